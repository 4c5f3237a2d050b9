"""Streamed OBJ (file or standard input in, file out): the bytes and errors of the in-memory path, in bounded memory."""

import os
import re
import subprocess
import sys
import tracemalloc

import numpy as np
import pytest

from conftest import assert_one_error_line, corpus_files, corpus_path, run
from rotcli.errors import InputError
from rotcli.formats import obj, obj_stream

SPECS = {
    "x90": ["-r", "x:90"],
    "general": ["-r", "x:37", "-r", "z:-12.5"],
    "identity": ["-r", "x:0"],
    "mirror-scale": ["-t", "mirror:1,2,-3", "-t", "scale:0.01", "-r", "y:15"],
}
PIVOTS = ["origin", "center", "centroid", "1.5,-2,3.25"]
ENCODINGS = {
    "utf-8": (b"", "utf-8"),
    "utf-8-bom": (b"\xef\xbb\xbf", "utf-8"),
    "utf-16-le": (b"\xff\xfe", "utf-16-le"),
    "utf-16-be": (b"\xfe\xff", "utf-16-be"),
}


def _numbers(rng, count):
    """Decimal numbers as exporters write them: exponents, zeros, -0, 17 digits, short ones."""
    values = rng.standard_normal(count) * 10.0 ** rng.integers(-6, 6, count)
    values[rng.random(count) < 0.1] = 0.0
    text = [repr(float(v)) for v in values]
    for k in np.flatnonzero(rng.random(count) < 0.05):
        text[k] = "-0"
    for k in np.flatnonzero(rng.random(count) < 0.1):
        text[k] = f"{values[k]:.6f}"
    return text


