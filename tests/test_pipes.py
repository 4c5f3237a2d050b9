"""Standard output in pipelines: every write checked, a closed pipe ends rotcli at once (issue 11 items 1-2).

Everything runs the installed rotcli in a subprocess, as shells and make run it:

- a file size limit (``RLIMIT_FSIZE``, set in the child; Python ignores
  SIGXFSZ, so the write fails with EFBIG after a short count) on the file that
  standard output points to: exit 4 and one ``rotcli: error: -: cannot write``
  line, for every command and output path that writes to standard output;
- a pipe whose reader has gone (closed before rotcli writes, or after reading
  the first 100 bytes as ``head -c 100`` does): exit 141, nothing on stderr
  (also with --debug), and no further work.
"""

import json
import os
import resource
import subprocess
import sys

import pytest

from conftest import REPO, SAMPLES, corpus_path, run

ENV = dict(os.environ, PYTHONPATH=str(REPO))
ROTCLI = [sys.executable, "-m", "rotcli"]
BIG_STL = "stl/1002_tray_bottom.STL"  # 1.3 MB: far more than a pipe holds
GOLDEN = REPO / "tests" / "golden" / "bracket_y90_iso.png"


def _stdout_commands():
    """(label, argv) for every way rotcli writes to standard output."""
    stl, ascii_stl, obj, glb = (SAMPLES / n for n in ("bracket.stl", "bracket_ascii.stl", "bracket.obj", "bracket.glb"))
    return [
        ("apply-stl-binary", ["apply", stl, "-r", "x:90", "-o", "-"]),
        ("apply-stl-ascii", ["apply", ascii_stl, "-r", "x:90", "-o", "-"]),
        ("apply-stdin-stl", ["apply", "-", "--from", "stl", "-r", "x:90", "-o", "-"]),
        ("apply-obj", ["apply", obj, "-r", "x:90", "-o", "-"]),
        ("apply-glb", ["apply", glb, "-r", "x:90", "-o", "-"]),
        ("apply-glb-bake", ["apply", glb, "-r", "x:90", "--mode", "bake", "-o", "-"]),
        (
            "apply-gltf",
            ["apply", "gltf/TextureCoordinateTest-embedded/TextureCoordinateTest.gltf", "-r", "x:90", "-o", "-"],
        ),
        # eight records of ~500 bytes: half of them is more than one 1 KB output file
        ("apply-json", ["apply", "COPIES", "-r", "x:90", "--out-dir", "OUT", "--json"]),
        ("apply-dry-run", ["apply", stl, "-r", "x:90", "--dry-run"]),
        ("apply-dry-run-json", ["apply", stl, "-r", "x:90", "--dry-run", "--json"]),
        ("matrix", ["matrix", "x:90"]),
        ("matrix-json", ["matrix", "x:90", "--format", "json"]),
        ("matrix-gltf", ["matrix", "x:90", "--format", "gltf"]),
        ("explain", ["explain", "x:90"]),
        ("explain-json", ["explain", "x:90", "--json"]),
        ("info", ["info", stl]),
        ("info-json", ["info", obj, "--json"]),
        ("help", ["apply", "--help"]),
        ("version", ["--version"]),
        ("compare-json", ["compare", GOLDEN, GOLDEN, "--json"]),
    ]


COMMANDS = dict(_stdout_commands())


def _argv(label, tmp_path):
    argv = []
    for item in COMMANDS[label]:
        arg = str(item)
        if arg == "COPIES":
            for index in range(8):
                copy = tmp_path / f"in{index}.stl"
                copy.write_bytes((SAMPLES / "bracket.stl").read_bytes())
                argv.append(str(copy))
            continue
        if arg.startswith("gltf/"):
            arg = str(corpus_path(arg))
        argv.append(arg.replace("OUT", str(tmp_path / "out")))
    return argv


def _stdin(label):
    return (SAMPLES / "bracket.stl").read_bytes() if label == "apply-stdin-stl" else b""


def _limit(size):
    def set_limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))

    return set_limit


