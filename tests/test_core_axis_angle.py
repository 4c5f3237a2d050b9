"""Axis-angle: Rodrigues, the axis-alignment composition, rotation vectors."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rotcli.core.axis_angle import (
    axis_alignment_angles,
    axis_angle_from_matrix,
    matrix_from_axis_alignment,
    matrix_from_axis_angle,
    matrix_from_rotation_vector,
    rotation_vector_from_matrix,
    unit_axis,
)

RNG = np.random.default_rng(0)
COORDINATE_AXES = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)]


def test_composition_equals_rodrigues_on_random_axes():
    for _ in range(500):
        axis = RNG.normal(size=3)
        deg = RNG.uniform(-720, 720)
        a = matrix_from_axis_angle(axis, deg)
        b = matrix_from_axis_alignment(axis, deg)
        assert np.abs(a - b).max() <= 1e-15 * 4, (axis, deg)


@pytest.mark.parametrize("axis", COORDINATE_AXES)
def test_composition_equals_rodrigues_on_coordinate_axes(axis):
    for deg in (0, 30, 90, 180, -90, 123.4):
        np.testing.assert_allclose(matrix_from_axis_alignment(axis, deg), matrix_from_axis_angle(axis, deg), atol=1e-15)


def test_axis_alignment_degenerate_along_z():
    assert axis_alignment_angles([0, 0, 5])[2] is True
    assert axis_alignment_angles([0, 0, -1])[1] == 180.0
    alpha, beta, degenerate = axis_alignment_angles([1, 0, 0])
    assert (alpha, beta, degenerate) == (90.0, 90.0, False)


def test_rodrigues_matches_scipy():
    for _ in range(200):
        axis = RNG.normal(size=3)
        deg = RNG.uniform(-360, 360)
        rv = axis / np.linalg.norm(axis) * np.radians(deg)
        np.testing.assert_allclose(
            matrix_from_axis_angle(axis, deg)[:3, :3], Rotation.from_rotvec(rv).as_matrix(), atol=1e-12
        )


def test_axis_angle_round_trip_by_matrix():
    for _ in range(200):
        m = matrix_from_axis_angle(RNG.normal(size=3), RNG.uniform(-360, 360))
        axis, deg = axis_angle_from_matrix(m)
        assert 0.0 <= deg <= 180.0
        np.testing.assert_allclose(matrix_from_axis_angle(axis, deg), m, atol=1e-12)


def test_rotation_vector_matches_scipy_and_round_trips():
    for _ in range(200):
        v = RNG.normal(size=3) * 2
        m = matrix_from_rotation_vector(v)
        np.testing.assert_allclose(m[:3, :3], Rotation.from_rotvec(v).as_matrix(), atol=1e-12)
        np.testing.assert_allclose(matrix_from_rotation_vector(rotation_vector_from_matrix(m)), m, atol=1e-12)
    assert (matrix_from_rotation_vector([0, 0, 0]) == np.eye(4)).all()


def test_unit_axis_rejects_zero_and_survives_huge():
    with pytest.raises(ValueError):
        unit_axis([0, 0, 0])
    np.testing.assert_allclose(unit_axis([1e200, 1e200, 0]), [2**-0.5, 2**-0.5, 0])
    assert unit_axis([0, 3, 0]).tolist() == [0, 1, 0]
