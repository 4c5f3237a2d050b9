"""Euler angles in all 12 sequences, intrinsic and extrinsic, with gimbal-lock detection.

A sequence is three letters of ``xyz``: **upper case = intrinsic** (each
rotation about the already-rotated axes), **lower case = extrinsic** (about
the fixed axes), as in scipy. Consecutive letters must differ. Six are
Tait-Bryan (three different axes, e.g. ``XYZ``) and six proper Euler (first
axis repeated, e.g. ``ZXZ``)::

    intrinsic "ABC", angles (a1, a2, a3):  M = RA(a1) RB(a2) RC(a3)
    extrinsic "abc", angles (a1, a2, a3):  M = Rc(a3) Rb(a2) Ra(a1)

so intrinsic ``XYZ`` equals extrinsic ``zyx`` with the angles reversed.

Converting a matrix back to angles follows Bernardes & Zee (2022), "Quaternion
to Euler angles conversion: a direct, general and computationally efficient
method" (PLOS ONE 17(11)), the method scipy uses. The middle angle is in
``[0°, 180°]`` (proper) or ``[−90°, 90°]`` (Tait-Bryan); at its singularity
(**gimbal lock**: 0°/180°, or ±90°) only the sum or difference of the outer
angles is determined, and the third angle is set to 0.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from rotcli.core.elementary import AXIS_INDEX, elementary
from rotcli.core.quaternion import quaternion_from_matrix

if TYPE_CHECKING:
    from collections.abc import Iterable

    from numpy.typing import ArrayLike, NDArray

#: Middle-angle distance from its singularity (radians) below which a matrix is gimbal-locked.
#: The middle angle is accurate to ~1e-16 here; setting the third angle to 0 at distance δ
#: moves the matrix by ~δ, so a small tolerance keeps round trips exact to ~1e-9.
GIMBAL_TOLERANCE = 1e-9

_TAIT_BRYAN = ("xyz", "xzy", "yxz", "yzx", "zxy", "zyx")
_PROPER = ("xyx", "xzx", "yxy", "yzy", "zxz", "zyz")
#: All 24 conventions: 12 sequences, intrinsic (upper case) and extrinsic (lower case).
SEQUENCES = tuple(s.upper() for s in _TAIT_BRYAN + _PROPER) + _TAIT_BRYAN + _PROPER


def check_sequence(seq: str) -> str:
    """Validate an Euler sequence.

    Parameters
    ----------
    seq : str

    Returns
    -------
    str
        The sequence unchanged.

    Raises
    ------
    ValueError
        With the reason: not 3 letters of x,y,z; mixed case; repeated consecutive axis.
    """
    if len(seq) != 3 or any(ch.lower() not in AXIS_INDEX for ch in seq):
        raise ValueError("sequence must be 3 letters of x,y,z")
    if not (seq.isupper() or seq.islower()):
        raise ValueError("sequence must be all upper case (intrinsic) or all lower case (extrinsic)")
    if seq[0].lower() == seq[1].lower() or seq[1].lower() == seq[2].lower():
        raise ValueError("consecutive axes of the sequence must differ")
    return seq


def is_intrinsic(seq: str) -> bool:
    """Whether ``seq`` is intrinsic (upper case)."""
    return seq.isupper()


def matrix_from_euler(seq: str, angles: Iterable[float]) -> NDArray[np.float64]:
    """Rotation matrix of Euler angles.

    Parameters
    ----------
    seq : str
        One of :data:`SEQUENCES`.
    angles : array_like, shape (3,)
        Degrees, in the order of the sequence's letters.

    Returns
    -------
    ndarray, shape (4, 4)

    Examples
    --------
    >>> m = matrix_from_euler("ZXZ", [90, 90, 0])   # Rz(90) Rx(90)
    """
    check_sequence(seq)
    a1, a2, a3 = (float(a) for a in angles)
    r1, r2, r3 = (elementary(axis, a) for axis, a in zip(seq, (a1, a2, a3), strict=True))
    return r1 @ r2 @ r3 if is_intrinsic(seq) else r3 @ r2 @ r1


def euler_from_matrix(matrix: ArrayLike, seq: str) -> tuple[NDArray[np.float64], bool]:
    """Euler angles of a rotation matrix in a sequence.

    Parameters
    ----------
    matrix : array_like, shape (4, 4) or (3, 3)
        A proper rotation.
    seq : str
        One of :data:`SEQUENCES`.

    Returns
    -------
    angles : ndarray, shape (3,)
        Degrees, first and third in ``(−180, 180]``.
    gimbal_locked : bool
        True when the middle angle is at its singularity; then the third angle
        is 0 and the first carries the determined sum/difference.
    """
    check_sequence(seq)
    extrinsic = not is_intrinsic(seq)
    axes = seq.lower() if extrinsic else seq.lower()[::-1]
    i, j, k = (AXIS_INDEX[a] for a in axes)
    proper = i == k
    if proper:
        k = 3 - i - j
    sign = (i - j) * (j - k) * (k - i) // 2
    q = quaternion_from_matrix(matrix)
    w, qi, qj, qk = q[0], q[1 + i], q[1 + j], q[1 + k] * sign
    if proper:
        a, b, c, d = w, qi, qj, qk
    else:
        a, b, c, d = w - qj, qi + qk, qj + w, qk - qi
    middle = 2.0 * math.atan2(math.hypot(c, d), math.hypot(a, b))
    half_sum = math.atan2(b, a)
    half_diff = math.atan2(d, c)
    at_zero = abs(middle) <= GIMBAL_TOLERANCE
    at_pi = abs(middle - math.pi) <= GIMBAL_TOLERANCE
    locked = at_zero or at_pi
    if not locked:
        first, third = half_sum - half_diff, half_sum + half_diff
    elif extrinsic:
        # The user's third angle is this computation's third: set it to 0.
        first, third = (2.0 * half_sum if at_zero else -2.0 * half_diff), 0.0
    else:
        # Intrinsic angles come out reversed: the user's third angle is `first` here.
        first, third = 0.0, (2.0 * half_sum if at_zero else 2.0 * half_diff)
    if not proper:
        third *= sign
        middle -= math.pi / 2.0
    angles = [first, middle, third] if extrinsic else [third, middle, first]
    return np.array([_wrap_radians_to_degrees(x) for x in angles]), locked


def _wrap_radians_to_degrees(radians: float) -> float:
    degrees = math.degrees(math.remainder(radians, 2.0 * math.pi))
    return 180.0 if degrees == -180.0 else degrees + 0.0
