"""``rotcli render`` finds OBJ textures as viewers do, and reports every asset problem where CI shows it.

A texture named with Windows separators, in another letter case, after
``map_Kd`` options or beside an MTL in another folder is drawn; one that is
missing or does not decode, a missing material library, an undefined material
and an undecodable glTF image are one ``rotcli: warning:`` line each, a record
in report.json, text beside the asset in the HTML page (opened in Chromium) and
the JUnit testcase's ``<system-out>``; ``--strict`` fails such a picture.
"""

import html
import json
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from conftest import Result, corpus_path, run
from rotcli.ops.render import images
from test_render_report_browser import CHROMIUM, _open

pytestmark = pytest.mark.render

SIZE = ["--size", "48", "--view", "front"]
ROTCLI = str(Path(sys.executable).with_name("rotcli"))
QUAD = """mtllib {mtllib}
v -1 -1 0
v 1 -1 0
v 1 1 0
v -1 1 0
vt 0 0
vt 1 0
vt 1 1
vt 0 1
usemtl {material}
f 1/1 2/2 3/3
f 1/1 3/3 4/4
"""


@pytest.fixture(scope="module")
def browser():
    """A headless Chromium (as test_render_report_browser's); skips with the reason when it is absent."""
    sync_api = pytest.importorskip("playwright.sync_api", reason="pip install 'rotcli[test]' installs Playwright")
    if CHROMIUM is None:
        pytest.skip("no chromium on PATH (Debian: apt-get install chromium; .ci/run installs it)")
    with sync_api.sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        try:
            yield chromium
        finally:
            chromium.close()


def _checker(path):
    """A red and blue 8x8 checker, nothing like the default grey."""
    pixels = np.zeros((8, 8, 3), dtype=np.float32)
    pixels[..., 0] = 1.0
    pixels[::2, ::2] = (0.0, 0.0, 1.0)
    pixels[1::2, 1::2] = (0.0, 0.0, 1.0)
    path.parent.mkdir(parents=True, exist_ok=True)
    images.write_rgb(path, pixels)
    return path


def _quad(folder, map_line, *, texture=None, mtllib="model.mtl", material="mat"):
    """A textured square: folder/model.obj, its MTL at ``mtllib`` (``map_line`` in it), ``texture`` written."""
    folder.mkdir(parents=True, exist_ok=True)
    obj = folder / "model.obj"
    obj.write_text(QUAD.format(mtllib=mtllib, material=material))
    mtl = folder / mtllib.replace("\\", "/")
    mtl.parent.mkdir(parents=True, exist_ok=True)
    mtl.write_text(f"newmtl mat\nKd 1 1 1\n{map_line}\n")
    if texture is not None:
        _checker(folder / texture)
    return obj


def _pixels(obj, tmp_path, name, *extra):
    """Render ``obj`` alone with -o; (pixels, stderr)."""
    picture = tmp_path / f"{name}.png"
    result = run("render", obj, *SIZE, "-o", picture, *extra)
    assert result.code == 0, result.stderr
    return images.read_rgb(picture), result.stderr


@pytest.fixture(scope="module")
def reference(gl, tmp_path_factory):
    """Pixels of the square textured (exact name) and drawn plain (texture absent)."""
    tmp_path = tmp_path_factory.mktemp("reference")
    textured, err = _pixels(_quad(tmp_path / "exact", "map_Kd tex.png", texture="tex.png"), tmp_path, "textured")
    assert err == ""
    plain, err = _pixels(_quad(tmp_path / "plain", "map_Kd tex.png"), tmp_path, "plain")
    assert "not found" in err
    assert np.abs(textured - plain).max() > 0.5  # the texture shows (red/blue against grey)
    return textured, plain


@pytest.mark.parametrize(
    ("map_line", "texture", "mtllib"),
    [
        (r"map_Kd .\tex.png", "tex.png", "model.mtl"),
        (r"map_Kd textures\Tex.png", "textures/tex.png", "model.mtl"),
        ("map_Kd TEX.PNG", "tex.png", "model.mtl"),
        ("map_Kd -s 1 1 1 -o 0 0 tex.png", "tex.png", "model.mtl"),
        ("map_Kd tex.png", "mats/tex.png", r"mats\model.mtl"),  # beside the MTL, not the OBJ
        (r"map_Kd C:\Users\me\Desktop\tex.png", "tex.png", "model.mtl"),  # the exporter's own disk
    ],
    ids=["dot-backslash", "backslash-folder-and-case", "upper-case", "options", "beside-the-mtl", "windows-absolute"],
)
def test_a_texture_written_as_viewers_read_it_is_drawn_without_a_warning(
    gl, tmp_path, reference, map_line, texture, mtllib
):
    textured, plain = reference
    pixels, err = _pixels(_quad(tmp_path, map_line, texture=texture, mtllib=mtllib), tmp_path, "found")
    assert err == ""
    assert np.array_equal(pixels, textured)
    assert not np.array_equal(pixels, plain)


