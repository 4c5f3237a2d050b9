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
instead, from a sorted half-edge list (8 bytes a half-edge, at most
:data:`rotcli.ops.inspect.topology.BUCKET_BYTES` of it held at once); genus and
components (counted from the same edge list) are computed the same way on both
paths. Results say which path was taken (``topology``).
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
#: Largest copy of the positions :func:`surface_measures` makes to measure them from their mean once.
CENTRED_BYTES = 1 << 26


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
    if len(faces) == 0:
        return _result(False, None, 0.0, 0.0, None, "NoError", 0, path)
    closed_by_edges, components = topology.edge_topology(faces, len(vertices))
    if path == "edges":
        return _analyse_edges(vertices, faces, signed_volume, area, components, path, closed_by_edges)
    status, volume, _ = measure_solid(vertices, faces)
    if (status == "NoError" and volume is None) or (status == "NonFiniteVertex" and np.isfinite(vertices).all()):
        # What manifold3d cannot judge from float32 positions: 2.x and 3.x build an empty solid from
        # some closed meshes that 4.x keeps (a flat box, a vertex far beyond the others), and a
        # coordinate past float32's range (3.4e38) becomes infinite. The edge rule judges those,
        # so that every version gives the same verdict.
        return _analyse_edges(vertices, faces, signed_volume, area, components, path, closed_by_edges)
    if volume is None:
        return _result(False, None, signed_volume, area, None, status, components, path)
    # manifold3d only judges: its own measures come from float32 positions (2.x also sums in
    # float32), so they would change with its version; numpy's float64 ones do not.
    return _result(
        True, signed_volume, signed_volume, area, _genus(faces, len(vertices), components), status, components, path
    )


def _analyse_edges(vertices, faces, signed_volume, area, components, path, closed):
    if not np.isfinite(vertices).all():
        return _result(False, None, signed_volume, area, None, "NonFiniteVertex", components, path)
    if not closed:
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
    # Measured from the origin once where that copy is small; else a piece of corners at a time.
    centred = len(vertices) * 24 <= CENTRED_BYTES
    points = vertices - origin if centred else vertices
    signed_volume = area = edges = 0.0
    for start in range(0, len(faces), PIECE_FACES):
        piece = faces[start : start + PIECE_FACES]
        p0, p1, p2 = (np.take(points, piece[:, i], axis=0) for i in range(3))
        if not centred:
            p0 -= origin
            p1 -= origin
            p2 -= origin
        signed_volume += float(np.einsum("ij,ij->", p0, _cross(p1, p2)) / 6.0)
        area += float(np.linalg.norm(_cross(p1 - p0, p2 - p0), axis=1).sum() / 2.0)
        if perimeter:
            edges += float(sum(np.linalg.norm(b - a, axis=1).sum() for a, b in ((p0, p1), (p1, p2), (p2, p0))))
    return signed_volume, area, edges


def _cross(a, b):
    """``np.cross`` of two (k, 3) float64 arrays, the same products and differences without its overhead (2.5x)."""
    out = np.empty_like(a)
    product = np.empty(len(a), dtype=a.dtype)
    for column, (j, k) in enumerate(((1, 2), (2, 0), (0, 1))):
        np.multiply(a[:, j], b[:, k], out=out[:, column])
        np.multiply(a[:, k], b[:, j], out=product)
        out[:, column] -= product
    return out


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
