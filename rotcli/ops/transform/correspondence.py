"""Which parts of two meshes correspond, and how far apart they are: the geometry behind ``apply --check``.

:mod:`rotcli.ops.transform.check` pairs the input (moved by the matrix) with
the output: stored vertex by stored vertex, face corners in file order, or
faces matched by position where a converter may have reordered them. The
functions here measure those pairings a piece of faces at a time, so that a
big mesh's ``(k, 3, 3)`` corner arrays are never all held.
"""

import numpy as np

from rotcli.ops.scene.weld import hash_rows

#: Faces compared per piece (bounds the (k, 3, 3) float64 corner temporaries).
PIECE_FACES = 1 << 16


def in_pieces(test, want, got, tolerance):
    """``test(want, got, tolerance)`` on the face corners piece by piece, results joined.

    ``want`` and ``got`` are ``(positions, vertex_map, faces)``: the corners
    of face ``f`` are ``positions[vertex_map[faces[f]]]`` (``positions[faces[f]]``
    without a map). ``(k, 3, 3)`` float64 corners for all faces would take 144
    bytes per face; pieces of :data:`PIECE_FACES` keep that bounded on big meshes.
    """
    results = []
    for start in range(0, len(want[2]), PIECE_FACES):
        piece = slice(start, start + PIECE_FACES)
        found = test(corners(want, piece), corners(got, piece), tolerance)
        if test is turned_faces:
            found = found + start
        results.append(found)
    if not results:
        return test(np.zeros((0, 3, 3)), np.zeros((0, 3, 3)), tolerance)
    return np.concatenate(results)


def corners(side, piece):
    """The corners ``(k, 3, 3)`` of ``faces[piece]`` of a ``(positions, vertex_map, faces)`` side."""
    positions, vertex_map, faces = side
    indices = faces[piece]
    return positions[indices if vertex_map is None else vertex_map[indices]]


def rotated_match(want, got):
    """Indices into ``got`` listing its triangles in ``want``'s order, or ``None`` when the two
    sets of triangles differ; a triangle matches its own rotations (same orientation) only."""
    if want.shape != got.shape:
        return None

    def canonical(faces):
        first = np.argmin(faces, axis=1)[:, None]
        return np.take_along_axis(faces, (first + np.arange(3)) % 3, axis=1)

    a, b = canonical(want), canonical(got)
    order_a, order_b = np.lexsort(a.T[::-1]), np.lexsort(b.T[::-1])
    if not np.array_equal(a[order_a], b[order_b]):
        return None
    order = np.empty(len(want), dtype=np.int64)
    order[order_a] = order_b
    return order


_CYCLIC = ((1, 2, 0), (2, 0, 1))
_REVERSED = ((0, 2, 1), (2, 1, 0), (1, 0, 2))


def corner_errors(want, got, tolerance, orders=_CYCLIC + _REVERSED):
    """Per face, the largest corner distance (max-norm) under the best corner order.

    A face whose corners are listed in another order is the same triangle (its
    orientation is the winding test's business), so faces that do not match in
    the stored order are tried in the other five orders.
    """
    errors = np.abs(got - want).max(axis=(1, 2)) if len(want) else np.zeros(0)
    bad = np.flatnonzero(~(errors <= tolerance))
    for order in orders:
        if not len(bad):
            break
        tried = np.abs(got[bad][:, order] - want[bad]).max(axis=(1, 2))
        errors[bad] = np.minimum(errors[bad], tried)
        bad = bad[~(errors[bad] <= tolerance)]
    return errors


