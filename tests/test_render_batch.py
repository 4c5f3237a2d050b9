"""``rotcli render INPUT... --out-dir``: one process for many files, golden folders, reports, signals."""

import json
import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO, assert_one_error_line, corpus_path, run
from rotcli.ops.golden import render_report
from rotcli.ops.golden.triptych import GAP, strip_height
from rotcli.ops.render import images, offscreen, render

pytestmark = pytest.mark.render

#: Corpus files of every family, small enough to draw quickly.
FILES = (
    "stl/cylinder.stl",
    "obj/capsule/capsule.obj",
    "gltf/BoxVertexColors-glb/BoxVertexColors.glb",
    "gltf/OrientationTest-glb/OrientationTest.glb",
    "gltf/Suzanne-gltf/Suzanne.gltf",
)
SIZE = ["--size", "48"]
NO_CI = {"CI": None}  # the suite itself runs under CI=true; these tests choose for themselves


def _inputs(*relative):
    return [corpus_path(r) for r in (relative or FILES)]


def _write_bracket(path, degrees=0.0):
    """An L bracket (no symmetry) as binary STL, turned ``degrees`` about z."""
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
    mesh = trimesh.util.concatenate(parts)
    mesh.apply_transform(trimesh.transformations.rotation_matrix(np.radians(degrees), (0, 0, 1)))
    path.write_bytes(mesh.export(file_type="stl"))
    return path


