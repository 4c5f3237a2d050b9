"""Welding a triangle soup: exactly coincident positions merged, in first-occurrence order.

An STL stores each facet's corners apart; topology (closed, genus) and the
centroid of distinct points need them merged. :func:`weld` sorts one 64-bit
hash per position (:func:`hash_rows`) instead of 24-byte rows, verifies that
no collision merged distinct points (and redoes the grouping exactly if one
did), and keeps the order in which positions first occur, so that welding a
rotated copy numbers its vertices as the original's.
"""

import numpy as np


def weld(vertices, faces):
    """Merge exactly coincident positions, keeping first-occurrence order.

    First-occurrence order (not sorted order) makes the welded vertex ``i`` of
    a rotated copy correspond to the welded vertex ``i`` of the original.

    Parameters
    ----------
    vertices : ndarray, shape (n, 3)
    faces : ndarray, shape (m, 3), int

    Returns
    -------
    vertices : ndarray, shape (k, 3), same dtype
        Distinct positions, ``k <= n``.
    faces : ndarray, shape (m, 3), int
        Faces re-indexed into them, of the input's integer type (the input
        array itself when no vertex merges).
    """
    vertices = np.asarray(vertices)
    faces = np.asarray(faces).reshape(-1, 3)
    if not np.issubdtype(faces.dtype, np.integer):
        faces = faces.astype(np.int64)
    if len(vertices) == 0:
        return vertices.reshape(0, 3), faces
    # Sorting one 64-bit hash is ~5x faster than sorting 24-byte rows; a collision
    # would merge distinct points, so the result is verified and redone exactly if so.
    first, inverse = _groups(_position_hashes(vertices))
    if len(first) == len(vertices):
        # Nothing to merge (no two hashes equal, so no collision either): the faces stand.
        return vertices, faces
    if not _same_positions(vertices, first, inverse):
        keys = _position_bits(vertices).view(np.dtype((np.void, 24))).ravel()
        _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
        inverse = inverse.ravel()
    order = np.argsort(first)  # distinct indices: no ties to keep in order
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return np.take(vertices, first[order], axis=0), rank[inverse].astype(faces.dtype, copy=False)[faces]


def _position_bits(vertices):
    # Bit patterns, with -0.0 folded into 0.0 so that equal numbers weld.
    return np.ascontiguousarray(vertices + 0.0, dtype=np.float64).view(np.uint64).reshape(-1, 3)


def _same_positions(vertices, first, inverse, piece=1 << 20):
    # Every vertex has the bits of the first vertex of its group (no hash collision merged
    # two points), checked a piece at a time instead of on two (n, 3) copies.
    representatives = _position_bits(np.take(vertices, first, axis=0))
    for start in range(0, len(vertices), piece):
        window = slice(start, start + piece)
        if not np.array_equal(np.take(representatives, inverse[window], axis=0), _position_bits(vertices[window])):
            return False
    return True


def _position_hashes(vertices, piece=1 << 20):
    # hash_rows of _position_bits, a piece at a time: 8 bytes per vertex, not 32.
    hashes = np.empty(len(vertices), dtype=np.uint64)
    for start in range(0, len(vertices), piece):
        hashes[start : start + piece] = hash_rows(_position_bits(vertices[start : start + piece]))
    return hashes


def _groups(keys):
    # Like np.unique(keys, return_index=True, return_inverse=True): each group's first
    # occurrence is the least index among its members (a stable sort would put it first,
    # at 7x the cost of numpy's default sort).
    # Temporaries freed as soon as they are used and group numbers in int32 where they fit:
    # this is the peak of reading a big STL (each n-array is 8 bytes a corner).
    order = np.argsort(keys)
    ordered = keys[order]
    starts = np.empty(len(keys), dtype=bool)
    starts[:1] = True
    np.not_equal(ordered[1:], ordered[:-1], out=starts[1:])
    del ordered
    numbers = np.cumsum(starts, dtype=np.int32 if len(keys) < 2**31 else np.int64)
    numbers -= 1
    inverse = np.empty(len(keys), dtype=numbers.dtype)
    inverse[order] = numbers
    del numbers
    return np.minimum.reduceat(order, np.flatnonzero(starts)), inverse


def hash_rows(bits):
    """A 64-bit hash of each row of a (n, 3) uint64 array (equal rows, equal hashes).

    splitmix64's finaliser chained over the three columns (uint64 arithmetic wraps).
    """

    def mix(x):
        x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        return x ^ (x >> np.uint64(31))

    with np.errstate(over="ignore"):
        return mix(mix(mix(bits[:, 0]) ^ bits[:, 1]) ^ bits[:, 2])


