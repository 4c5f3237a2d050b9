"""``rotcli matrix`` and ``rotcli explain`` through the CLI, plus shared CLI behaviour."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from conftest import REPO, assert_one_error_line, run
from rotcli.cli import cli

COMMANDS = cli.list_commands(None)


def matrix_of(*args):
    result = run("matrix", *args)
    assert result.code == 0, result.stderr
    return np.array([[float(v) for v in line.split()] for line in result.stdout.splitlines()])


def test_lecture_example_maps_x_to_minus_z_exactly():
    m = matrix_of("y:90")
    assert (m @ [1, 0, 0, 1]).tolist() == [0, 0, -1, 1]
    assert run("matrix", "y:90").stdout == "0 0 1 0\n0 1 0 0\n-1 0 0 0\n0 0 0 1\n"


def test_goldstein_passive_is_transpose_of_active():
    active = matrix_of("euler:ZXZ:30,50,70")
    passive = matrix_of("euler:ZXZ:30,50,70", "--passive")
    np.testing.assert_array_equal(passive, active.T)
    expected = Rotation.from_euler("ZXZ", [30, 50, 70], degrees=True).inv().as_matrix()
    np.testing.assert_allclose(passive[:3, :3], expected, atol=1e-15)


def test_text_is_round_trip_exact():
    m = matrix_of("axis:1,2,3:37")
    r = Rotation.from_rotvec(np.array([1, 2, 3]) / np.sqrt(14) * np.radians(37)).as_matrix()
    np.testing.assert_allclose(m[:3, :3], r, atol=1e-15)


def test_json_and_gltf_formats():
    rows = json.loads(run("matrix", "z:90", "--pivot", "1,0,0", "--format", "json").stdout)
    assert rows == [[0, -1, 0, 1], [1, 0, 0, -1], [0, 0, 1, 0], [0, 0, 0, 1]]
    column_major = json.loads(run("matrix", "z:90", "--pivot", "1,0,0", "--format", "gltf").stdout)
    assert column_major == np.array(rows).T.reshape(-1).tolist()
    assert len(column_major) == 16


def test_precision_inverse_and_composition():
    assert run("matrix", "x:30", "--precision", "3").stdout.splitlines()[1] == "0.000 0.866 -0.500 0.000"
    m = matrix_of("x:30", "y:40")
    np.testing.assert_allclose(m, matrix_of("y:40") @ matrix_of("x:30"), atol=1e-15)
    np.testing.assert_allclose(matrix_of("x:30", "y:40", "--inverse") @ m, np.eye(4), atol=1e-15)


def test_pivot_words_need_geometry():
    assert_one_error_line(run("matrix", "x:90", "--pivot", "center"), 2)
    assert_one_error_line(run("matrix", "x:90", "--pivot", "1,2"), 2)


def test_explain_json_is_complete_and_full_precision():
    data = json.loads(run("explain", "euler:ZYX:30,90,10", "--json").stdout)
    assert len(data["euler"]) == 24
    assert data["euler"]["ZYX"]["gimbal_lock"] is True
    assert data["euler"]["XYZ"]["gimbal_lock"] is False
    m = np.array(data["matrix"])
    expected = Rotation.from_euler("ZYX", [30, 90, 10], degrees=True)
    np.testing.assert_allclose(m[:3, :3], expected.as_matrix(), atol=1e-15)
    q = np.array(data["quaternion_wxyz"])
    assert q[0] >= 0
    np.testing.assert_allclose(Rotation.from_quat(data["quaternion_xyzw"]).as_matrix(), m[:3, :3], atol=1e-15)
    for seq, entry in data["euler"].items():
        np.testing.assert_allclose(
            Rotation.from_euler(seq, entry["angles_deg"], degrees=True).as_matrix(), m[:3, :3], atol=1e-12
        )
    align = data["axis_alignment"]
    assert align["max_error"] < 1e-15
    assert data["determinant"] == pytest.approx(1.0, abs=1e-15)


def test_explain_calls_out_axis_along_z():
    data = json.loads(run("explain", "z:40", "--json").stdout)
    assert data["axis_alignment"]["degenerate"] is True
    assert "undefined" in data["axis_alignment"]["note"]
    text = run("explain", "z:40").stdout
    assert "undefined" in text.split("euler angles")[0]


def test_explain_text_flags_gimbal_lock():
    lines = run("explain", "y:90").stdout.splitlines()
    xyz = next(line for line in lines if line.strip().startswith("XYZ "))
    xzy = next(line for line in lines if line.strip().startswith("XZY "))
    assert "gimbal lock" in xyz and "gimbal lock" not in xzy


BAD_SPECS = [
    "axis:0,0,0:90",
    "quat:0,0,0,0",
    "quat:nan,0,0,1",
    "quat:inf,0,0,0",
    "quat-xyzw:0,0,0,0",
    "quat:1,0,0",
    "quat:1,0,0,0,0",
    "euler:XYW:1,2,3",
    "euler:XyZ:1,2,3",
    "euler:XXY:1,2,3",
    "euler:xyz:1,2",
    "euler:xy:1,2,3",
    "euler:xyz:1,2,3,4",
    "matrix:1,0,0,0,1,0,0,0,2",
    "matrix:1,1,0,0,1,0,0,0,1",
    "matrix:1,0,0,0,1,0,0,0",
    "matrix:1,0,0,0,0,1,0,0,0,0,1,0,1,0,0,1",
    "matrix:1,2,3,4,5,6,7,8,9",
    "x:90grad",
    "x:1e400",
    "x:",
    "x:abc",
    "w:90",
    "spin:1,2,3",
    "",
    "axis:1,0:90",
    "axis:1,0,0",
    "rotvec:1,2",
    "rotvec:1e308,1e308,1e308",
    "align:0,0,0:1,0,0",
    "align:1,0,0:0,0,0",
    "align:1,0,0",
    "x:90rad,1",
    "euler:xyz:1deg,2,3rad",
    "x:nan",
    "axis:1,0,0:90:3",
    "quat:1,0,0,x",
    "zup-to-xup",
]


@pytest.mark.parametrize("spec", BAD_SPECS)
def test_bad_specs_exit_2_with_one_line(spec):
    result = run("matrix", spec)
    assert_one_error_line(result, 2)
    assert "bad spec" in result.stderr
    assert repr(spec) in result.stderr
    assert "expected" in result.stderr


def test_there_are_at_least_25_bad_specs():
    assert len(BAD_SPECS) >= 25


def test_non_unit_quaternion_warns_on_stderr():
    result = run("matrix", "quat:2,0,0,0")
    assert result.code == 0
    assert result.stderr.startswith("rotcli: warning: quaternion")
    assert result.stdout.splitlines()[0] == "1 0 0 0"


def test_debug_shows_traceback():
    result = run("--debug", "matrix", "x:abc")
    assert result.code == 2
    assert "Traceback" in result.stderr


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_every_command_help_has_an_example(name):
    result = run(name, "--help")
    assert result.code == 0, result.stderr
    assert "Example:" in result.stdout
    assert f"rotcli {name}" in result.stdout.split("Example:")[1]


def test_top_level_help_lists_commands():
    result = run("--help")
    assert result.code == 0
    for name in COMMANDS:
        assert name in result.stdout


def test_installed_console_script_runs_in_a_subprocess():
    exe = os.path.join(os.path.dirname(sys.executable), "rotcli")
    done = subprocess.run([exe, "matrix", "y:90", "--format", "gltf"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)[8] == 1.0
    bad = subprocess.run(
        [sys.executable, "-m", "rotcli", "matrix", "euler:XYW:1,2,3"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=REPO,
    )
    assert bad.returncode == 2
    assert bad.stderr == (
        "rotcli: error: bad spec 'euler:XYW:1,2,3': sequence must be 3 letters of x,y,z, "
        "got 'XYW' (expected euler:SEQ:A1,A2,A3)\n"
    )


def test_matrix_does_not_import_heavy_libraries():
    code = (
        "import sys; from rotcli.cli import main; main(['matrix', 'x:90']); "
        "print(sorted(m for m in ('trimesh', 'pyrender', 'OpenImageIO', 'scipy', 'manifold3d') if m in sys.modules))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.stdout.strip().splitlines()[-1] == "[]"