def test_batch_pictures_are_byte_identical_to_single_file_renders(gl, tmp_path):
    inputs = _inputs()
    args = ["-r", "x:30", "-r", "y:45", "--pivot", "center", *SIZE, "--view", "iso,top"]
    result = run("render", *inputs, *args, "--out-dir", tmp_path / "batch")
    assert result.code == 0, result.stderr
    for source in inputs:
        single = tmp_path / f"single-{source.stem}.png"
        proc = subprocess.run(
            [sys.executable, "-m", "rotcli", "render", str(source), *args, "-o", str(single)],
            cwd=REPO,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert proc.returncode == 0, proc.stderr
        assert (tmp_path / "batch" / f"{source.stem}.png").read_bytes() == single.read_bytes(), source


def test_one_picture_per_view_with_the_view_field_and_other_sizes_in_one_process(gl, tmp_path):
    source = _inputs("gltf/BoxVertexColors-glb/BoxVertexColors.glb")[0]
    batch = run(
        "render",
        source,
        "-r",
        "z:20",
        "--size",
        "40x32",
        "--view",
        "front,left",
        "--out-dir",
        tmp_path,
        "--name",
        "{parent}/{stem}-{view}.png",
    )
    assert batch.code == 0, batch.stderr
    for view in ("front", "left"):
        single = tmp_path / f"{view}.png"
        assert run("render", source, "-r", "z:20", "--size", "40x32", "--view", view, "-o", single).code == 0
        picture = tmp_path / source.parent.name / f"{source.stem}-{view}.png"
        assert picture.read_bytes() == single.read_bytes()
    # the renderer is reused across sizes and its GPU buffers are released after each picture
    assert offscreen.renderer_size() == (40, 32)
    assert offscreen._RENDERER._renderer._meshes == set()
    assert offscreen._RENDERER._renderer._mesh_textures == set()


def test_two_inputs_with_one_output_name_are_a_usage_error_before_any_work(tmp_path):
    a, b = tmp_path / "a" / "part.stl", tmp_path / "b" / "part.stl"
    for path in (a, b):
        path.parent.mkdir()
        _write_bracket(path)
    out = tmp_path / "out"
    result = run("render", a, b, "--out-dir", out)
    assert_one_error_line(result, 2)
    assert "--name" in result.stderr and "part.png" in result.stderr
    assert not out.exists()
    assert run("render", a, b, "--out-dir", out, *SIZE, "--name", "{parent}-{stem}.png").code == 0
    assert sorted(p.name for p in out.iterdir()) == ["a-part.png", "b-part.png"]
    for bad in ("{stem}.txt", "../{stem}.png", "{colour}.png", "{stem:>5}.png"):
        assert_one_error_line(run("render", a, "--out-dir", out, "--name", bad), 2)
    assert_one_error_line(run("render", a, b, "-o", tmp_path / "x.png"), 2)
    assert_one_error_line(run("render", a, "--out-dir", out, "--golden", tmp_path / "g.png"), 2)
    assert_one_error_line(run("render", a, "-o", tmp_path / "x.png", "--name", "{stem}-x.png"), 2)
    assert not (tmp_path / "x.png").exists()


def _golden_setup(tmp_path):
    """Three brackets and a golden folder made from them; returns (inputs, out, golden)."""
    inputs = [_write_bracket(tmp_path / f"part{i}.stl", 10.0 * i) for i in range(3)]
    out, golden = tmp_path / "out", tmp_path / "golden"
    result = run("render", *inputs, *SIZE, "--out-dir", out, "--golden-dir", golden, "--update-golden=all", env=NO_CI)
    assert result.code == 0, result.stderr
    assert sorted(p.name for p in golden.iterdir()) == ["part0.png", "part1.png", "part2.png"]
    return inputs, out, golden


def test_golden_dir_pass_fail_missing_and_stale_diff_images(gl, tmp_path):
    inputs, out, golden = _golden_setup(tmp_path)
    assert run("render", *inputs, *SIZE, "--out-dir", out, "--golden-dir", golden, env=NO_CI).code == 0
    _write_bracket(inputs[1], 14.0)  # part1 moves: a real mismatch
    (golden / "part2.png").unlink()
    result = run("render", *inputs, *SIZE, "--out-dir", out, "--golden-dir", golden, env=NO_CI)
    assert result.code == 1
    errors = [line for line in result.stderr.splitlines() if line.startswith("rotcli: error: ")]
    assert len(errors) == 2 and "part1.png" in errors[0] and "did not exist" in errors[1]
    assert (golden / "part2.png").read_bytes() == (out / "part2.png").read_bytes()  # written for review
    diff, triptych = out / "part1.diff.png", out / "part1.triptych.png"
    assert images.read_rgb(diff).max() > 0.5
    expected = images.read_rgb(golden / "part1.png")
    trio = images.read_rgb(triptych)
    height, width = expected.shape[:2]
    top = strip_height(height)
    assert trio.shape == (height + 2 * top, 3 * width + 2 * GAP, 3)
    # EXPECTED | ACTUAL | DIFF: the baseline, the new picture and the diff image, untouched
    for i, source in enumerate((golden / "part1.png", out / "part1.png", diff)):
        panel = trio[top : top + height, i * (width + GAP) : i * (width + GAP) + width]
        assert np.abs(panel - images.read_rgb(source)).max() < 1e-6, source
    # once part1 passes again its diff and triptych are removed
    _write_bracket(inputs[1], 10.0)
    assert run("render", *inputs, *SIZE, "--out-dir", out, "--golden-dir", golden, env=NO_CI).code == 0
    assert not diff.exists() and not triptych.exists()


@pytest.mark.parametrize(
    "scope, rewritten",
    [
        ("missing", {"part2.png"}),
        ("failed", {"part1.png", "part2.png"}),
        ("all", {"part0.png", "part1.png", "part2.png"}),
    ],
)
def test_update_scopes(gl, tmp_path, scope, rewritten):
    inputs, out, golden = _golden_setup(tmp_path)
    _write_bracket(inputs[1], 14.0)
    (golden / "part2.png").unlink()
    # part0 passes with a baseline that is not byte-identical (noise below every threshold)
    pixels = images.read_rgb(golden / "part0.png")
    pixels[0, 0] = np.clip(pixels[0, 0] - 2 / 255, 0, 1)
    images.write_rgb(golden / "part0.png", pixels)
    before = {p.name: p.read_bytes() for p in golden.iterdir()}
    result = run(
        "render", *inputs, *SIZE, "--out-dir", out, "--golden-dir", golden, f"--update-golden={scope}", env=NO_CI
    )
    changed = {p.name for p in golden.iterdir() if before.get(p.name) != p.read_bytes()}
    assert changed == rewritten
    for name in rewritten:
        assert (golden / name).read_bytes() == (out / name).read_bytes()
    assert result.code == (1 if scope == "missing" else 0), result.stderr  # part1 still fails under 'missing'


def test_update_golden_without_a_scope_means_failed_and_the_environment_variable(gl, tmp_path):
    inputs, out, golden = _golden_setup(tmp_path)
    _write_bracket(inputs[1], 14.0)
    stamp = (golden / "part0.png").stat().st_mtime_ns
    result = run("render", *inputs, *SIZE, "--out-dir", out, "--golden-dir", golden, "--update-golden", env=NO_CI)
    assert result.code == 0 and "updated golden image" in result.stderr and "part1" in result.stderr
    assert (golden / "part0.png").stat().st_mtime_ns == stamp  # a passing baseline is never rewritten
    _write_bracket(inputs[1], 18.0)
    env = {"ROTCLI_UPDATE_GOLDEN": "failed", "CI": None}
    assert run("render", *inputs, *SIZE, "--out-dir", out, "--golden-dir", golden, env=env).code == 0
    assert_one_error_line(
        run("render", inputs[0], *SIZE, "--out-dir", out, "--golden-dir", golden, env={"ROTCLI_UPDATE_GOLDEN": "some"}),
        2,
    )


def test_ci_never_creates_a_missing_baseline_silently(gl, tmp_path):
    source = _write_bracket(tmp_path / "part.stl")
    out, golden = tmp_path / "out", tmp_path / "golden"
    for args in (["--out-dir", out, "--golden-dir", golden], ["-o", out / "part.png", "--golden", golden / "part.png"]):
        result = run("render", source, *SIZE, *args, env={"CI": "true"})
        assert result.code == 1
        message = [line for line in result.stderr.splitlines() if line.startswith("rotcli: error: ")]
        assert len(message) == 1 and "CI" in message[0] and "--update-golden=missing" in message[0]
        assert not (golden / "part.png").exists()
    # an explicit update is not silent: it creates the baseline, says it was written on CI and fails
    result = run(
        "render", source, *SIZE, "--out-dir", out, "--golden-dir", golden, "--update-golden=missing", env={"CI": "true"}
    )
    assert result.code == 1
    (line,) = [line for line in result.stderr.splitlines() if line.startswith("rotcli: error: ")]
    assert "created golden image" in line and "on CI" in line
    assert (golden / "part.png").is_file()


def test_update_golden_takes_its_scope_only_after_an_equals_sign(gl, tmp_path):
    a, b = _write_bracket(tmp_path / "a.stl"), _write_bracket(tmp_path / "b.stl", 30.0)
    out, golden = tmp_path / "out", tmp_path / "golden"
    result = run("render", a, *SIZE, "--out-dir", out, "--golden-dir", golden, "--update-golden", b, env=NO_CI)
    assert result.code == 0, result.stderr  # b is an input, drawn and given its baseline, not a scope
    assert sorted(p.name for p in golden.iterdir()) == ["a.png", "b.png"]
    old = run("render", a, *SIZE, "--out-dir", out, "--golden-dir", golden, "--update-golden", "all", env=NO_CI)
    assert_one_error_line(old, 2)
    assert "--update-golden=all" in old.stderr
    assert_one_error_line(
        run("render", a, *SIZE, "--out-dir", out, "--golden-dir", golden, "--update-golden=some", env=NO_CI), 2
    )


def _report_files(tmp_path):
    document = json.loads((tmp_path / "report" / "report.json").read_text())
    suite = ET.parse(tmp_path / "junit.xml").getroot().find("testsuite")
    page = (tmp_path / "report" / "index.html").read_text()
    return document, suite, page


@pytest.mark.parametrize("how", ["flag", "environment"])
def test_a_baseline_written_on_ci_is_announced_and_fails_unless_allowed(gl, tmp_path, how):
    inputs, out, golden = _golden_setup(tmp_path)
    _write_bracket(inputs[1], 14.0)
    (golden / "part2.png").unlink()
    reports = ["--report", tmp_path / "report", "--junit", tmp_path / "junit.xml"]
    env = {"CI": "1"} if how == "flag" else {"CI": "1", "ROTCLI_UPDATE_GOLDEN": "1"}
    update = ["--update-golden"] if how == "flag" else []
    result = run("render", *inputs, *SIZE, "--out-dir", out, "--golden-dir", golden, *update, *reports, env=env)
    assert result.code == 1, result.stderr
    errors = [line for line in result.stderr.splitlines() if line.startswith("rotcli: error: ")]
    assert len(errors) == 2 and all("on CI (CI=1)" in line for line in errors)
    assert "updated golden image" in errors[0] and "created golden image" in errors[1]
    document, suite, page = _report_files(tmp_path)
    assert document["totals"]["ci_writes"] == 2 and document["totals"]["passed"] == 1
    assert document["exit_code"] == 1
    written = [r for r in document["records"] if r["status"] == "ci-write"]
    assert [r["golden_write"] for r in written] == ["updated", "created"]
    assert not any(r["passed"] for r in written) and all(r["exit_code"] == 1 for r in written)
    assert suite.get("failures") == "2" and suite.get("skipped") == "0"
    assert [c.find("failure").get("type") for c in suite.iter("testcase") if c.find("failure") is not None] == [
        "ci-write",
        "ci-write",
    ]
    assert page.count('data-status="ci-write"') == 2 and "2 of 3 pictures failed" in page
    # allowed: exit 0, still marked as written on CI (skipped in JUnit), never as passed
    result = run(
        "render",
        *inputs,
        *SIZE,
        "--out-dir",
        out,
        "--golden-dir",
        golden,
        "--update-golden=all",
        "--allow-update-in-ci",
        *reports,
        env=env,
    )
    assert result.code == 0, result.stderr
    assert result.stderr.count("rotcli: warning: ") == 3 and "on CI" in result.stderr
    document, suite, page = _report_files(tmp_path)
    assert document["totals"]["ci_writes"] == 3 and document["totals"]["passed"] == 0
    assert suite.get("skipped") == "3" and suite.get("failures") == "0"


@pytest.mark.parametrize("ci", [None, "true"])
def test_a_missing_golden_dir_is_one_line(gl, tmp_path, ci):
    inputs = [_write_bracket(tmp_path / f"part{i}.stl", 10.0 * i) for i in range(3)]
    golden = tmp_path / "nowhere"
    result = run("render", *inputs, *SIZE, "--out-dir", tmp_path / "out", "--golden-dir", golden, env={"CI": ci})
    assert_one_error_line(result, 1)
    assert str(golden) in result.stderr and "3 baselines missing" in result.stderr
    assert golden.is_dir() == (ci is None)


def test_report_json_and_junit_carry_compare_json_numbers(gl, tmp_path):
    inputs, out, golden = _golden_setup(tmp_path)
    _write_bracket(inputs[1], 14.0)
    (golden / "part2.png").unlink()
    missing_input = tmp_path / "absent.stl"
    report, junit = tmp_path / "report", tmp_path / "junit.xml"
    result = run(
        "render",
        *inputs,
        missing_input,
        *SIZE,
        "--out-dir",
        out,
        "--golden-dir",
        golden,
        "--report",
        report,
        "--junit",
        junit,
        env=NO_CI,
    )
    assert result.code == 3  # the unreadable input decides over the failed checks
    document = json.loads((report / "report.json").read_text())
    assert document["schema"] == "rotcli-render-report/1" and document["exit_code"] == 3
    assert tuple(document) == render_report.REPORT_KEYS
    assert all(tuple(record) == render_report.RECORD_KEYS for record in document["records"])
    assert document["gl_renderer"] == offscreen.gl_renderer_name()
    totals = document["totals"]
    assert (totals["pictures"], totals["passed"], totals["failed"], totals["missing"], totals["errors"]) == (
        4,
        1,
        1,
        1,
        1,
    )
    records = {r["input"]: r for r in document["records"]}
    failed = records[str(inputs[1])]
    assert failed["status"] == "fail" and failed["triptych"] == str(out / "part1.triptych.png")
    compared = run("compare", golden / "part1.png", out / "part1.png", "--json")
    assert compared.code == 1
    assert failed["compare"] == json.loads(compared.stdout)
    passed = records[str(inputs[0])]
    assert passed["compare"] == json.loads(run("compare", golden / "part0.png", out / "part0.png", "--json").stdout)
    error = records[str(missing_input)]
    assert error["status"] == "error" and error["error"] == "InputError" and error["exit_code"] == 3
    suite = ET.parse(junit).getroot()
    assert suite.tag == "testsuites"
    cases = suite.findall("./testsuite/testcase")
    assert len(cases) == 4 == int(suite.get("tests"))
    assert int(suite.get("failures")) == len(suite.findall(".//failure")) == 2
    assert int(suite.get("errors")) == len(suite.findall(".//error")) == 1
    failure = next(c for c in cases if c.get("file") == str(inputs[1])).find("failure")
    assert f"{failed['compare']['percent_over_fail']:.3g}%" in failure.get("message")
    assert f"max error: {failed['compare']['max_error']:.6g}" in failure.text


def test_an_unreadable_input_is_reported_and_the_batch_goes_on(gl, tmp_path):
    good = _write_bracket(tmp_path / "good.stl")
    broken = corpus_path("broken/glb-WrongJsonLength/WrongJsonLength.glb")
    out = tmp_path / "out"
    result = run("render", broken, good, *SIZE, "--out-dir", out)
    assert result.code == 3
    errors = [line for line in result.stderr.splitlines() if line.startswith("rotcli: error: ")]
    assert len(errors) == 1 and str(broken) in errors[0]
    assert (out / "good.png").is_file() and not (out / "WrongJsonLength.png").exists()


def test_jobs_give_the_same_bytes_as_one_process(gl, tmp_path):
    inputs = _inputs()
    args = ["-r", "y:60", *SIZE]
    assert run("render", *inputs, *args, "--out-dir", tmp_path / "one").code == 0
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "rotcli",
            "render",
            *map(str, inputs),
            *args,
            "--out-dir",
            str(tmp_path / "two"),
            "--jobs",
            "2",
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    for source in inputs:
        name = f"{source.stem}.png"
        assert (tmp_path / "one" / name).read_bytes() == (tmp_path / "two" / name).read_bytes()


def test_jobs_without_opengl_exit_4_with_the_one_hint_line(tmp_path):
    """Each worker makes its renderer when it starts; when it cannot, the first picture says why (exit 4)."""
    inputs = [_write_bracket(tmp_path / f"b{i}.stl", 10.0 * i) for i in range(4)]
    env = dict(
        os.environ,
        PYOPENGL_PLATFORM="egl",
        __EGL_VENDOR_LIBRARY_FILENAMES="/nonexistent/vendor.json",
        EGL_DEVICE_ID="99",
    )
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "rotcli", "render", *map(str, inputs), *SIZE, "--out-dir", str(out), "--jobs", "2"],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 4, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rotcli: error: cannot create an OpenGL context"), proc.stderr
    assert "libegl1" in lines[0] and "Traceback" not in proc.stderr
    assert not out.exists() or not any(out.iterdir())


