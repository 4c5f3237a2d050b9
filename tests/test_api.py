"""The public Python API (rotcli.api, reached as rotcli.<name>) and the README's "Python API" section."""

import doctest
import importlib
import importlib.resources
import json
import os
import pickle
import re
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import rotcli
from conftest import REPO, SAMPLES, corpus_path, run
from rotcli.errors import CheckFailed, InputError, OutputError, RotcliWarning, SpecError, UsageError


def _json_records(result):
    assert result.code == 0, result.stderr
    return [json.loads(line) for line in result.stdout.splitlines()]


def _without_seconds(record):
    return {key: value for key, value in record.items() if key != "seconds"}


# --- import rotcli stays light ------------------------------------------------------------------


def _modules_after(code):
    probe = (
        code + "; import sys; print(sorted(m for m in ('numpy', 'trimesh', 'pyrender', 'OpenImageIO', "
        "'manifold3d', 'scipy', 'distributed', 'rotcli.api') if m in sys.modules))"
    )
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip().splitlines()[-1]


def test_import_rotcli_imports_no_numpy_and_no_api():
    assert _modules_after("import rotcli") == "[]"


def test_matrix_and_explain_load_numpy_but_no_mesh_or_render_library():
    assert _modules_after("import rotcli; rotcli.matrix('x:90'); rotcli.explain('y:1')") == "['numpy', 'rotcli.api']"


def test_public_names_are_listed_and_unknown_ones_raise_attribute_error():
    for name in ("matrix", "explain", "info", "compare_images", "render_file", "apply_file"):
        assert name in dir(rotcli) and name in rotcli.__all__
        assert getattr(rotcli, name) is getattr(importlib.import_module("rotcli.api"), name)
    for name in ("ApplyRecord", "CompareReport", "RenderRecord"):
        assert getattr(rotcli, name) is getattr(importlib.import_module("rotcli.records"), name)
    assert sorted(rotcli.__all__) == sorted(["__version__", *rotcli._LAZY])
    with pytest.raises(AttributeError, match="no attribute 'rotate_everything'"):
        _ = rotcli.rotate_everything


def test_package_is_typed():
    assert importlib.resources.files("rotcli").joinpath("py.typed").is_file()