def _batch(tmp_path, inputs, *extra, jobs=None):
    """A batch with --report and --junit: (result, report.json, JUnit root, report folder).

    With ``jobs`` it runs in a process of its own (workers forked from a process that holds
    an EGL context, as the test process does, could hang).
    """
    report, junit = tmp_path / "report", tmp_path / "junit.xml"
    args = ["render", *inputs, *SIZE, "--out-dir", tmp_path / "out", "--report", report, "--junit", junit, *extra]
    if jobs is None:
        result = run(*args)
    else:
        done = _installed(*args, "--jobs", str(jobs))
        result = Result(done.returncode, done.stdout.encode(), done.stderr)
    document = json.loads((report / "report.json").read_text(encoding="utf-8"))
    return result, document, ET.parse(junit).getroot(), report


def _case(root, obj):
    (case,) = [c for c in root.iter("testcase") if c.get("file") == str(obj)]
    return case


@pytest.mark.parametrize(
    ("map_line", "asked", "forms"),
    [
        ("map_Kd tex.png", "tex.png", "tex.png"),
        (r"map_Kd textures\Gone.png", r"textures\Gone.png", r"textures\Gone.png, textures/Gone.png and Gone.png"),
    ],
    ids=["absent", "windows-path-to-an-absent-file"],
)
def test_a_missing_texture_is_one_warning_in_stderr_report_junit_and_html(
    gl,
    tmp_path,
    reference,
    browser,
    map_line,
    asked,
    forms,
):
    obj = _quad(tmp_path / "asset", map_line)
    clean = _quad(tmp_path / "clean", "map_Kd tex.png", texture="tex.png")
    expected = (
        f"{obj}: texture '{asked}' (map_Kd in model.mtl) not found; looked in {obj.parent} for {forms}, "
        "in any letter case; drawn without it"
    )
    result, document, junit, report = _batch(tmp_path, [obj, clean], "--name", "{parent}.png")
    assert result.code == 0, result.stderr
    warnings = [line for line in result.stderr.splitlines() if "warning" in line]
    assert warnings == [f"rotcli: warning: {expected}"]
    by_input = {r["input"]: r for r in document["records"]}
    assert by_input[str(obj)]["warnings"] == [expected] and by_input[str(obj)]["status"] == "rendered"
    assert by_input[str(clean)]["warnings"] == []
    assert _case(junit, obj).find("system-out").text == f"warning: {expected}"
    assert _case(junit, clean).find("system-out") is None
    assert np.array_equal(images.read_rgb(tmp_path / "out" / "asset.png"), reference[1])  # drawn plain

    shutil.rmtree(tmp_path / "out")  # the report folder stands alone, as a CI artifact does
    page, errors, failed = _open(browser, report / "index.html")
    assert errors == [] and failed == []
    shown = page.evaluate(
        """Array.from(document.querySelectorAll('.case')).map(c => [
            (c.querySelector('h3') || c).textContent,
            Array.from(c.querySelectorAll('ul.warnings li')).map(l => l.textContent),
            Array.from(c.querySelectorAll('img')).map(i => i.naturalWidth)])"""
    )
    warned = [case for case in shown if case[1]]
    assert len(warned) == 1, shown
    title, lines, widths = warned[0]
    assert str(obj) in title and lines == [expected]
    assert widths and all(width > 0 for width in widths)  # the picture beside its warning


