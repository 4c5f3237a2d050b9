"""Termination signals during ``apply`` (issue 11 item 3): temporaries removed, exit 128 + N.

Each test runs the installed rotcli on a 50 MB binary STL and sends a real
signal at a moment when a ``.rotcli-*.tmp`` file exists (polled in the output
folder): the streamed path, the in-memory path (``--pivot centroid``) and a
``--jobs 2`` batch, where the parent must cancel the pending files and stop
its workers before it exits. Only SIGKILL may leave a temporary
(tests/test_destinations.py).
"""

import os
import signal
import subprocess
import sys
import time

import pytest

from conftest import REPO, run
from test_destinations import OLD, _big_stl

ENV = dict(os.environ, PYTHONPATH=str(REPO))
ROTCLI = [sys.executable, "-m", "rotcli"]
SIGNALS = [signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT]


def _temporaries(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(".rotcli-"))


def _wait_for_temporary(proc, folder, timeout=60.0):
    """Poll until a temporary appears in ``folder`` (True) or the process ends first (False)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            return False
        if any(name.endswith(".tmp") for name in _temporaries(folder)):
            return True
        time.sleep(0.001)
    raise AssertionError("no temporary appeared")


@pytest.fixture(scope="module")
def big(tmp_path_factory):
    """A 1,000,000-facet binary STL and its rotation by x:90."""
    folder = tmp_path_factory.mktemp("big")
    src = folder / "big.stl"
    _big_stl(src)
    reference = folder / "reference.stl"
    assert run("apply", src, "-r", "x:90", "-o", reference).code == 0
    return src, reference.read_bytes()


def _interrupted(proc, signum):
    # communicate() waits for the end of stderr too: a worker left running would keep it open
    stderr = proc.communicate(timeout=60)[1].decode()
    assert proc.returncode == 128 + signum, stderr
    assert stderr.splitlines() == [f"rotcli: error: interrupted by {signal.Signals(signum).name}"], stderr


@pytest.mark.parametrize("signum", SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_signal_during_streamed_apply_removes_the_temporary(tmp_path, big, signum):
    src, _ = big
    out = tmp_path / "out"
    out.mkdir()
    dest = out / "big.stl"
    dest.write_bytes(OLD)
    proc = subprocess.Popen(
        [*ROTCLI, "apply", str(src), "-r", "x:90", "-o", str(dest)],
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    assert _wait_for_temporary(proc, out), "finished before the signal"
    proc.send_signal(signum)
    _interrupted(proc, signum)
    assert _temporaries(out) == []
    assert dest.read_bytes() == OLD


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP], ids=lambda s: signal.Signals(s).name)
def test_signal_during_in_memory_apply_removes_the_temporary(tmp_path, big, signum):
    """--pivot centroid takes the in-memory path: the whole file is rotated, then written in one go."""
    src, _ = big
    out = tmp_path / "out"
    out.mkdir()
    dest = out / "big.stl"
    dest.write_bytes(OLD)
    argv = [*ROTCLI, "apply", str(src), "-r", "x:90", "--pivot", "centroid", "-o", str(dest)]
    for _ in range(3):  # the write is short: try again if the signal came too late
        proc = subprocess.Popen(argv, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        caught = _wait_for_temporary(proc, out)
        if caught:
            proc.send_signal(signum)
        stderr = proc.communicate(timeout=60)[1].decode()
        code = proc.returncode
        assert _temporaries(out) == []
        if code == 0:
            assert dest.read_bytes() != OLD and os.path.getsize(dest) == os.path.getsize(src)
            dest.write_bytes(OLD)
            continue
        assert code == 128 + signum, stderr
        assert stderr.splitlines() == [f"rotcli: error: interrupted by {signal.Signals(signum).name}"]
        assert dest.read_bytes() == OLD
        return
    pytest.fail("the signal never arrived while the output was being written")


def _batch(tmp_path, count=6, facets=200_000):
    srcs = []
    first = tmp_path / "in0.stl"
    _big_stl(first, facets)
    for index in range(count):
        src = tmp_path / f"in{index}.stl"
        if index:
            os.link(first, src)
        srcs.append(src)
    reference = tmp_path / "reference.stl"
    assert run("apply", first, "-r", "x:90", "-o", reference).code == 0
    out = tmp_path / "out"
    out.mkdir()
    for src in srcs:
        (out / src.name).write_bytes(OLD)
    return srcs, out, reference.read_bytes()


@pytest.mark.parametrize("to_group", [False, True], ids=["SIGTERM-to-rotcli", "SIGINT-to-group"])
def test_signal_cancels_a_jobs_batch_and_stops_its_workers(tmp_path, to_group):
    """``--jobs 2``: CI cancellation (SIGTERM to rotcli alone) and Ctrl-C (SIGINT to the whole process group)."""
    srcs, out, expected = _batch(tmp_path)
    signum = signal.SIGINT if to_group else signal.SIGTERM
    proc = subprocess.Popen(
        [*ROTCLI, "apply", *map(str, srcs), "-r", "x:90", "--out-dir", str(out), "--jobs", "2"],
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    try:
        assert _wait_for_temporary(proc, out), "finished before the signal"
        if to_group:
            os.killpg(proc.pid, signum)
        else:
            proc.send_signal(signum)
        _interrupted(proc, signum)
        with pytest.raises(ProcessLookupError):  # no worker outlives rotcli
            os.killpg(proc.pid, 0)
    finally:
        try:  # whatever failed, leave no process behind
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    assert _temporaries(out) == []
    contents = [(out / src.name).read_bytes() for src in srcs]
    assert all(content in (OLD, expected) for content in contents)
    assert contents[-2:] == [OLD, OLD], "pending files were not cancelled"
