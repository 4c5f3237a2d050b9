"""Elementary 4x4 transforms: rotations about the coordinate axes, translations,
uniform scales and reflections.

All follow the core conventions (active rotation, column vectors, degrees)::

    Rx(a) = [[1, 0,  0, 0],     Ry(a) = [[ c, 0, s, 0],     Rz(a) = [[c, -s, 0, 0],
             [0, c, -s, 0],              [ 0, 1, 0, 0],              [s,  c, 0, 0],
             [0, s,  c, 0],              [-s, 0, c, 0],              [0,  0, 1, 0],
             [0, 0,  0, 1]]              [ 0, 0, 0, 1]]              [0,  0, 0, 1]]
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from rotcli.core.angles import cos_sin_degrees

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

#: Axis letter -> index.
AXIS_INDEX: dict[str, int] = {"x": 0, "y": 1, "z": 2}


def elementary(axis: int | str, degrees: float) -> NDArray[np.float64]:
    """Rotation by ``degrees`` about coordinate axis ``axis``.

    Parameters
    ----------
    axis : int or str
        0/1/2 or ``"x"``/``"y"``/``"z"`` (either case).
    degrees : float
        The angle; multiples of 90° give exact 0/±1 entries.

    Returns
    -------
    ndarray, shape (4, 4)
    """
    i = AXIS_INDEX[axis.lower()] if isinstance(axis, str) else int(axis)
    j, k = (i + 1) % 3, (i + 2) % 3
    c, s = cos_sin_degrees(degrees)
    m = np.eye(4)
    m[j, j] = c
    m[j, k] = -s
    m[k, j] = s
    m[k, k] = c
    return m


def rx(degrees: float) -> NDArray[np.float64]:
    """``Rx(degrees)``, shape (4, 4)."""
    return elementary(0, degrees)


def ry(degrees: float) -> NDArray[np.float64]:
    """``Ry(degrees)``, shape (4, 4)."""
    return elementary(1, degrees)


def rz(degrees: float) -> NDArray[np.float64]:
    """``Rz(degrees)``, shape (4, 4)."""
    return elementary(2, degrees)


def translation(offset: ArrayLike) -> NDArray[np.float64]:
    """Translation ``T(offset)``, shape (4, 4), for an ``offset`` of shape (3,)."""
    m = np.eye(4)
    m[:3, 3] = np.asarray(offset, dtype=np.float64)
    return m


def uniform_scale(factor: float) -> NDArray[np.float64]:
    """Uniform scale ``S(factor) = diag(factor, factor, factor, 1)``, shape (4, 4)."""
    m = np.eye(4)
    m[0, 0] = m[1, 1] = m[2, 2] = float(factor)
    return m


def reflection(normal: ArrayLike) -> NDArray[np.float64]:
    """Reflection in the plane through the origin normal to ``normal``.

    ``F = I − 2 v vᵀ / (vᵀv)`` (determinant −1), computed from the vector as
    given so that integer normals give exact entries: ``(0, 0, 1)`` is
    ``diag(1, 1, −1)`` and ``(1, 1, 0)`` swaps x and y exactly.

    Parameters
    ----------
    normal : array_like, shape (3,)
        The plane's normal, non-zero and finite; its length does not matter
        (keep it near 1 in magnitude: the square must not overflow).

    Returns
    -------
    ndarray, shape (4, 4)
    """
    v = np.asarray(normal, dtype=np.float64).reshape(3)
    m = np.eye(4)
    m[:3, :3] -= np.outer(v, v) * (2.0 / float(v @ v))
    return m + 0.0
