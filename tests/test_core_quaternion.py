"""Quaternion algebra and conversions (scalar-first w, x, y, z)."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

from rotcli.core import quaternion as quat
from rotcli.core.axis_angle import matrix_from_axis_angle

RNG = np.random.default_rng(0)
finite = st.floats(-10, 10, allow_nan=False)
nonzero_quaternions = st.lists(finite, min_size=4, max_size=4).filter(lambda q: np.linalg.norm(q) > 1e-3)


def random_unit():
    q = RNG.normal(size=4)
    return q / np.linalg.norm(q)


def test_product_matches_scipy_composition():
    for _ in range(200):
        a, b = random_unit(), random_unit()
        ra = Rotation.from_quat(a, scalar_first=True)
        rb = Rotation.from_quat(b, scalar_first=True)
        expected = (ra * rb).as_quat(scalar_first=True)
        got = quat.product(a, b)
        assert np.allclose(got, expected, atol=1e-12) or np.allclose(got, -expected, atol=1e-12)


def test_rotate_point_q_p_qinv_equals_matrix():
    for _ in range(200):
        q, p = random_unit() * RNG.uniform(0.1, 5), RNG.normal(size=3)
        np.testing.assert_allclose(quat.rotate_point(q, p), quat.matrix_from_quaternion(q)[:3, :3] @ p, atol=1e-12)


def test_worked_example_about_y():
    q = [np.cos(np.pi / 4), 0, np.sin(np.pi / 4), 0]
    np.testing.assert_allclose(quat.rotate_point(q, [1, 0, 0]), [0, 0, -1], atol=1e-15)


def test_inverse_and_conjugate():
    q = np.array([1.0, 2.0, 3.0, 4.0])
    np.testing.assert_allclose(quat.product(q, quat.inverse(q)), [1, 0, 0, 0], atol=1e-15)
    assert quat.conjugate(q).tolist() == [1, -2, -3, -4]


def test_matrix_matches_scipy():
    for _ in range(200):
        q = random_unit()
        np.testing.assert_allclose(
            quat.matrix_from_quaternion(q)[:3, :3], Rotation.from_quat(q, scalar_first=True).as_matrix(), atol=1e-12
        )


def test_from_matrix_is_canonical_and_robust_at_180():
    for axis in ([1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [0, -1, 1], [-1, -2, -3]):
        m = matrix_from_axis_angle(axis, 180.0)[:3, :3]
        q = quat.quaternion_from_matrix(m)
        assert q[0] == 0.0
        assert q[np.flatnonzero(np.abs(q) > 1e-12)[0]] > 0
        np.testing.assert_allclose(quat.matrix_from_quaternion(q)[:3, :3], m, atol=1e-15)


def test_normalize_rejects_zero_and_non_finite():
    for bad in ([0, 0, 0, 0], [np.nan, 0, 0, 1], [np.inf, 0, 0, 0]):
        with pytest.raises(ValueError):
            quat.normalize(bad)
    unit, norm = quat.normalize([2, 0, 0, 0])
    assert unit.tolist() == [1, 0, 0, 0] and norm == 2


@settings(max_examples=200, deadline=None)
@given(nonzero_quaternions)
def test_q_and_minus_q_give_one_matrix(q):
    np.testing.assert_allclose(quat.matrix_from_quaternion(q), quat.matrix_from_quaternion(-np.array(q)), atol=1e-15)


@settings(max_examples=200, deadline=None)
@given(nonzero_quaternions)
def test_quaternion_matrix_round_trip(q):
    m = quat.matrix_from_quaternion(q)
    back = quat.quaternion_from_matrix(m)
    assert back[0] >= 0
    np.testing.assert_allclose(quat.matrix_from_quaternion(back), m, atol=1e-12)
    r = m[:3, :3]
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-14)
    assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-14)