ROTCLI = str(Path(sys.executable).with_name("rotcli"))
#: glvnd's libEGL finds no vendor library: no EGL context can be made (as in test_doctor.py).
NO_EGL = {"__EGL_VENDOR_LIBRARY_DIRS": "/nonexistent", "PYOPENGL_PLATFORM": "egl"}


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_without_an_opengl_context_every_input_is_an_error_record_in_all_three_reports(gl, tmp_path, jobs):
    inputs, out, golden = _golden_setup(tmp_path)  # drawn once with a context: pictures of an earlier run
    report, junit = tmp_path / "report", tmp_path / "junit.xml"
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    proc = subprocess.run(
        [
            ROTCLI,
            "render",
            *map(str, inputs),
            *map(str, SIZE),
            "--out-dir",
            str(out),
            "--golden-dir",
            str(golden),
            "--report",
            str(report),
            "--junit",
            str(junit),
            "--jobs",
            jobs,
        ],
        env=dict(env, **NO_EGL),
        capture_output=True,
        text=True,
        timeout=300,
    )
    if proc.returncode == 0:
        pytest.skip("this machine's libEGL ignores __EGL_VENDOR_LIBRARY_DIRS (not glvnd)")
    assert proc.returncode == 4, proc.stderr
    (line,) = proc.stderr.splitlines()
    assert line.startswith("rotcli: error: cannot create an OpenGL context") and "Traceback" not in line
    assert "3 of 3 pictures not drawn" in line and "LIBGL_ALWAYS_SOFTWARE=1" in line and "PYOPENGL_PLATFORM" in line
    document = json.loads((report / "report.json").read_text())
    assert document["exit_code"] == 4 and document["totals"]["errors"] == 3
    assert [r["input"] for r in document["records"]] == list(map(str, inputs))
    assert all(
        r["status"] == "error" and r["error"] == "RenderEnvironmentError" and r["exit_code"] == 4
        for r in document["records"]
    )
    assert all(tuple(r) == render_report.RECORD_KEYS for r in document["records"])
    suite = ET.parse(junit).getroot().find("testsuite")
    assert suite.get("errors") == "3" and len(suite.findall("testcase/error")) == 3
    page = (report / "index.html").read_text()
    assert page.count('data-status="error"') == 3 and "OpenGL context" in page
    # the pictures of the earlier run are gone, and the records say so
    assert not list(out.glob("*.png"))
    assert [r["removed"] for r in document["records"]] == [[str(out / f"part{i}.png")] for i in range(3)]


