"""STL under scales and mirrors: winding reversed, normals by the normal matrix, bytes kept.

The expected facets are computed here with numpy from the independent reader
of tests/test_stl.py: vertices ``M v``, normals ``Q n`` (``M = [s Q, t]``) and,
when ``det M < 0``, corners 2 and 3 swapped.
"""

import struct
import subprocess
import sys

import numpy as np
import pytest
import trimesh

from conftest import SAMPLES, corpus_files, corpus_path
from matrices import random_rotation
from rotcli.formats import read_source, stl
from test_stl import is_binary, read_ascii, read_binary

MIRROR_Z = np.diag([1.0, 1.0, -1.0, 1.0])
TRANSFORMS = {
    "mirror-z": MIRROR_Z,
    "mirror-x": np.diag([-1.0, 1.0, 1.0, 1.0]),
    "scale": np.diag([0.01, 0.01, 0.01, 1.0]),
    "mirror-scaled-turned": random_rotation(3) @ np.diag([2.5, -2.5, 2.5, 1.0]),
}
STL_FILES = corpus_files("stl/*")


def expected_facets(records, m):
    """(n, 4, 3) float64: normal ``Q n``, vertices ``M v``, winding reversed under a mirror."""
    linear, t = m[:3, :3], m[:3, 3]
    s = abs(np.linalg.det(linear)) ** (1 / 3)
    f = records.astype(np.float64)
    out = np.concatenate([f[:, :1] @ (linear / s).T, f[:, 1:] @ linear.T + t], axis=1)
    if np.linalg.det(linear) < 0:
        out = out[:, [0, 1, 3, 2]]
    return out


@pytest.mark.parametrize("name", sorted(TRANSFORMS))
@pytest.mark.parametrize("rel", STL_FILES)
def test_corpus_stl_under_similarity(rel, name):
    source = read_source(corpus_path(rel))
    m = TRANSFORMS[name]
    result = stl.rotate(source, m, mode="bake", output_name="out.stl")
    if is_binary(source.data):
        h0, c0, f0, a0, tail0 = read_binary(source.data)
        h1, c1, f1, a1, tail1 = read_binary(result.data)
        assert (h1, c1, tail1) == (h0, c0, tail0) and np.array_equal(a1, a0)
        want = expected_facets(f0, m)
        finite = np.isfinite(want)
        tol = 4 * np.spacing(np.abs(want[finite]).astype(np.float32)).astype(np.float64) + 1e-30
        assert np.all(np.abs(f1.astype(np.float64)[finite] - want[finite]) <= tol)
    else:
        lines0, nums0 = read_ascii(source.data)
        lines1, nums1 = read_ascii(result.data)
        assert len(lines1) == len(lines0)
        assert [(i, parts) for i, parts, _ in nums1] == [(i, parts) for i, parts, _ in nums0]
        values0 = np.array([v for _, _, v in nums0]).reshape(-1, 4, 3)
        values1 = np.array([v for _, _, v in nums1]).reshape(-1, 4, 3)
        np.testing.assert_allclose(values1, expected_facets(values0, m), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("sample", ["bracket.stl", "bracket_ascii.stl"])
@pytest.mark.parametrize(
    "spec, volume_factor", [("mirror:z", 1.0), ("mirror:1,2,3", 1.0), ("scale:0.01", 1e-6), ("mirror:x scale:10", 1e3)]
)
def test_closed_mesh_stays_outward_through_the_cli(tmp_path, sample, spec, volume_factor):
    out = tmp_path / sample
    args = [a for s in spec.split() for a in ("-t", s)]
    proc = subprocess.run(
        [sys.executable, "-m", "rotcli", "apply", str(SAMPLES / sample), *args, "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    before = trimesh.load(SAMPLES / sample, process=True)
    after = trimesh.load(out, process=True)
    assert before.is_watertight and after.is_watertight and after.is_winding_consistent
    # inside-out would make the signed volume negative; the volume scales by s^3
    assert after.volume > 0
    np.testing.assert_allclose(after.volume, before.volume * volume_factor, rtol=1e-5)
    # stored facet normals agree with the right-hand rule of the written corners
    if sample == "bracket.stl":
        _, _, f1, _, _ = read_binary(out.read_bytes())
        corners = f1[:, 1:].astype(np.float64)
        right_hand = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        right_hand /= np.linalg.norm(right_hand, axis=1, keepdims=True)
        np.testing.assert_allclose(f1[:, 0], right_hand, atol=1e-5)


def test_streamed_binary_equals_in_memory_under_a_mirror(tmp_path):
    rng = np.random.default_rng(5)
    count = 3 * stl.STREAM_RECORDS // 2 + 7  # more than one chunk
    records = rng.normal(size=(count, 4, 3)).astype("<f4")
    raw = np.zeros(count, dtype=[("f", "<f4", (4, 3)), ("a", "<u2")])
    raw["f"], raw["a"] = records, np.arange(count) % 65536
    src = tmp_path / "big.stl"
    src.write_bytes(b"h" * 80 + struct.pack("<I", count) + raw.tobytes())
    for spec in (["mirror:y"], ["mirror:0.2,0.3,-1", "scale:3"], ["z:90", "mirror:x"]):
        streamed, memory = tmp_path / "s.stl", tmp_path / "m.stl"
        args = [a for s in spec for a in ("-r", s)]
        base = [sys.executable, "-m", "rotcli", "apply"]
        assert subprocess.run([*base, str(src), *args, "-o", str(streamed)], timeout=120).returncode == 0
        # standard input takes the in-memory path
        with open(src, "rb") as stdin:
            piped = subprocess.run(
                [*base, "-", "--from", "stl", *args, "-o", "-"], stdin=stdin, capture_output=True, timeout=120
            )
        assert piped.returncode == 0
        memory.write_bytes(piped.stdout)
        assert streamed.read_bytes() == memory.read_bytes(), spec
        _, _, _, a1, _ = read_binary(streamed.read_bytes())
        assert np.array_equal(a1, raw["a"])
