"""Pivot points for ``--pivot origin|center|centroid|X,Y,Z``.

A pivot ``c`` turns the rotation ``M`` into ``T(c) · M · T(−c)``
(:func:`rotcli.core.matrix.about_pivot`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from rotcli.core.bounds import column_bounds
from rotcli.errors import InputError, UsageError

if TYPE_CHECKING:
    from numpy.typing import NDArray

PIVOT_WORDS = ("origin", "center", "centroid")


def parse_pivot(text: str) -> str | NDArray[np.float64]:
    """Parse a ``--pivot`` value.

    Parameters
    ----------
    text : str
        ``origin``, ``center``, ``centroid`` or ``X,Y,Z``.

    Returns
    -------
    str or ndarray, shape (3,)
        The word, or the point as float64.

    Raises
    ------
    UsageError
        When it is neither a word above nor three finite numbers.
    """
    word = text.strip().lower()
    if word in PIVOT_WORDS:
        return word
    parts = text.split(",")
    try:
        point = [float(p) for p in parts]
    except ValueError:
        point = []
    if len(point) != 3 or not all(math.isfinite(v) for v in point):
        raise UsageError(f"bad pivot {text!r}: expected origin, center, centroid or X,Y,Z")
    return np.array(point, dtype=np.float64)


def pivot_point(pivot, positions=None):
    """The pivot as a point.

    Parameters
    ----------
    pivot : str or array_like, shape (3,)
        A value returned by :func:`parse_pivot`.
    positions : ndarray, shape (n, 3), optional
        World-space vertex positions; needed for ``center`` and ``centroid``.

    Returns
    -------
    ndarray, shape (3,)
        ``origin`` → 0; ``center`` → centre of the axis-aligned bounding box;
        ``centroid`` → mean of the distinct vertex positions (so a triangle soup
        that repeats each corner is not weighted by repetition).

    Raises
    ------
    InputError
        ``center``/``centroid`` of a file without vertices; ``centroid`` of
        2³¹ positions or more.
    """
    if not isinstance(pivot, str):
        return np.asarray(pivot, dtype=np.float64)
    if pivot == "origin":
        return np.zeros(3)
    points = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    if len(points) == 0:
        raise InputError(f"--pivot {pivot} needs geometry, and the input has no vertices")
    if not np.isfinite(points).all():
        raise InputError(f"--pivot {pivot} needs finite vertex positions, and the input has NaN or infinite ones")
    if pivot == "center":
        lo, hi = column_bounds(points)
        return (lo + hi) / 2.0
    return distinct_rows(points).mean(axis=0)


def distinct_rows(points):
    """The distinct rows of ``points`` in lexicographic order, as ``np.unique(points, axis=0)`` gives them.

    Parameters
    ----------
    points : ndarray, shape (n, 3), float64
        Finite positions, fewer than 2³¹.

    Returns
    -------
    ndarray, shape (k, 3), float64
        The same rows in the same order as ``np.unique(points, axis=0)``, so
        that their mean is the same to the bit. Rows that differ only in the
        sign of a zero are equal to both; of such a run this keeps the first
        one in the input, where ``np.unique`` keeps whichever its unstable
        sort puts first (it changes a mean only where a column is all zeros).

    Raises
    ------
    InputError
        2³¹ positions or more (48 GiB of them).

    Notes
    -----
    ``np.unique`` over rows copies the points twice and sorts them as 24-byte
    records with a field-by-field comparison, and ``np.lexsort`` does three
    indirect stable sorts. Here each column becomes its dense rank (one sort
    of its values), the ranks combine into one integer per row that orders
    the rows lexicographically, and one sort of those integers gives the
    order: numpy's unstable sorts of 64-bit values are several times faster
    than a stable indirect one.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) < 2:
        return points.copy()
    if len(points) >= 2**31:
        raise InputError(f"{len(points)} vertex positions: the centroid sorts at most 2**31 of them")
    keys = lexicographic_keys(points)
    order = np.argsort(keys)
    keys = keys[order]
    runs = np.flatnonzero(np.concatenate(([True], keys[1:] != keys[:-1])))
    del keys
    return points[np.minimum.reduceat(order, runs)]  # of equal rows, the first in the input


#: Keys stay below this, so that a product of a key and a rank never overflows int64.
KEY_LIMIT = 1 << 62


def lexicographic_keys(points):
    """One integer per row, ordered as the rows are lexicographically.

    Parameters
    ----------
    points : ndarray, shape (n, c), float64
        Rows without NaN, ``n < 2**31`` (so that a product of two counts fits).

    Returns
    -------
    ndarray, shape (n,), int64
        ``keys[i] < keys[j]`` exactly where row ``i`` sorts before row ``j``
        (column 0 first, ``-0.0 == 0.0``), and equal exactly where the rows
        are equal.
    """
    keys, count = _dense_ranks(points[:, 0])
    keys = keys.astype(np.int64)
    for column in range(1, points.shape[1]):
        ranks, distinct = _dense_ranks(points[:, column])
        if count * distinct >= KEY_LIMIT:
            keys, count = _dense_ranks(keys)  # at most n keys, and n * n < 2**62 for n < 2**31
            keys = keys.astype(np.int64)
        keys *= distinct
        keys += ranks
        count *= distinct
    return keys


def _dense_ranks(values):
    # The rank of each value among the distinct values (0-based), and how many there are.
    # Temporaries are freed as they are done with: this runs on every position of a big file.
    order = np.argsort(values)
    ordered = values[order]
    steps = np.empty(len(values), dtype=bool)
    steps[0] = False
    np.not_equal(ordered[1:], ordered[:-1], out=steps[1:])
    del ordered
    index = np.int32 if len(values) < 2**31 else np.int64
    ranks_in_order = np.cumsum(steps, dtype=index)
    del steps
    ranks = np.empty(len(values), dtype=index)
    ranks[order] = ranks_in_order
    return ranks, int(ranks_in_order[-1]) + 1


def needs_positions(pivot):
    """Whether :func:`pivot_point` needs the input's vertex positions for ``pivot``."""
    return isinstance(pivot, str) and pivot != "origin"
