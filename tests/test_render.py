"""rotcli.ops.render.render and ``rotcli render``: corpus families, conventions, determinism, errors."""

import os
import subprocess
import sys

import numpy as np
import pytest

from conftest import REPO, assert_one_error_line, corpus_path, run
from rotcli.errors import UsageError
from rotcli.ops.render import camera, images, render

SIZE = 96
FAMILIES = {
    "stl": "stl/cylinder.stl",
    "obj-texture": "obj/capsule/capsule.obj",
    "gltf-vertex-colours": "gltf/BoxVertexColors-glb/BoxVertexColors.glb",
    "gltf-multi-node": "gltf/OrientationTest-glb/OrientationTest.glb",
}


def _panels(path, size=SIZE):
    """Split a one-view before|after picture into its two panels (uint8)."""
    pixels = np.round(images.read_rgb(path) * 255).astype(np.uint8)
    assert pixels.shape == (size, 2 * size + render.GUTTER, 3)
    return pixels[:, :size], pixels[:, size + render.GUTTER :]


def _foreground(panel, background=(255, 255, 255)):
    return np.any(panel != np.asarray(background, dtype=np.uint8), axis=2)


def _l_shape():
    """Three boxes: a foot along +x, an upright along +y, a stub along +z (no symmetry)."""
    import trimesh

    parts = []
    for extents, offset in (
        ((2.0, 0.5, 0.5), (0.75, 0, 0)),
        ((0.5, 1.5, 0.5), (0, 0.5, 0)),
        ((0.5, 0.5, 1.0), (0, 0, 0.75)),
    ):
        box = trimesh.creation.box(extents=extents)
        box.apply_translation(offset)
        parts.append(box)
    return parts


@pytest.mark.render
@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_corpus_families_render_non_blank_and_rotated(gl, tmp_path, family):
    source = corpus_path(FAMILIES[family])
    out = tmp_path / "pic.png"
    result = run("render", source, "-r", "y:90", "--pivot", "center", "-o", out, "--size", SIZE, "--no-labels")
    assert result.code == 0, result.stderr
    before, after = _panels(out)
    for panel in (before, after):
        covered = _foreground(panel).mean()
        assert 0.02 < covered < 0.95, covered
    assert np.abs(before.astype(int) - after.astype(int)).max() > 64
    # textures and vertex colours come through: coloured pixels (the default material is a pale grey)
    saturation = before.max(axis=2).astype(int) - before.min(axis=2).astype(int)
    coloured = (saturation[_foreground(before)] > 30).mean()
    assert coloured == 0.0 if family == "stl" else coloured > 0.05, coloured


