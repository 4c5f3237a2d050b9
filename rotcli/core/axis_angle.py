"""Axis-angle rotations, rotation vectors and the axis-alignment composition.

A rotation by θ about the unit axis ``u`` is built with Rodrigues' formula::

    R = I + sin θ K + (1 − cos θ) K²,    K = [[0, −uz, uy], [uz, 0, −ux], [−uy, ux, 0]]

The same rotation is also the lecture's axis-alignment composition::

    M = Rz(−α) Rx(−β) Rz(θ) Rx(β) Rz(α),   α = atan2(ux, uy),  β = atan2(√(ux² + uy²), uz)

``Rz(α)`` then ``Rx(β)`` carry ``u`` onto +z, ``Rz(θ)`` turns about it, and the
last two undo the alignment. When the axis is along ±z, α is undefined
(``atan2(0, 0)``); any α works and 0 is used — a singularity of this
parameterisation, not gimbal lock.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from rotcli.core.angles import cos_sin_degrees
from rotcli.core.elementary import rx, rz

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray


def unit_axis(axis: ArrayLike) -> NDArray[np.float64]:
    """Normalise a 3-vector axis.

    Parameters
    ----------
    axis : array_like, shape (3,)

    Returns
    -------
    ndarray, shape (3,)
        ``axis / |axis|``; exactly-unit axes (like ``(0, 1, 0)``) are returned unchanged.

    Raises
    ------
    ValueError
        When the axis is zero or not finite.
    """
    u = np.asarray(axis, dtype=np.float64).reshape(3)
    if not np.all(np.isfinite(u)):
        raise ValueError("axis is not finite")
    largest = float(np.abs(u).max())
    if largest == 0.0:
        raise ValueError("axis has zero length")
    # Dividing by the largest component first keeps |u|² from overflowing (1e200 axes).
    scaled = u / largest
    norm = math.sqrt(float(scaled @ scaled))
    return u if largest == 1.0 and norm == 1.0 else scaled / norm


def matrix_from_cos_sin(u: NDArray[np.float64], c: float, s: float) -> NDArray[np.float64]:
    """Rodrigues' rotation about a unit axis from the angle's cosine and sine.

    Parameters
    ----------
    u : ndarray, shape (3,)
        Unit axis.
    c, s : float
        ``cos θ`` and ``sin θ``.

    Returns
    -------
    ndarray, shape (4, 4)
    """
    k = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    m = np.eye(4)
    m[:3, :3] += s * k + (1.0 - c) * (k @ k)
    return m


def matrix_from_axis_angle(axis: ArrayLike, degrees: float) -> NDArray[np.float64]:
    """Rotation by ``degrees`` about ``axis`` (Rodrigues).

    Parameters
    ----------
    axis : array_like, shape (3,)
        Any non-zero axis; it is normalised.
    degrees : float

    Returns
    -------
    ndarray, shape (4, 4)

    Examples
    --------
    >>> matrix_from_axis_angle([0, 1, 0], 90)[:3, :3] @ [1, 0, 0]
    array([ 0.,  0., -1.])
    """
    c, s = cos_sin_degrees(degrees)
    return matrix_from_cos_sin(unit_axis(axis), c, s)


def axis_alignment_angles(axis: ArrayLike) -> tuple[float, float, bool]:
    """The angles α, β that align ``axis`` with +z, and whether α is undefined.

    Parameters
    ----------
    axis : array_like, shape (3,)

    Returns
    -------
    alpha, beta : float
        Degrees: ``α = atan2(ux, uy)``, ``β = atan2(√(ux² + uy²), uz)``.
    degenerate : bool
        True when the axis is along ±z, so α is undefined (0 is used).
    """
    u = unit_axis(axis)
    degenerate = bool(u[0] == 0.0 and u[1] == 0.0)
    alpha = 0.0 if degenerate else math.degrees(math.atan2(u[0], u[1]))
    beta = math.degrees(math.atan2(math.hypot(u[0], u[1]), u[2]))
    return alpha, beta, degenerate


def matrix_from_axis_alignment(axis: ArrayLike, degrees: float) -> NDArray[np.float64]:
    """Rotation about ``axis`` by the composition ``Rz(−α) Rx(−β) Rz(θ) Rx(β) Rz(α)``.

    Equal to :func:`matrix_from_axis_angle` (to ~1e-15); kept as an
    independent construction for cross-checks and for ``rotcli explain``.

    Returns
    -------
    ndarray, shape (4, 4)
    """
    alpha, beta, _ = axis_alignment_angles(axis)
    return rz(-alpha) @ rx(-beta) @ rz(degrees) @ rx(beta) @ rz(alpha)


def axis_angle_from_matrix(matrix: ArrayLike) -> tuple[NDArray[np.float64], float]:
    """Axis and angle of a rotation matrix.

    Parameters
    ----------
    matrix : array_like, shape (4, 4) or (3, 3)
        A proper rotation.

    Returns
    -------
    axis : ndarray, shape (3,)
        Unit axis; ``(0, 0, 1)`` for the identity, where any axis would do.
    degrees : float
        In ``[0, 180]``.
    """
    from rotcli.core.quaternion import quaternion_from_matrix

    q = quaternion_from_matrix(matrix)
    v = q[1:]
    sin_half = math.sqrt(float(v @ v))
    if sin_half == 0.0:
        return np.array([0.0, 0.0, 1.0]), 0.0
    return v / sin_half, math.degrees(2.0 * math.atan2(sin_half, q[0]))


def matrix_from_rotation_vector(vector: ArrayLike, degrees_per_unit: float = 180.0 / math.pi) -> NDArray[np.float64]:
    """Rotation whose axis is ``vector``'s direction and angle its length.

    Parameters
    ----------
    vector : array_like, shape (3,)
    degrees_per_unit : float
        How many degrees one unit of length means (radians by default).

    Returns
    -------
    ndarray, shape (4, 4)
        The identity for the zero vector.
    """
    v = np.asarray(vector, dtype=np.float64).reshape(3)
    length = math.sqrt(float(v @ v))
    if not math.isfinite(length):
        raise ValueError("rotation vector is not finite")
    if length == 0.0:
        return np.eye(4)
    return matrix_from_axis_angle(v / length, length * degrees_per_unit)


def rotation_vector_from_matrix(matrix: ArrayLike) -> NDArray[np.float64]:
    """Rotation vector (axis × angle in **radians**) of a rotation, shape (3,)."""
    axis, degrees = axis_angle_from_matrix(matrix)
    return axis * math.radians(degrees)
