"""Closedness and connectivity of a triangle mesh from a compact sorted edge list.

This is how :func:`rotcli.ops.inspect.manifold.analyse` counts the
edge-connected pieces of every mesh, and decides closedness for meshes too big
for manifold3d (which needs about 300 bytes per face). It holds one 64-bit
key per half-edge (the two vertex indices ``a``, ``b`` of ``a → b`` packed
into one word) and decides what manifold3d's acceptance test decides: the
surface is closed and consistently oriented when every edge is traversed as
many times ``a → b`` as ``b → a``, so that each half-edge can be paired with a
twin. Like manifold3d it pairs up an edge that four faces share, two each way
(two closed pieces touching along an edge).

The keys of a big mesh are not all held at once: a first pass over the faces
counts the half-edges by their lower vertex, and each later pass takes the
half-edges of one range of lower vertices (at most :data:`BUCKET_BYTES` of
keys), sorts them, compares the two directions and joins the range's distinct
edges into a union-find forest of the vertices. A mesh of 23.6 M faces then
holds 128 MiB of keys rather than 540 MiB.

Differences from manifold3d, all on degenerate input: triangles that name a
vertex twice are left out of the pairing (manifold3d drops them too; their
edges still connect their vertices), but manifold3d also collapses triangles
folded flat onto each other (a triangle and its reverse) and judges a surface
that collapses to nothing not closed; the edge list counts a surface made only
of such folds (volume zero) as closed.
"""

import numpy as np

#: Faces handled per piece of a pass (bounds the temporaries).
PIECE_FACES = 1 << 18
#: Most bytes of half-edge keys held at once; a mesh with more is taken a range of vertices at a time.
BUCKET_BYTES = 1 << 27
#: Distinct edges joined into the forest at a time (bounds the temporaries of the join).
JOIN_EDGES = 1 << 20
#: The three sides of a triangle as (tail, head) corners.
_SIDES = ((0, 1), (1, 2), (2, 0))
_LOW_WORD = (1 << 32) - 1


def edge_topology(faces, vertex_count):
    """Whether a mesh is closed and oriented, and how many edge-connected pieces it has.

    Parameters
    ----------
    faces : ndarray, shape (m, 3), int
        Triangles indexing ``vertex_count`` welded vertices (exactly
        coincident positions merged), counter-clockwise seen from outside.
    vertex_count : int
        Number of vertices; must be below ``2**31``.

    Returns
    -------
    closed : bool
        Every edge is traversed as often in one direction as in the other
        (``False`` for a mesh without non-degenerate faces).
    components : int
        Edge-connected pieces (vertices no face uses are not counted).

    Notes
    -----
    A half-edge ``a → b`` with ``a < b`` is *forward* and keyed ``a·2³² + b``;
    one with ``a > b`` is *backward* and keyed by its twin, ``b·2³² + a``. The
    mesh is closed exactly when the sorted forward keys equal the sorted
    backward keys, range by range of the lower vertex. The distinct keys of a
    range are its edges, joined into the forest by hooking the larger root
    under the smaller one and jumping pointers to the roots, until every edge
    joins one tree. Peak memory is one range's keys, the forest (one index a
    vertex) and a piece of temporaries.
    """
    faces = np.asarray(faces).reshape(-1, 3)
    if vertex_count >= 2**31:
        raise ValueError(f"{vertex_count} vertices: the edge list holds vertex indices as int32")
    if len(faces) == 0:
        return False, 0
    index = np.int32  # vertex_count < 2**31, checked above
    parent = np.arange(vertex_count, dtype=index)
    used = np.zeros(vertex_count, dtype=bool)
    used[faces.ravel()] = True
    proper = _proper(faces)
    if proper.all():
        proper = None
    else:
        # A triangle naming a vertex twice has no half-edges to pair, but connects its vertices.
        degenerate = faces[~proper]
        _join(parent, degenerate[:, [0, 1]].ravel(), degenerate[:, [1, 2]].ravel())
    shift = max(0, int(vertex_count - 1).bit_length() - 12)  # about 4096 bins of lower vertices
    forward_bins, backward_bins = _count_bins(faces, proper, shift, vertex_count >> shift)
    closed = bool(forward_bins.sum()) and np.array_equal(forward_bins, backward_bins)
    ranges = _buckets(forward_bins + backward_bins)
    for first, last in ranges:
        window = (first << shift, last << shift) if len(ranges) > 1 else None
        forward, backward = _bucket_keys(
            faces, proper, window, forward_bins[first:last].sum(), backward_bins[first:last].sum()
        )
        forward.sort()
        backward.sort()
        closed = closed and np.array_equal(forward, backward)
        if closed:
            edges = forward  # the backward keys are the same
        else:
            edges = np.concatenate([forward, backward])
            edges.sort()
        del forward, backward
        distinct = np.empty(len(edges), dtype=bool)
        distinct[:1] = True
        np.not_equal(edges[1:], edges[:-1], out=distinct[1:])
        edges = edges[distinct]
        del distinct
        for start in range(0, len(edges), JOIN_EDGES):
            chunk = edges[start : start + JOIN_EDGES]
            _join(parent, (chunk >> 32).astype(index), (chunk & _LOW_WORD).astype(index))
    return bool(closed), _count_roots(parent, used)


