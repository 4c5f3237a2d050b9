"""Scale, translation and mirrors: the spec language against an independent construction.

The expected matrices are built here with plain numpy (``I − 2 n nᵀ`` from a
normalised normal, ``s · I``, a translation column) and scipy for the rotation
part; rotcli builds its own in :mod:`rotcli.core`.
"""

import json
import warnings

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

from conftest import run
from rotcli.core.describe import describe_transform
from rotcli.core.matrix import (
    about_pivot,
    check_similarity_matrix,
    decompose_similarity,
    invert,
    is_mirror,
    linear_scale,
    normal_matrix,
)
from rotcli.core.spec import parse_spec, parse_specs
from rotcli.errors import RotcliWarning, SpecError

RNG = np.random.default_rng(0)


def fmt(values):
    return ",".join(repr(float(v)) for v in values)


def expected_mirror(normal):
    n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    m = np.eye(4)
    m[:3, :3] = np.eye(3) - 2 * np.outer(n, n)
    return m


def expected_scale(s):
    return np.diag([s, s, s, 1.0])


def expected_translate(t):
    m = np.eye(4)
    m[:3, 3] = t
    return m


def as4(r):
    m = np.eye(4)
    m[:3, :3] = r.as_matrix()
    return m


def test_axis_mirrors_are_exact():
    assert parse_spec("mirror:x").tolist() == np.diag([-1.0, 1, 1, 1]).tolist()
    assert parse_spec("mirror:Y").tolist() == np.diag([1.0, -1, 1, 1]).tolist()
    assert parse_spec("mirror:z").tolist() == np.diag([1.0, 1, -1, 1]).tolist()
    # an integer normal gives exact entries too: the plane x = y swaps x and y
    assert parse_spec("mirror:1,1,0")[:3, :3].tolist() == [[0, -1, 0], [-1, 0, 0], [0, 0, 1]]
    assert parse_spec("mirror:0,0,-7").tolist() == parse_spec("mirror:z").tolist()


def test_scale_and_translate_are_exact():
    assert parse_spec("scale:0.01").tolist() == expected_scale(0.01).tolist()
    assert parse_spec("translate:1,-2.5,3e3").tolist() == expected_translate([1, -2.5, 3000]).tolist()


@pytest.mark.parametrize("trial", range(30))
def test_random_specs_match_independent_construction(trial):
    normal = RNG.normal(size=3)
    s = float(np.exp(RNG.uniform(-5, 5)))
    t = RNG.normal(size=3) * 10
    r = Rotation.random(random_state=RNG)
    np.testing.assert_allclose(parse_spec(f"mirror:{fmt(normal)}"), expected_mirror(normal), atol=1e-12)
    np.testing.assert_allclose(parse_spec(f"scale:{s!r}"), expected_scale(s), rtol=1e-15)
    np.testing.assert_allclose(parse_spec(f"translate:{fmt(t)}"), expected_translate(t), atol=0)
    # composition: first applied first, pivots about the point
    specs = [f"quat-xyzw:{fmt(r.as_quat())}", f"mirror:{fmt(normal)}", f"scale:{s!r}", f"translate:{fmt(t)}"]
    want = expected_translate(t) @ expected_scale(s) @ expected_mirror(normal) @ as4(r)
    np.testing.assert_allclose(parse_specs(specs), want, atol=1e-12 * max(1.0, s))
    c = RNG.normal(size=3)
    pivoted = expected_translate(c) @ want @ expected_translate(-c)
    np.testing.assert_allclose(about_pivot(parse_specs(specs), c), pivoted, atol=1e-11 * max(1.0, s))


def test_similarity_matrix_spec_is_accepted_and_a_mirror_warns():
    r = Rotation.random(random_state=RNG).as_matrix()
    scaled = 2.5 * r
    np.testing.assert_allclose(parse_spec(f"matrix:{fmt(scaled.reshape(-1))}")[:3, :3], scaled, atol=1e-15)
    mirrored = r @ np.diag([1.0, -1.0, 1.0])
    with pytest.warns(RotcliWarning, match="mirrors"):
        m = parse_spec(f"matrix:{fmt(mirrored.reshape(-1))}")
    np.testing.assert_allclose(m[:3, :3], mirrored, atol=1e-15)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parse_spec("mirror:x")  # the named form does not warn: it says what it does


@pytest.mark.parametrize(
    "values, test",
    [
        ([2, 0, 0, 0, 1, 0, 0, 0, 1], "non-uniform scale"),
        ([1, 0, 0, 0, 1, 0, 0, 0, 3], "non-uniform scale"),
        ([1, 0.5, 0, 0, 1, 0, 0, 0, 1], "shear"),
        ([0, 0, 0, 0, 0, 0, 0, 0, 0], "singular"),
    ],
)
def test_shear_and_non_uniform_scale_are_refused_naming_the_test(values, test):
    with pytest.raises(SpecError, match=test):
        parse_spec("matrix:" + ",".join(map(str, values)))
    result = run("matrix", "matrix:" + ",".join(map(str, values)))
    assert result.code == 2 and test in result.stderr