def test_api_docstring_examples_run():
    import rotcli.api

    failures, tried = doctest.testmod(rotcli.api, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert tried >= 2 and failures == 0


def test_functions_pickle_by_reference_for_process_pools_and_dask():
    for name in ("matrix", "explain", "info", "compare_images", "render_file", "apply_file"):
        function = getattr(rotcli, name)
        assert pickle.loads(pickle.dumps(function)) is function


# --- matrix and explain ---------------------------------------------------------------------------


def test_matrix_is_the_cli_matrix():
    result = run("matrix", "x:30", "y:40", "--pivot", "1,2,3", "--format", "json")
    assert result.code == 0, result.stderr
    assert rotcli.matrix("x:30", "y:40", pivot="1,2,3").tolist() == json.loads(result.stdout)
    assert rotcli.matrix("x:30", "y:40", pivot=(1, 2, 3)).tolist() == json.loads(result.stdout)
    assert rotcli.matrix("y:90").dtype == np.float64 and rotcli.matrix("y:90").shape == (4, 4)


def test_matrix_errors_are_rotcli_errors_not_system_exit():
    with pytest.raises(SpecError, match="bad spec 'euler:XYW:1,2,3'"):
        rotcli.matrix("euler:XYW:1,2,3")
    with pytest.raises(UsageError, match="at least one rotation spec"):
        rotcli.matrix()
    with pytest.raises(UsageError, match="separate arguments"):
        rotcli.matrix(["x:90", "y:90"])
    with pytest.raises(UsageError, match="no geometry"):
        rotcli.matrix("x:90", pivot="center")
    with pytest.raises(UsageError, match="bad pivot"):
        rotcli.matrix("x:90", pivot=(1, 2))


def test_non_unit_quaternion_warns_through_python_warnings():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        m = rotcli.matrix("quat:1,1,0,0")
    assert [issubclass(w.category, RotcliWarning) for w in caught] == [True]
    assert m[1, 2] == -1.0


def test_explain_is_the_cli_json():
    result = run("explain", "euler:ZYX:30,90,10", "x:5", "--json")
    assert result.code == 0, result.stderr
    assert rotcli.explain("euler:ZYX:30,90,10", "x:5") == json.loads(result.stdout)


# --- info and compare_images ---------------------------------------------------------------------


@pytest.mark.parametrize("relative", ["stl/cylinder.stl", "obj/capsule/capsule.obj"])
def test_info_is_the_cli_json(relative):
    path = corpus_path(relative)
    result = run("info", path, "--json")
    assert result.code == 0, result.stderr
    assert json.loads(json.dumps(rotcli.info(path))) == json.loads(result.stdout)


def test_info_of_a_malformed_file_raises_input_error(tmp_path):
    bad = tmp_path / "bad.glb"
    bad.write_bytes(b"glTF\x02\x00\x00\x00garbage")
    with pytest.raises(InputError, match=re.escape("bad.glb")):
        rotcli.info(bad)


def _picture(path, shift=0):
    from rotcli.ops.render import images

    pixels = np.full((40, 40, 3), 255, np.uint8)
    pixels[10:30, 10 + shift : 30 + shift] = 0
    images.write_rgb(path, pixels)
    return path


def test_compare_images_returns_the_cli_report_and_a_mismatch_is_a_verdict(tmp_path):
    ref, moved = _picture(tmp_path / "ref.png"), _picture(tmp_path / "moved.png", shift=3)
    report = rotcli.compare_images(ref, moved, diff=tmp_path / "diff.png")
    assert report["verdict"] == "fail" and report["pixels_over_fail"] == 2 * 3 * 20
    assert (tmp_path / "diff.png").stat().st_size > 0
    cli = run("compare", ref, moved, "--json")
    assert cli.code == 1
    assert json.loads(cli.stdout) == report
    assert rotcli.compare_images(ref, ref)["verdict"] == "pass"
    assert rotcli.compare_images(ref, moved, failpercent=50)["verdict"] == "warn"


def test_compare_images_errors(tmp_path):
    ref = _picture(tmp_path / "ref.png")
    with pytest.raises(InputError, match=re.escape("missing.png")):
        rotcli.compare_images(ref, tmp_path / "missing.png")
    with pytest.raises(UsageError, match="metric"):
        rotcli.compare_images(ref, ref, metric="ssim")
    with pytest.raises(UsageError):
        rotcli.compare_images(ref, ref, diff=tmp_path / "diff.unknown")


# --- apply_file ------------------------------------------------------------------------------------


APPLY_CASES = {
    "stl": ("stl/cylinder.stl", "out.stl", ()),
    "obj": ("obj/capsule/capsule.obj", "out.obj", ()),
    "gltf": ("gltf/BoxVertexColors-glb/BoxVertexColors.glb", "out.gltf", ()),
    "glb-bake": ("gltf/OrientationTest-glb/OrientationTest.glb", "out.glb", ("--mode", "bake")),
}


@pytest.mark.parametrize("case", sorted(APPLY_CASES))
def test_apply_file_writes_the_cli_bytes_and_returns_the_cli_record(tmp_path, case):
    relative, name, extra = APPLY_CASES[case]
    source = corpus_path(relative)
    (tmp_path / "cli").mkdir()
    (tmp_path / "api").mkdir()
    cli = _json_records(
        run(
            "apply",
            source,
            "-r",
            "zup-to-yup",
            "-r",
            "z:30",
            "--pivot",
            "center",
            "-o",
            tmp_path / "cli" / name,
            "--json",
            "--check",
            *extra,
        )
    )[0]
    mode = extra[1] if extra else None
    record = rotcli.apply_file(
        source, tmp_path / "api" / name, "zup-to-yup", "z:30", pivot="center", check=True, mode=mode
    )
    assert record["check"]["passed"]
    cli = json.loads(json.dumps(cli).replace(str(tmp_path / "cli"), str(tmp_path / "api")))
    assert _without_seconds(json.loads(json.dumps(record))) == _without_seconds(cli)
    for written in record["written"]:
        relative_name = os.path.relpath(written, tmp_path / "api")
        assert (tmp_path / "api" / relative_name).read_bytes() == (tmp_path / "cli" / relative_name).read_bytes()


def test_apply_file_pivot_as_a_point_and_dry_run(tmp_path):
    source = SAMPLES / "bracket.stl"
    dry = rotcli.apply_file(source, None, "y:90", pivot=(1, 0, 0), dry_run=True)
    assert dry["written"] == [] and dry["matrix"][0][3] == 1.0 and dry["matrix"][2][3] == 1.0
    assert not list(tmp_path.iterdir())


def test_apply_file_onto_its_source_replaces_it(tmp_path):
    target = tmp_path / "bracket.stl"
    shutil.copyfile(SAMPLES / "bracket.stl", target)
    expected = tmp_path / "expected.stl"
    rotcli.apply_file(SAMPLES / "bracket.stl", expected, "x:90")
    record = rotcli.apply_file(target, target, "x:90")
    assert record["written"] == [str(target)]
    assert target.read_bytes() == expected.read_bytes()


def test_apply_file_errors_are_rotcli_errors(tmp_path):
    source = SAMPLES / "bracket.stl"
    with pytest.raises(InputError, match=re.escape("missing.stl: no such file")):
        rotcli.apply_file(tmp_path / "missing.stl", tmp_path / "out.stl", "y:90")
    with pytest.raises(SpecError):
        rotcli.apply_file(source, tmp_path / "out.stl", "y:ninety")
    with pytest.raises(UsageError, match="say where"):
        rotcli.apply_file(source, None, "y:90")
    with pytest.raises(UsageError, match="standard input/output"):
        rotcli.apply_file(source, "-", "y:90")
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(OutputError):
        rotcli.apply_file(source, blocker / "out.stl", "y:90")
    with pytest.raises(InputError, match="--strict"):
        rotcli.apply_file(SAMPLES / "bracket.obj", tmp_path / "out.stl", "y:90", strict=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_apply_file_check_failure_raises_check_failed_with_the_record(tmp_path, monkeypatch):
    # the check re-reads the output with an independent reader; make that reader see the wrong rotation
    import rotcli.ops.transform.check as check

    real = check.verify_rotation
    monkeypatch.setattr(check, "verify_rotation", lambda i, o, m, **kw: real(i, o, rotcli.matrix("x:91"), **kw))
    with pytest.raises(CheckFailed) as caught:
        rotcli.apply_file(SAMPLES / "bracket.stl", tmp_path / "out.stl", "x:90", check=True)
    assert caught.value.record["check"]["passed"] is False
    assert "positions" in caught.value.record["check"]["failed"]


def test_cross_format_losses_warn_through_python_warnings(tmp_path):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        record = rotcli.apply_file(SAMPLES / "bracket.obj", tmp_path / "out.stl", "y:90")
    assert record["path"] == "trimesh" and record["losses"]
    assert any(issubclass(w.category, RotcliWarning) and "not carried over" in str(w.message) for w in caught)


# --- render_file ----------------------------------------------------------------------------------


@pytest.mark.render
def test_render_file_writes_the_cli_picture(tmp_path, gl):
    source = SAMPLES / "bracket.obj"
    cli = run(
        "render",
        source,
        "-r",
        "zup-to-yup",
        "--pivot",
        "center",
        "--size",
        "64x48",
        "--view",
        "iso,top",
        "-o",
        tmp_path / "cli.png",
        "--after",
        tmp_path / "cli-after.png",
    )
    assert cli.code == 0, cli.stderr
    record = rotcli.render_file(
        source,
        tmp_path / "api.png",
        "zup-to-yup",
        pivot="center",
        size=(64, 48),
        views=["iso", "top"],
        after=tmp_path / "api-after.png",
    )
    assert record["image"] == str(tmp_path / "api.png") and record["view"] == "iso,top"
    assert record["status"] == "rendered" and record["golden"] is None
    assert (tmp_path / "api.png").read_bytes() == (tmp_path / "cli.png").read_bytes()
    assert (tmp_path / "api-after.png").read_bytes() == (tmp_path / "cli-after.png").read_bytes()


@pytest.mark.render
def test_render_file_golden_check(tmp_path, gl, monkeypatch):
    monkeypatch.delenv("CI", raising=False)
    monkeypatch.delenv("ROTCLI_UPDATE_GOLDEN", raising=False)
    source = SAMPLES / "bracket.stl"
    golden = tmp_path / "golden.png"
    with pytest.raises(CheckFailed, match="did not exist") as caught:
        rotcli.render_file(source, tmp_path / "a.png", "x:90", size=64, golden=golden)
    assert caught.value.record["status"] == "missing" and golden.is_file()
    record = rotcli.render_file(source, tmp_path / "b.png", "x:90", size=64, golden=golden)
    assert record["status"] == "pass" and record["compare"]["verdict"] == "pass"
    with pytest.raises(CheckFailed) as caught:
        rotcli.render_file(source, tmp_path / "c.png", "x:80", size=64, golden=golden)
    assert caught.value.record["status"] == "fail" and Path(caught.value.record["diff"]).is_file()
    record = rotcli.render_file(source, tmp_path / "d.png", "x:80", size=64, golden=golden, update_golden=True)
    assert record["status"] == "updated" and golden.read_bytes() == (tmp_path / "d.png").read_bytes()


@pytest.mark.render
def test_render_file_errors_are_the_rotcli_error_classes(tmp_path, gl):
    broken = corpus_path("broken/glb-WrongJsonLength/WrongJsonLength.glb")
    with pytest.raises(InputError, match=re.escape("WrongJsonLength.glb")):
        rotcli.render_file(broken, tmp_path / "a.png", "x:90", size=64)
    assert not (tmp_path / "a.png").exists()


def test_render_file_refuses_bad_arguments_before_rendering(tmp_path):
    source = SAMPLES / "bracket.stl"
    with pytest.raises(UsageError, match="needs a rotation"):
        rotcli.render_file(source, tmp_path / "a.png", after=tmp_path / "b.png")
    with pytest.raises(UsageError, match="bad size"):
        rotcli.render_file(source, tmp_path / "a.png", "x:90", size=(8, 8))
    with pytest.raises(UsageError, match="bad view"):
        rotcli.render_file(source, tmp_path / "a.png", "x:90", views="sideways")
    with pytest.raises(InputError):
        rotcli.render_file(tmp_path / "missing.stl", tmp_path / "a.png", "x:90")
    assert not list(tmp_path.iterdir())


# --- the README's Python API section ---------------------------------------------------------------


def readme_section(title):
    """The text of the README section ``## title``, up to the next ``## `` heading."""
    text = (REPO / "README.md").read_text(encoding="utf-8")
    match = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## )", text, flags=re.S | re.M)
    assert match, f"README has no '## {title}' section"
    return match.group(1)


def readme_blocks(title, language):
    """The fenced ``language`` code blocks of a README section, in order."""
    return re.findall(rf"^```{language}\n(.*?)^```", readme_section(title), flags=re.S | re.M)


def test_readme_python_api_blocks_run_as_shown(tmp_path, monkeypatch, request):
    blocks = readme_blocks("Python API", "pycon")
    assert len(blocks) >= 5
    shutil.copytree(SAMPLES, tmp_path / "sample_meshes")
    monkeypatch.chdir(tmp_path)
    parser = doctest.DocTestParser()
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    namespace = {}
    for index, block in enumerate(blocks):
        if "render_file" in block:
            request.getfixturevalue("gl")  # skips the rest where no EGL context exists
        test = parser.get_doctest(block, {}, f"README Python API block {index}", "README.md", 0)
        test.globs = namespace  # one session across the blocks, as a reader types them
        output = []
        runner.run(test, out=output.append, clear_globs=False)
        assert runner.failures == 0, "".join(output)
    assert (tmp_path / "out" / "bracket-yup.stl").is_file()
