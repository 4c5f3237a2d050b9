"""Euler angles: 24 conventions against scipy, gimbal lock, round trips by matrix."""

import warnings

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

from rotcli.core.elementary import rx, rz
from rotcli.core.euler import SEQUENCES, check_sequence, euler_from_matrix, matrix_from_euler

RNG = np.random.default_rng(0)
angle = st.floats(-360, 360, allow_nan=False)


def test_there_are_24_conventions():
    assert len(SEQUENCES) == len(set(SEQUENCES)) == 24


@pytest.mark.parametrize("seq", SEQUENCES)
def test_matrix_from_euler_matches_scipy(seq):
    for _ in range(100):
        angles = RNG.uniform(-180, 180, 3)
        expected = Rotation.from_euler(seq, angles, degrees=True).as_matrix()
        np.testing.assert_allclose(matrix_from_euler(seq, angles)[:3, :3], expected, atol=1e-12)


@pytest.mark.parametrize("seq", SEQUENCES)
def test_euler_from_matrix_matches_scipy_by_matrix(seq):
    for _ in range(100):
        r = Rotation.random(random_state=RNG)
        angles, locked = euler_from_matrix(np.pad(r.as_matrix(), (0, 1)) + np.diag([0, 0, 0, 1]), seq)
        assert not locked
        np.testing.assert_allclose(matrix_from_euler(seq, angles)[:3, :3], r.as_matrix(), atol=1e-12)
        np.testing.assert_allclose(angles, r.as_euler(seq, degrees=True), atol=1e-9)


def test_goldstein_zxz_passive_is_transpose_of_active():
    phi, theta, psi = 30.0, 50.0, 70.0
    # Goldstein's x-convention: D = frame rotation about z by phi, C about x by theta, B about z by psi.
    d = rz(phi).T
    c = rx(theta).T
    b = rz(psi).T
    a = b @ c @ d
    active = matrix_from_euler("ZXZ", [phi, theta, psi])
    np.testing.assert_allclose(a, active.T, atol=1e-15)
    expected = Rotation.from_euler("ZXZ", [phi, theta, psi], degrees=True).inv().as_matrix()
    np.testing.assert_allclose(a[:3, :3], expected, atol=1e-12)


@pytest.mark.parametrize("seq", SEQUENCES)
@pytest.mark.parametrize("which", ["low", "high"])
def test_gimbal_lock_is_detected_and_round_trips(seq, which):
    proper = seq[0].lower() == seq[2].lower()
    middle = (0.0 if which == "low" else 180.0) if proper else (-90.0 if which == "low" else 90.0)
    m = matrix_from_euler(seq, [37.0, middle, 21.0])
    angles, locked = euler_from_matrix(m, seq)
    assert locked
    assert angles[2] == 0.0
    np.testing.assert_allclose(matrix_from_euler(seq, angles), m, atol=1e-12)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scipy_angles = Rotation.from_matrix(m[:3, :3]).as_euler(seq, degrees=True)
    np.testing.assert_allclose(matrix_from_euler(seq, scipy_angles), m, atol=1e-12)


@pytest.mark.parametrize("seq", ["XYZ", "zxz"])
def test_near_but_not_at_gimbal_lock_is_not_flagged(seq):
    middle = 89.99 if seq == "XYZ" else 0.01
    angles, locked = euler_from_matrix(matrix_from_euler(seq, [10, middle, 20]), seq)
    assert not locked
    np.testing.assert_allclose(angles, [10, middle, 20], atol=1e-9)


def test_intrinsic_xyz_is_extrinsic_zyx_reversed():
    np.testing.assert_allclose(
        matrix_from_euler("XYZ", [10, 20, 30]), matrix_from_euler("zyx", [30, 20, 10]), atol=1e-15
    )


@pytest.mark.parametrize("bad", ["XYW", "XyZ", "XXY", "xyy", "XY", "XYZX", ""])
def test_bad_sequences(bad):
    with pytest.raises(ValueError):
        check_sequence(bad)


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(SEQUENCES), angle, angle, angle)
def test_euler_round_trip_property(seq, a, b, c):
    m = matrix_from_euler(seq, [a, b, c])
    r = m[:3, :3]
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-14)
    assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-14)
    angles, _ = euler_from_matrix(m, seq)
    np.testing.assert_allclose(matrix_from_euler(seq, angles), m, atol=1e-9)
