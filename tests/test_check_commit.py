"""Check before commit (issue 11 item 4): a failed ``--check`` or write leaves every destination as it was.

``apply --check`` verifies the finished temporary output (with its companions
already beside it) and renames it into place only when the check passes.
On failure -- a failed check, a full disk while companions are written --
the output keeps its old bytes or stays absent, companions (``.mtl``,
textures, ``.bin``) that were not there before are removed, replaced ones get
their old bytes back, and folders rotcli created are removed again.

To make a check fail honestly, the installed rotcli runs with a
``sitecustomize`` module that damages what a writer produces (one vertex of
an OBJ, one float of a streamed binary STL), exactly the kind of writer bug
``--check`` exists to catch. A real ``make`` drives it: a failed check must
fail the second ``make`` too.
"""

import os
import resource
import shutil
import subprocess
import sys
import textwrap

import pytest

from conftest import REPO, SAMPLES
from test_destinations import OLD

ROTCLI = os.path.join(os.path.dirname(sys.executable), "rotcli")

SITECUSTOMIZE = """
import os
import re

_damage = os.environ.get("ROTCLI_TEST_DAMAGE")
if _damage == "obj":
    import rotcli.formats.obj as _obj

    _rotate = _obj.rotate

    def rotate(*args, **kwargs):
        rotated = _rotate(*args, **kwargs)
        data = b"".join(bytes(piece) for piece in rotated.pieces)
        rotated.pieces = [re.sub(rb"(?m)^v [^\\r\\n]*", b"v 12345 0 0", data, count=1)]
        return rotated

    _obj.rotate = rotate

    class _MoveFirstVertex:
        def __init__(self, out):
            self.out, self.done = out, False

        def write(self, data):
            if not self.done:
                data, self.done = re.subn(rb"(?m)^v [^\\r\\n]*", b"v 12345 0 0", bytes(data), count=1)
            return self.out.write(data)

        def __getattr__(self, name):
            return getattr(self.out, name)

    import rotcli.formats.obj_stream as _obj_stream

    _write = _obj_stream.ObjStream.write_rotated

    def write_rotated(self, out, matrix):
        return _write(self, _MoveFirstVertex(out) if out is not None else None, matrix)

    _obj_stream.ObjStream.write_rotated = write_rotated
elif _damage == "stl-stream":
    import rotcli.formats.stl as _stl

    _write = _stl.BinaryStream.write_rotated

    class _FlipOneFloat:
        def __init__(self, out):
            self.out, self.seen = out, 0

        def write(self, data):
            data = bytearray(data)
            if self.seen <= 99 < self.seen + len(data):  # the exponent byte of the first vertex x
                data[99 - self.seen] ^= 0x40
            self.seen += len(data)
            return self.out.write(data)

    def write_rotated(self, out, matrix):
        return _write(self, _FlipOneFloat(out) if out is not None else None, matrix)

    _stl.BinaryStream.write_rotated = write_rotated
"""


