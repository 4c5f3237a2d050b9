"""``--check`` knows scales and mirrors: volume by s³, area by s², winding reversed under a mirror.

The transformed files are written by the test-only writer of tests/test_check.py
(plain numpy), with and without the winding reversal a mirror needs.
"""

import subprocess
import sys

import numpy as np
import pytest

from conftest import SAMPLES
from rotcli.errors import CheckFailed
from rotcli.ops.transform.check import verify_rotation
from test_check import STL_RECORD, rigid, stl_bytes

MIRROR = rigid() @ np.diag([1.0, -1.0, 1.0, 1.0])
SCALE = rigid() @ np.diag([0.01, 0.01, 0.01, 1.0])


def transform_box(matrix, *, rewind=True):
    import trimesh

    box = trimesh.creation.box((1.0, 2.0, 3.0))
    records = np.zeros(len(box.faces), dtype=STL_RECORD)
    records["corners"] = box.vertices[box.faces]
    records["normal"] = box.face_normals
    out = records.copy()
    corners = records["corners"].astype(np.float64).reshape(-1, 3) @ matrix[:3, :3].T + matrix[:3, 3]
    out["corners"] = corners.reshape(-1, 3, 3).astype(np.float32)
    if rewind and np.linalg.det(matrix[:3, :3]) < 0:
        out["corners"] = out["corners"][:, [0, 2, 1]]
    return stl_bytes(records, header=b"box"), stl_bytes(out)


def check(tmp_path, source_bytes, output_bytes, matrix):
    source, output = tmp_path / "box.stl", tmp_path / "out.stl"
    source.write_bytes(source_bytes)
    output.write_bytes(output_bytes)
    return verify_rotation(source, output, matrix)


@pytest.mark.parametrize("matrix, volume", [(MIRROR, 6.0), (SCALE, 6e-6), (np.diag([-3.0, 3, 3, 1]), 162.0)])
def test_correct_similarity_passes_with_scaled_measures(tmp_path, matrix, volume):
    report = check(tmp_path, *transform_box(matrix), matrix)
    s = abs(np.linalg.det(matrix[:3, :3])) ** (1 / 3)
    assert report["passed"]
    mesh = report["meshes"][0]
    assert report["volume_before"] == pytest.approx(6.0)
    assert abs(report["volume_after"] - volume) <= mesh["volume_tolerance"] and report["volume_after"] > 0
    assert report["volume_after"] == pytest.approx(volume, rel=1e-4)
    assert abs(report["area_after"] - 22.0 * s**2) <= mesh["area_tolerance"]


def test_mirror_without_the_winding_flip_fails_winding(tmp_path):
    with pytest.raises(CheckFailed, match="winding") as caught:
        check(tmp_path, *transform_box(MIRROR, rewind=False), MIRROR)
    assert caught.value.report["failed"][0] == "winding"
    assert caught.value.report["meshes"][0]["signed_volume_after"] == pytest.approx(-6.0, rel=1e-6)


def test_scale_applied_twice_fails_positions_and_volume(tmp_path):
    twice = SCALE @ np.diag([0.01, 0.01, 0.01, 1.0])
    source, output = transform_box(twice)
    with pytest.raises(CheckFailed, match="positions") as caught:
        check(tmp_path, source, output, SCALE)
    assert {"positions", "volume", "area"} <= set(caught.value.report["failed"])


def test_unscaled_output_of_a_scale_fails_volume(tmp_path):
    """A writer that ignored the scale: positions off, and the volume is s^-3 too big."""
    source, output = transform_box(rigid())
    with pytest.raises(CheckFailed) as caught:
        check(tmp_path, source, output, SCALE)
    assert (
        caught.value.report["failed"][:2] == ["positions", "winding"] or caught.value.report["failed"][0] == "positions"
    )
    assert "volume" in caught.value.report["failed"]
    assert caught.value.report["meshes"][0]["volume_rel_error"] == pytest.approx(1e6 - 1, rel=1e-3)


@pytest.mark.parametrize("sample", ["bracket.stl", "bracket_ascii.stl"])
@pytest.mark.parametrize("spec", ["mirror:z", "mirror:-1,2,0.5", "scale:0.01", "scale:254"])
def test_apply_check_passes_on_rotcli_output(tmp_path, sample, spec):
    out = tmp_path / sample
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "rotcli",
            "apply",
            str(SAMPLES / sample),
            "-t",
            spec,
            "-r",
            "y:30",
            "--pivot",
            "center",
            "-o",
            str(out),
            "--check",
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert '"passed": true' in proc.stdout