class PieceWelder:
    """A triangle soup welded a piece of corners at a time, for readers that stream a file.

    Each piece is welded on its own (:func:`weld`), so what is held is the
    pieces' distinct points, which repeat only where a position occurs in
    several pieces; :func:`weld` of :meth:`result` then gives exactly what
    welding all the corners at once gives (first occurrences keep their order
    across pieces).
    """

    def __init__(self):
        self._points, self._triangles, self._count = [], [], 0

    def __len__(self):
        """Points held so far."""
        return self._count

    def add(self, corners):
        """Weld one piece: ``corners`` (3k, 3), three per facet in file order."""
        points, triangles = weld(corners, np.arange(len(corners), dtype=np.int32).reshape(-1, 3))
        if self._count + len(points) >= 2**31:
            triangles = triangles.astype(np.int64)
        self._points.append(points)
        self._triangles.append(triangles + self._count)
        self._count += len(points)

    def result(self):
        """``(points (n, 3), triangles (k, 3))`` with ``points[triangles]`` the corners added; the pieces are let go."""
        if not self._points:
            return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int32)
        points, triangles = np.concatenate(self._points), np.concatenate(self._triangles)
        self._points, self._triangles = [], []
        return points, triangles


class WeldCollision(Exception):
    """Two distinct positions share a 64-bit hash: :class:`StreamWelder` cannot number them apart."""


class StreamWelder:
    """Positions welded as they stream in, against every distinct position seen so far.

    Each distinct position is held once (24 bytes, plus 12 for its hash and
    number), so that a file whose copies of a mesh coincide costs one copy.
    The numbers are what :func:`weld` of all the positions at once gives: a
    position's first occurrence gets the next number, a repeat the number of
    its first occurrence. The hashes of the distinct positions are kept in a
    few sorted runs whose sizes shrink geometrically (each new piece's run is
    merged into the last one while that is not more than twice its size), so
    that a lookup costs a few binary searches and the merges linear time in all.
    """

    def __init__(self):
        self._points = np.empty((0, 3), dtype=np.float64)
        self._count = 0
        self._runs: list[tuple[np.ndarray, np.ndarray]] = []  # (sorted hashes, their numbers)

    def __len__(self):
        """Distinct positions so far."""
        return self._count

    def add(self, positions):
        """Number one piece of positions.

        Parameters
        ----------
        positions : ndarray, shape (n, 3), float64

        Returns
        -------
        ndarray, shape (n,), int64
            The number of each position's distinct point (:meth:`points` row).

        Raises
        ------
        WeldCollision
            Two distinct positions hash alike (about one chance in 2⁶⁴ per pair);
            the caller welds another way (:func:`weld`, which checks and redoes).
        """
        bits = _position_bits(positions)
        hashes = hash_rows(bits)
        # Sorted queries: numpy's binary search starts each one where the last ended (4x faster).
        order = np.argsort(hashes)
        ordered = hashes[order]
        found = np.full(len(positions), -1, dtype=np.int64)
        for run_hashes, run_numbers in self._runs:
            at = np.minimum(np.searchsorted(run_hashes, ordered), len(run_hashes) - 1)
            hit = run_hashes[at] == ordered
            found[hit] = run_numbers[at[hit]]
        numbers = np.empty_like(found)
        numbers[order] = found
        del order, ordered, found
        seen = numbers >= 0
        # np.take of rows: 3x faster than fancy indexing.
        if seen.any():
            everything = bool(seen.all())
            known = np.take(self._points, numbers if everything else numbers[seen], axis=0)
            if not np.array_equal(_position_bits(known), bits if everything else bits[seen]):
                raise WeldCollision
        fresh = np.flatnonzero(~seen)
        if len(fresh):
            first, inverse = _groups(hashes[fresh])
            if len(first) < len(fresh):  # repeats within the piece (or a collision: all hashes apart means none)
                fresh_bits = np.take(bits, fresh, axis=0)
                if not np.array_equal(np.take(fresh_bits, first[inverse], axis=0), fresh_bits):
                    raise WeldCollision
            rank = np.empty(len(first), dtype=np.int64)
            rank[np.argsort(first)] = np.arange(self._count, self._count + len(first))
            numbers[fresh] = rank[inverse]
            self._append(np.take(positions, fresh[np.sort(first)], axis=0))
            self._runs.append((hashes[fresh[first]], rank))  # _groups gives first in hash order
            while len(self._runs) > 1 and len(self._runs[-2][0]) <= 2 * len(self._runs[-1][0]):
                self._merge(2)
        elif len(self._runs) > 1:
            self._merge(len(self._runs))  # nothing new (a repeated copy): one run, one search
        return numbers

    def _merge(self, count):
        # The last ``count`` runs become one; runs are sorted, so timsort merges them in linear time.
        runs, self._runs = self._runs[-count:], self._runs[:-count]
        merged = np.concatenate([hashes for hashes, _ in runs])
        order = np.argsort(merged, kind="stable")
        self._runs.append((merged[order], np.concatenate([numbers for _, numbers in runs])[order]))

    def _append(self, points):
        # Capacity doubles, so that appending costs linear time in all.
        end = self._count + len(points)
        if end > len(self._points):
            grown = np.empty((max(end, 2 * len(self._points), 1024), 3), dtype=np.float64)
            grown[: self._count] = self._points[: self._count]
            self._points = grown
        self._points[self._count : end] = points
        self._count = end

    def points(self):
        """The distinct positions, ``(k, 3)`` float64, by number (as first given, ``-0.0`` kept)."""
        return self._points[: self._count].copy()
