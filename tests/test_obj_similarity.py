"""OBJ under mirrors and scales: ``f`` references reversed after the first, ``vn`` by the normal matrix.

Checked against the text itself (every other byte kept) and against trimesh's reading
of the output (closed meshes stay outward: positive volume, scaled by s³).
"""

import subprocess
import sys

import numpy as np
import pytest
import trimesh

from conftest import SAMPLES, run
from rotcli.formats.obj_layout import reversed_faces


@pytest.mark.parametrize(
    "line, turned",
    [
        (b"f 1 2 3", b"f 1 3 2"),
        (b"f 1/1/1 2/2/2 3/3/3 4/4/4\r", b"f 1/1/1 4/4/4 3/3/3 2/2/2\r"),
        (b"  f  1//1\t2//2  3//3 # a comment", b"  f  1//1\t3//3  2//2 # a comment"),
        (b"f -3 -2 -1 5 6", b"f -3 6 5 -1 -2"),
        (b"l 1 2 3", b"l 1 2 3"),
        (b"p 1 2", b"p 1 2"),
        (b"fo 1 2 3", b"fo 1 2 3"),
        (b"# f 1 2 3", b"# f 1 2 3"),
    ],
)
def test_reversed_faces_moves_tokens_only(line, turned):
    assert reversed_faces(line + b"\n") == turned + b"\n"
    assert reversed_faces(line) == turned  # the last line without its line ending


@pytest.mark.parametrize(
    "spec, volume", [("mirror:x", 1.0), ("mirror:-1,2,0.5", 1.0), ("scale:0.01", 1e-6), ("mirror:z scale:10", 1e3)]
)
def test_closed_obj_stays_outward_and_other_lines_stay(tmp_path, spec, volume):
    src = SAMPLES / "bracket.obj"
    out = tmp_path / "bracket.obj"
    args = [a for s in spec.split() for a in ("-t", s)]
    result = run("apply", src, *args, "-o", out, "--check")
    assert result.code == 0, result.stderr
    before_lines = src.read_bytes().split(b"\n")
    after_lines = out.read_bytes().split(b"\n")
    assert len(after_lines) == len(before_lines)
    for a, b in zip(before_lines, after_lines, strict=True):
        if a.startswith(b"f "):
            assert b == reversed_faces(a) if "mirror" in spec else b == a
        elif not a.startswith((b"v ", b"vn ")):
            assert a == b
    before, after = trimesh.load(src, force="mesh"), trimesh.load(out, force="mesh")
    for mesh in (before, after):
        mesh.merge_vertices(merge_tex=True, merge_norm=True)  # weld the UV seams
    assert before.is_watertight and after.is_watertight and after.volume > 0
    np.testing.assert_allclose(after.volume, before.volume * volume, rtol=1e-9)
    normals = np.array([[float(x) for x in line.split()[1:4]] for line in after_lines if line.startswith(b"vn ")])
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-12)


def test_a_mirror_written_without_reversing_faces_fails_the_check(tmp_path):
    from rotcli.errors import CheckFailed
    from rotcli.ops.transform.check import verify_rotation

    src = SAMPLES / "bracket.obj"
    out = tmp_path / "b.obj"
    assert run("apply", src, "-t", "mirror:y", "-o", out).code == 0
    unreversed = b"\n".join(
        reversed_faces(line) if line.startswith(b"f ") else line for line in out.read_bytes().split(b"\n")
    )  # reversing twice undoes it
    out.write_bytes(unreversed)
    with pytest.raises(CheckFailed, match="winding") as caught:
        verify_rotation(src, out, np.diag([1.0, -1.0, 1.0, 1.0]))
    assert {"winding", "faces"} <= set(caught.value.report["failed"])


def test_mirror_through_the_installed_rotcli_from_standard_input(tmp_path):
    data = (SAMPLES / "bracket.obj").read_bytes()
    piped = subprocess.run(
        [sys.executable, "-m", "rotcli", "apply", "-", "--from", "obj", "-t", "mirror:x", "-o", "-"],
        input=data,
        capture_output=True,
        timeout=120,
    )
    assert piped.returncode == 0
    out = tmp_path / "f.obj"
    assert run("apply", SAMPLES / "bracket.obj", "-t", "mirror:x", "-o", out).code == 0
    assert piped.stdout == out.read_bytes()
