"""Is a triangle mesh a closed oriented 2-manifold, and its volume, area and genus.

manifold3d decides closedness: it accepts a mesh only when every edge is
shared by exactly two triangles that traverse it in opposite directions (a
closed, consistently oriented surface). Topology is taken by position: exactly
coincident vertices are welded first, so a triangle soup (STL) or a mesh split
along normal/UV seams (glTF, OBJ) is measured as the surface it draws.

Volume and area are computed here in float64 with numpy (divergence
theorem, summed piece by piece) for every mesh, closed or not: manifold3d only
judges, since its own measures come from float32 positions and change with its
version (2.x sums in float32 too), and ``apply --check``'s tolerances need
numbers computed the same way before and after.

manifold3d holds the whole mesh in its own structures, about 300 bytes per
face (a 23.6M-face mesh peaked at 7.5 GiB). Past :func:`manifold_face_limit`
faces the ``edges`` path of :mod:`rotcli.ops.inspect.topology` decides closedness
instead, from a sorted half-edge list (24 bytes per face); genus and
components are computed the same way on both paths. Results say which path was taken (``topology``).
"""

import os

import numpy as np

from rotcli.ops.inspect import topology
from rotcli.ops.inspect.manifold_adapter import measure_solid
from rotcli.ops.scene.weld import weld

#: Default largest face count analysed by manifold3d: about 150 MiB of its structures at
#: 300 bytes per face. Bigger meshes go to the sorted edge list (24 bytes per face, the same
#: verdicts: tests/test_manifold.py), so that ``info`` of a 1.3M-face scan stays near 300 MiB
#: rather than 550 MiB. ``ROTCLI_MANIFOLD_MAX_FACES`` overrides it.
MANIFOLD_MAX_FACES = 524_288
#: The two ways :func:`analyse` decides closedness.
TOPOLOGY_PATHS = ("manifold3d", "edges")
#: Faces per piece in :func:`surface_measures` (bounds its float64 temporaries).
PIECE_FACES = 1 << 18


def manifold_face_limit():
    """The largest face count :func:`analyse` hands to manifold3d.

    ``ROTCLI_MANIFOLD_MAX_FACES`` (a non-negative integer) when set, else
    :data:`MANIFOLD_MAX_FACES`; a value that is not an integer is ignored.
    """
    text = os.environ.get("ROTCLI_MANIFOLD_MAX_FACES", "").strip()
    try:
        return max(0, int(text.replace("_", "")))
    except ValueError:
        return MANIFOLD_MAX_FACES


def topology_path(face_count):
    """``"manifold3d"`` up to :func:`manifold_face_limit` faces, ``"edges"`` above."""
    return "manifold3d" if face_count <= manifold_face_limit() else "edges"


def analyse(vertices, faces, *, welded=False, path=None):
    """Manifold properties of one triangle mesh.

    Parameters
    ----------
    vertices : array_like, shape (n, 3)
        Positions (any float type; float64 world space from
        :mod:`rotcli.ops.scene.meshes`).
    faces : array_like, shape (m, 3), int
        Triangles, counter-clockwise seen from outside.
    welded : bool, optional
        The caller has already merged exactly coincident vertices (as
        :func:`rotcli.ops.scene.meshes.load` does for STL); skips that step.
    path : {"manifold3d", "edges"}, optional
        How closedness is decided; by default :func:`topology_path` of the
        face count.

    Returns
    -------
    dict
        ``closed`` (bool): manifold3d accepted it and it has faces.
        ``volume`` (float or None): when closed, ``signed_volume`` (negative
        when the surface is inside out), else ``None``.
        ``signed_volume`` (float): numpy divergence-theorem volume, measured
        from the mean of the referenced vertices (so an open mesh's value does
        not change when the mesh is rotated or moved).
        ``area`` (float): surface area (numpy, float64, on both paths).
        ``genus`` (int or None): when closed, the sum of the components'
        genera, ``components − χ/2`` with ``χ = V − E + F`` (manifold3d's own
        ``genus()`` is ``1 − χ/2``, i.e. −1 for two spheres).
        ``status`` (str): manifold3d's status name (``NoError``,
        ``NotManifold``, ``NonFiniteVertex``, …); the ``edges`` path says
        ``NoError``, ``NotManifold`` or ``NonFiniteVertex`` in the same cases.
        ``components`` (int): edge-connected pieces.
        ``topology`` (str): the path taken, ``manifold3d`` or ``edges``.
    """
    vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    faces = np.asarray(faces).reshape(-1, 3)
    if not np.issubdtype(faces.dtype, np.integer):
        faces = faces.astype(np.int64)
    path = path or topology_path(len(faces))
    if path not in TOPOLOGY_PATHS:
        raise ValueError(f"unknown topology path {path!r}")
    if len(faces) and (faces.min() < 0 or faces.max() >= len(vertices)):
        return _result(False, None, None, None, None, "VertexOutOfBounds", 0, path)
    if not welded:
        vertices, faces = weld(vertices, faces)
    signed_volume, area, _ = surface_measures(vertices, faces, perimeter=False)
    components = count_components(faces)
    if len(faces) == 0:
        return _result(False, None, 0.0, 0.0, None, "NoError", 0, path)
    if path == "edges":
        return _analyse_edges(vertices, faces, signed_volume, area, components, path)
    status, volume, _ = measure_solid(vertices, faces)
    if (status == "NoError" and volume is None) or (status == "NonFiniteVertex" and np.isfinite(vertices).all()):
        # What manifold3d cannot judge from float32 positions: 2.x and 3.x build an empty solid from
        # some closed meshes that 4.x keeps (a flat box, a vertex far beyond the others), and a
        # coordinate past float32's range (3.4e38) becomes infinite. The edge rule judges those,
        # so that every version gives the same verdict.
        return _analyse_edges(vertices, faces, signed_volume, area, components, path)
    if volume is None:
        return _result(False, None, signed_volume, area, None, status, components, path)
    # manifold3d only judges: its own measures come from float32 positions (2.x also sums in
    # float32), so they would change with its version; numpy's float64 ones do not.
    return _result(
        True, signed_volume, signed_volume, area, _genus(faces, len(vertices), components), status, components, path
    )