def match_faces(want, got, tolerance):
    """For each face of ``want``, the index of a face of ``got`` with the same corners.

    Parameters
    ----------
    want, got : ndarray, shape (m, 3, 3) and (k, 3, 3)
        Face corners.
    tolerance : float
        Largest allowed corner distance (max-norm), any corner order.

    Returns
    -------
    ndarray, shape (m,), int64
        Index into ``got``, or −1 where no face matches.

    Notes
    -----
    Face centroids are binned in cubes of ``4 · tolerance``; a matching face's
    centroid moves by at most ``tolerance``, so it lies in the same or a
    neighbouring cube. The own cube is searched first, the 26 neighbours
    only for faces still unmatched; corners in the same cyclic order first,
    then reversed ones.
    """
    import itertools

    found = np.full(len(want), -1, dtype=np.int64)
    if not len(want) or not len(got):
        return found
    cell = 4.0 * tolerance if tolerance > 0 else 1.0
    cells_want = np.floor(want.mean(axis=1) / cell).astype(np.int64)
    cells_got = np.floor(got.mean(axis=1) / cell).astype(np.int64)
    keys = hash_rows(cells_got.view(np.uint64))
    order = np.argsort(keys, kind="stable")
    keys = keys[order]
    offsets = sorted(itertools.product((-1, 0, 1), repeat=3), key=lambda o: o != (0, 0, 0))
    # Same-winding matches first, so that a double-sided pair of faces is not cross-matched.
    for orders, offset in itertools.product((_CYCLIC, _CYCLIC + _REVERSED), offsets):
        rows = np.flatnonzero(found < 0)
        if not len(rows):
            break
        query = hash_rows(np.ascontiguousarray(cells_want[rows] + offset).view(np.uint64))
        low, high = np.searchsorted(keys, query, "left"), np.searchsorted(keys, query, "right")
        for k in range(int((high - low).max(initial=0))):
            take = (high - low > k) & (found[rows] < 0)
            candidates = order[low[take] + k]
            ok = corner_errors(want[rows[take]], got[candidates], tolerance, orders) <= tolerance
            found[rows[take][ok]] = candidates[ok]
    return found


def turned_faces(want, got, tolerance):
    """Indices of faces whose normal points against the expected one (cosine below −0.5).

    Only faces whose orientation survives rounding are judged: moving each
    corner by up to ``√3 · tolerance`` changes ``(b − a) × (c − a)`` by at most
    about ``2√3 · tolerance · perimeter``, so slivers and zero-area faces whose
    doubled area is below four times that are skipped.
    """
    if not len(want):
        return np.zeros(0, dtype=np.int64)
    n_want = np.cross(want[:, 1] - want[:, 0], want[:, 2] - want[:, 0])
    n_got = np.cross(got[:, 1] - got[:, 0], got[:, 2] - got[:, 0])
    size_want, size_got = np.linalg.norm(n_want, axis=1), np.linalg.norm(n_got, axis=1)
    perimeter = sum(np.linalg.norm(want[:, i] - want[:, (i + 1) % 3], axis=1) for i in range(3))
    judged = size_want > 8.0 * np.sqrt(3.0) * tolerance * perimeter
    dots = np.einsum("ij,ij->i", n_want, n_got)
    return np.flatnonzero(judged & (dots < -0.5 * size_want * size_got))


def magnitude(vertices):
    # max |x| without an |x| copy of the array
    return float(max(-vertices.min(), vertices.max())) if len(vertices) else 0.0


def vertex_errors(got, want, count):
    """The stored vertex of ``got`` farthest (max-norm) from ``want``'s, and that distance.

    ``got`` and ``want`` are ``(positions, vertex_map)``: stored vertex ``i``
    is ``positions[vertex_map[i]]`` (``positions[i]`` without a map). Measured
    a piece at a time, without a distance array of all ``count`` vertices; the
    index is ``np.argmax``'s over all of them (the first of equals, the first
    NaN before any number).
    """
    worst = []
    for start in range(0, count, PIECE_FACES):
        piece = slice(start, start + PIECE_FACES)
        rows = [p[piece] if m is None else p[m[piece]] for p, m in (got, want)]
        errors = np.abs(rows[0] - rows[1]).max(axis=1)
        at = int(np.argmax(errors))
        worst.append((errors[at], start + at))
    if not worst:
        return 0, 0.0
    at = int(np.argmax([error for error, _ in worst]))
    return worst[at][1], float(worst[at][0])
