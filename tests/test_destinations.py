"""Destinations: exit 4 when an output cannot be written, created folders, atomic replacement.

Decisions tested here (DESIGN §3-§4):

- A missing output folder is **created** (``-o a/b/out.stl``, ``--out-dir``,
  companions, ``render -o``), as Makefile rules expect.
- An output that cannot be written -- its parent is a regular file, it lies
  under ``/proc``, it is an existing folder -- is exit 4 with one error line;
  a folder given as *input* is exit 3.
- Every write is a temporary file in the destination folder renamed over the
  destination: a normal error leaves no ``.rotcli-*.tmp`` file and the old
  destination; a SIGKILL at any moment leaves the old destination or the
  complete new one (a ``.rotcli-*.tmp`` file may then remain: nothing can
  clean up after SIGKILL).
"""

import os
import random
import signal
import struct
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import REPO, SAMPLES, run

OLD = b"old destination bytes\n"


def temporaries(folder):
    return sorted(str(p) for p in folder.rglob(".rotcli-*"))


def assert_error(result, code):
    lines = result.stderr.strip().splitlines()
    assert result.code == code, result.stderr
    assert len(lines) == 1 and lines[0].startswith("rotcli: error: "), result.stderr
    assert "Traceback" not in result.stderr and "internal error" not in result.stderr


# --------------------------------------------------------------------------- exit 4


def _unwritable(tmp_path, kind):
    """An output folder that cannot hold files (works as root, where permissions do not stop writes)."""
    if kind == "parent-is-a-file":
        blocker = tmp_path / "blocker"
        blocker.write_bytes(OLD)
        return blocker / "sub"
    if kind == "under-proc-file":
        return type(tmp_path)("/proc/version/sub")
    if kind == "proc-root":
        return type(tmp_path)("/proc")
    raise ValueError(kind)


@pytest.mark.parametrize("kind", ["parent-is-a-file", "under-proc-file", "proc-root"])
@pytest.mark.parametrize(
    "source, name",
    [
        ("bracket.stl", "o.stl"),
        ("bracket.stl", "o.obj"),
        ("bracket.obj", "o.obj"),
        ("bracket.gltf", "o.gltf"),
        ("bracket.glb", "o.glb"),
    ],
)
def test_unwritable_output_is_exit_4(tmp_path, kind, source, name):
    folder = _unwritable(tmp_path, kind)
    for extra in ([], ["--mode", "bake"] if name.endswith((".gltf", ".glb")) else [], ["--check"]):
        result = run("apply", SAMPLES / source, "-r", "x:90", "-o", folder / name, *extra)
        assert_error(result, 4)
        assert "cannot write" in result.stderr
    assert_error(run("apply", SAMPLES / source, "-r", "x:90", "--out-dir", folder), 4)
    assert temporaries(tmp_path) == []
    if kind == "parent-is-a-file":
        assert (tmp_path / "blocker").read_bytes() == OLD