@pytest.mark.parametrize(
    "spec, problem",
    [
        ("scale:0", "> 0"),
        ("scale:-2", "> 0"),
        ("scale:inf", "not a number"),
        ("scale:1,2", "unexpected suffix"),
        ("mirror:0,0,0", "zero length"),
        ("mirror:w", "give x, y, z"),
        ("mirror:1,2", "3 numbers"),
        ("translate:1,2", "3 numbers"),
        ("translate:1,2,x", "not a number"),
    ],
)
def test_bad_new_specs_are_usage_errors(spec, problem):
    with pytest.raises(SpecError, match=problem):
        parse_spec(spec)


vectors = st.lists(st.floats(-10, 10, allow_nan=False), min_size=3, max_size=3).filter(
    lambda v: np.linalg.norm(v) > 1e-2
)
scales = st.floats(1e-3, 1e3)


@settings(max_examples=200, deadline=None)
@given(
    normal=vectors,
    s=scales,
    q=st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 1e-2),
    mirror=st.booleans(),
    t=vectors,
)
def test_decomposition_properties(normal, s, q, mirror, t):
    specs = [f"quat:{fmt(q)}", f"scale:{s!r}", f"translate:{fmt(t)}"]
    if mirror:
        specs.insert(1, f"mirror:{fmt(normal)}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RotcliWarning)
        m = parse_specs(specs)
    linear = m[:3, :3]
    assert np.sign(np.linalg.det(linear)) == (-1 if mirror else 1)
    np.testing.assert_allclose(abs(np.linalg.det(linear)), s**3, rtol=1e-12)
    assert is_mirror(m) == mirror
    np.testing.assert_allclose(linear_scale(m), s, rtol=1e-12)
    # normals: the normalised normal matrix is orthogonal and equals (L^-1)^T up to the scale
    nm = normal_matrix(m)
    np.testing.assert_allclose(nm @ nm.T, np.eye(3), atol=1e-12)
    inv_t = np.linalg.inv(linear).T
    np.testing.assert_allclose(nm, inv_t * s, atol=1e-12)
    # M = T(t) s R F^k with R a proper rotation
    offset, scale, mirrored, rotation = decompose_similarity(m)
    r = rotation[:3, :3]
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) > 0 and mirrored == mirror
    f = np.diag([1.0, 1.0, -1.0]) if mirror else np.eye(3)
    np.testing.assert_allclose(scale * r @ f, linear, atol=1e-12 * max(1.0, s))
    np.testing.assert_allclose(offset, m[:3, 3], atol=0)
    # the inverse undoes it
    np.testing.assert_allclose(invert(m) @ m, np.eye(4), atol=1e-9)


def test_invert_stays_exact_for_exact_similarities():
    m = parse_specs(["z:90", "mirror:x", "scale:2", "translate:1,2,3"])
    assert (invert(m) @ m).tolist() == np.eye(4).tolist()


def test_check_similarity_cleans_noise_and_keeps_the_sign():
    r = Rotation.random(random_state=RNG).as_matrix() @ np.diag([1.0, 1.0, -1.0])
    cleaned = check_similarity_matrix((3.0 * r + 1e-8).reshape(-1))
    linear = cleaned[:3, :3] / 3.0
    np.testing.assert_allclose(linear @ linear.T, np.eye(3), atol=1e-14)
    assert np.linalg.det(linear) < 0
    # a rotation with noise stays a rotation (scale snapped to exactly 1)
    noisy = check_similarity_matrix((Rotation.random(random_state=RNG).as_matrix() + 1e-9).reshape(-1))
    assert linear_scale(noisy) == pytest.approx(1.0, abs=1e-15)


def test_explain_decomposes_the_transform():
    data = describe_transform(parse_specs(["z:90", "mirror:z", "scale:0.01", "translate:1,2,3"]))
    assert data["translation"] == [1.0, 2.0, 3.0]
    assert data["scale"] == 0.01
    assert data["mirrors"] is True and data["mirror_factor"] == "mirror:z"
    # z:90 then mirror:z = 0.01 · Rz(90) · Fz: the rotation part is z:90 itself
    assert data["rotation_matrix"] == [[0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
    assert data["angle_deg"] == 90.0 and data["axis"] == [0.0, 0.0, 1.0]
    assert data["determinant"] == pytest.approx(-1e-6, rel=1e-12)
    result = run("explain", "mirror:z", "--json")
    d = json.loads(result.stdout)
    assert result.code == 0 and d["mirrors"] and d["scale"] == 1.0 and d["angle_deg"] == 0.0
    text = run("explain", "mirror:x", "scale:2").stdout
    assert "scale 2, mirror yes, F = mirror:z" in text and text.startswith("transform")
    # a pure rotation says so, and has no mirror
    d = json.loads(run("explain", "y:90", "--json").stdout)
    assert d["mirrors"] is False and d["scale"] == 1.0 and d["translation"] == [0.0, 0.0, 0.0]


def test_matrix_command_prints_similarities():
    result = run("matrix", "mirror:x", "scale:2", "translate:1,0,0")
    assert result.code == 0
    assert result.stdout.splitlines() == ["-2 0 0 1", "0 2 0 0", "0 0 2 0", "0 0 0 1"]
    warned = run("matrix", "matrix:1,0,0,0,1,0,0,0,-1")
    assert warned.code == 0 and "rotcli: warning: matrix in 'matrix:1,0,0,0,1,0,0,0,-1' mirrors" in warned.stderr
    inverse = run("matrix", "scale:4", "--inverse")
    assert inverse.stdout.splitlines()[0] == "0.25 0 0 0"
