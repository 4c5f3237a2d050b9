"""``rotcli --version`` and ``rotcli doctor``: the stack a bug report needs, text and JSON, and a machine without GL."""

import json
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest

import rotcli
from conftest import REPO, run
from rotcli.ops.doctor import environment

ROTCLI = str(Path(sys.executable).with_name("rotcli"))
#: Makes glvnd's libEGL find no vendor library: no EGL context can be created.
NO_EGL = {"__EGL_VENDOR_LIBRARY_DIRS": "/nonexistent"}
NAMES = ("numpy", "trimesh", "manifold3d", "OpenImageIO", "pyrender", "PyOpenGL", "click")


def installed(name):
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def rotcli_cli(*args, timeout=180):
    done = subprocess.run([ROTCLI, *args], capture_output=True, text=True, timeout=timeout)
    return done.returncode, done.stdout, done.stderr


def test_version_first_line_is_what_scripts_parse_then_the_stack():
    result = run("--version")
    assert result.code == 0 and result.stderr == ""
    lines = result.stdout.splitlines()
    assert lines[0] == f"rotcli {rotcli.__version__}"
    version = ".".join(map(str, sys.version_info[:3]))
    assert lines[1].startswith(f"Python {version} ({'CPython' if sys.implementation.name == 'cpython' else ''}")
    listed = dict(line.split(" ", 1) for line in lines[2:])
    for name in NAMES:
        assert listed[name] == installed(name), name
    for name in ("dask", "distributed"):
        assert listed.get(name) == installed(name)  # listed exactly when installed


def test_version_json_is_the_same_as_the_text_and_the_api():
    result = run("--version", "--json")
    assert result.code == 0
    found = json.loads(result.stdout)
    assert found == rotcli.versions()
    assert found["rotcli"] == rotcli.__version__
    assert found["python"] == {
        "version": ".".join(map(str, sys.version_info[:3])),
        "implementation": {"cpython": "CPython"}.get(sys.implementation.name, sys.implementation.name),
    }
    assert all(found["packages"][name] == installed(name) for name in NAMES)
    assert environment.version_lines(found) == run("--version").stdout.splitlines()