def test_a_missing_gltf_image_and_an_empty_scene_are_warnings_in_every_report(gl, tmp_path):
    folder = tmp_path / "box"
    shutil.copytree(corpus_path("gltf/BoxTextured-gltf"), folder)
    (folder / "CesiumLogoFlat.png").unlink()
    box, empty = folder / "BoxTextured.gltf", corpus_path("broken/stl/stl_empty_bin.stl")
    expected = {
        box: f"{box}: image 'CesiumLogoFlat.png' (images[0]) is missing: looked for {folder / 'CesiumLogoFlat.png'}; "
        "drawn without it",
        empty: f"{empty}: the scene is empty: no triangles to draw; the picture shows the background alone",
    }
    result, document, junit, report = _batch(tmp_path, [box, empty], "--name", "{stem}.png")
    assert result.code == 0, result.stderr
    assert sorted(line for line in result.stderr.splitlines() if "warning" in line) == sorted(
        f"rotcli: warning: {line}" for line in expected.values()
    )
    by_input = {r["input"]: r for r in document["records"]}
    page = (report / "index.html").read_text(encoding="utf-8")
    for path, line in expected.items():
        assert by_input[str(path)]["warnings"] == [line] and by_input[str(path)]["status"] == "rendered"
        assert _case(junit, path).find("system-out").text == f"warning: {line}"
        assert html.escape(line) in page
    assert (tmp_path / "out" / "stl_empty_bin.png").is_file()


def test_every_kind_of_asset_problem_is_named_once(gl, tmp_path):
    cases = {
        "no-library": _quad(tmp_path / "no-library", "map_Kd tex.png", mtllib="gone.mtl"),
        "undefined": _quad(tmp_path / "undefined", "map_Kd tex.png", texture="tex.png", material="other"),
        "broken": _quad(tmp_path / "broken", "map_Kd tex.png"),
        "outside": _quad(tmp_path / "outside", "map_Kd ../shared/tex.png"),
    }
    shared = _checker(tmp_path / "shared" / "tex.png")  # rotcli reads nothing outside the input's folder
    (tmp_path / "broken" / "tex.png").write_bytes(b"not a PNG at all")
    (tmp_path / "no-library" / "gone.mtl").unlink()
    expected = {
        "no-library": "material library 'gone.mtl' (mtllib) not found; looked in {dir} for gone.mtl, in any letter "
        "case; its materials are drawn in the default colour",
        "undefined": "material 'other' (usemtl) not defined in 'model.mtl'; drawn in the default colour",
        "broken": "texture 'tex.png' (map_Kd in model.mtl) does not decode: ",
        "outside": f"texture '../shared/tex.png' (map_Kd in model.mtl) is {shared}, outside the input's folder "
        f"{tmp_path / 'outside'}: not read; drawn without it",
    }
    for name, obj in cases.items():
        result = run("render", obj, *SIZE, "-o", tmp_path / f"{name}.png")
        assert result.code == 0, result.stderr
        lines = result.stderr.splitlines()
        assert len(lines) == 1, result.stderr
        assert lines[0].startswith(f"rotcli: warning: {obj}: " + expected[name].format(dir=obj.parent)), lines


def test_a_gltf_image_that_does_not_decode_is_a_warning(gl, tmp_path):
    folder = tmp_path / "box"
    shutil.copytree(corpus_path("gltf/BoxTextured-gltf"), folder)
    (folder / "CesiumLogoFlat.png").write_bytes(b"\x89PNG\r\n\x1a\nthen nothing that decodes")
    result = run("render", folder / "BoxTextured.gltf", *SIZE, "-o", tmp_path / "box.png")
    assert result.code == 0, result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(
        f"rotcli: warning: {folder / 'BoxTextured.gltf'}: image 'CesiumLogoFlat.png' (images[0]) does not decode: "
    ), lines


def test_a_missing_gltf_image_is_a_warning_for_render_and_an_error_for_apply(gl, tmp_path):
    folder = tmp_path / "box"
    shutil.copytree(corpus_path("gltf/BoxTextured-gltf"), folder)
    textured, err = _pixels(folder / "BoxTextured.gltf", tmp_path, "textured")
    assert err == ""
    (folder / "CesiumLogoFlat.png").rename(folder / "elsewhere.png")
    plain, err = _pixels(folder / "BoxTextured.gltf", tmp_path, "plain")
    looked = folder / "CesiumLogoFlat.png"
    expected = f"rotcli: warning: {folder / 'BoxTextured.gltf'}: image 'CesiumLogoFlat.png' (images[0]) is missing: "
    assert err.splitlines() == [expected + f"looked for {looked}; drawn without it"]
    assert np.abs(textured - plain).max() > 0.2  # drawn, without the logo
    strict = run("render", folder / "BoxTextured.gltf", *SIZE, "-o", tmp_path / "strict.png", "--strict")
    assert strict.code == 1 and "is missing" in strict.stderr
    # apply cannot write the asset whole without the image: an error, nothing written
    rotated = run("apply", "-r", "x:90", folder / "BoxTextured.gltf", "-o", tmp_path / "out" / "r.gltf")
    assert rotated.code == 3 and rotated.stderr.splitlines() == [
        f"rotcli: error: {folder / 'BoxTextured.gltf'}: images[0]: referenced file 'CesiumLogoFlat.png' is missing"
    ]
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_a_texture_on_faces_without_texture_coordinates_is_a_warning(gl, tmp_path):
    obj = _quad(tmp_path, "map_Kd tex.png", texture="tex.png")
    obj.write_text(obj.read_text().replace("/1 ", " ").replace("/2 ", " ").replace("/3", "").replace("/4", ""))
    result = run("render", obj, *SIZE, "-o", tmp_path / "no-uv.png")
    assert result.code == 0, result.stderr
    expected = (
        f"rotcli: warning: {obj}: material 'mat': texture 'tex.png' is not drawn: the faces using it have no "
        "texture coordinates (vt / TEXCOORD_0); drawn in its colour"
    )
    assert result.stderr.splitlines() == [expected]