def _obj_text(vertices=300, seed=0, eol="\n", irregular=False, long_line=0):
    """An OBJ whose vertices repeat (centroid of distinct ones), with v/vn blocks split by other lines.

    ``irregular`` adds ``w``, vertex colours, comments after numbers, tabs,
    double spaces, indented keywords and blank lines; ``long_line`` adds a
    comment of that many characters in the middle.
    """
    rng = np.random.default_rng(seed)
    lines = ["# made by test_obj_stream: café ☃ 𝄞", "mtllib missing.mtl", "o thing"]
    numbers = _numbers(rng, 3 * vertices)
    normals = _numbers(rng, 3 * vertices)
    for i in range(vertices):
        x, y, z = numbers[3 * i : 3 * i + 3] if i % 7 else numbers[:3]  # every 7th repeats the first point
        line = f"v {x} {y} {z}"
        if irregular and i % 5 == 1:
            line = [
                f"v {x} {y} {z} 0.5",
                f"v {x} {y} {z} 0.25 0.5 1",
                f"v\t{x}  {y} {z}",
                f"  v {x} {y} {z} # c",
                f"v {x} {y} {z}\t",
            ][i % 25 // 5]
        lines.append(line)
        if i % 40 == 39:
            lines += ["g part", "vt 0.5 0.25", "usemtl m", ""]
        if long_line and i == vertices // 2:
            lines.append("# " + "long comment " * (long_line // 13))
    lines += [f"vn {' '.join(normals[3 * i : 3 * i + 3])}" for i in range(vertices)]
    if irregular:
        lines += ["vn 0 1 0 # up", "", "vn\t0 0 1"]
    lines += [f"f {i}//{i} {i + 1}//{i + 1} {i + 2}//{i + 2}" for i in range(1, vertices - 1, 3)]
    return eol.join(lines) + eol


def _encode(text, encoding):
    bom, codec = ENCODINGS[encoding]
    return bom + text.encode(codec)


def _in_memory(data, args):
    """The in-memory path's output and messages (standard input to standard output)."""
    return run("apply", "-", "--from", "obj", *args, "-o", "-", input=data)


@pytest.fixture
def small_pieces(monkeypatch):
    """Pieces of 512 bytes, so a test file spans dozens (and long lines cross several)."""
    monkeypatch.setattr(obj_stream.ObjStream, "PIECE", 512)


@pytest.fixture
def no_whole_reads(monkeypatch):
    """Make the in-memory reader fail, so that a test proves the run streamed."""
    import rotcli.formats
    import rotcli.ops.transform.apply as apply_module

    def refuse(*args, **kwargs):
        raise AssertionError("the streamed path must not read the whole file")

    monkeypatch.setattr(apply_module, "read_source", refuse)
    monkeypatch.setattr(rotcli.formats, "read_source", refuse)


@pytest.mark.parametrize(
    "variant",
    [
        {},
        {"eol": "\r\n"},
        {"irregular": True},
        {"long_line": 3000},
        {"irregular": True, "eol": "\r\n"},
    ],
)
@pytest.mark.parametrize("encoding", sorted(ENCODINGS))
@pytest.mark.parametrize("pivot", PIVOTS)
@pytest.mark.parametrize("spec", sorted(SPECS))
def test_streamed_equals_in_memory(tmp_path, small_pieces, spec, pivot, encoding, variant):
    data = _encode(_obj_text(**variant), encoding)
    args = [*SPECS[spec], "--pivot", pivot]
    want = _in_memory(data, args)
    assert want.code == 0, want.stderr
    src = tmp_path / "in.obj"
    src.write_bytes(data)
    out = tmp_path / "out.obj"
    streamed = run("apply", src, *args, "-o", out, "--json")
    assert streamed.code == 0, streamed.stderr
    assert out.read_bytes() == want.stdout_bytes
    assert '"faces": 100' in streamed.stdout_bytes.decode()
    if spec == "identity" and pivot == "origin":
        assert out.read_bytes() == data


@pytest.mark.parametrize("pivot", PIVOTS)
@pytest.mark.parametrize("encoding", ["utf-8", "utf-16-le"])
def test_standard_input_streams_into_a_file(tmp_path, monkeypatch, pivot, encoding):
    data = _encode(_obj_text(irregular=True), encoding)
    args = ["-r", "y:-71", "--pivot", pivot]
    want = _in_memory(data, args)
    assert want.code == 0, want.stderr
    import rotcli.formats
    import rotcli.ops.transform.apply as apply_module

    monkeypatch.setattr(obj_stream.ObjStream, "PIECE", 512)
    monkeypatch.setattr(apply_module, "read_source", None)  # the in-memory reader is not called
    monkeypatch.setattr(rotcli.formats, "read_source", None)
    out = tmp_path / "out.obj"
    streamed = run("apply", "-", "--from", "obj", *args, "-o", out, input=data)
    assert streamed.code == 0, streamed.stderr
    assert out.read_bytes() == want.stdout_bytes
    assert os.listdir(tmp_path) == ["out.obj"]  # the spool of a two-pass run is anonymous


def test_streams_without_reading_the_file_whole(tmp_path, small_pieces, no_whole_reads):
    src = tmp_path / "in.obj"
    src.write_bytes(_obj_text().encode())
    for pivot in PIVOTS:
        result = run("apply", src, "-r", "x:37", "--pivot", pivot, "-o", tmp_path / "o.obj", "--json")
        assert result.code == 0, result.stderr
        assert '"vertices": 300' in result.stdout_bytes.decode()


@pytest.mark.parametrize("rel", corpus_files("obj/**/*.obj"))
def test_corpus_streamed_equals_in_memory(tmp_path, small_pieces, rel):
    src = corpus_path(rel)
    args = ["-r", "y:90", "-r", "x:-33", "--pivot", "centroid"]
    want = _in_memory(src.read_bytes(), args)
    out = tmp_path / "out" / "o.obj"
    result = run("apply", src, *args, "-o", out)
    assert result.code == want.code
    if want.code:
        assert result.stderr == want.stderr.replace("<stdin>", str(src))
        assert not out.parent.exists() or os.listdir(out.parent) == []
    else:
        assert out.read_bytes() == want.stdout_bytes


def test_companions_are_copied_beside_a_streamed_output(tmp_path, no_whole_reads):
    src = corpus_path("obj/capsule/capsule.obj")
    out = tmp_path / "elsewhere" / "turned.obj"
    result = run("apply", src, "-r", "x:90", "-o", out, "--json")
    assert result.code == 0, result.stderr
    assert sorted(os.listdir(out.parent)) == ["capsule.mtl", "capsule0.jpg", "turned.obj"]
    assert (out.parent / "capsule0.jpg").read_bytes() == (src.parent / "capsule0.jpg").read_bytes()
    assert str(out.parent / "capsule.mtl") in result.stdout_bytes.decode()


def _with_lines(text, problems):
    """``text`` with line ``k`` (1-based) replaced for each ``k: line`` in ``problems``."""
    lines = text.split("\n")
    for k, line in problems.items():
        lines[k - 1] = line
    return "\n".join(lines)


# Problems placed so that the first piece's is not the one the whole-file reading reports.
_PROBLEMS = {
    "malformed": ({20: "v 1 2"}, "line 20: expected 3 numbers after 'v', got 'v 1 2'"),
    "range": ({20: "v 1 2 1e999"}, "line 20: number out of float64 range"),
    "malformed-beats-range": ({10: "v 1 2 1e999", 280: "vn 1 x 3"}, "line 280: expected 3 numbers after 'vn'"),
    "nul-beats-malformed": ({10: "v 1 2", 400: "# \x00"}, "contains NUL bytes"),
    "first-malformed-wins": ({30: "v 1", 250: "v 2"}, "line 30: expected 3 numbers after 'v', got 'v 1'"),
}


@pytest.mark.parametrize("encoding", ["utf-8", "utf-16-be"])
@pytest.mark.parametrize("problem", sorted(_PROBLEMS))
def test_errors_are_the_in_memory_ones(tmp_path, small_pieces, problem, encoding):
    lines, message = _PROBLEMS[problem]
    data = _encode(_with_lines(_obj_text(), lines), encoding)
    want = _in_memory(data, ["-r", "x:30"])
    assert_one_error_line(want, 3)
    assert message in want.stderr
    src = tmp_path / "in.obj"
    src.write_bytes(data)
    out = tmp_path / "out" / "o.obj"
    for pivot in ("origin", "center", "centroid"):
        result = run("apply", src, "-r", "x:30", "--pivot", pivot, "-o", out)
        assert result.stderr == want.stderr.replace("<stdin>", str(src))
        assert result.code == 3
        assert not out.parent.exists() or os.listdir(out.parent) == []


def test_decoding_errors_across_pieces(tmp_path, small_pieces):
    text = _obj_text().encode("utf-16-le")
    # a lone high surrogate where a piece ends, and an odd final byte
    for bad in (text[:1022] + b"\x00\xd8" + text[1022:], b"\x00" + text):
        data = b"\xff\xfe" + bad
        want = _in_memory(data, ["-r", "x:30"])
        assert_one_error_line(want, 3)
        assert "not valid UTF-16-LE text" in want.stderr
        src = tmp_path / "in.obj"
        src.write_bytes(data)
        result = run("apply", src, "-r", "x:30", "--pivot", "center", "-o", tmp_path / "o.obj")
        assert result.stderr == want.stderr.replace("<stdin>", str(src))
    # a surrogate pair cut by the piece boundary is not an error
    pair = "🙂".encode("utf-16-le")
    data = b"\xff\xfe" + text[:1020] + "# ".encode("utf-16-le") + pair + text[1020:]
    assert len(b"\xff\xfe" + text[:1022]) % 512 == 0
    src.write_bytes(data)
    result = run("apply", src, "-r", "x:30", "-o", tmp_path / "o.obj")
    assert result.code == 0, result.stderr
    assert (tmp_path / "o.obj").read_bytes() == _in_memory(data, ["-r", "x:30"]).stdout_bytes


def test_no_vertices_and_empty_files(tmp_path):
    for data in (b"", b"\xff\xfe", b"# nothing\nf 1 2 3\n"):
        src = tmp_path / "in.obj"
        src.write_bytes(data)
        want = _in_memory(data, ["-r", "x:30"])
        result = run("apply", src, "-r", "x:30", "-o", tmp_path / "o.obj")
        assert result.code == want.code == 3
        assert result.stderr == want.stderr.replace("<stdin>", str(src))


def test_file_that_changes_while_read_is_an_input_error(tmp_path):
    src = tmp_path / "in.obj"
    data = _obj_text().encode()
    for change in ("append", "rewrite", "replace"):
        src.write_bytes(data)
        stream = obj.open_stream(src)
        stream.extreme_positions()  # the first pass (for a pivot)
        if change == "append":
            with open(src, "ab") as handle:
                handle.write(b"v 9 9 9\n")
        elif change == "rewrite":
            src.write_bytes(data.replace(b"v ", b"v  ", 1))
        else:
            (tmp_path / "new.obj").write_bytes(data)
            os.replace(tmp_path / "new.obj", src)
        with pytest.raises(InputError, match=re.escape("in.obj: the file changed while it was read")):
            stream.write_rotated(None, np.eye(4))


def test_file_that_grows_during_the_pass_is_an_input_error(tmp_path, small_pieces):
    src = tmp_path / "in.obj"
    src.write_bytes(_obj_text().encode())
    stream = obj.open_stream(src)
    pieces = stream._layouts(spool=False)
    next(pieces)
    with open(src, "ab") as handle:
        handle.write(b"v 9 9 9\n")
    with pytest.raises(InputError, match="changed while it was read"):
        list(pieces)


@pytest.mark.filterwarnings("ignore:.*mtllib 'missing.mtl' not found")
def test_peak_memory_is_bounded_by_the_piece(tmp_path, monkeypatch):
    monkeypatch.setattr(obj_stream.ObjStream, "PIECE", 1 << 16)
    src = tmp_path / "in.obj"
    src.write_bytes(_obj_text(vertices=40000, irregular=True).encode())
    assert src.stat().st_size > 3_000_000
    stream = obj.open_stream(src)
    matrix = np.eye(4)
    matrix[:3, :3] = [[0.6, -0.8, 0], [0.8, 0.6, 0], [0, 0, 1]]
    with open(tmp_path / "out.obj", "wb") as out:
        tracemalloc.start()
        stream.extreme_positions()
        stream.write_rotated(out, matrix)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    assert peak < 2_000_000  # the in-memory path holds the text and several copies of it
    assert stream.counts == {"vertices": 40000, "faces": 13333, "normals": 40002}


def test_pipeline_from_standard_input_through_the_installed_rotcli(tmp_path):
    """A 3 MB OBJ piped into rotcli (pieces of the real size), with and without a problem in a late piece."""
    text = _obj_text(vertices=40000, irregular=True)
    out = tmp_path / "o.obj"
    command = [sys.executable, "-m", "rotcli", "apply", "-", "--from", "obj", "-r", "z:90", "--pivot", "center"]
    good = subprocess.run([*command, "-o", out], input=text.encode(), capture_output=True, timeout=120)
    assert good.returncode == 0, good.stderr
    want = subprocess.run([*command, "-o", "-"], input=text.encode(), capture_output=True, timeout=120)
    assert out.read_bytes() == want.stdout
    out.unlink()
    bad = _with_lines(text, {5: "v 1 2 1e999", 45000: "vn 1 2"}).encode()
    failed = subprocess.run([*command, "-o", out], input=bad, capture_output=True, timeout=120)
    assert failed.returncode == 3
    assert failed.stderr.decode() == "rotcli: error: <stdin>: line 45000: expected 3 numbers after 'vn', got 'vn 1 2'\n"
    assert os.listdir(tmp_path) == []
