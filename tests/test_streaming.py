"""Streamed binary STL (file in, file out): the same bytes and checks as the in-memory path, in bounded memory."""

import itertools
import os
import struct
import tracemalloc

import numpy as np
import pytest

from conftest import assert_one_error_line, corpus_files, corpus_path, run
from rotcli.core.matrix import signed_permutation
from rotcli.errors import InputError
from rotcli.formats import stl, stl_ascii, stl_records

SPECS = {
    "x90": ["-r", "x:90"],
    "general": ["-r", "x:37", "-r", "z:-12.5"],
    "identity": ["-r", "x:0"],
}
PIVOTS = ["origin", "center", "1.5,-2,3.25"]


def _binary_stl(path, count, seed=0, tail=b"", header=b"made by test_streaming"):
    """A binary STL of ``count`` random facets with zeros, -0 and NaN normals; returns its bytes."""
    rng = np.random.default_rng(seed)
    floats = rng.standard_normal((count, 12)).astype(np.float32)
    floats[rng.random((count, 12)) < 0.1] = 0.0
    floats[rng.random((count, 12)) < 0.1] = -0.0
    normals = floats[:, :3]
    np.putmask(normals, rng.random((count, 3)) < 0.02, np.float32(np.nan))
    floats[:, :3] = normals
    records = np.zeros(count, dtype=[("f", "<f4", (12,)), ("a", "<u2")])
    records["f"] = floats
    records["a"] = rng.integers(0, 65535, count)
    data = header.ljust(80, b"\0") + struct.pack("<I", count) + records.tobytes() + tail
    path.write_bytes(data)
    return data


def _in_memory(tmp_path, src, args):
    """The in-memory path's output (standard input, standard output)."""
    result = run("apply", "-", "--from", "stl", *args, "-o", "-", input=src.read_bytes())
    assert result.code == 0, result.stderr
    return result.stdout_bytes


@pytest.mark.parametrize("pivot", PIVOTS)
@pytest.mark.parametrize("spec", sorted(SPECS))
def test_streamed_equals_in_memory(tmp_path, monkeypatch, spec, pivot):
    # small chunks so the file spans many of them, with a partial last chunk and trailing bytes
    monkeypatch.setattr(stl, "STREAM_RECORDS", 97)
    src = tmp_path / "in.stl"
    _binary_stl(src, 1000, tail=b"\x01\x02\x03")
    args = [*SPECS[spec], "--pivot", pivot]
    want = _in_memory(tmp_path, src, args)
    out = tmp_path / "out.stl"
    result = run("apply", src, *args, "-o", out)
    assert result.code == 0, result.stderr
    assert out.read_bytes() == want
    assert stl.open_stream(src) is not None


@pytest.mark.parametrize("rel", corpus_files("stl/*"))
def test_corpus_streamed_equals_in_memory(tmp_path, rel):
    src = corpus_path(rel)
    args = ["-r", "y:90", "-r", "x:-33", "--pivot", "center"]
    want = _in_memory(tmp_path, src, args)
    out = tmp_path / "out.stl"
    result = run("apply", src, *args, "-o", out)
    assert result.code == 0, result.stderr
    assert out.read_bytes() == want


def test_open_stream_only_takes_binary_by_size(tmp_path):
    good = tmp_path / "good.stl"
    _binary_stl(good, 10, tail=b"x" * 49)
    assert stl.open_stream(good).counts == {"vertices": 30, "faces": 10}
    long = tmp_path / "long.stl"
    _binary_stl(long, 10, tail=b"x" * 50)
    assert stl.open_stream(long) is None
    ascii_file = tmp_path / "a.stl"
    ascii_file.write_bytes(b"solid x\nendsolid x\n")
    assert stl.open_stream(ascii_file) is None
    assert stl.open_stream(tmp_path / "missing.stl") is None
    assert stl.open_stream(tmp_path) is None


