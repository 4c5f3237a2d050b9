"""One transform every way: the data behind ``rotcli explain``."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from rotcli.core.axis_angle import (
    axis_alignment_angles,
    axis_angle_from_matrix,
    matrix_from_axis_alignment,
)
from rotcli.core.euler import SEQUENCES, euler_from_matrix
from rotcli.core.matrix import decompose_similarity, rotation_errors
from rotcli.core.quaternion import quaternion_from_matrix, xyzw

if TYPE_CHECKING:
    from collections.abc import Iterable

    from numpy.typing import ArrayLike, NDArray


def describe_transform(matrix: ArrayLike) -> dict[str, Any]:
    """A similarity transform decomposed, and its rotation part every way.

    ``M = T(t) · s · R · F^k`` (see :func:`rotcli.core.matrix.decompose_similarity`:
    ``F`` is ``mirror:z`` when the transform mirrors).

    Parameters
    ----------
    matrix : ndarray, shape (4, 4)
        A similarity transform (rotation, uniform scale, mirror, translation).

    Returns
    -------
    dict
        ``matrix`` (the whole transform, 4 rows), ``determinant`` (of its 3x3
        part: ``±s³``), ``translation`` (3), ``scale`` (``s``), ``mirrors``
        (bool), ``mirror_factor`` (``"mirror:z"`` or ``None``),
        ``rotation_matrix`` (``R``, 4 rows), and every key of
        :func:`describe_rotation` for ``R`` (its ``orthonormality_error``
        included).
    """
    m = np.asarray(matrix, dtype=np.float64)
    offset, scale, mirrored, rotation = decompose_similarity(m)
    data = describe_rotation(rotation)
    return {
        **data,
        "matrix": [_floats(row) for row in m],
        "determinant": float(np.linalg.det(m[:3, :3])) + 0.0,
        "translation": _floats(offset),
        "scale": scale,
        "mirrors": mirrored,
        "mirror_factor": "mirror:z" if mirrored else None,
        "rotation_matrix": data["matrix"],
    }


def describe_rotation(matrix: ArrayLike) -> dict[str, Any]:
    """Every representation of a rotation, as JSON-ready plain data.

    Parameters
    ----------
    matrix : ndarray, shape (4, 4)
        A proper rotation (a translation part is ignored).

    Returns
    -------
    dict
        ``matrix`` (4 rows), ``determinant``, ``orthonormality_error``,
        ``quaternion_wxyz`` / ``quaternion_xyzw`` (canonical, ``w ≥ 0``),
        ``axis``, ``angle_deg``, ``angle_rad``, ``rotation_vector`` (radians),
        ``euler`` (sequence → ``{"angles_deg": [a1, a2, a3], "gimbal_lock": bool}``
        for all 24 conventions) and ``axis_alignment`` (``alpha_deg``,
        ``beta_deg``, ``theta_deg``, ``degenerate``, ``note``,
        ``max_error`` of the recomposed ``Rz(−α) Rx(−β) Rz(θ) Rx(β) Rz(α)``).
    """
    m = np.asarray(matrix, dtype=np.float64)
    orthonormality, determinant = rotation_errors(m)
    q = quaternion_from_matrix(m)
    axis, degrees = axis_angle_from_matrix(m)
    euler: dict[str, dict[str, Any]] = {}
    for seq in SEQUENCES:
        angles, locked = euler_from_matrix(m, seq)
        euler[seq] = {"angles_deg": _floats(angles), "gimbal_lock": bool(locked)}
    return {
        "matrix": [_floats(row) for row in m],
        "determinant": determinant,
        "orthonormality_error": orthonormality,
        "quaternion_wxyz": _floats(q),
        "quaternion_xyzw": _floats(xyzw(q)),
        "axis": _floats(axis),
        "angle_deg": degrees,
        "angle_rad": math.radians(degrees),
        "rotation_vector": _floats(axis * math.radians(degrees)),
        "euler": euler,
        "axis_alignment": _axis_alignment(m, axis, degrees),
    }


def _axis_alignment(m: NDArray[np.float64], axis: NDArray[np.float64], degrees: float) -> dict[str, Any]:
    alpha, beta, degenerate = axis_alignment_angles(axis)
    recomposed = matrix_from_axis_alignment(axis, degrees)
    note = None
    if degrees == 0.0:
        note = "identity: any axis works; (0, 0, 1) is used, so α is undefined"
    elif degenerate:
        note = (
            "axis along ±z: α = atan2(0, 0) is undefined and taken as 0 "
            "(a singularity of the axis parameterisation, not gimbal lock)"
        )
    return {
        "alpha_deg": alpha,
        "beta_deg": beta,
        "theta_deg": degrees,
        "degenerate": bool(degenerate),
        "note": note,
        "max_error": float(np.abs(recomposed[:3, :3] - m[:3, :3]).max()),
    }


def _floats(values: Iterable[float]) -> list[float]:
    return [float(v) + 0.0 for v in values]
