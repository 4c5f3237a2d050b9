"""Per-axis bounds of point arrays (bounding boxes, glTF accessor ``min``/``max``)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray


def column_bounds(points: ArrayLike) -> tuple[NDArray[Any], NDArray[Any]]:
    """The minimum and the maximum of each column.

    Parameters
    ----------
    points : array_like, shape (n, k)
        ``n >= 1`` rows, any real dtype, any strides.

    Returns
    -------
    lo, hi : ndarray, shape (k,)
        Same dtype as ``points``; a NaN in a column makes both NaN, as
        ``points.min(axis=0)`` does.

    Notes
    -----
    One reduction per column: numpy reduces a narrow ``(n, 3)`` array along
    axis 0 row by row, about 20 times slower (17 ms instead of 0.9 ms for
    655,362 rows).
    """
    columns = np.asarray(points).T
    lo = np.array([column.min() for column in columns], dtype=columns.dtype)
    hi = np.array([column.max() for column in columns], dtype=columns.dtype)
    return lo, hi