def _proper(piece):
    # Triangles naming three distinct vertices (manifold3d drops the others too).
    return (piece[:, 0] != piece[:, 1]) & (piece[:, 1] != piece[:, 2]) & (piece[:, 2] != piece[:, 0])


def _count_bins(faces, proper, shift, top_bin):
    """Forward and backward half-edges of the proper triangles, per bin of lower vertex (``lower >> shift``)."""
    forward = np.zeros(top_bin + 1, dtype=np.int64)
    backward = np.zeros(top_bin + 1, dtype=np.int64)
    for piece in _proper_pieces(faces, proper):
        for tail, head in _SIDES:
            a, b = piece[:, tail], piece[:, head]
            low = np.minimum(a, b) >> shift
            ahead = a < b
            forward += np.bincount(low[ahead], minlength=top_bin + 1)
            backward += np.bincount(low[~ahead], minlength=top_bin + 1)
    return forward, backward


def _proper_pieces(faces, proper):
    # The proper triangles a piece at a time (``proper`` None: all are).
    for start in range(0, len(faces), PIECE_FACES):
        piece = faces[start : start + PIECE_FACES]
        yield piece if proper is None else piece[proper[start : start + PIECE_FACES]]


def _buckets(bin_counts):
    """Ranges ``[first, last)`` of bins whose keys fit in :data:`BUCKET_BYTES` (a bigger bin alone)."""
    limit = max(1, BUCKET_BYTES // 8)
    ranges, first, held = [], 0, 0
    for at, count in enumerate(bin_counts.tolist()):
        if held and held + count > limit:
            ranges.append((first, at))
            first, held = at, 0
        held += count
    if held:
        ranges.append((first, len(bin_counts)))
    return ranges


def _bucket_keys(faces, proper, window, forward_count, backward_count):
    """The forward and backward keys of proper half-edges, lower vertex in ``window`` (``[low, high)``; None: all)."""
    forward = np.empty(int(forward_count), dtype=np.int64)
    backward = np.empty(int(backward_count), dtype=np.int64)
    f_at = b_at = 0
    for piece in _proper_pieces(faces, proper):
        for tail, head in _SIDES:
            a, b = piece[:, tail], piece[:, head]
            if window is not None:
                # One unsigned comparison tests low <= lower < high; only the range's half-edges go on.
                lower = np.minimum(a, b).astype(np.int64)
                inside = np.flatnonzero((lower - window[0]).astype(np.uint64) < window[1] - window[0])
                a, b = a[inside], b[inside]
            ahead = a < b
            keys = (np.minimum(a, b).astype(np.int64) << 32) | np.maximum(a, b)
            chosen = keys[ahead]
            forward[f_at : f_at + len(chosen)] = chosen
            f_at += len(chosen)
            chosen = keys[~ahead]
            backward[b_at : b_at + len(chosen)] = chosen
            b_at += len(chosen)
    return forward, backward


def _join(parent, a, b):
    """Join the trees of ``parent`` that the edges ``a–b`` connect; every pointer ends at its root."""
    while len(a):
        roots_a, roots_b = parent[a], parent[b]
        apart = roots_a != roots_b
        if not apart.any():
            break
        # Edges inside one tree stay inside it: only the others are looked at again.
        a, b, roots_a, roots_b = a[apart], b[apart], roots_a[apart], roots_b[apart]
        np.minimum.at(parent, np.maximum(roots_a, roots_b), np.minimum(roots_a, roots_b))
        _jump(parent)


def _jump(parent):
    # Pointers always point to smaller indices, so this ends (in about log₂ of the depth rounds).
    while True:
        jumped = parent[parent]
        if np.array_equal(jumped, parent):
            return
        parent[:] = jumped


def _count_roots(parent, used):
    # After _jump every vertex points at its tree's root, the tree's smallest vertex (a used one).
    return int(np.count_nonzero(used & (parent == np.arange(len(parent), dtype=parent.dtype))))
