"""Rigid 4x4 transforms: validation, composition, pivots, inversion, vector alignment."""

import math

import numpy as np

from rotcli.core.axis_angle import matrix_from_cos_sin, unit_axis
from rotcli.core.elementary import translation

#: How far a user-given matrix may be from a proper rotation (max absolute deviation).
ROTATION_TOLERANCE = 1e-6


def check_rotation_matrix(values):
    """Validate a row-major 3x3 or 4x4 matrix as a proper rigid rotation.

    Parameters
    ----------
    values : array_like, 9 or 16 numbers, or shape (3, 3) / (4, 4)
        Row-major. A 4x4 may carry a translation in its last column.

    Returns
    -------
    ndarray, shape (4, 4)
        The matrix, with its 3x3 part replaced by the nearest rotation (polar
        factor) when it is not already orthonormal to rounding; entries that
        are exact (0, ±1) stay exact.

    Raises
    ------
    ValueError
        Naming the failed test: count, non-finite, last row not ``0 0 0 1``,
        not orthonormal (scaled or sheared; the deviation is given), or
        determinant −1 (a reflection).
    """
    m = np.asarray(values, dtype=np.float64)
    if m.size not in (9, 16):
        raise ValueError(f"a matrix needs 9 (3x3) or 16 (4x4) numbers, got {m.size}")
    if not np.all(np.isfinite(m)):
        raise ValueError("matrix entries must be finite")
    n = 3 if m.size == 9 else 4
    m = m.reshape(n, n)
    if n == 4 and not np.allclose(m[3], [0.0, 0.0, 0.0, 1.0], rtol=0.0, atol=ROTATION_TOLERANCE):
        raise ValueError(f"last row must be 0 0 0 1, got {' '.join(_short(v) for v in m[3])}")
    r = m[:3, :3]
    deviation = float(np.abs(r @ r.T - np.eye(3)).max())
    if deviation > ROTATION_TOLERANCE:
        raise ValueError(
            f"not orthonormal (|R Rᵀ − I| = {deviation:.3g} > {ROTATION_TOLERANCE:g}): scaled or sheared matrices are not rotations"
        )
    if np.linalg.det(r) < 0.0:
        raise ValueError("determinant is −1: a reflection, not a rotation")
    result = np.eye(4)
    result[:3, :3] = r if deviation <= 4 * np.finfo(float).eps else _nearest_rotation(r)
    if n == 4:
        result[:3, 3] = m[:3, 3]
    return result


def _nearest_rotation(r):
    u, _, vt = np.linalg.svd(r)
    return u @ vt


def _short(value):
    return repr(float(value) + 0.0)


def compose(*matrices):
    """Compose transforms, the **first applied first**: ``compose(A, B) = B @ A``.

    Parameters
    ----------
    *matrices : ndarray, shape (4, 4)

    Returns
    -------
    ndarray, shape (4, 4)
        The identity when none is given.
    """
    result = np.eye(4)
    for m in matrices:
        result = np.asarray(m, dtype=np.float64) @ result
    return result


def about_pivot(matrix, point):
    """``T(c) · M · T(−c)``: the transform ``matrix`` performed about the point ``c``.

    Parameters
    ----------
    matrix : ndarray, shape (4, 4)
    point : array_like, shape (3,)

    Returns
    -------
    ndarray, shape (4, 4)
    """
    c = np.asarray(point, dtype=np.float64).reshape(3)
    if not c.any():
        return np.array(matrix, dtype=np.float64)
    return translation(c) @ matrix @ translation(-c)


def invert(matrix):
    """Inverse of a rigid transform: ``[Rᵀ, −Rᵀ t]`` (exact for exact entries).

    This is also the **passive** (frame) matrix of an active rotation.
    """
    m = np.asarray(matrix, dtype=np.float64)
    result = np.eye(4)
    result[:3, :3] = m[:3, :3].T
    result[:3, 3] = -(m[:3, :3].T @ m[:3, 3])
    return result + 0.0


def matrix_from_align(source, target):
    """The shortest rotation taking direction ``source`` to direction ``target``.

    Parameters
    ----------
    source, target : array_like, shape (3,)
        Non-zero directions (normalised here).

    Returns
    -------
    ndarray, shape (4, 4)
        Rotation about ``source × target`` by the angle between them; the
        identity for parallel inputs; for anti-parallel inputs a 180° turn
        about an axis perpendicular to ``source`` (the cross product with the
        coordinate axis least aligned with it, so the choice is deterministic).
    """
    a = unit_axis(source)
    b = unit_axis(target)
    axis = np.cross(a, b)
    s = math.sqrt(float(axis @ axis))
    c = float(a @ b)
    if s <= 1e-15 * max(1.0, abs(c)):
        if c > 0.0:
            return np.eye(4)
        helper = np.zeros(3)
        helper[int(np.argmin(np.abs(a)))] = 1.0
        return matrix_from_cos_sin(unit_axis(np.cross(a, helper)), -1.0, 0.0)
    # cos and sin of the angle between a and b, exact for axis-aligned inputs.
    norm = math.hypot(s, c)
    return matrix_from_cos_sin(axis / s, c / norm, s / norm)


def rotation_errors(matrix):
    """How far a 4x4 is from a proper rigid transform.

    Returns
    -------
    orthonormality : float
        ``max |R Rᵀ − I|``.
    determinant : float
        ``det R``.
    """
    r = np.asarray(matrix, dtype=np.float64)[:3, :3]
    return float(np.abs(r @ r.T - np.eye(3)).max()), float(np.linalg.det(r))


def signed_permutation(linear):
    """``(columns, signs)`` when a 3x3 matrix is an exact right-angle turn, else ``None``.

    Such a matrix has one entry ``±1`` per row and column and zeros elsewhere,
    so each rotated component is one input component, its sign flipped or
    not: ``(linear @ p)[i] == signs[i] * p[columns[i]]`` exactly, which lets
    callers rotate float32 data without float64 arithmetic.

    Parameters
    ----------
    linear : ndarray, shape (3, 3)

    Returns
    -------
    tuple of (ndarray, shape (3,), int; ndarray, shape (3,), float32) or None
    """
    linear = np.asarray(linear, dtype=np.float64)
    if not np.isin(linear, (-1.0, 0.0, 1.0)).all():
        return None
    nonzero = linear != 0
    if not (nonzero.sum(axis=0) == 1).all() or not (nonzero.sum(axis=1) == 1).all():
        return None
    columns = np.argmax(nonzero, axis=1)
    return columns, linear[np.arange(3), columns].astype(np.float32)