def test_warnings_are_the_same_with_worker_processes(gl, tmp_path):
    inputs = [_quad(tmp_path / f"in{i}", "map_Kd tex.png", texture="tex.png" if i % 2 else None) for i in range(4)]
    one = _batch(tmp_path / "one", inputs, "--name", "{parent}.png", jobs=1)
    two = _batch(tmp_path / "two", inputs, "--name", "{parent}.png", jobs=2)
    assert one[0].code == two[0].code == 0
    warned = [[r["input"] for r in document["records"] if r["warnings"]] for document in (one[1], two[1])]
    assert warned[0] == warned[1] == [str(inputs[0]), str(inputs[2])]
    assert sorted(one[0].stderr.splitlines()) == sorted(two[0].stderr.replace("/two/", "/one/").splitlines())


def _installed(*args):
    """``rotcli ARGS`` as a user runs it (the installed script, a process of its own)."""
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    return subprocess.run([ROTCLI, *map(str, args)], env=env, capture_output=True, text=True, timeout=300)


def test_strict_fails_a_picture_with_a_warning_and_passes_a_clean_one(gl, tmp_path):
    obj = _quad(tmp_path / "asset", "map_Kd tex.png")
    clean = _quad(tmp_path / "clean", "map_Kd tex.png", texture="tex.png")
    out, golden, report, junit = (tmp_path / n for n in ("out", "golden", "report", "junit.xml"))
    common = [*SIZE, "--name", "{parent}.png", "--out-dir", out, "--golden-dir", golden]
    assert _installed("render", obj, clean, *common, "--update-golden=all").returncode == 0
    before = (golden / "asset.png").read_bytes()

    lenient = _installed("render", obj, clean, *common, "--report", report)
    assert lenient.returncode == 0, lenient.stderr
    strict = _installed(
        "render", obj, clean, *common, "--update-golden=all", "--strict", "--report", report, "--junit", junit
    )
    assert strict.returncode == 1, strict.stderr
    warning = f"{obj}: texture 'tex.png' (map_Kd in model.mtl) not found"
    errors = [line for line in strict.stderr.splitlines() if line.startswith("rotcli: error:")]
    assert len(errors) == 1 and errors[0].startswith(f"rotcli: error: --strict: {warning}"), strict.stderr
    assert "rotcli: warning:" not in strict.stderr
    assert (golden / "asset.png").read_bytes() == before  # no baseline is made from a picture that warned

    document = json.loads((report / "report.json").read_text(encoding="utf-8"))
    by_input = {r["input"]: r for r in document["records"]}
    assert by_input[str(obj)]["status"] == "fail" and by_input[str(obj)]["exit_code"] == 1
    assert by_input[str(obj)]["message"].startswith(f"--strict: {warning}")
    assert by_input[str(clean)]["status"] == "updated"
    assert document["exit_code"] == 1 and document["totals"]["failed"] == 1
    failure = _case(ET.parse(junit).getroot(), obj).find("failure")
    assert failure is not None and failure.get("message").startswith(f"--strict: {warning}")
    page = (report / "index.html").read_text(encoding="utf-8")
    assert 'data-status="fail"' in page and "--strict: " in page

    alone = _installed("render", clean, *SIZE, "-o", tmp_path / "clean.png", "--strict")
    assert alone.returncode == 0 and alone.stderr == ""
    single = _installed("render", obj, *SIZE, "-o", tmp_path / "asset.png", "--strict")
    assert single.returncode == 1
    assert single.stderr.splitlines() == [f"rotcli: error: --strict: {errors[0].split('--strict: ', 1)[1]}"]