def test_a_stale_picture_diff_and_triptych_are_removed_when_the_input_now_fails(gl, tmp_path):
    inputs, out, golden = _golden_setup(tmp_path)
    _write_bracket(inputs[1], 14.0)
    assert run("render", *inputs, *SIZE, "--out-dir", out, "--golden-dir", golden, env=NO_CI).code == 1
    stale = [out / "part1.png", out / "part1.diff.png", out / "part1.triptych.png"]
    assert all(path.is_file() for path in stale)
    inputs[1].write_bytes(b"solid nothing\n")  # now unreadable
    report = tmp_path / "report"
    result = run("render", *inputs, *SIZE, "--out-dir", out, "--golden-dir", golden, "--report", report, env=NO_CI)
    assert result.code == 3, result.stderr
    assert not any(path.exists() for path in stale)
    assert (out / "part0.png").is_file() and (out / "part2.png").is_file()
    (error,) = [line for line in result.stderr.splitlines() if line.startswith("rotcli: error: ")]
    assert "removed the earlier run's" in error and str(stale[0]) in error
    record = json.loads((report / "report.json").read_text())["records"][1]
    assert record["status"] == "error" and record["removed"] == list(map(str, stale))


def test_the_batch_exit_code_does_not_depend_on_the_input_order(gl, tmp_path):
    import itertools

    inputs, out, golden = _golden_setup(tmp_path)
    _write_bracket(inputs[0], 14.0)  # a failed check: 1
    unreadable = tmp_path / "junk.stl"
    unreadable.write_bytes(b"junk")  # an unreadable input: 3
    (out / "part2.png").unlink()
    (out / "part2.png").mkdir()  # a picture that cannot be written: 4
    for order in itertools.permutations([inputs[0], unreadable, inputs[2]]):
        assert run("render", *order, *SIZE, "--out-dir", out, "--golden-dir", golden, env=NO_CI).code == 4, order
    for order in itertools.permutations([inputs[0], unreadable, inputs[1]]):
        assert run("render", *order, *SIZE, "--out-dir", out, "--golden-dir", golden, env=NO_CI).code == 3, order