@pytest.mark.render
def test_same_command_writes_the_same_bytes(gl, tmp_path):
    source = corpus_path("gltf/BoxVertexColors-glb/BoxVertexColors.glb")
    args = ["-r", "x:30", "-r", "y:45", "--size", "64", "--view", "iso,top"]
    first, second = tmp_path / "a.png", tmp_path / "b.png"
    assert run("render", source, *args, "-o", first).code == 0
    assert run("render", source, *args, "-o", second).code == 0
    assert first.read_bytes() == second.read_bytes()
    # and in a fresh process (new context, new imports)
    third = tmp_path / "c.png"
    proc = subprocess.run(
        [sys.executable, "-m", "rotcli", "render", str(source), *args, "-o", str(third)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert third.read_bytes() == first.read_bytes()


@pytest.mark.render
def test_rotation_about_the_view_axis_turns_the_silhouette_counter_clockwise(gl):
    # front looks along -Z from +Z: an active +90 degree turn about +Z is counter-clockwise on screen.
    meshes = _l_shape()
    centre = (render.world_positions(meshes).min(axis=0) + render.world_positions(meshes).max(axis=0)) / 2
    turn = np.eye(4)
    turn[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    shift, back = np.eye(4), np.eye(4)
    shift[:3, 3], back[:3, 3] = centre, -centre
    picture = render.render_picture(meshes, shift @ turn @ back, size=(128, 128), views=("front",), labels=False)
    before = _foreground(picture.columns["before"])
    after = _foreground(picture.columns["after"])
    expected = np.rot90(before, k=1)
    iou = (expected & after).sum() / (expected | after).sum()
    assert iou > 0.95, iou
    wrong_way = np.rot90(before, k=-1)
    assert (wrong_way & after).sum() / (wrong_way | after).sum() < 0.8


@pytest.mark.render
@pytest.mark.parametrize(
    "view, offset, where",
    [
        ("front", (1.0, 0, 0), "right"),
        ("back", (1.0, 0, 0), "left"),
        ("left", (0, 0, 1.0), "right"),
        ("right", (0, 0, 1.0), "left"),
        ("top", (0, 0, -1.0), "up"),
        ("bottom", (0, 0, 1.0), "up"),
        ("front", (0, 1.0, 0), "up"),
    ],
)
def test_view_conventions_y_up(gl, view, offset, where):
    import trimesh

    anchor = trimesh.creation.box(extents=(0.4, 0.4, 0.4))
    marker = trimesh.creation.box(extents=(0.4, 0.4, 0.4))
    marker.apply_translation(np.asarray(offset) * 2)
    marker.visual.face_colors = (230, 20, 20, 255)
    picture = render.render_picture([anchor, marker], None, size=(64, 64), views=(view,), labels=False)
    rgb = picture.grid.astype(int)
    red = (rgb[..., 0] - rgb[..., 1] > 80) & (rgb[..., 0] - rgb[..., 2] > 80)
    assert red.sum() > 20
    ys, xs = np.nonzero(red)
    side = {"right": xs.mean() > 40, "left": xs.mean() < 24, "up": ys.mean() < 24}[where]
    assert side, (view, xs.mean(), ys.mean())


@pytest.mark.render
def test_input_alone_grid_of_views_and_single_columns(gl, tmp_path):
    source = corpus_path("stl/cylinder.stl")
    alone = tmp_path / "alone.png"
    assert run("render", source, "-o", alone, "--size", "48x40").code == 0
    assert images.read_rgb(alone).shape == (40, 48, 3)

    grid, before, after = tmp_path / "grid.png", tmp_path / "before.png", tmp_path / "after.png"
    result = run(
        "render",
        source,
        "-r",
        "x:90",
        "-o",
        grid,
        "--size",
        "48",
        "--view",
        "iso,top,left",
        "--before",
        before,
        "--after",
        after,
    )
    assert result.code == 0, result.stderr
    g = images.read_rgb(grid)
    assert g.shape == (3 * 48 + 2 * render.GUTTER, 2 * 48 + render.GUTTER, 3)
    assert np.array_equal(images.read_rgb(before), g[:, :48])
    assert np.array_equal(images.read_rgb(after), g[:, 48 + render.GUTTER :])


@pytest.mark.render
def test_image_formats_by_extension(gl, tmp_path):
    source = corpus_path("stl/cylinder.stl")
    png = tmp_path / "p.png"
    assert run("render", source, "-r", "z:45", "-o", png, "--size", "32").code == 0
    reference = images.read_rgb(png)
    for ext, tolerance in ((".exr", 1.5 / 255), (".tif", 0.0), (".tiff", 0.0), (".jpg", 0.25)):
        out = tmp_path / f"p{ext}"
        assert run("render", source, "-r", "z:45", "-o", out, "--size", "32").code == 0
        assert np.abs(images.read_rgb(out) - reference).max() <= tolerance + 1e-6, ext
    assert_one_error_line(run("render", source, "-o", tmp_path / "p.bmp"), 2)


@pytest.mark.render
def test_background_and_labels(gl, tmp_path):
    source = corpus_path("stl/cylinder.stl")
    plain, labelled = tmp_path / "plain.png", tmp_path / "labelled.png"
    assert run("render", source, "-o", plain, "--size", "64", "--background", "#336699", "--no-labels").code == 0
    assert run("render", source, "-o", labelled, "--size", "64", "--background", "#336699").code == 0
    a, b = images.read_rgb(plain), images.read_rgb(labelled)
    assert np.allclose(a[-1, -1], np.array([0x33, 0x66, 0x99]) / 255, atol=1e-6)
    differs = np.any(a != b, axis=2)
    assert differs[:12, :64].any() and not differs[12:].any()


def test_apply_render_entry_point_signature(tmp_path, gl):
    source = corpus_path("stl/cylinder.stl")
    matrix = np.eye(4)
    matrix[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]
    out = tmp_path / "r.png"
    picture = render.render_before_after(source, matrix, out, size=(40, 40), views=("front",), background="black")
    assert out.is_file()
    assert picture.grid.shape == (40, 80 + render.GUTTER, 3)
    assert np.array_equal(np.round(images.read_rgb(out) * 255).astype(np.uint8), picture.grid)


def test_no_opengl_exits_4_with_one_hint_line(tmp_path):
    source = corpus_path("stl/cylinder.stl")
    # No EGL vendor library for glvnd, and a device index that does not exist where glvnd is absent.
    env = dict(
        os.environ,
        PYOPENGL_PLATFORM="egl",
        __EGL_VENDOR_LIBRARY_FILENAMES="/nonexistent/vendor.json",
        EGL_DEVICE_ID="99",
    )
    proc = subprocess.run(
        [sys.executable, "-m", "rotcli", "render", str(source), "-o", str(tmp_path / "x.png")],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 4, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rotcli: error: "), proc.stderr
    assert "libegl1" in lines[0] and "PYOPENGL_PLATFORM" in lines[0]
    assert not (tmp_path / "x.png").exists()


def test_a_malformed_input_exits_3_and_writes_nothing(tmp_path):
    result = run("render", corpus_path("broken/glb-WrongJsonLength/WrongJsonLength.glb"), "-o", tmp_path / "x.png")
    assert_one_error_line(result, 3)
    assert "malformed GLB" in result.stderr
    assert not (tmp_path / "x.png").exists()


@pytest.mark.parametrize(
    "relative, only",
    [
        ("broken/glb-empty_nodes/empty_nodes.glb", ""),
        ("broken/stl/stl_empty_bin.stl", ""),
        ("broken/obj/obj_wireframe.obj", " (only lines or points)"),
    ],
)
def test_an_empty_scene_is_a_warning_and_a_picture_of_the_background(gl, tmp_path, relative, only):
    source = corpus_path(relative)
    out = tmp_path / "x.png"
    result = run("render", source, "-o", out, "--size", "24", "--view", "front", "--no-labels", "-r", "y:30")
    assert result.code == 0, result.stderr
    expected = f"rotcli: warning: {source}: the scene is empty: no triangles to draw{only}; the picture shows "
    assert result.stderr.splitlines() == [expected + "the background alone"]
    before, after = _panels(out, 24)
    assert not _foreground(before).any() and not _foreground(after).any()
    strict = run("render", source, "-o", tmp_path / "strict.png", "--size", "24", "--strict")
    assert strict.code == 1 and "the scene is empty" in strict.stderr


def test_usage_errors(tmp_path):
    source = corpus_path("stl/cylinder.stl")
    out = tmp_path / "x.png"
    for args in (
        ["--size", "0"],
        ["--size", "10x"],
        ["--view", "sideways"],
        ["--background", "#12"],
        ["--after", tmp_path / "a.png"],
        ["--pivot", "center"],
        ["-r", "q:1"],
        ["--update-golden"],
        ["--fail", "-1", "-r", "x:1"],
    ):
        assert_one_error_line(run("render", source, "-o", out, *args), 2)
    assert_one_error_line(run("render", tmp_path / "missing.stl", "-o", out), 3)
    assert not out.exists()


def test_parsers():
    assert render.parse_size("256") == (256, 256)
    assert render.parse_size("320x200") == (320, 200)
    assert render.parse_views("iso, top,front") == ("iso", "top", "front")
    assert render.parse_colour("#fff") == (1.0, 1.0, 1.0)
    assert render.parse_colour("#336699") == (0x33 / 255, 0x66 / 255, 0x99 / 255)
    assert render.parse_colour("Black") == (0.0, 0.0, 0.0)
    with pytest.raises(UsageError):
        render.parse_colour("chartreuse-ish")
    assert render.text_mask("AB").shape == (7, 11)
    assert render.text_mask("A", scale=2).shape == (14, 10)


def test_camera_fit_holds_before_and_after():
    rng = np.random.default_rng(0)
    points = rng.normal(size=(200, 3)) + (5.0, 0.0, 0.0)
    turn = np.eye(4)
    turn[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]  # about the origin: the points move
    centre, radius = camera.fit_sphere(points, turn)
    after = points @ turn[:3, :3].T
    for p in (points, after):
        assert np.linalg.norm(p - centre, axis=1).max() <= radius + 1e-12
    for view in render.VIEWS:
        pose = camera.camera_pose(view, centre, 10.0)
        assert np.allclose(pose[:3, :3].T @ pose[:3, :3], np.eye(3))
        assert np.isclose(np.linalg.det(pose[:3, :3]), 1.0)
        # the camera looks (along its -Z) at the centre from 10 units away
        assert np.allclose(pose[:3, 3] - 10.0 * pose[:3, 2], centre)
    assert np.allclose(camera.camera_pose("front", (0, 0, 0), 1)[:3, 2], (0, 0, 1))
    assert np.allclose(camera.camera_pose("top", (0, 0, 0), 1)[:3, 1], (0, 0, -1))
