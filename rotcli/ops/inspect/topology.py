"""Closedness and connectivity of a triangle mesh from a compact sorted edge list.

This is the path :func:`rotcli.ops.inspect.manifold.analyse` takes for meshes too big
for manifold3d (which needs about 300 bytes per face). It holds one 64-bit
key per half-edge (the two int32 vertex indices ``a``, ``b`` of ``a → b``
packed into one word, 24 bytes per face) and decides what manifold3d's
acceptance test decides: the surface is closed and consistently oriented when
every edge is traversed as many times ``a → b`` as ``b → a``, so that each
half-edge can be paired with a twin. Like manifold3d it pairs up an edge that
four faces share, two each way (two closed pieces touching along an edge).

Differences from manifold3d, all on degenerate input: triangles that name a
vertex twice are left out of the pairing (manifold3d drops them too), but
manifold3d also collapses triangles folded flat onto each other (a triangle
and its reverse) and judges a surface that collapses to nothing not closed;
the edge list counts a surface made only of such folds (volume zero) as
closed.
"""

import numpy as np

#: Faces handled per piece when building the edge list (bounds the temporaries).
PIECE_FACES = 1 << 18


def is_closed(faces, vertex_count):
    """Whether every edge is traversed as often in one direction as in the other.

    Parameters
    ----------
    faces : ndarray, shape (m, 3), int
        Triangles indexing ``vertex_count`` welded vertices (exactly
        coincident positions merged), counter-clockwise seen from outside.
    vertex_count : int
        Number of vertices; must be below ``2**31``.

    Returns
    -------
    bool
        ``False`` for a mesh without (non-degenerate) faces.

    Notes
    -----
    The half-edges ``a → b`` with ``a < b`` go into one array as ``a·2³² + b``
    and those with ``a > b`` into another as ``b·2³² + a`` (their twin's key);
    both are sorted in place. The mesh is closed exactly when the two sorted
    arrays are equal: each forward half-edge then has a backward twin and the
    other way round. Peak memory is the two arrays, 8 bytes per half-edge,
    plus one piece of temporaries.
    """
    faces = np.asarray(faces).reshape(-1, 3)
    if vertex_count >= 2**31:
        raise ValueError(f"{vertex_count} vertices: the edge list holds vertex indices as int32")
    forward_count = total = 0
    for piece in _pieces(faces):
        a, b = _half_edges(piece)
        forward_count += int(np.count_nonzero(a < b))
        total += len(a)
    backward_count = total - forward_count
    if total == 0 or forward_count != backward_count:
        return False
    forward = np.empty(forward_count, dtype=np.int64)
    backward = np.empty(backward_count, dtype=np.int64)
    f_at = b_at = 0
    for piece in _pieces(faces):
        a, b = _half_edges(piece)
        ahead = a < b
        keys = np.where(ahead, (a << 32) | b, (b << 32) | a)
        chosen = keys[ahead]
        forward[f_at : f_at + len(chosen)] = chosen
        f_at += len(chosen)
        chosen = keys[~ahead]
        backward[b_at : b_at + len(chosen)] = chosen
        b_at += len(chosen)
    forward.sort()
    backward.sort()
    return bool(np.array_equal(forward, backward))


def _pieces(faces):
    for start in range(0, len(faces), PIECE_FACES):
        yield faces[start : start + PIECE_FACES]


def _proper(piece):
    # Triangles naming three distinct vertices (manifold3d drops the others too).
    return (piece[:, 0] != piece[:, 1]) & (piece[:, 1] != piece[:, 2]) & (piece[:, 2] != piece[:, 0])


def _half_edges(piece):
    """Tails and heads (int64) of the half-edges of a piece's proper triangles, corner order."""
    tri = piece[_proper(piece)].astype(np.int64)
    tails = tri.ravel()
    heads = tri[:, [1, 2, 0]].ravel()
    return tails, heads