@pytest.mark.parametrize("spec", ["x90", "general", "identity"])
def test_non_finite_vertex_in_last_chunk_fails_and_writes_nothing(tmp_path, monkeypatch, spec):
    monkeypatch.setattr(stl, "STREAM_RECORDS", 64)
    src = tmp_path / "in.stl"
    data = bytearray(_binary_stl(src, 300))
    struct.pack_into("<f", data, 84 + 50 * 299 + 12 + 4 * 7, float("inf"))
    src.write_bytes(bytes(data))
    out = tmp_path / "out" / "o.stl"
    result = run("apply", src, *SPECS[spec], "-o", out)
    assert_one_error_line(result, 3)
    assert "not all finite" in result.stderr
    memory = run("apply", "-", "--from", "stl", *SPECS[spec], "-o", "-", input=bytes(data))
    assert memory.stderr == result.stderr.replace(str(src), "<stdin>")
    assert not out.exists()
    assert not out.parent.exists()  # the folder created for it is removed again


def test_existing_output_kept_on_failure(tmp_path):
    src = tmp_path / "in.stl"
    data = bytearray(_binary_stl(src, 50))
    struct.pack_into("<f", data, 84 + 50 * 3 + 12, float("nan"))
    src.write_bytes(bytes(data))
    out = tmp_path / "o.stl"
    out.write_bytes(b"old")
    result = run("apply", src, "-r", "x:90", "-o", out)
    assert_one_error_line(result, 3)
    assert out.read_bytes() == b"old"
    assert sorted(os.listdir(tmp_path)) == ["in.stl", "o.stl"]


def test_in_place_and_dry_run(tmp_path):
    src = tmp_path / "in.stl"
    _binary_stl(src, 500)
    want = _in_memory(tmp_path, src, ["-r", "z:90"])
    dry = run("apply", src, "-r", "z:90", "--dry-run", "--json")
    assert dry.code == 0, dry.stderr
    assert '"faces": 500' in dry.stdout_bytes.decode()
    assert run("apply", src, "-r", "z:90", "--in-place").code == 0
    assert src.read_bytes() == want


def test_file_that_shrinks_while_read_is_an_input_error(tmp_path):
    src = tmp_path / "in.stl"
    _binary_stl(src, 200)
    stream = stl.open_stream(src)
    with open(src, "r+b") as handle:
        handle.truncate(84 + 50 * 100)
    with pytest.raises(InputError, match="shorter"):
        stream.write_rotated(None, np.eye(4))


def _traced_peak(stream, out_path):
    """Peak traced memory (bytes) of a general rotation streamed into ``out_path``, then ``extreme_positions``."""
    matrix = np.eye(4)
    matrix[:3, :3] = [[0.6, -0.8, 0], [0.8, 0.6, 0], [0, 0, 1]]
    with open(out_path, "wb") as out:
        tracemalloc.start()
        stream.write_rotated(out, matrix)
        stream.extreme_positions()
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    return peak


def test_peak_memory_is_bounded_by_the_chunk(tmp_path, monkeypatch):
    monkeypatch.setattr(stl, "STREAM_RECORDS", 2000)
    src = tmp_path / "in.stl"
    _binary_stl(src, 60000)  # 3 MB
    stream = stl.open_stream(src)
    peak = _traced_peak(stream, tmp_path / "out.stl")
    assert peak < 1_000_000  # a whole-file path would hold several copies of 3 MB
    assert (tmp_path / "out.stl").stat().st_size == src.stat().st_size


