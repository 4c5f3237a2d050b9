"""Golden-image workflow: ``rotcli render --golden`` against tests/golden/*.png, and the defaults.

The meshes are generated here (deterministically), so these tests depend on
nothing but trimesh. Refresh the pictures with ``pytest --update-golden``
(then look at them before committing).
"""

import numpy as np
import pytest

from conftest import assert_one_error_line, run
from golden_plugin import GOLDEN
from rotcli.errors import CheckFailed
from rotcli.ops.golden import compare, golden
from rotcli.ops.render import images, render

pytestmark = pytest.mark.render


def _boxes(spec):
    import trimesh

    parts = []
    for extents, offset in spec:
        box = trimesh.creation.box(extents=extents)
        box.apply_translation(offset)
        parts.append(box)
    return trimesh.util.concatenate(parts)


def _bracket():
    """An L bracket with a stub: foot along +x, upright along +y, stub along +z (no symmetry)."""
    return _boxes([((2.0, 0.5, 0.5), (0.75, 0, 0)), ((0.5, 1.5, 0.5), (0, 0.5, 0)), ((0.5, 0.5, 1.0), (0, 0, 0.75))])


def _arrow():
    """An arrow along +z coloured blue (tail) to red (tip), with a fin on +x."""
    import trimesh

    shaft = trimesh.creation.cylinder(radius=0.12, height=1.4, sections=24)
    head = trimesh.creation.cone(radius=0.3, height=0.5, sections=24)
    head.apply_translation((0, 0, 0.7))
    fin = trimesh.creation.box(extents=(0.5, 0.04, 0.3))
    fin.apply_translation((0.3, 0, -0.5))
    arrow = trimesh.util.concatenate([shaft, head, fin])
    t = (arrow.vertices[:, 2] - arrow.vertices[:, 2].min()) / np.ptp(arrow.vertices[:, 2])
    colours = np.stack([255 * t, 60 + 0 * t, 255 * (1 - t), 255 + 0 * t], axis=1).astype(np.uint8)
    arrow.visual = trimesh.visual.ColorVisuals(arrow, vertex_colors=colours)
    return arrow


def _write_mesh(tmp_path, kind):
    import trimesh

    if kind == "bracket.stl":
        path = tmp_path / kind
        path.write_bytes(_bracket().export(file_type="stl"))
    else:
        path = tmp_path / kind
        path.write_bytes(trimesh.Scene(_arrow()).export(file_type="glb"))
    return path


#: name -> (mesh, arguments, arguments with the rotation 2 degrees off)
CASES = {
    "bracket_y90_iso.png": ("bracket.stl", ["-r", "y:90", "--pivot", "center"], ["-r", "y:92", "--pivot", "center"]),
    "bracket_x30_z45_front_top.png": (
        "bracket.stl",
        ["-r", "x:30", "-r", "z:45", "--pivot", "centroid", "--view", "front,top"],
        ["-r", "x:30", "-r", "z:47", "--pivot", "centroid", "--view", "front,top"],
    ),
    "arrow_colours_xm90_dark.png": (
        "arrow.glb",
        ["-r", "x:-90", "--background", "#202830", "--view", "iso,right"],
        ["-r", "x:-88", "--background", "#202830", "--view", "iso,right"],
    ),
}
SIZE = ["--size", "192"]


def test_generated_meshes_are_deterministic(tmp_path):
    for kind in ("bracket.stl", "arrow.glb"):
        first = _write_mesh(tmp_path, kind).read_bytes()
        assert _write_mesh(tmp_path, kind).read_bytes() == first


@pytest.mark.parametrize("name", sorted(CASES))
def test_golden_pictures_match(gl, tmp_path, update_golden, name):
    kind, args, _ = CASES[name]
    out = tmp_path / "out.png"
    extra = ["--update-golden"] if update_golden else []
    result = run(
        "render",
        _write_mesh(tmp_path, kind),
        *args,
        *SIZE,
        "-o",
        out,
        "--golden",
        GOLDEN / name,
        *extra,
        env={"CI": None} if update_golden else None,
    )
    assert result.code == 0, result.stderr
    assert not (tmp_path / "out.diff.png").exists()


@pytest.mark.parametrize("name", sorted(CASES))
def test_golden_pictures_catch_a_rotation_2_degrees_off(gl, tmp_path, name):
    kind, _, wrong = CASES[name]
    reference = GOLDEN / name
    if not reference.exists():
        pytest.fail(f"{reference} is missing; run pytest --update-golden and review it")
    out = tmp_path / "out.png"
    result = run("render", _write_mesh(tmp_path, kind), *wrong, *SIZE, "-o", out, "--golden", reference)
    assert_one_error_line(result, 1)
    assert "golden check failed" in result.stderr
    diff = tmp_path / "out.diff.png"
    assert diff.is_file() and images.read_rgb(diff).max() > 0.5
    assert str(diff) in result.stderr


def test_missing_reference_is_written_and_fails_then_passes(gl, tmp_path):
    mesh = _write_mesh(tmp_path, "bracket.stl")
    ref, out = tmp_path / "golden" / "new.png", tmp_path / "out.png"
    first = run("render", mesh, "-r", "z:90", "--size", "64", "-o", out, "--golden", ref, env={"CI": None})
    assert_one_error_line(first, 1)
    assert "did not exist" in first.stderr and "not a pass" in first.stderr
    assert ref.read_bytes() == out.read_bytes()
    assert run("render", mesh, "-r", "z:90", "--size", "64", "-o", out, "--golden", ref).code == 0


