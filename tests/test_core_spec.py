"""The spec language, differentially against scipy, and its error messages."""

import warnings

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

from rotcli.core.euler import SEQUENCES
from rotcli.core.spec import parse_spec, parse_specs
from rotcli.errors import RotcliWarning, SpecError

RNG = np.random.default_rng(0)


def as4(r):
    m = np.eye(4)
    m[:3, :3] = r.as_matrix()
    return m


def fmt(values):
    return ",".join(repr(float(v)) for v in values)


def random_spec():
    """One random spec of each form with its scipy rotation."""
    r = Rotation.random(random_state=RNG)
    q = r.as_quat(scalar_first=True)
    rotvec = r.as_rotvec()
    axis = RNG.normal(size=3)
    deg = float(RNG.uniform(-360, 360))
    seq = SEQUENCES[RNG.integers(len(SEQUENCES))]
    eul = RNG.uniform(-180, 180, 3)
    letter = "xyz"[RNG.integers(3)]
    a, b = RNG.normal(size=3), RNG.normal(size=3)
    yield f"{letter}:{deg!r}", Rotation.from_euler(letter, deg, degrees=True)
    yield f"{letter}:{float(np.radians(deg))!r}rad", Rotation.from_euler(letter, deg, degrees=True)
    yield f"{letter}:{float(deg / 360)!r}turn", Rotation.from_euler(letter, deg, degrees=True)
    yield f"axis:{fmt(axis)}:{deg!r}", Rotation.from_rotvec(axis / np.linalg.norm(axis) * np.radians(deg))
    yield f"euler:{seq}:{fmt(eul)}", Rotation.from_euler(seq, eul, degrees=True)
    yield f"euler:{seq}:{fmt(np.radians(eul))}rad", Rotation.from_euler(seq, eul, degrees=True)
    yield f"quat:{fmt(q)}", r
    yield f"quat-xyzw:{fmt(r.as_quat())}", r
    yield f"rotvec:{fmt(rotvec)}", r
    yield f"rotvec:{fmt(np.degrees(rotvec))}deg", r
    yield f"matrix:{fmt(r.as_matrix().reshape(-1))}", r
    yield f"matrix:{fmt(as4(r).reshape(-1))}", r
    yield f"align:{fmt(a)}:{fmt(b)}", Rotation.align_vectors([b], [a])[0]


@pytest.mark.parametrize("trial", range(40))
def test_every_form_matches_scipy(trial):
    for spec, expected in random_spec():
        np.testing.assert_allclose(parse_spec(spec), as4(expected), atol=1e-12, err_msg=spec)


def test_composition_order_and_pivot_match_scipy():
    from rotcli.core.matrix import about_pivot

    for _ in range(50):
        pairs = [next(random_spec()) for _ in range(3)]
        m = parse_specs([s for s, _ in pairs])
        expected = pairs[2][1] * pairs[1][1] * pairs[0][1]  # scipy: (a * b) applies b first
        np.testing.assert_allclose(m, as4(expected), atol=1e-12)
        c = RNG.normal(size=3)
        p = RNG.normal(size=3)
        moved = about_pivot(m, c) @ np.append(p, 1.0)
        np.testing.assert_allclose(moved[:3], expected.apply(p - c) + c, atol=1e-12)


def test_presets_and_exact_right_angles():
    assert parse_spec("zup-to-yup").tolist() == parse_spec("x:-90").tolist()
    assert parse_spec("yup-to-zup").tolist() == parse_spec("x:90").tolist()
    for spec in (
        "x:90",
        "y:-270",
        "z:0.5turn",
        "axis:0,0,1:90",
        "euler:ZXZ:90,180,-90",
        "align:0,0,1:1,0,0",
        "rotvec:0,180,0deg",
    ):
        assert set(np.unique(parse_spec(spec))) <= {-1.0, 0.0, 1.0}, spec
    # z-up (+z) becomes y-up (+y).
    assert (parse_spec("zup-to-yup")[:3, :3] @ [0, 0, 1]).tolist() == [0, 1, 0]


def test_non_unit_quaternion_warns_and_normalises():
    with pytest.warns(RotcliWarning, match="norm 2"):
        m = parse_spec("quat:2,0,0,0")
    assert (m == np.eye(4)).all()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parse_spec("quat:0.7071067811865476,0,0.7071067811865476,0")


def test_unit_suffix_on_last_angle_applies_to_all():
    np.testing.assert_allclose(
        parse_spec("euler:xyz:0.1,0.2,0.3rad"), parse_spec("euler:xyz:" + fmt(np.degrees([0.1, 0.2, 0.3]))), atol=1e-15
    )
    np.testing.assert_allclose(
        parse_spec("euler:xyz:90deg,0.25turn,1rad"), parse_spec(f"euler:xyz:90,90,{float(np.degrees(1))!r}"), atol=1e-15
    )


def test_error_quotes_spec_part_and_form():
    with pytest.raises(SpecError) as info:
        parse_spec("euler:XYW:1,2,3")
    assert (
        str(info.value)
        == "bad spec 'euler:XYW:1,2,3': sequence must be 3 letters of x,y,z, got 'XYW' (expected euler:SEQ:A1,A2,A3)"
    )


@settings(max_examples=500, deadline=None)
@given(st.text(max_size=40))
def test_any_string_parses_or_raises_spec_error(text):
    try:
        m = parse_spec(text)
    except SpecError:
        return
    r = m[:3, :3]
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