def test_right_angle_fast_path_matches_general_arithmetic():
    rng = np.random.default_rng(3)
    floats = rng.standard_normal((4000, 12)).astype(np.float32)
    floats[rng.random(floats.shape) < 0.15] = 0.0
    floats[rng.random(floats.shape) < 0.15] = -0.0
    normals = floats[:, :3]
    np.putmask(normals, rng.random(normals.shape) < 0.03, np.float32(np.nan))
    np.putmask(normals, rng.random(normals.shape) < 0.03, np.float32(-np.inf))
    floats[:, :3] = normals

    class Named:
        name = "t"

    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            matrix = np.eye(4)
            matrix[:3, :3] = 0
            matrix[np.arange(3), perm] = signs
            assert signed_permutation(matrix[:3, :3]) is not None
            fast = floats.copy()
            stl_records.rotate_records(Named, fast, matrix)
            general = stl_records.transform_facets(floats.reshape(-1, 4, 3), matrix).reshape(-1, 12).astype(np.float32)
            assert fast.tobytes() == general.tobytes()
    shifted = np.eye(4)
    shifted[0, 3] = 1.0
    fast = floats.copy()
    stl_records.rotate_records(Named, fast, shifted)  # a translation takes the general path
    assert (
        fast.tobytes()
        == stl_records.transform_facets(floats.reshape(-1, 4, 3), shifted).reshape(-1, 12).astype(np.float32).tobytes()
    )
    assert signed_permutation(np.diag([2.0, 1.0, 1.0])) is None
    assert signed_permutation([[0, 1, 0], [0, 1, 0], [1, 0, 0]]) is None


def test_apply_streams_without_reading_the_file_whole(tmp_path, monkeypatch):
    import rotcli.ops.transform.apply as apply_module

    def refuse(*args, **kwargs):
        raise AssertionError("the streamed path must not read the whole file")

    monkeypatch.setattr(apply_module, "read_source", refuse)
    src = tmp_path / "in.stl"
    _binary_stl(src, 20)
    result = run("apply", src, "-r", "x:90", "--pivot", "center", "-o", tmp_path / "o.stl", "--json")
    assert result.code == 0, result.stderr
    assert '"path": "native"' in result.stdout_bytes.decode()


# ---------------------------------------------------------------- ASCII STL


def _ascii_stl(path, facets, seed=0, eol=b"\n", bom=b"", middle=None):
    """A regular ASCII STL of random facets (exponents, zeros, 17-digit numbers).

    ``middle`` replaces facet facets//2.
    """
    rng = np.random.default_rng(seed)
    numbers = rng.standard_normal((facets, 4, 3)) * 10.0 ** rng.integers(-7, 7, (facets, 4, 3))
    numbers[rng.random(numbers.shape) < 0.1] = 0.0
    out = [bom + b"solid streamed" + eol]
    for index, facet in enumerate(numbers):
        text = [repr(float(v)).encode() for v in facet.ravel()]
        block = [b"  facet normal " + b" ".join(text[:3]), b"    outer loop"]
        block += [b"      vertex " + b" ".join(text[k : k + 3]) for k in (3, 6, 9)]
        block += [b"    endloop", b"  endfacet"]
        if middle is not None and index == facets // 2:
            block = middle
        out.append(eol.join(block) + eol)
    out.append(b"endsolid streamed" + eol)
    data = b"".join(out)
    path.write_bytes(data)
    return data


@pytest.mark.parametrize("variant", [{}, {"eol": b"\r\n"}, {"bom": b"\xef\xbb\xbf"}])
@pytest.mark.parametrize("pivot", PIVOTS)
@pytest.mark.parametrize("spec", sorted(SPECS))
def test_ascii_streamed_equals_in_memory(tmp_path, monkeypatch, spec, pivot, variant):
    # small pieces, so the file spans dozens of them
    monkeypatch.setattr(stl_ascii._RegularAscii, "PIECE", 700)
    src = tmp_path / "in.stl"
    _ascii_stl(src, 120, **variant)
    assert isinstance(stl.open_stream(src), stl.AsciiStream)
    args = [*SPECS[spec], "--pivot", pivot]
    want = _in_memory(tmp_path, src, args)
    out = tmp_path / "out.stl"
    result = run("apply", src, *args, "-o", out, "--json")
    assert result.code == 0, result.stderr
    assert '"faces": 120' in result.stdout_bytes.decode()
    assert out.read_bytes() == want
    if spec == "identity" and pivot == "origin":
        assert want == src.read_bytes()