@pytest.mark.parametrize("label", sorted(COMMANDS))
def test_short_write_to_stdout_is_exit_4(tmp_path, label):
    argv = _argv(label, tmp_path)
    full = subprocess.run([*ROTCLI, *argv], input=_stdin(label), env=ENV, capture_output=True, cwd=tmp_path)
    assert full.returncode == 0, full.stderr
    assert len(full.stdout) > 1
    limit = len(full.stdout) // 2  # the output cannot fit: a short write, then EFBIG
    target = tmp_path / "stdout.bin"
    with open(target, "wb") as stdout:
        result = subprocess.run(
            [*ROTCLI, *argv],
            input=_stdin(label),
            stdout=stdout,
            stderr=subprocess.PIPE,
            env=ENV,
            cwd=tmp_path,
            preexec_fn=_limit(limit),
        )
    stderr = result.stderr.decode()
    assert result.returncode == 4, (label, result.returncode, stderr)
    errors = [line for line in stderr.splitlines() if not line.startswith("rotcli: warning: ")]
    assert errors == ["rotcli: error: -: cannot write: File too large"], stderr
    assert target.stat().st_size == limit  # what fitted went out; the rest was reported, not dropped


def test_streamed_output_file_over_the_size_limit_is_exit_4_and_leaves_nothing(tmp_path):
    """The streaming writer (binary STL to a file) under the same limit: exit 4, no partial file, no temporary."""
    src = corpus_path(BIG_STL)
    out = tmp_path / "out"
    out.mkdir()
    result = subprocess.run(
        [*ROTCLI, "apply", str(src), "-r", "x:90", "-o", str(out / "o.stl")],
        env=ENV,
        capture_output=True,
        preexec_fn=_limit(100_000),
    )
    assert result.returncode == 4, result.stderr
    assert result.stderr.decode().splitlines() == [f"rotcli: error: cannot write {out / 'o.stl'}: File too large"]
    assert list(out.iterdir()) == []


# --------------------------------------------------------------------------- broken pipes


def _closed_pipe():
    """A pipe's write end whose read end is already closed: every write gets EPIPE."""
    read_end, write_end = os.pipe()
    os.close(read_end)
    return write_end


@pytest.mark.parametrize("debug", [False, True])
@pytest.mark.parametrize("label", sorted(COMMANDS))
def test_closed_pipe_is_exit_141_with_nothing_on_stderr(tmp_path, label, debug):
    argv = _argv(label, tmp_path)
    write_end = _closed_pipe()
    try:
        result = subprocess.run(
            [*ROTCLI, *(["--debug"] if debug else []), *argv],
            input=_stdin(label),
            stdout=write_end,
            stderr=subprocess.PIPE,
            env=ENV,
            cwd=tmp_path,
        )
    finally:
        os.close(write_end)
    stderr = result.stderr.decode()
    assert result.returncode == 141, (label, result.returncode, stderr)
    assert [line for line in stderr.splitlines() if not line.startswith("rotcli: warning: ")] == [], stderr


@pytest.mark.parametrize("debug", [False, True])
def test_reader_that_stops_after_100_bytes_ends_rotcli_with_141(tmp_path, debug):
    """``rotcli apply big.stl -o - | head -c 100``."""
    src = corpus_path(BIG_STL)
    proc = subprocess.Popen(
        [*ROTCLI, *(["--debug"] if debug else []), "apply", str(src), "-r", "x:90", "-o", "-"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=ENV,
    )
    head = proc.stdout.read(100)
    proc.stdout.close()
    stderr = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 141, stderr
    assert stderr == ""
    assert len(head) == 100 and head.startswith(b"solid ")  # an ASCII STL: the solid line comes first


def test_closed_pipe_stops_the_batch(tmp_path):
    """No further work: the first --json record cannot be written, so the second file is never rotated."""
    inputs = []
    for name in ("a.stl", "b.stl", "c.stl"):
        (tmp_path / name).write_bytes((SAMPLES / "bracket.stl").read_bytes())
        inputs.append(str(tmp_path / name))
    out = tmp_path / "out"
    write_end = _closed_pipe()
    try:
        result = subprocess.run(
            [*ROTCLI, "apply", *inputs, "-r", "x:90", "--out-dir", str(out), "--json"],
            stdout=write_end,
            stderr=subprocess.PIPE,
            env=ENV,
        )
    finally:
        os.close(write_end)
    assert result.returncode == 141, result.stderr
    assert result.stderr == b""
    assert sorted(p.name for p in out.iterdir()) == ["a.stl"]


def test_in_process_main_still_writes_to_a_captured_stdout():
    """Callers whose sys.stdout has no file descriptor (CliRunner, notebooks) keep their stream."""
    result = run("matrix", "x:90", "--format", "json")
    assert result.code == 0
    assert json.loads(result.stdout) == [[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]]