def test_update_golden_flag_and_environment(gl, tmp_path):
    mesh = _write_mesh(tmp_path, "bracket.stl")
    ref, out = tmp_path / "ref.png", tmp_path / "out.png"
    assert run("render", mesh, "-r", "z:90", "--size", "64", "-o", out, "--golden", ref, env={"CI": None}).code == 1
    assert run("render", mesh, "-r", "z:60", "--size", "64", "-o", out, "--golden", ref).code == 1  # mismatch
    result = run(
        "render", mesh, "-r", "z:60", "--size", "64", "-o", out, "--golden", ref, "--update-golden", env={"CI": None}
    )
    assert result.code == 0 and "updated golden" in result.stderr
    assert ref.read_bytes() == out.read_bytes()
    result = run(
        "render",
        mesh,
        "-r",
        "z:30",
        "--size",
        "64",
        "-o",
        out,
        "--golden",
        ref,
        env={"ROTCLI_UPDATE_GOLDEN": "1", "CI": None},
    )
    assert result.code == 0 and ref.read_bytes() == out.read_bytes()
    assert (
        run(
            "render", mesh, "-r", "z:30", "--size", "64", "-o", out, "--golden", ref, env={"ROTCLI_UPDATE_GOLDEN": "0"}
        ).code
        == 0
    )  # compared, and it matches


def test_golden_in_another_format_and_size_mismatch(gl, tmp_path):
    mesh = _write_mesh(tmp_path, "bracket.stl")
    ref, out = tmp_path / "ref.exr", tmp_path / "out.png"
    assert (
        run("render", mesh, "--size", "64", "-o", out, "--golden", ref, "--update-golden", env={"CI": None}).code == 0
    )
    assert run("render", mesh, "--size", "64", "-o", out, "--golden", ref).code == 0  # EXR vs PNG, linear vs sRGB
    small = run("render", mesh, "--size", "60", "-o", out, "--golden", ref)
    assert_one_error_line(small, 1)
    assert "different sizes" in small.stderr
    assert not (tmp_path / "out.diff.png").exists()


def test_check_golden_library(gl, tmp_path):
    pixels = np.full((20, 30, 3), 128, dtype=np.uint8)
    image, ref = tmp_path / "a.png", tmp_path / "b.png"
    images.write_rgb(image, pixels)
    images.write_rgb(ref, pixels)
    limits = compare.thresholds()
    assert golden.check_golden(image, ref, limits).status == "pass"
    pixels[:10] = 0
    images.write_rgb(image, pixels)
    with pytest.raises(CheckFailed) as caught:
        golden.check_golden(image, ref, limits)
    assert caught.value.report.verdict == "fail" and caught.value.diff == tmp_path / "a.diff.png"
    assert golden.check_golden(image, ref, limits, update=True).status == "updated"
    assert golden.update_requested(False) is False


def test_default_thresholds_against_measured_render_differences(gl):
    """The numbers behind DEFAULTS: identical, noise and anti-aliasing pass; 2 degrees off fails."""
    meshes = [_bracket()]
    points = render.world_positions(meshes)
    centre = (points.min(axis=0) + points.max(axis=0)) / 2

    def turned(degrees_y, size):
        c, s = np.cos(np.radians(degrees_y)), np.sin(np.radians(degrees_y))
        m = np.eye(4)
        m[:3, :3] = [[c, 0, s], [0, 1, 0], [-s, 0, c]]
        m[:3, 3] = centre - m[:3, :3] @ centre
        picture = render.render_picture(meshes, m, size=(size, size), labels=False)
        return [picture.columns[k].astype(np.float32) / 255 for k in ("before", "after")]

    def whole(columns):
        gutter = np.ones((columns[0].shape[0], render.GUTTER, 3), dtype=np.float32)
        return np.concatenate([columns[0], gutter, columns[1]], axis=1)

    def downsampled(columns):
        return [c.reshape(c.shape[0] // 2, 2, c.shape[1] // 2, 2, 3).mean(axis=(1, 3)) for c in columns]

    limits = compare.thresholds()
    reference = whole(turned(30, 256))
    rng = np.random.default_rng(0)
    noisy = reference.copy()
    mask = rng.random(noisy.shape[:2]) < 0.005
    noisy[mask] = np.clip(noisy[mask] + rng.choice([-2, -1, 1, 2], size=(mask.sum(), 3)) / 255, 0, 1)
    verdict = {
        "identical": compare.compare_arrays(reference, whole(turned(30, 256)), limits),
        "noise": compare.compare_arrays(reference, noisy, limits),
        "anti-aliasing": compare.compare_arrays(reference, whole(downsampled(turned(30, 512))), limits),
        "2 degrees off": compare.compare_arrays(reference, whole(turned(32, 256)), limits),
    }
    assert verdict["identical"].max_error == 0.0
    assert verdict["noise"].verdict == "pass" and verdict["noise"].pixels_over_warn == 0
    assert verdict["anti-aliasing"].passed
    assert verdict["anti-aliasing"].percent_over_fail < limits.failpercent / 2
    assert verdict["2 degrees off"].verdict == "fail"
    assert verdict["2 degrees off"].percent_over_fail > 2 * limits.failpercent
