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
        ``center``/``centroid`` of a file without vertices.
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


def distinct_rows(points, piece=1 << 20):
    """The distinct rows of ``points`` in lexicographic order, as ``np.unique(points, axis=0)`` gives them.

    Parameters
    ----------
    points : ndarray, shape (n, 3), float64
        Finite positions.
    piece : int
        Rows compared with their neighbours at a time (bounds the temporaries).

    Returns
    -------
    ndarray, shape (k, 3), float64
        The same rows in the same order as ``np.unique(points, axis=0)``, so
        that their mean is the same to the bit. Rows that differ only in the
        sign of a zero are equal to both; of such a run this keeps the first
        one in the input, where ``np.unique`` keeps whichever its unstable
        sort puts first (it changes a mean only where a column is all zeros).

    Notes
    -----
    ``np.unique`` over rows copies the points twice and sorts them as 24-byte
    records with a field-by-field comparison; one stable sort of row indices
    by the three columns (``np.lexsort``) gives the same order, and the runs of
    equal rows are found by comparing sorted neighbours a piece at a time.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) < 2:
        return points.copy()
    order = np.lexsort((points[:, 2], points[:, 1], points[:, 0]))
    keep = np.ones(len(points), dtype=bool)
    for start in range(1, len(points), piece):
        rows = points[order[start - 1 : start + piece]]
        keep[start : start + piece] = (rows[1:] != rows[:-1]).any(axis=1)
    return points[order[keep]]


def needs_positions(pivot):
    """Whether :func:`pivot_point` needs the input's vertex positions for ``pivot``."""
    return isinstance(pivot, str) and pivot != "origin"
