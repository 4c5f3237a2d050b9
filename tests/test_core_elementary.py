"""Elementary rotations and exact angle reduction."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rotcli.core.angles import cos_sin_degrees, wrap_degrees
from rotcli.core.elementary import elementary, rx, ry, rz, translation


@pytest.mark.parametrize("k", range(-12, 13))
def test_multiples_of_90_are_exact(k):
    c, s = cos_sin_degrees(90.0 * k)
    assert (c, s) == ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))[k % 4]
    for make in (rx, ry, rz):
        m = make(90.0 * k)
        assert set(np.unique(m)) <= {-1.0, 0.0, 1.0}


def test_general_angles_match_math():
    for deg in np.random.default_rng(0).uniform(-1000, 1000, 200):
        c, s = cos_sin_degrees(deg)
        assert c == pytest.approx(math.cos(math.radians(deg)), abs=1e-14)
        assert s == pytest.approx(math.sin(math.radians(deg)), abs=1e-14)


@pytest.mark.parametrize("axis", "xyz")
def test_elementary_matches_scipy(axis):
    for deg in np.random.default_rng(1).uniform(-360, 360, 50):
        expected = Rotation.from_euler(axis, deg, degrees=True).as_matrix()
        np.testing.assert_allclose(elementary(axis, deg)[:3, :3], expected, atol=1e-15)


def test_lecture_example_y90_maps_x_to_minus_z_exactly():
    assert (ry(90) @ [1, 0, 0, 1]).tolist() == [0.0, 0.0, -1.0, 1.0]


def test_translation_and_wrap():
    assert (translation([1, 2, 3]) @ [0, 0, 0, 1]).tolist() == [1, 2, 3, 1]
    assert wrap_degrees(270.0) == -90.0
    assert wrap_degrees(-180.0) == 180.0