@pytest.mark.parametrize(
    "signum, jobs",
    [
        (signal.SIGINT, "1"),
        (signal.SIGTERM, "1"),
        (signal.SIGQUIT, "1"),
        (signal.SIGINT, "2"),
        (signal.SIGTERM, "2"),
        (signal.SIGHUP, "2"),
    ],
)
def test_a_stop_signal_ends_the_batch_promptly_without_partial_pictures(gl, tmp_path, signum, jobs):
    import trimesh

    heavy = trimesh.creation.icosphere(subdivisions=5)  # 20k triangles at 512 px: a few tenths of a second each
    inputs = []
    for i in range(40):
        path = tmp_path / f"m{i:02d}.stl"
        path.write_bytes(heavy.export(file_type="stl"))
        inputs.append(str(path))
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "rotcli",
            "render",
            *inputs,
            "-r",
            "x:90",
            "--size",
            "512",
            "--view",
            "iso,top",
            "--out-dir",
            str(out),
            "--jobs",
            jobs,
        ],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while not (out.is_dir() and any(p.suffix == ".png" for p in out.iterdir())):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(signum)
    sent = time.monotonic()
    _stdout, stderr = proc.communicate(timeout=30)
    elapsed = time.monotonic() - sent
    assert proc.returncode == 128 + signum, stderr
    assert elapsed < 3.0, elapsed
    assert stderr.strip().splitlines()[-1].startswith("rotcli: error: interrupted")
    written = sorted(out.iterdir())
    assert all(p.suffix == ".png" and not p.name.startswith(".") for p in written), written
    assert len(written) < len(inputs)
    for picture in written:  # every picture there is complete
        assert images.read_rgb(picture).shape == (1024 + render.GUTTER, 1024 + render.GUTTER, 3)


