"""Mirrored and scaled models render lit from outside, with one camera fitting both panels.

The *after* panel of ``render A -t T`` must equal the *before* panel of ``render B -t T⁻¹`` where
``B`` is ``A`` transformed by rotcli apply (whose winding --check proves outward): the shared
camera fits the same sphere in both pictures, and a before panel is drawn without any transform.
An inside-out after panel (a mirror drawn as a node pose, its front faces culled) fails this.
"""

import subprocess
import sys

import pytest

from conftest import SAMPLES
from rotcli.ops.golden.compare import compare_files, thresholds


def rotcli(*args):
    proc = subprocess.run(
        [sys.executable, "-m", "rotcli", *map(str, args)], capture_output=True, text=True, timeout=180
    )
    assert proc.returncode == 0, proc.stderr
    return proc


@pytest.mark.parametrize(
    "spec, inverse",
    [("mirror:x", "mirror:x"), ("mirror:1,1,0", "mirror:1,1,0"), ("scale:3", "scale:0.3333333333333333")],
)
@pytest.mark.parametrize("sample", ["bracket_zup.stl", "bracket.obj"])
def test_after_panel_equals_the_transformed_file_drawn_plain(tmp_path, gl, sample, spec, inverse):
    transformed = tmp_path / ("b" + (SAMPLES / sample).suffix)
    rotcli("apply", SAMPLES / sample, "-t", spec, "-o", transformed, "--check")
    after, before = tmp_path / "after.png", tmp_path / "before.png"
    rotcli(
        "render", SAMPLES / sample, "-t", spec, "-o", tmp_path / "a.png", "--after", after, "--size", 160, "--no-labels"
    )
    rotcli(
        "render", transformed, "-t", inverse, "-o", tmp_path / "b.png", "--before", before, "--size", 160, "--no-labels"
    )
    report = compare_files(before, after, thresholds())
    assert report.verdict == "pass", report.message