@pytest.mark.parametrize(
    "middle, message",
    [
        (
            [
                b" facet normal 0 0 1",
                b"outer loop",
                b"vertex 1 2 3",
                b"vertex 4 5 6",
                b"vertex 7 8 9",
                b"endloop",
                b"endfacet",
            ],
            None,
        ),
        (
            [
                b"facet normal 0 0 1",
                b"outer loop",
                b"vertex 1 2",
                b"vertex 4 5 6",
                b"vertex 7 8 9",
                b"endloop",
                b"endfacet",
            ],
            "expected 3 numbers after 'vertex'",
        ),
        (
            [
                b"facet normal 0 0 1",
                b"outer loop",
                b"vertex 1 2 1e999",
                b"vertex 4 5 6",
                b"vertex 7 8 9",
                b"endloop",
                b"endfacet",
            ],
            "out of float64 range",
        ),
        (
            [b"facet normal 0 0 1", b"outer loop", b"vertex 1 2 3", b"vertex 4 5 6", b"endloop", b"endfacet"],
            "expected 'vertex', got 'endloop'",
        ),
    ],
)
def test_ascii_irregular_piece_gives_the_in_memory_result(tmp_path, monkeypatch, middle, message):
    monkeypatch.setattr(stl_ascii._RegularAscii, "PIECE", 500)
    src = tmp_path / "in.stl"
    data = _ascii_stl(src, 60, middle=middle)
    assert isinstance(stl.open_stream(src), stl.AsciiStream)  # its first and last facets are regular
    memory = run("apply", "-", "--from", "stl", "-r", "x:30", "-o", "-", input=data)
    out = tmp_path / "out" / "o.stl"
    result = run("apply", src, "-r", "x:30", "-o", out)
    if message is None:
        assert result.code == 0, result.stderr
        assert out.read_bytes() == memory.stdout_bytes
    else:
        assert_one_error_line(result, 3)
        assert message in result.stderr
        assert memory.stderr == result.stderr.replace(str(src), "<stdin>")
        assert not out.parent.exists()  # the folder created for it is removed again


def test_ascii_file_that_shrinks_while_read_takes_the_general_path(tmp_path):
    src = tmp_path / "in.stl"
    data = _ascii_stl(src, 100)
    stream = stl.open_stream(src)
    src.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match=r"ends inside the facet|expected"):
        stream.write_rotated(None, np.eye(4))


def test_ascii_peak_memory_is_bounded_by_the_piece(tmp_path, monkeypatch):
    monkeypatch.setattr(stl_ascii._RegularAscii, "PIECE", 1 << 16)
    src = tmp_path / "in.stl"
    _ascii_stl(src, 12000)  # about 3.5 MB
    stream = stl.open_stream(src)
    peak = _traced_peak(stream, tmp_path / "out.stl")
    assert src.stat().st_size > 3_000_000
    assert peak < 1_500_000  # the in-memory path holds the text and several copies of it
    assert stream.counts == {"vertices": 36000, "faces": 12000}


def test_apply_streams_ascii_without_reading_the_file_whole(tmp_path, monkeypatch):
    import rotcli.formats
    import rotcli.ops.transform.apply as apply_module

    def refuse(*args, **kwargs):
        raise AssertionError("the streamed path must not read the whole file")

    monkeypatch.setattr(apply_module, "read_source", refuse)
    monkeypatch.setattr(rotcli.formats, "read_source", refuse)
    src = tmp_path / "in.stl"
    _ascii_stl(src, 40)
    result = run("apply", src, "-r", "x:37", "--pivot", "center", "-o", tmp_path / "o.stl", "--json")
    assert result.code == 0, result.stderr
    assert '"faces": 40' in result.stdout_bytes.decode()
