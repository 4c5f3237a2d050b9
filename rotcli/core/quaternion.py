"""Hamilton quaternions, stored scalar-first ``(w, x, y, z)``.

``q = cos(θ/2) + sin(θ/2)(ux i + uy j + uz k)`` rotates a point ``p`` (as the
pure quaternion ``(0, p)``) to ``q p q⁻¹`` — an active rotation by θ about
``u``. The matrix of a unit quaternion is::

    [[1 − 2(y² + z²),  2(xy − wz),      2(xz + wy)    ],
     [2(xy + wz),      1 − 2(x² + z²),  2(yz − wx)    ],
     [2(xz − wy),      2(yz + wx),      1 − 2(x² + y²)]]

which assumes ``|q| = 1``: :func:`normalize` first.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray


def normalize(q: ArrayLike) -> tuple[NDArray[np.float64], float]:
    """Unit quaternion in the direction of ``q``.

    Parameters
    ----------
    q : array_like, shape (4,)

    Returns
    -------
    unit : ndarray, shape (4,)
    norm : float
        The input's norm (callers warn when it is far from 1).

    Raises
    ------
    ValueError
        For a zero or non-finite quaternion.
    """
    q = np.asarray(q, dtype=np.float64).reshape(4)
    if not np.all(np.isfinite(q)):
        raise ValueError("quaternion is not finite")
    largest = float(np.abs(q).max())
    if largest == 0.0:
        raise ValueError("quaternion has zero length")
    # Scale first so that |q|² cannot overflow or underflow.
    scaled = q / largest
    norm = math.sqrt(float(scaled @ scaled))
    return (q if largest == 1.0 and norm == 1.0 else scaled / norm), norm * largest


def product(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Hamilton product ``a b``, shape (4,)."""
    aw, ax, ay, az = np.asarray(a, dtype=np.float64)
    bw, bx, by, bz = np.asarray(b, dtype=np.float64)
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def conjugate(q: ArrayLike) -> NDArray[np.float64]:
    """``q*`` = ``(w, −x, −y, −z)``, shape (4,)."""
    q = np.asarray(q, dtype=np.float64)
    return np.array([q[0], -q[1], -q[2], -q[3]])


def inverse(q: ArrayLike) -> NDArray[np.float64]:
    """``q⁻¹ = q* / |q|²``, shape (4,)."""
    q = np.asarray(q, dtype=np.float64)
    return conjugate(q) / float(q @ q)


def rotate_point(q: ArrayLike, point: ArrayLike) -> NDArray[np.float64]:
    """Rotate a 3-D point by the quaternion: the vector part of ``q p q⁻¹``.

    Parameters
    ----------
    q : array_like, shape (4,)
        Any non-zero quaternion (its norm cancels).
    point : array_like, shape (3,)

    Returns
    -------
    ndarray, shape (3,)
    """
    p = np.concatenate([[0.0], np.asarray(point, dtype=np.float64)])
    return product(product(q, p), inverse(q))[1:]


def canonical(q: ArrayLike) -> NDArray[np.float64]:
    """The one of ``q``, ``−q`` with ``w > 0`` (or, when ``w = 0``, first non-zero part positive)."""
    v = np.asarray(q, dtype=np.float64)
    nonzero = np.flatnonzero(v)
    if len(nonzero) and v[nonzero[0]] < 0.0:
        v = -v
    return v + 0.0


def matrix_from_quaternion(q: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrix of a quaternion of any non-zero length.

    Uses ``s = 2 / |q|²`` with the unnormalised components, which equals the
    unit formula above and keeps exact inputs exact (``quat:1,1,0,0`` gives
    exact 0 and ±1).

    Parameters
    ----------
    q : array_like, shape (4,)
        ``(w, x, y, z)``.

    Returns
    -------
    ndarray, shape (4, 4)

    Raises
    ------
    ValueError
        For a zero or non-finite quaternion.
    """
    q = np.asarray(q, dtype=np.float64).reshape(4)
    normalize(q)  # validates
    w, x, y, z = q / float(np.abs(q).max())
    s = 2.0 / (w * w + x * x + y * y + z * z)
    m = np.eye(4)
    m[:3, :3] = [
        [1.0 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y)],
        [s * (x * y + w * z), 1.0 - s * (x * x + z * z), s * (y * z - w * x)],
        [s * (x * z - w * y), s * (y * z + w * x), 1.0 - s * (x * x + y * y)],
    ]
    return m


def quaternion_from_matrix(matrix: ArrayLike) -> NDArray[np.float64]:
    """Canonical unit quaternion of a rotation matrix (Shepperd's method).

    Picks the largest of ``w², x², y², z²`` to divide by, so it is accurate for
    every rotation, including 180° turns where ``w = 0``.

    Parameters
    ----------
    matrix : array_like, shape (4, 4) or (3, 3)
        A proper rotation.

    Returns
    -------
    ndarray, shape (4,)
        ``(w, x, y, z)`` with ``w ≥ 0`` (see :func:`canonical`).
    """
    m = np.asarray(matrix, dtype=np.float64)[:3, :3]
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    candidates = (trace, m[0, 0], m[1, 1], m[2, 2])
    largest = int(np.argmax(candidates))
    if largest == 0:
        w = math.sqrt(1.0 + trace) / 2.0
        q = [w, (m[2, 1] - m[1, 2]) / (4 * w), (m[0, 2] - m[2, 0]) / (4 * w), (m[1, 0] - m[0, 1]) / (4 * w)]
    else:
        i = largest - 1
        j, k = (i + 1) % 3, (i + 2) % 3
        v = [0.0, 0.0, 0.0]
        v[i] = math.sqrt(max(0.0, 1.0 + m[i, i] - m[j, j] - m[k, k])) / 2.0
        v[j] = (m[j, i] + m[i, j]) / (4 * v[i])
        v[k] = (m[k, i] + m[i, k]) / (4 * v[i])
        w = (m[k, j] - m[j, k]) / (4 * v[i])
        q = [w, *v]
    return canonical(normalize(q)[0])


def xyzw(q: ArrayLike) -> NDArray[np.float64]:
    """Scalar-last ``(x, y, z, w)`` order (glTF, ROS, Unity, scipy's default) of ``(w, x, y, z)``."""
    q = np.asarray(q, dtype=np.float64)
    return np.array([q[1], q[2], q[3], q[0]])