def _analyse_edges(vertices, faces, signed_volume, area, components, path):
    if not np.isfinite(vertices).all():
        return _result(False, None, signed_volume, area, None, "NonFiniteVertex", components, path)
    if not topology.is_closed(faces, len(vertices)):
        return _result(False, None, signed_volume, area, None, "NotManifold", components, path)
    genus = _genus(faces, len(vertices), components)
    return _result(True, signed_volume, signed_volume, area, genus, "NoError", components, path)


def _genus(faces, vertex_count, components):
    # Closed, so every edge borders exactly two faces: E = 3F/2; χ = V − E + F per
    # component sums to the whole mesh's, and each component's genus is 1 − χᵢ/2.
    euler = int(np.count_nonzero(_used(faces, vertex_count))) - len(faces) * 3 // 2 + len(faces)
    return int(components - euler // 2)


def surface_measures(vertices, faces, *, perimeter=True):
    """Signed volume, area and total edge length of a triangle mesh, in float64.

    Parameters
    ----------
    vertices : array_like, shape (n, 3)
    faces : array_like, shape (m, 3), int
    perimeter : bool, optional
        Measure the total edge length (``False``: 0.0 is returned for it, a
        third of the work saved where only volume and area are wanted).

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
    faces = np.asarray(faces).reshape(-1, 3)
    if len(faces) == 0:
        return 0.0, 0.0, 0.0
    vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    origin = vertices[_used(faces, len(vertices))].mean(axis=0)
    signed_volume = area = edges = 0.0
    for start in range(0, len(faces), PIECE_FACES):
        piece = faces[start : start + PIECE_FACES]
        p0, p1, p2 = (vertices[piece[:, i]] - origin for i in range(3))
        signed_volume += float(np.einsum("ij,ij->", p0, np.cross(p1, p2)) / 6.0)
        area += float(np.linalg.norm(np.cross(p1 - p0, p2 - p0), axis=1).sum() / 2.0)
        if perimeter:
            edges += float(sum(np.linalg.norm(b - a, axis=1).sum() for a, b in ((p0, p1), (p1, p2), (p2, p0))))
    return signed_volume, area, edges


def count_components(faces):
    """Number of edge-connected pieces of a triangle mesh (isolated vertices not counted).

    Parameters
    ----------
    faces : array_like, shape (m, 3), int

    Returns
    -------
    int

    Notes
    -----
    Union-find in rounds: every edge that joins two trees hooks the larger
    root onto the smaller one, then pointers jump to the roots, until every
    edge joins two vertices of one tree (a few rounds even on large meshes).
    Trees only ever merge, so an edge found inside one tree is dropped for
    good: the first rounds take the edges from the faces a piece at a time,
    and the ones still joining two trees are kept once they are few. Peak
    memory is the parent array and a piece of temporaries, not the 2·m edges.
    """
    faces = np.asarray(faces).reshape(-1, 3)
    if len(faces) == 0:
        return 0
    used = _used(faces, int(faces.max()) + 1)
    # int32 where it fits: this runs on the biggest meshes.
    index = np.int32 if len(used) < 2**31 else np.int64
    local = None if used.all() else np.cumsum(used, dtype=index) - 1
    parent = np.arange(int(np.count_nonzero(used)), dtype=index)

    def face_edges():
        for start in range(0, len(faces), PIECE_FACES):
            piece = faces[start : start + PIECE_FACES]
            piece = (local[piece] if local is not None else piece).astype(index, copy=False)
            yield piece[:, [0, 1]].ravel(), piece[:, [1, 2]].ravel()

    edges = None  # the edges still joining two trees, once few enough to hold
    while True:
        hooked = parent.copy()
        kept: list[tuple[np.ndarray, np.ndarray]] | None = []
        kept_size, joined = 0, False
        for a, b in face_edges() if edges is None else [edges]:
            ra, rb = parent[a], parent[b]
            differ = ra != rb
            if not differ.any():
                continue
            joined = True
            np.minimum.at(hooked, np.maximum(ra, rb)[differ], np.minimum(ra, rb)[differ])
            if kept is not None:
                kept_size += int(np.count_nonzero(differ))
                kept = kept + [(a[differ], b[differ])] if kept_size <= len(faces) // 2 else None
        if not joined:
            break
        parent = hooked
        del hooked
        while True:
            jumped = parent[parent]
            if np.array_equal(jumped, parent):
                break
            parent = jumped
        if kept is not None:
            edges = (np.concatenate([k[0] for k in kept]), np.concatenate([k[1] for k in kept])) if kept else None
            if edges is None:
                break
    return len(np.unique(parent))


def _used(faces, count):
    used = np.zeros(count, dtype=bool)
    used[faces.ravel()] = True
    return used


def _result(closed, volume, signed_volume, area, genus, status, components, path):
    return {
        "closed": closed,
        "volume": volume,
        "signed_volume": signed_volume,
        "area": area,
        "genus": genus,
        "status": status,
        "components": components,
        "topology": path,
    }