def test_obj_with_texture_coordinates_but_no_material_shades_like_without_them(gl, tmp_path):
    source = corpus_path("obj/fandisk.obj")
    text = source.read_text()
    plain = tmp_path / "plain.obj"
    plain.write_text(text)
    lines = text.splitlines()
    vertices = sum(1 for line in lines if line.startswith("v "))
    with_uv = ["vt 0.5 0.5"] * vertices
    faces = []
    for line in lines:
        face = line
        if line.startswith("f "):
            corners = [c.split("/") for c in line.split()[1:]]
            # the vertex index doubles as the texture-coordinate index; normals stay as they were
            face = "f " + " ".join("/".join([c[0], c[0], *c[2:]]) for c in corners)
        faces.append(face)
    textured = tmp_path / "textured.obj"
    textured.write_text("\n".join(with_uv + faces) + "\n")
    assert textured.read_text().count("\nvt ") == vertices - 1
    assert "usemtl" not in text and "mtllib" not in text
    a, b = tmp_path / "plain.png", tmp_path / "textured.png"
    assert run("render", plain, *SIZE, "--no-labels", "-o", a).code == 0
    assert run("render", textured, *SIZE, "--no-labels", "-o", b).code == 0
    assert np.array_equal(images.read_rgb(a), images.read_rgb(b))  # not the bytes: the input's name is in them


