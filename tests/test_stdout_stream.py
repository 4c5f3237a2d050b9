"""``apply -o -`` writes as it goes: the bytes of the file output, the memory of the file output (issue 22 item 3).

The CLI runs in a subprocess (the installed rotcli); :class:`rotcli.ops.transform.apply.Forward`,
the handle that stands for standard output, is also tested on its own.
"""

import io
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from conftest import REPO, SAMPLES, corpus_path
from rotcli.errors import OutputError
from rotcli.ops.transform.apply import Forward

ENV = dict(os.environ, PYTHONPATH=str(REPO))
ROTCLI = [sys.executable, "-m", "rotcli"]

CASES = {
    "stl-binary": ("bracket.stl", []),
    "stl-ascii": ("bracket_ascii.stl", []),
    "stl-ascii-irregular": ("corpus:stl/HalfDonut.stl", []),  # the stream starts over on the in-memory path
    "obj": ("bracket.obj", []),
    "glb-node": ("bracket.glb", []),
    "glb-bake": ("bracket.glb", ["--mode", "bake"]),
    "gltf-node": ("bracket.gltf", []),
    "gltf-embedded": ("corpus:gltf/TextureCoordinateTest-embedded/TextureCoordinateTest.gltf", ["--mode", "bake"]),
}


def _input(name):
    return corpus_path(name.removeprefix("corpus:")) if name.startswith("corpus:") else SAMPLES / name


def rotcli(*args, **kwargs):
    return subprocess.run([*ROTCLI, *map(str, args)], capture_output=True, env=ENV, timeout=300, **kwargs)


@pytest.mark.parametrize("label", sorted(CASES))
@pytest.mark.parametrize("pivot", ["origin", "center"])
def test_stdout_is_byte_identical_to_the_file_output(tmp_path, label, pivot):
    name, options = CASES[label]
    source = _input(name)
    target = tmp_path / f"out{source.suffix}"
    to_file = rotcli("apply", source, "-r", "x:90", "-r", "z:30", "--pivot", pivot, *options, "-o", target)
    assert to_file.returncode == 0, to_file.stderr
    to_stdout = rotcli("apply", source, "-r", "x:90", "-r", "z:30", "--pivot", pivot, *options, "-o", "-")
    assert to_stdout.returncode == 0, to_stdout.stderr
    assert to_stdout.stdout == target.read_bytes()
    assert b"Traceback" not in to_stdout.stderr


def test_obj_from_standard_input_to_standard_output_is_the_file_output(tmp_path):
    data = (SAMPLES / "bracket.obj").read_bytes()
    target = tmp_path / "out.obj"
    assert rotcli("apply", "-", "--from", "obj", "-r", "y:90", "-o", target, input=data).returncode == 0
    piped = rotcli("apply", "-", "--from", "obj", "-r", "y:90", "-o", "-", input=data)
    assert piped.returncode == 0, piped.stderr
    assert piped.stdout == target.read_bytes()


def _peak_child_mib(argv, stdout_path):
    """Peak RSS (MiB) of ``argv`` run in a fresh parent, so that no other child counts."""
    script = (
        "import resource, subprocess, sys\n"
        "with open(sys.argv[1], 'wb') as out:\n"
        "    code = subprocess.run(sys.argv[2:], stdout=out).returncode\n"
        "print(code, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script, str(stdout_path), *map(str, argv)],
        capture_output=True,
        env=ENV,
        text=True,
        timeout=300,
    )
    code, peak = done.stdout.split()
    assert code == "0", done.stderr
    return float(peak)


def test_a_streamed_stl_to_stdout_costs_the_memory_of_a_file(tmp_path):
    """A 40 MB binary STL: the in-memory path held input and output (+80 MB), the stream holds chunks."""
    facets = 800_000
    rng = np.random.default_rng(5)
    records = np.zeros(facets, dtype=[("normal", "<f4", 3), ("corners", "<f4", (3, 3)), ("attr", "<u2")])
    records["corners"] = rng.random((facets, 3, 3), dtype=np.float32)
    source = tmp_path / "big.stl"
    source.write_bytes(b"\0" * 80 + np.uint32(facets).tobytes() + records.tobytes())
    target = tmp_path / "out.stl"
    file_peak = _peak_child_mib([*ROTCLI, "apply", source, "-r", "x:90", "-o", target], tmp_path / "none")
    stdout_peak = _peak_child_mib([*ROTCLI, "apply", source, "-r", "x:90", "-o", "-"], tmp_path / "piped.stl")
    assert (tmp_path / "piped.stl").read_bytes() == target.read_bytes()
    assert stdout_peak <= 1.25 * file_peak + 5, (stdout_peak, file_peak)
    assert stdout_peak < file_peak + 0.5 * source.stat().st_size / 2**20, (stdout_peak, file_peak)


def test_forward_passes_writes_on_and_answers_where_it_is():
    target = io.BytesIO()
    forward = Forward(target, "in.stl")
    forward.write(b"abc")
    forward.write(memoryview(b"de"))
    assert forward.tell() == forward.seek(0, io.SEEK_END) == 5
    with pytest.raises(OutputError, match=re.escape("in.stl")):
        forward.seek(0)  # not a stream that may start over
    forward.finish()
    assert target.getvalue() == b"abcde"


def test_forward_starting_over_passes_on_only_what_follows_the_bytes_already_sent():
    target = io.BytesIO()
    forward = Forward(target, "in.stl", rewinds=True)
    forward.write(b"solid x\nfacet")
    forward.seek(0)
    forward.truncate()
    forward.write(b"solid x\nfa")
    assert forward.tell() == 10
    forward.write(b"cet normal 0 0 1\nendsolid x\n")
    forward.finish()
    assert target.getvalue() == b"solid x\nfacet normal 0 0 1\nendsolid x\n"


@pytest.mark.parametrize("rewritten", [b"solid y\nfacet and more", b"solid"])
def test_forward_refuses_a_start_over_that_differs_or_stays_shorter(rewritten):
    forward = Forward(io.BytesIO(), "in.stl", rewinds=True)
    forward.write(b"solid x\nfacet")
    forward.seek(0)
    with pytest.raises(OutputError, match="start over"):
        forward.write(rewritten)
        forward.finish()
