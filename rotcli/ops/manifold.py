"""Is a triangle mesh a closed oriented 2-manifold, and its volume, area and genus.

manifold3d decides closedness: it accepts a mesh only when every edge is
shared by exactly two triangles that traverse it in opposite directions (a
closed, consistently oriented surface). Topology is taken by position: exactly
coincident vertices are welded first, so a triangle soup (STL) or a mesh split
along normal/UV seams (glTF, OBJ) is measured as the surface it draws.

Volume and area are also computed here in float64 with numpy (divergence
theorem), for meshes manifold3d refuses and for ``apply --check``, whose
tolerances need numbers computed the same way before and after.
"""

import numpy as np

from rotcli.ops.meshes import weld


def analyse(vertices, faces, *, welded=False):
    """Manifold properties of one triangle mesh.

    Parameters
    ----------
    vertices : array_like, shape (n, 3)
        Positions (any float type; float64 world space from
        :mod:`rotcli.ops.meshes`).
    faces : array_like, shape (m, 3), int
        Triangles, counter-clockwise seen from outside.
    welded : bool, optional
        The caller has already merged exactly coincident vertices (as
        :func:`rotcli.ops.meshes.load` does for STL); skips that step.

    Returns
    -------
    dict
        ``closed`` (bool): manifold3d accepted it and it has faces.
        ``volume`` (float or None): manifold3d's volume when closed (negative
        when the surface is inside out), else ``None``.
        ``signed_volume`` (float): numpy divergence-theorem volume, measured
        from the mean of the referenced vertices (so an open mesh's value does
        not change when the mesh is rotated or moved).
        ``area`` (float): manifold3d's surface area when closed, else numpy's.
        ``genus`` (int or None): when closed, the sum of the components'
        genera, ``components − χ/2`` with ``χ = V − E + F`` (manifold3d's own
        ``genus()`` is ``1 − χ/2``, i.e. −1 for two spheres).
        ``status`` (str): manifold3d's status name (``NoError``,
        ``NotManifold``, ``NonFiniteVertex``, …).
        ``components`` (int): edge-connected pieces.
    """
    import manifold3d

    vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if len(faces) and (faces.min() < 0 or faces.max() >= len(vertices)):
        return _result(False, None, None, None, None, "VertexOutOfBounds", 0)
    if not welded:
        vertices, faces = weld(vertices, faces)
    signed_volume, area, _ = surface_measures(vertices, faces)
    components = count_components(faces)
    if len(faces) == 0:
        return _result(False, None, 0.0, 0.0, None, "NoError", 0)
    mesh = manifold3d.Mesh(
        vert_properties=np.ascontiguousarray(vertices, dtype=np.float32),
        tri_verts=np.ascontiguousarray(faces, dtype=np.uint32),
    )
    solid = manifold3d.Manifold(mesh)
    status = solid.status().name
    if status != "NoError" or solid.is_empty():
        return _result(False, None, signed_volume, area, None, status, components)
    # manifold3d accepted it, so every edge borders exactly two faces: E = 3F/2.
    euler = int(np.count_nonzero(_used(faces, len(vertices)))) - len(faces) * 3 // 2 + len(faces)
    genus = components - euler // 2
    volume, area = float(solid.volume()), float(solid.surface_area())
    return _result(True, volume, signed_volume, area, int(genus), status, components)


def surface_measures(vertices, faces):
    """Signed volume, area and total edge length of a triangle mesh, in float64.

    Parameters
    ----------
    vertices : array_like, shape (n, 3)
    faces : array_like, shape (m, 3), int

    Returns
    -------
    signed_volume : float
        ``Σ p0 · (p1 × p2) / 6`` with positions measured from the mean of the
        referenced vertices (the mesh's volume when it is closed; positive when
        its faces wind counter-clockwise seen from outside).
    area : float
        ``Σ |(p1 − p0) × (p2 − p0)| / 2``.
    perimeter : float
        Sum of the three edge lengths of every face (used to bound how much
        rounding the positions can change the area).
    """
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if len(faces) == 0:
        return 0.0, 0.0, 0.0
    vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    origin = vertices[_used(faces, len(vertices))].mean(axis=0)
    p0, p1, p2 = (vertices[faces[:, i]] - origin for i in range(3))
    signed_volume = float(np.einsum("ij,ij->", p0, np.cross(p1, p2)) / 6.0)
    area = float(np.linalg.norm(np.cross(p1 - p0, p2 - p0), axis=1).sum() / 2.0)
    perimeter = float(sum(np.linalg.norm(b - a, axis=1).sum() for a, b in ((p0, p1), (p1, p2), (p2, p0))))
    return signed_volume, area, perimeter


def count_components(faces):
    """Number of edge-connected pieces of a triangle mesh (isolated vertices not counted).

    Parameters
    ----------
    faces : array_like, shape (m, 3), int

    Returns
    -------
    int
    """
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if len(faces) == 0:
        return 0
    used = _used(faces, int(faces.max()) + 1)
    local = (np.cumsum(used) - 1)[faces]
    a = local[:, [0, 1]].ravel()
    b = local[:, [1, 2]].ravel()
    parent = np.arange(int(np.count_nonzero(used)))
    # Hook roots onto smaller roots, then jump pointers to the roots, until every
    # edge joins two vertices with the same root (a few rounds even on large meshes).
    while True:
        ra, rb = parent[a], parent[b]
        differ = ra != rb
        if not differ.any():
            break
        np.minimum.at(parent, np.maximum(ra, rb)[differ], np.minimum(ra, rb)[differ])
        while True:
            jumped = parent[parent]
            if np.array_equal(jumped, parent):
                break
            parent = jumped
    return int(len(np.unique(parent)))


def _used(faces, count):
    used = np.zeros(count, dtype=bool)
    used[faces.ravel()] = True
    return used


def _result(closed, volume, signed_volume, area, genus, status, components):
    return {
        "closed": closed,
        "volume": volume,
        "signed_volume": signed_volume,
        "area": area,
        "genus": genus,
        "status": status,
        "components": components,
    }
