"""4x4 similarity transforms: validation, decomposition, composition, pivots, inversion, alignment."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from rotcli.core.axis_angle import matrix_from_cos_sin, unit_axis
from rotcli.core.elementary import translation

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

#: How far a user-given matrix may be from a similarity transform (max absolute deviation of
#: ``LᵀL / s² − I``, and of the last row from ``0 0 0 1``).
SIMILARITY_TOLERANCE = 1e-6

#: The reflection a mirroring transform is factored with: ``mirror:z`` (``z → −z``).
#: See :func:`decompose_similarity`.
CANONICAL_MIRROR = np.diag([1.0, 1.0, -1.0])


def check_similarity_matrix(values: ArrayLike) -> NDArray[np.float64]:
    """Validate a row-major 3x3 or 4x4 matrix as a similarity transform.

    A similarity is an orthogonal matrix times a uniform scale ``s > 0``
    (either determinant sign: a rotation or a mirror), plus a translation.

    Parameters
    ----------
    values : array_like, 9 or 16 numbers, or shape (3, 3) / (4, 4)
        Row-major. A 4x4 may carry a translation in its last column.

    Returns
    -------
    ndarray, shape (4, 4)
        The matrix, with its 3x3 part replaced by the nearest similarity
        (``s`` times the polar factor, same determinant sign) when it is not
        already one to rounding; entries that are exact (0, ±1, ±s) stay exact.
        A scale within the tolerance of 1 is taken as exactly 1 (a rotation).

    Raises
    ------
    ValueError
        Naming the failed test: count, non-finite, last row not ``0 0 0 1``,
        singular (a zero scale), non-uniform scale (the column lengths are
        given), or shear (columns not orthogonal; the deviation is given).
    """
    m = np.asarray(values, dtype=np.float64)
    if m.size not in (9, 16):
        raise ValueError(f"a matrix needs 9 (3x3) or 16 (4x4) numbers, got {m.size}")
    if not np.all(np.isfinite(m)):
        raise ValueError("matrix entries must be finite")
    n = 3 if m.size == 9 else 4
    m = m.reshape(n, n)
    if n == 4 and not np.allclose(m[3], [0.0, 0.0, 0.0, 1.0], rtol=0.0, atol=SIMILARITY_TOLERANCE):
        raise ValueError(f"last row must be 0 0 0 1, got {' '.join(_short(v) for v in m[3])}")
    linear = m[:3, :3]
    lengths = np.sqrt((linear * linear).sum(axis=0))
    if not np.all(np.isfinite(lengths)) or lengths.min() == 0.0:
        raise ValueError("singular: a column is zero (a zero scale is not a transform)")
    s = float(lengths.mean())
    if abs(s - 1.0) <= SIMILARITY_TOLERANCE:
        s = 1.0  # a rotation with rounding noise, not a scale
    unit = linear / s
    gram = unit.T @ unit
    lengths_off = float(np.abs(np.diag(gram) - 1.0).max())
    shear = float(np.abs(gram - np.diag(np.diag(gram))).max())
    if shear > SIMILARITY_TOLERANCE:
        raise ValueError(
            f"columns are not orthogonal (shear: |LᵀL/s² − I| off the diagonal = {shear:.3g} > "
            f"{SIMILARITY_TOLERANCE:g})"
        )
    if lengths_off > SIMILARITY_TOLERANCE:
        raise ValueError(
            f"non-uniform scale: the columns have lengths {' '.join(f'{v:.9g}' for v in lengths)}; "
            "only a uniform scale is allowed"
        )
    result = np.eye(4)
    deviation = max(lengths_off, shear)
    result[:3, :3] = linear if deviation <= 4 * np.finfo(float).eps else s * _nearest_orthogonal(unit)
    if n == 4:
        result[:3, 3] = m[:3, 3]
    return result


def decompose_similarity(matrix: ArrayLike) -> tuple[NDArray[np.float64], float, bool, NDArray[np.float64]]:
    """Factor a similarity transform as ``M = T(t) · s · R · F^k``.

    ``R`` is a proper rotation, ``s > 0`` the uniform scale, and ``F`` is
    :data:`CANONICAL_MIRROR` (``mirror:z``) when the transform mirrors
    (``k = 1``, ``det M < 0``), else the identity (``k = 0``). Choosing
    ``mirror:z`` as the factor makes the handedness conversion ``mirror:z``
    decompose with ``R = I``.

    Parameters
    ----------
    matrix : ndarray, shape (4, 4)
        A similarity (see :func:`check_similarity_matrix`).

    Returns
    -------
    translation : ndarray, shape (3,)
    scale : float
        ``s``, the mean column length of the 3x3 part (exact for exact input).
    mirrored : bool
        ``det M < 0``.
    rotation : ndarray, shape (4, 4)
        ``R`` as a homogeneous matrix with no translation.
    """
    m = np.asarray(matrix, dtype=np.float64)
    linear = m[:3, :3]
    scale = linear_scale(m)
    mirrored = is_mirror(m)
    r = linear / scale if scale != 1.0 else linear.copy()
    if mirrored:
        r = r @ CANONICAL_MIRROR
    rotation = np.eye(4)
    rotation[:3, :3] = r + 0.0
    return m[:3, 3] + 0.0, scale, mirrored, rotation


#: A scale this close to 1 is a rigid transform's rounding (a composed rotation's columns
#: have lengths 1 ± a few ulp), taken as exactly 1 so rotations keep their bytes.
RIGID_SCALE_TOLERANCE = 1e-12


def linear_scale(matrix: ArrayLike) -> float:
    """The uniform scale ``s`` of a similarity transform's 3x3 part (mean column length).

    Exactly ``1.0`` within :data:`RIGID_SCALE_TOLERANCE` of it.
    """
    linear = np.asarray(matrix, dtype=np.float64)[:3, :3]
    s = float(np.sqrt((linear * linear).sum(axis=0)).mean())
    return 1.0 if abs(s - 1.0) <= RIGID_SCALE_TOLERANCE else s


def is_mirror(matrix: ArrayLike) -> bool:
    """``True`` when the transform reverses orientation (``det`` of the 3x3 part ``< 0``)."""
    return bool(np.linalg.det(np.asarray(matrix, dtype=np.float64)[:3, :3]) < 0.0)


def normal_matrix(matrix: ArrayLike) -> NDArray[np.float64]:
    """The 3x3 matrix that maps normals: ``(L⁻¹)ᵀ``, scaled to unit length per axis.

    For a similarity ``L = s Q`` this is ``Q`` itself (``(L⁻¹)ᵀ = Q / s``), so
    normals stay unit length; a mirror mirrors them too.

    Parameters
    ----------
    matrix : ndarray, shape (4, 4)

    Returns
    -------
    ndarray, shape (3, 3)
    """
    linear = np.asarray(matrix, dtype=np.float64)[:3, :3]
    scale = linear_scale(matrix)
    return linear / scale if scale != 1.0 else linear.copy()


def _nearest_orthogonal(unit: NDArray[np.float64]) -> NDArray[np.float64]:
    """The orthogonal matrix nearest to ``unit`` (polar factor), with its determinant sign."""
    u, _, vt = np.linalg.svd(unit)
    nearest: NDArray[np.float64] = u @ vt
    # One Newton-Schulz step: the SVD's product leaves up to ~13 ulp off orthonormal, this ~3.
    half_cube: NDArray[np.float64] = 0.5 * nearest @ nearest.T @ nearest
    return 1.5 * nearest - half_cube


def _short(value: float) -> str:
    return repr(float(value) + 0.0)


def compose(*matrices: ArrayLike) -> NDArray[np.float64]:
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


def about_pivot(matrix: ArrayLike, point: ArrayLike) -> NDArray[np.float64]:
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
    return translation(c) @ np.asarray(matrix, dtype=np.float64) @ translation(-c)


def invert(matrix: ArrayLike) -> NDArray[np.float64]:
    """Inverse of a similarity transform ``[L, t]``: ``[L⁻¹, −L⁻¹ t]`` with ``L⁻¹ = Lᵀ / s²``.

    Exact for exact entries: a rigid transform (``s = 1``) inverts by its
    transpose. For a rotation this is also the **passive** (frame) matrix.
    """
    m = np.asarray(matrix, dtype=np.float64)
    linear = m[:3, :3]
    s2 = float((linear * linear).sum(axis=0).mean())
    inverse = linear.T if abs(s2 - 1.0) <= 1e-12 else linear.T / s2
    result = np.eye(4)
    result[:3, :3] = inverse
    result[:3, 3] = -(inverse @ m[:3, 3])
    return result + 0.0


def matrix_from_align(source: ArrayLike, target: ArrayLike) -> NDArray[np.float64]:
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


def rotation_errors(matrix: ArrayLike) -> tuple[float, float]:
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


def signed_permutation(linear: ArrayLike) -> tuple[NDArray[np.intp], NDArray[np.float32]] | None:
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