@pytest.mark.skipif(os.geteuid() == 0, reason="permissions do not stop root; the other exit-4 cases cover it")
def test_read_only_folder_is_exit_4(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        assert_error(run("apply", SAMPLES / "bracket.stl", "-r", "x:90", "-o", folder / "o.stl"), 4)
    finally:
        folder.chmod(0o700)


@pytest.mark.parametrize("name", ["o.stl", "o.dirout", "o.dirout/"])
def test_output_that_is_a_folder_is_a_usage_error_suggesting_out_dir(tmp_path, name):
    """``-o existing_folder`` is a usage error (exit 2) that says so and suggests --out-dir (issue 11 item 8)."""
    folder = tmp_path / name.rstrip("/")
    folder.mkdir()
    (folder / "keep").write_bytes(OLD)
    dest = str(tmp_path / name.rstrip("/")) + ("/" if name.endswith("/") else "")
    result = run("apply", SAMPLES / "bracket.stl", "-r", "x:90", "-o", dest)
    assert_error(result, 2)
    assert "is a folder" in result.stderr and f"--out-dir {dest}" in result.stderr
    assert "unsupported format" not in result.stderr
    assert [p.name for p in folder.iterdir()] == ["keep"] and (folder / "keep").read_bytes() == OLD
    assert temporaries(tmp_path) == []


def test_output_in_a_missing_folder_named_with_a_slash_is_a_usage_error(tmp_path):
    result = run("apply", SAMPLES / "bracket.stl", "-r", "x:90", "-o", f"{tmp_path / 'new'}/")
    assert_error(result, 2)
    assert "--out-dir" in result.stderr
    assert not (tmp_path / "new").exists()


def test_output_replacing_a_folder_at_write_time_is_exit_4_and_leaves_no_temporary(tmp_path):
    """A folder in the way of a companion (decided at write time, not planning): exit 4, nothing left behind."""
    out = tmp_path / "out"
    (out / "bracket.mtl").mkdir(parents=True)
    assert_error(run("apply", SAMPLES / "bracket.obj", "-r", "x:90", "-o", out / "bracket.obj"), 4)
    assert [p.name for p in out.iterdir()] == ["bracket.mtl"]
    assert temporaries(tmp_path) == []


def test_companion_that_cannot_be_written_keeps_the_main_destination(tmp_path):
    """A baked .gltf writes its new .bin first; when that fails, the old .gltf stays."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "o.bin").mkdir()  # the companion's name is taken by a folder
    (out / "o.gltf").write_bytes(OLD)
    result = run("apply", SAMPLES / "bracket.gltf", "-r", "x:90", "--mode", "bake", "-o", out / "o.gltf")
    assert_error(result, 4)
    assert (out / "o.gltf").read_bytes() == OLD
    assert temporaries(tmp_path) == []


@pytest.mark.render
def test_render_to_unwritable_folder_is_exit_4(tmp_path, gl):
    for folder in (_unwritable(tmp_path, "parent-is-a-file"), _unwritable(tmp_path, "under-proc-file")):
        assert_error(run("render", SAMPLES / "bracket.stl", "-o", folder / "p.png", "--size", "32"), 4)
        result = run(
            "apply", SAMPLES / "bracket.stl", "-r", "x:90", "-o", tmp_path / "ok.stl", "--render", folder / "p.png"
        )
        assert result.code == 4, result.stderr
    assert temporaries(tmp_path) == []


# --------------------------------------------------------------------------- exit 3 for folders as input


@pytest.mark.parametrize("name", ["plain", "looks.stl", "looks.obj", "looks.gltf", "looks.glb"])
def test_folder_as_input_is_exit_3(tmp_path, name):
    folder = tmp_path / name
    folder.mkdir()
    out = tmp_path / "out"
    out.mkdir()
    for argv in (
        ["apply", folder, "-r", "x:90", "-o", out / "o.stl"],
        ["apply", folder, "-r", "x:90", "--in-place"],
        ["apply", folder, "-r", "x:90", "--out-dir", out],
        ["info", folder],
    ):
        assert_error(run(*argv), 3)
    assert list(out.iterdir()) == []


@pytest.mark.render
def test_folder_as_input_to_render_is_exit_3(tmp_path, gl):
    folder = tmp_path / "looks.stl"
    folder.mkdir()
    result = run("render", folder, "-o", tmp_path / "p.png")
    assert_error(result, 3)
    assert "folder" in result.stderr
    assert not (tmp_path / "p.png").exists()


# --------------------------------------------------------------------------- created folders


def test_missing_output_folders_are_created(tmp_path):
    cases = [
        (["-o", tmp_path / "a" / "b" / "o.stl"], [tmp_path / "a" / "b" / "o.stl"], "bracket.stl"),
        (
            ["--out-dir", tmp_path / "c" / "d"],
            [
                tmp_path / "c" / "d" / "bracket.obj",
                tmp_path / "c" / "d" / "bracket.mtl",
                tmp_path / "c" / "d" / "textures" / "checker.png",
            ],
            "bracket.obj",
        ),
        (
            ["--mode", "bake", "-o", tmp_path / "e" / "f" / "o.gltf"],
            [
                tmp_path / "e" / "f" / "o.gltf",
                tmp_path / "e" / "f" / "o.bin",
                tmp_path / "e" / "f" / "textures" / "checker.png",
            ],
            "bracket.gltf",
        ),
        (["-o", tmp_path / "g" / "o.glb", "--check"], [tmp_path / "g" / "o.glb"], "bracket.glb"),
    ]
    for args, expected, source in cases:
        result = run("apply", SAMPLES / source, "-r", "x:90", *args)
        assert result.code == 0, result.stderr
        for path in expected:
            assert path.is_file() and path.stat().st_size > 0, path
    assert temporaries(tmp_path) == []


@pytest.mark.render
def test_render_creates_its_folder(tmp_path, gl):
    picture = tmp_path / "pics" / "new" / "p.png"
    result = run("render", SAMPLES / "bracket.stl", "-r", "x:90", "-o", picture, "--size", "32")
    assert result.code == 0, result.stderr
    assert picture.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert temporaries(tmp_path) == []


# --------------------------------------------------------------------------- nothing lost on errors


def test_bad_input_in_place_is_untouched(tmp_path):
    bad = tmp_path / "bad.stl"
    content = b"solid x\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n"
    bad.write_bytes(content)
    assert_error(run("apply", bad, "-r", "x:90", "--in-place"), 3)
    assert bad.read_bytes() == content
    assert temporaries(tmp_path) == []


def test_bad_input_to_stdout_writes_nothing(tmp_path):
    result = run("apply", "-", "--from", "stl", "-r", "x:90", "-o", "-", input=b"\1" * 150)
    assert_error(result, 3)
    assert result.stdout_bytes == b""


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_one_bad_file_of_many_keeps_the_others(tmp_path, jobs):
    """--out-dir with a good and a bad input: the good one is written, exit 3, no temporaries."""
    good = tmp_path / "good.stl"
    good.write_bytes((SAMPLES / "bracket.stl").read_bytes())
    bad = tmp_path / "bad.stl"
    bad.write_bytes(b"not an stl at all, and long enough to not be a header" * 3)
    out = tmp_path / "out"
    out.mkdir()
    (out / "bad.stl").write_bytes(OLD)
    result = run("apply", good, bad, "-r", "x:90", "--out-dir", out, "--jobs", jobs)
    assert_error(result, 3)
    assert (out / "good.stl").stat().st_size == good.stat().st_size
    assert (out / "bad.stl").read_bytes() == OLD
    assert temporaries(tmp_path) == []


# --------------------------------------------------------------------------- SIGKILL


def _big_stl(path, facets=1_000_000):
    """A binary STL of ``facets`` random triangles (50 MB for a million)."""
    rng = np.random.default_rng(7)
    records = np.zeros(facets, dtype=[("f", "<f4", (12,)), ("a", "<u2")])
    records["f"] = rng.standard_normal((facets, 12), dtype=np.float32)
    path.write_bytes(b"big".ljust(80) + struct.pack("<I", facets) + records.tobytes())


def test_sigkill_leaves_old_or_complete_new_destination(tmp_path):
    src = tmp_path / "big.stl"
    _big_stl(src)
    reference = tmp_path / "reference.stl"
    assert run("apply", src, "-r", "x:90", "-o", reference).code == 0
    expected = reference.read_bytes()
    out = tmp_path / "out"
    out.mkdir()
    dest = out / "big.stl"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    argv = [sys.executable, "-m", "rotcli", "apply", str(src), "-r", "x:90", "-o", str(dest)]

    start = time.monotonic()
    subprocess.run(argv, env=env, check=True, capture_output=True)
    full = time.monotonic() - start
    assert dest.read_bytes() == expected

    rng = random.Random(11)
    # spread over the run, most after start-up (imports), where reading, rotating and writing happen
    moments = sorted(
        [rng.uniform(0.05, 0.4) * full for _ in range(2)] + [rng.uniform(0.4, 1.0) * full for _ in range(8)]
    )
    outcomes = {"old": 0, "new": 0}
    for moment in moments:
        dest.write_bytes(OLD)
        proc = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(moment)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        content = dest.read_bytes()
        assert content in (OLD, expected), f"partial destination after SIGKILL at {moment:.2f} s of {full:.2f} s"
        outcomes["old" if content == OLD else "new"] += 1
        for tmp in out.glob(".rotcli-*.tmp"):  # allowed after SIGKILL; cleared so each round starts clean
            tmp.unlink()
    assert sum(outcomes.values()) == len(moments)
    assert [p.name for p in out.iterdir()] == ["big.stl"]


def test_missing_input_with_an_existing_destination_is_exit_3(tmp_path):
    """The overwrite-the-input test must not trip over an input that does not exist."""
    dest = tmp_path / "old.glb"
    dest.write_bytes(b"old bytes")
    proc = subprocess.run(
        [sys.executable, "-m", "rotcli", "apply", str(tmp_path / "missing.glb"), "-r", "x:90", "-o", str(dest)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 3, proc.stderr
    assert proc.stderr.strip().splitlines() == [f"rotcli: error: {tmp_path / 'missing.glb'}: no such file"]
    assert dest.read_bytes() == b"old bytes"