def test_glb_with_a_zero_length_bin_chunk_exits_3_before_anything_is_written(tmp_path):
    import struct

    document = {
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": 36}],
        "bufferViews": [{"buffer": 0, "byteLength": 36}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]}
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "nodes": [{"mesh": 0}],
        "scenes": [{"nodes": [0]}],
        "scene": 0,
    }
    text = json.dumps(document).encode()
    text += b" " * (-len(text) % 4)
    chunks = struct.pack("<II", len(text), 0x4E4F534A) + text + struct.pack("<II", 0, 0x004E4942)
    source = tmp_path / "empty-bin.glb"
    source.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks)
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "rotcli", "render", str(source), "-o", str(out / "x.png")],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 3, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and proc.stderr.startswith("rotcli: error: ")
    assert not out.exists()


@pytest.mark.parametrize(
    "relative",
    [
        "broken/glb-WrongJsonLength/WrongJsonLength.glb",
        "broken/gltf-MissingBin/BoxTextured.gltf",
        "broken/gltf-invalid-primitive-indices/invalid-primitive-indices.gltf",
    ],
)
def test_apply_and_render_give_one_message_for_a_malformed_file(tmp_path, relative):
    source = corpus_path(relative)
    applied = run("apply", source, "-r", "x:90", "-o", tmp_path / ("out" + source.suffix))
    rendered = run("render", source, "-o", tmp_path / "out.png")
    assert_one_error_line(applied, 3)
    assert_one_error_line(rendered, 3)
    assert rendered.stderr == applied.stderr
    assert not os.listdir(tmp_path)


def test_the_readme_makefile_rule_fails_again_on_a_rerun_after_a_failure(gl, tmp_path):
    readme = (REPO / "README.md").read_text()
    section = readme[readme.index("## Golden checks") :]
    block = section[section.index("```make\n") + len("```make\n") :]
    rule = block[: block.index("```")]
    assert "\t" in rule and ".DELETE_ON_ERROR:" in rule
    (tmp_path / "Makefile").write_text(rule.replace("rotcli render", f"{sys.executable} -m rotcli render"))
    assets = tmp_path / "assets"
    assets.mkdir()
    for relative in ("gltf/BoxVertexColors-glb/BoxVertexColors.glb", "gltf/OrientationTest-glb/OrientationTest.glb"):
        (assets / relative.split("/")[-1]).write_bytes(corpus_path(relative).read_bytes())
    baselines = subprocess.run(
        [
            sys.executable,
            "-m",
            "rotcli",
            "render",
            *sorted(map(str, assets.iterdir())),
            "--size",
            "256",
            "--out-dir",
            "build/pictures",
            "--golden-dir",
            "golden",
            "--update-golden=all",
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
        env={k: v for k, v in os.environ.items() if k != "CI"},
    )
    assert baselines.returncode == 0, baselines.stderr

    def make():
        return subprocess.run(
            ["make", "build/golden.stamp"],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=300,
            env=dict(os.environ, CI="true"),
        )

    first = make()
    assert first.returncode == 0, first.stderr
    assert (tmp_path / "build" / "golden.stamp").is_file() and (tmp_path / "build" / "junit.xml").is_file()
    changed = assets / "OrientationTest.glb"
    turned = run("apply", changed, "-r", "y:20", "--in-place")
    assert turned.code == 0, turned.stderr
    for _ in range(2):  # the failure is seen on every run, not only the first
        again = make()
        assert again.returncode != 0 and "golden check failed" in again.stderr
        assert not (tmp_path / "build" / "golden.stamp").exists()
        assert (tmp_path / "build" / "report" / "index.html").is_file()
