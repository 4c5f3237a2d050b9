"""Matrix validation, composition order, pivots, inversion, vector alignment."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

from rotcli.core.elementary import rx, ry, rz
from rotcli.core.matrix import about_pivot, check_similarity_matrix, compose, invert, matrix_from_align

RNG = np.random.default_rng(0)
vectors = st.lists(st.floats(-10, 10, allow_nan=False), min_size=3, max_size=3).filter(
    lambda v: np.linalg.norm(v) > 1e-3
)


def homogeneous(r):
    m = np.eye(4)
    m[:3, :3] = r
    return m


def test_compose_applies_first_first():
    a, b = rx(90), rz(90)
    assert (compose(a, b) == b @ a).all()
    # x:90 then z:90 takes +y to +z (x:90), which z:90 leaves alone.
    assert (compose(a, b)[:3, :3] @ [0, 1, 0]).tolist() == [0, 0, 1]


def test_pivot_example_from_notes():
    m = about_pivot(ry(90), [1, 0, 0])
    np.testing.assert_array_equal(m @ [2, 0, 0, 1], [1, 0, -1, 1])


def test_invert_is_exact_inverse():
    for _ in range(50):
        m = about_pivot(homogeneous(Rotation.random(random_state=RNG).as_matrix()), RNG.normal(size=3))
        np.testing.assert_allclose(invert(m) @ m, np.eye(4), atol=1e-14)


@pytest.mark.parametrize(
    "values, message",
    [
        ([2, 0, 0, 0, 1, 0, 0, 0, 1], "non-uniform scale"),
        ([1, 0.1, 0, 0, 1, 0, 0, 0, 1], "shear"),
        ([0, 0, 0, 0, 1, 0, 0, 0, 1], "singular"),
        ([1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 1, 1], "last row"),
        ([1, 0, 0, 0, 1, 0, 0, 0], r"9 \(3x3\) or 16"),
        ([np.nan, 0, 0, 0, 1, 0, 0, 0, 1], "finite"),
    ],
)
def test_check_similarity_matrix_names_the_failed_test(values, message):
    with pytest.raises(ValueError, match=message):
        check_similarity_matrix(values)


def test_check_similarity_matrix_accepts_and_cleans():
    r = Rotation.random(random_state=RNG).as_matrix()
    noisy = r + 1e-8
    cleaned = check_similarity_matrix(noisy.reshape(-1))
    np.testing.assert_allclose(cleaned[:3, :3] @ cleaned[:3, :3].T, np.eye(3), atol=1e-15)
    exact = check_similarity_matrix([0, -1, 0, 1, 0, 0, 0, 0, 1])
    assert exact.tolist() == rz(90).tolist()
    with_translation = check_similarity_matrix([1, 0, 0, 5, 0, 1, 0, 6, 0, 0, 1, 7, 0, 0, 0, 1])
    assert with_translation[:3, 3].tolist() == [5, 6, 7]


@pytest.mark.parametrize(
    "a, b",
    [
        ([1, 0, 0], [0, 1, 0]),
        ([0, 0, 1], [0, 0, -1]),
        ([1, 2, 3], [1, 2, 3]),
        ([1, 2, 3], [-1, -2, -3]),
        ([0, 1, 0], [0, -1, 0]),
    ],
)
def test_align_edge_cases(a, b):
    m = matrix_from_align(a, b)
    np.testing.assert_allclose(
        m[:3, :3] @ (np.array(a) / np.linalg.norm(a)), np.array(b) / np.linalg.norm(b), atol=1e-15
    )
    np.testing.assert_allclose(m[:3, :3] @ m[:3, :3].T, np.eye(3), atol=1e-15)
    assert np.linalg.det(m[:3, :3]) == pytest.approx(1)


def test_align_exact_for_axis_aligned_and_matches_scipy():
    assert matrix_from_align([1, 0, 0], [0, 1, 0]).tolist() == rz(90).tolist()
    for _ in range(200):
        a, b = RNG.normal(size=3), RNG.normal(size=3)
        expected, _ = Rotation.align_vectors([b], [a])
        np.testing.assert_allclose(matrix_from_align(a, b)[:3, :3], expected.as_matrix(), atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(vectors, vectors)
def test_align_property(a, b):
    m = matrix_from_align(a, b)[:3, :3]
    np.testing.assert_allclose(m @ (np.array(a) / np.linalg.norm(a)), np.array(b) / np.linalg.norm(b), atol=1e-12)
    np.testing.assert_allclose(m @ m.T, np.eye(3), atol=1e-14)
    assert np.linalg.det(m) == pytest.approx(1.0, abs=1e-14)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-360, 360, allow_nan=False), min_size=9, max_size=9))
def test_composition_is_associative(angles):
    a = rx(angles[0]) @ ry(angles[1]) @ rz(angles[2])
    b = ry(angles[3]) @ rz(angles[4]) @ rx(angles[5])
    c = rz(angles[6]) @ rx(angles[7]) @ ry(angles[8])
    np.testing.assert_allclose(compose(compose(a, b), c), compose(a, compose(b, c)), atol=1e-14)


def test_column_bounds_equal_numpy_axis_reductions():
    from rotcli.core.bounds import column_bounds

    rng = np.random.default_rng(5)
    for points in (
        rng.standard_normal((1000, 3)).astype(np.float32),
        rng.standard_normal((7, 4)),
        rng.standard_normal((50, 12))[:, 3:6],
    ):
        lo, hi = column_bounds(points)
        assert lo.dtype == points.dtype and lo.tobytes() == points.min(axis=0).tobytes()
        assert hi.tobytes() == points.max(axis=0).tobytes()
    with_nan = rng.standard_normal((10, 3))
    with_nan[4, 1] = np.nan
    lo, hi = column_bounds(with_nan)
    assert np.isnan(lo[1]) and np.isnan(hi[1]) and np.isfinite(lo[[0, 2]]).all()