@pytest.fixture
def damaged_env(tmp_path):
    """The environment for a rotcli whose OBJ or STL writer is damaged (pick with ROTCLI_TEST_DAMAGE)."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(SITECUSTOMIZE)
    return dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), str(site)]))


def _tree(folder):
    """Every file under ``folder`` with its bytes (temporaries included), or None when it is absent."""
    if not folder.exists():
        return None
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _make(tmp_path, env):
    return subprocess.run(
        ["make", "--no-print-directory", "-C", str(tmp_path)], env=env, capture_output=True, text=True
    )


def _makefile(tmp_path):
    """The README's rule shape: the target is rotcli's output, checked."""
    (tmp_path / "Makefile").write_text(
        textwrap.dedent(f"""\
        build/bracket-yup.obj: assets/bracket.obj
        \t{ROTCLI} apply $< -r zup-to-yup -o $@ --check
        """)
    )
    assets = tmp_path / "assets"
    shutil.copytree(SAMPLES, assets, ignore=shutil.ignore_patterns("*.py", "*.md"))


@pytest.mark.parametrize("before", ["absent", "old"])
def test_failed_check_fails_every_make_run_and_keeps_the_destination(tmp_path, damaged_env, before):
    _makefile(tmp_path)
    build = tmp_path / "build"
    if before == "old":  # an earlier build's output and companions
        (build / "textures").mkdir(parents=True)
        for name in ("bracket-yup.obj", "bracket.mtl", "textures/checker.png"):
            (build / name).write_bytes(OLD)
            os.utime(build / name, (946684800, 946684800))  # older than the asset: make rebuilds it
    found = _tree(build)
    env = dict(damaged_env, ROTCLI_TEST_DAMAGE="obj")
    for attempt in (1, 2):
        result = _make(tmp_path, env)
        assert result.returncode != 0, f"make run {attempt} passed:\n{result.stdout}{result.stderr}"
        errors = [line for line in result.stderr.splitlines() if line.startswith("rotcli: error: ")]
        assert len(errors) == 1 and "check failed: positions" in errors[0], result.stderr
        assert "error: build/bracket-yup.obj: check failed" in errors[0] and ".rotcli-" not in errors[0]
        assert "Traceback" not in result.stderr
        assert _tree(build) == found  # as rotcli found it: no output, no new companion, no temporary

    clean = dict(damaged_env, ROTCLI_TEST_DAMAGE="")
    assert _make(tmp_path, clean).returncode == 0
    assert (build / "bracket-yup.obj").read_bytes() != OLD
    assert (build / "bracket.mtl").read_bytes() == (SAMPLES / "bracket.mtl").read_bytes()
    again = _make(tmp_path, clean)
    assert again.returncode == 0 and "rotcli" not in again.stdout  # up to date: nothing ran


def test_failed_check_of_a_streamed_stl_keeps_the_old_bytes(tmp_path, damaged_env):
    src = tmp_path / "in.stl"
    src.write_bytes((SAMPLES / "bracket.stl").read_bytes())
    out = tmp_path / "out"
    out.mkdir()
    dest = out / "o.stl"
    dest.write_bytes(OLD)
    env = dict(damaged_env, ROTCLI_TEST_DAMAGE="stl-stream")
    result = subprocess.run(
        [ROTCLI, "apply", str(src), "-r", "x:90", "-o", str(dest), "--check", "--json"],
        env=env,
        capture_output=True,
        text=True,
    )
    assert result.returncode == 1, result.stderr
    assert result.stderr.startswith(f"rotcli: error: {dest}: check failed: positions")
    assert len(result.stderr.splitlines()) == 1
    assert '"passed": false' in result.stdout and '"written": []' in result.stdout
    assert _tree(out) == {"o.stl": OLD}


@pytest.mark.parametrize(
    "name, limit", [("bracket.obj", 100), ("bracket.gltf", 2000)], ids=["streamed-obj", "gltf-after-its-companions"]
)
def test_full_disk_while_writing_companions_leaves_the_folder_as_it_was(tmp_path, name, limit):
    """RLIMIT_FSIZE stops the 2.3 KB OBJ, or the 2.2 KB glTF after its 1.9 KB .bin and its texture were written."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_bytes(OLD)

    def set_limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    result = subprocess.run(
        [ROTCLI, "apply", str(SAMPLES / name), "-r", "x:90", "-o", str(out / "sub" / name)],
        capture_output=True,
        text=True,
        env=dict(os.environ, PYTHONPATH=str(REPO)),
        preexec_fn=set_limit,
    )
    assert result.returncode == 4, result.stderr
    assert result.stderr.startswith("rotcli: error: cannot write ") and "File too large" in result.stderr
    assert _tree(out) == {"keep.txt": OLD}
    assert not (out / "sub").exists()  # the folder rotcli created for it is gone again