def test_version_imports_none_of_the_stack():
    code = (
        "import sys; from rotcli.cli import main; code = main(['--version', '--json']); "
        "print(sorted({m.split('.')[0] for m in sys.modules} & {'numpy', 'trimesh', 'manifold3d', "
        "'OpenImageIO', 'pyrender', 'OpenGL', 'dask', 'distributed', 'orjson', 'lxml'}), code)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "[] 0"


def test_json_before_a_command_without_version_is_a_usage_error():
    result = run("--json", "matrix", "x:90")
    assert result.code == 2 and "goes with --version" in result.stderr


def test_help_lists_doctor_and_doctor_help_has_an_example():
    assert "doctor" in run("--help").stdout
    text = run("doctor", "--help").stdout
    assert "Example:" in text and "$ rotcli doctor --json" in text


@pytest.mark.render
def test_doctor_reports_the_context_render_uses(gl):
    code, out, err = rotcli_cli("doctor")
    assert code == 0 and err == "", err
    lines = out.splitlines()
    assert lines[: len(environment.version_lines(rotcli.versions()))] == environment.version_lines(rotcli.versions())
    platform = environment.render_platform()
    assert f"rendering: ok (rotcli render uses PYOPENGL_PLATFORM={platform})" in lines
    (row,) = [line for line in lines if line.startswith(f"  {platform}: ")]
    renderer, vendor, version = row.split(": ", 1)[1].split(" | ")
    assert renderer == gl and vendor and version.startswith("OpenGL ")
    assert any(line.startswith("glTF-Validator: ") for line in lines)
    assert any(line.startswith("Draco decoder: ") for line in lines)

    code, out, _ = rotcli_cli("doctor", "--json")
    found = json.loads(out)
    assert code == 0 and found["ok"] is True
    assert {key: found[key] for key in rotcli.versions()} == rotcli.versions()
    rendering = found["rendering"]
    assert rendering["platform"] == platform and rendering["usable"] and rendering["hint"] is None
    assert [p["platform"] for p in rendering["platforms"]][:2] == ["egl", "osmesa"]
    (probe,) = [p for p in rendering["platforms"] if p["platform"] == platform]
    assert probe["ok"] and probe["renderer"] == gl and probe["error"] is None
    assert probe["version"] == version.removeprefix("OpenGL ") and probe["vendor"] == vendor
    for p in rendering["platforms"]:
        assert p["ok"] == (p["error"] is None) and (p["renderer"] is None) == (not p["ok"])


def test_doctor_without_any_gl_says_why_and_exits_1(monkeypatch):
    for key, value in dict(NO_EGL, PYOPENGL_PLATFORM="egl").items():
        monkeypatch.setenv(key, value)
    if environment.probe_platform("egl", timeout=60)["ok"]:
        pytest.skip("this machine's libEGL ignores __EGL_VENDOR_LIBRARY_DIRS (not glvnd)")
    code, out, err = rotcli_cli("doctor")
    assert code == 1, err
    assert "Traceback" not in out + err
    assert "rendering: NOT AVAILABLE (rotcli render uses PYOPENGL_PLATFORM=egl)" in out
    (row,) = [line for line in out.splitlines() if line.startswith("  egl: ")]
    assert row.startswith("  egl: no context: ") and len(row) > len("  egl: no context: ")
    assert any(line.startswith("  fix: ") for line in out.splitlines())
    (line,) = err.splitlines()
    assert line.startswith("rotcli: error: rotcli render cannot create an OpenGL context here (PYOPENGL_PLATFORM=egl:")
    assert out.splitlines()[0] == f"rotcli {rotcli.__version__}"  # the versions are still reported

    code, out, err = rotcli_cli("doctor", "--json")
    found = json.loads(out)
    assert code == 1 and found["ok"] is False and found["rendering"]["usable"] is False
    (egl,) = [p for p in found["rendering"]["platforms"] if p["platform"] == "egl"]
    assert egl["ok"] is False and egl["error"] and egl["renderer"] is None
    assert found["rendering"]["hint"]


def test_a_probe_that_crashes_or_hangs_is_reported_not_raised(monkeypatch):
    monkeypatch.setattr(environment, "_PROBE", "import os, signal; os.kill(os.getpid(), signal.SIGSEGV)")
    crashed = environment.probe_platform("egl")
    assert crashed["ok"] is False and crashed["error"].startswith("the probe crashed (SIGSEGV)")
    monkeypatch.setattr(environment, "_PROBE", "import time; time.sleep(30)")
    hung = environment.probe_platform("egl", timeout=0.5)
    assert hung == {
        "platform": "egl",
        "ok": False,
        "renderer": None,
        "vendor": None,
        "version": None,
        "error": "no answer within 0.5 s (the probe was stopped)",
    }
    monkeypatch.setattr(environment, "_PROBE", "import sys; sys.exit('no display here')")
    assert environment.probe_platform("osmesa")["error"] == "the probe exited with status 1: no display here"


def test_render_platform_follows_pyopengl_platform(monkeypatch):
    monkeypatch.delenv("PYOPENGL_PLATFORM", raising=False)
    assert environment.render_platform() == "egl"
    monkeypatch.setenv("PYOPENGL_PLATFORM", "OSMesa")
    assert environment.render_platform() == "osmesa"


def test_validator_and_draco_status_say_what_is_missing(tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path))  # no node
    monkeypatch.delenv("NODE_PATH", raising=False)
    monkeypatch.setattr(environment, "VALIDATOR_PACKAGE", "gltf-validator-that-is-not-there")
    status = environment.validator_status(tmp_path)
    assert status["available"] is False and status["reason"] == "node is not on PATH"
    package = tmp_path / "project" / "node_modules" / "gltf-validator-that-is-not-there"
    package.mkdir(parents=True)
    (package / "package.json").write_text('{"version": "9.8.7"}')
    found = environment.validator_status(tmp_path / "project" / "sub")
    assert (found["package"], found["package_version"]) == (str(package), "9.8.7")

    monkeypatch.setattr(environment, "DRACO_MODULE", "no_such_draco_module")
    draco = environment.draco_status()
    assert draco == {
        "available": False,
        "module": "no_such_draco_module",
        "version": None,
        "reason": "No module named 'no_such_draco_module'",
    }
    monkeypatch.setattr(environment, "DRACO_MODULE", "json")  # any importable module stands in
    assert environment.draco_status()["available"] is True
