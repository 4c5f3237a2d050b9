"""Tests for rotcli.formats.stl: every corpus STL, checked by a reader written here."""

import re
import struct
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import corpus_files, corpus_path
from matrices import X90, about_pivot, random_rotation
from rotcli.errors import InputError, UsageError
from rotcli.formats import Source, read_source, stl

MATRICES = {
    "x90": X90,
    "random": random_rotation(1),
    "pivot": about_pivot(random_rotation(2), [10.5, -3.0, 7.25]),
}
STL_FILES = corpus_files("stl/*") + corpus_files("broken/stl/*")


# --- an independent reader -------------------------------------------------------


def read_binary(data):
    """Header, count, (n, 4, 3) float32, attribute words, trailing bytes."""
    (n,) = struct.unpack("<I", data[80:84])
    dt = np.dtype([("f", "<f4", (4, 3)), ("a", "<u2")])
    rec = np.frombuffer(data, dtype=dt, count=n, offset=84)
    return data[:80], data[80:84], rec["f"].copy(), rec["a"].copy(), data[84 + 50 * n :]


NUM_LINE = re.compile(r"^(\s*(?:facet\s+normal|vertex)\s+)(\S+)(\s+)(\S+)(\s+)(\S+)(\s*)$", re.I)


def read_ascii(data):
    """Lines, and for each number line its index, non-number pieces and three floats."""
    lines = data.decode("latin-1").split("\n")
    numbers = []
    for i, line in enumerate(lines):
        m = NUM_LINE.match(line)
        if m:
            numbers.append((i, (m[1], m[3], m[5], m[7]), [float(m[2]), float(m[4]), float(m[6])]))
    return lines, numbers


def is_binary(data):
    return len(data) >= 84 and 0 <= len(data) - 84 - 50 * struct.unpack("<I", data[80:84])[0] < 50


# --- every corpus STL -------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(MATRICES))
@pytest.mark.parametrize("rel", STL_FILES)
def test_corpus_rotation(rel, name):
    source = read_source(corpus_path(rel))
    m = MATRICES[name]
    result = stl.rotate(source, m, mode="bake", output_name="out.stl")
    r, t = m[:3, :3], m[:3, 3]
    if is_binary(source.data):
        h0, c0, f0, a0, tail0 = read_binary(source.data)
        h1, c1, f1, a1, tail1 = read_binary(result.data)
        assert (h1, c1, tail1) == (h0, c0, tail0)
        assert np.array_equal(a1, a0)
        assert len(result.data) == len(source.data)
        f0 = f0.astype(np.float64)
        want = np.concatenate([f0[:, :1] @ r.T, f0[:, 1:] @ r.T + t], axis=1)
        ulp = np.spacing(np.abs(want).astype(np.float32)).astype(np.float64)
        assert np.all(np.abs(f1 - want) <= ulp)
        assert result.counts == {"vertices": 3 * len(f0), "faces": len(f0)}
    else:
        lines0, nums0 = read_ascii(source.data)
        lines1, nums1 = read_ascii(result.data)
        assert len(lines1) == len(lines0)
        changed = {i for i, _, _ in nums0}
        assert [i for i, _, _ in nums1] == sorted(changed)
        for i, (a, b) in enumerate(zip(lines0, lines1, strict=True)):
            if i not in changed:
                assert a == b, f"line {i + 1} changed"
            else:
                assert a.endswith("\r") == b.endswith("\r")
        v0 = np.array([v for _, _, v in nums0]).reshape(-1, 4, 3)
        v1 = np.array([v for _, _, v in nums1]).reshape(-1, 4, 3)
        want = np.concatenate([v0[:, :1] @ r.T, v0[:, 1:] @ r.T + t], axis=1)
        scale = max(1.0, np.abs(v0).max())
        np.testing.assert_allclose(v1, want, rtol=1e-12, atol=1e-12 * scale)
        assert [p for _, p, _ in nums1] == [p for _, p, _ in nums0]
        assert result.counts["faces"] == len(v0)


@pytest.mark.parametrize("rel", STL_FILES)
def test_identity_and_determinism(rel):
    source = read_source(corpus_path(rel))
    same = stl.rotate(source, np.eye(4), mode="bake", output_name="o.stl")
    assert same.data == source.data
    m = MATRICES["random"]
    one = stl.rotate(source, m, mode="bake", output_name="o.stl").data
    two = stl.rotate(source, m, mode="bake", output_name="o.stl").data
    assert one == two


@pytest.mark.parametrize("rel", STL_FILES)
def test_world_positions_match_trimesh(rel):
    trimesh = pytest.importorskip("trimesh")
    path = corpus_path(rel)
    positions = stl.world_positions(read_source(path))
    mesh = trimesh.load(str(path), process=False, force="mesh") if positions.size else None
    assert positions.dtype == np.float64 and positions.shape[1] == 3
    if mesh is not None and len(mesh.vertices) == len(positions):
        np.testing.assert_allclose(positions, mesh.vertices, rtol=1e-6, atol=1e-6)
    elif is_binary(path.read_bytes()):
        # trimesh misreads some binary files with a 'solid' header: check against our reader
        _h, _c, f, _a, _t = read_binary(path.read_bytes())
        assert np.array_equal(positions, f[:, 1:].reshape(-1, 3).astype(np.float64))
    else:  # trimesh keeps only one of several ASCII solids
        _lines, numbers = read_ascii(path.read_bytes())
        want = np.array([v for _, _, v in numbers]).reshape(-1, 4, 3)[:, 1:].reshape(-1, 3)
        assert np.array_equal(positions, want)


# --- exact values and layout ------------------------------------------------------

TEST_HEADER = b"test".ljust(80, b" ")


def _binary(vertices, normal=(0, 0, 1), header=TEST_HEADER, attribute=0xBEEF, tail=b""):
    record = struct.pack("<12fH", *normal, *np.ravel(vertices), attribute)
    return header + struct.pack("<I", 1) + record + tail


def test_x90_exact_binary():
    data = _binary([[1, 2, 3], [4, 5, 6], [-7, 8.5, 0]], normal=(0, 1, 0))
    out = stl.rotate(Source(data, None, "stl"), X90, mode="bake", output_name="-").data
    _h, _c, f, a, _t = read_binary(out)
    assert f[0].tolist() == [[0, 0, 1], [1, -3, 2], [4, -6, 5], [-7, 0, 8.5]]
    assert a.tolist() == [0xBEEF]


def test_x90_exact_ascii_keeps_layout():
    text = (
        b"solid  my part \r\n  facet normal 0 1 0\r\n\touter loop\r\n"
        b"      vertex 1.0 2.0 3.0\r\n      vertex 0 0 0\r\n      VERTEX 0.5  -1e1 2e-3\r\n"
        b"    endloop\r\n  endfacet\r\n\r\nendsolid my part\r\n"
    )
    out = stl.rotate(Source(text, None, "stl"), X90, mode="bake", output_name="-").data
    assert out == (
        b"solid  my part \r\n  facet normal 0 0 1\r\n\touter loop\r\n"
        b"      vertex 1 -3 2\r\n      vertex 0 0 0\r\n      VERTEX 0.5  -0.002 -10\r\n"
        b"    endloop\r\n  endfacet\r\n\r\nendsolid my part\r\n"
    )


def test_ascii_bom_and_several_solids():
    facet = b"facet normal 0 0 1\nouter loop\nvertex 1 2 3\nvertex 1 2 3\nvertex 1 2 3\nendloop\nendfacet\n"
    text = b"\xef\xbb\xbf  solid a\n" + facet + b"endsolid a\nsolid b\n" + facet + facet + b"endsolid b"
    result = stl.rotate(Source(text, None, "stl"), X90, mode="bake", output_name="-")
    assert result.data.startswith(b"\xef\xbb\xbf  solid a\nfacet normal 0 -1 0\n")
    assert result.data.count(b"vertex 1 -3 2\n") == 9
    assert result.data.endswith(b"endsolid b")
    assert result.counts == {"vertices": 9, "faces": 3}


def test_solid_header_binary_is_binary():
    source = read_source(corpus_path("stl/angle_block.STL"))
    assert source.data.startswith(b"solid")
    result = stl.rotate(source, X90, mode="bake", output_name="o.stl")
    assert result.counts["faces"] == 704
    assert result.data[:84] == source.data[:84]
    data = _binary([[1, 2, 3]] * 3, header=b"solid trick".ljust(80))
    assert stl.world_positions(Source(data, None, "stl")).tolist() == [[1, 2, 3]] * 3


@pytest.mark.parametrize("extra", [1, 7, 49])
def test_trailing_bytes_kept(extra):
    tail = bytes(range(extra))
    data = _binary([[1, 2, 3], [4, 5, 6], [7, 8, 9]], header=b"solid x".ljust(80), tail=tail)
    out = stl.rotate(Source(data, None, "stl"), X90, mode="bake", output_name="-").data
    assert out.endswith(tail) and len(out) == len(data)
    assert read_binary(out)[2][0, 1].tolist() == [1, -3, 2]


def test_empty_binary_is_valid():
    source = read_source(corpus_path("broken/stl/stl_empty_bin.stl"))
    result = stl.rotate(source, MATRICES["random"], mode="bake", output_name="o.stl")
    assert result.data == source.data
    assert result.counts == {"vertices": 0, "faces": 0}
    assert stl.world_positions(source).shape == (0, 3)


# --- errors -------------------------------------------------------------------------


def test_huge_count_fails_fast_without_allocating():
    data = b"\x00" * 80 + struct.pack("<I", 0xFFFFFFFF) + b"\x01" * 100
    start = time.perf_counter()
    with pytest.raises(InputError, match=r"size 184 does not match 84 \+ 50 × count 4294967295"):
        stl.rotate(Source(data, Path("big.stl"), "stl"), X90, mode="bake", output_name="-")
    assert time.perf_counter() - start < 0.5


def test_truncated_binary():
    source = read_source(corpus_path("stl/teapot.stl"))
    cut = Source(source.data[:-60], source.path, "stl")
    with pytest.raises(InputError, match=re.escape("teapot.stl: not a binary STL")):
        stl.rotate(cut, X90, mode="bake", output_name="-")
    with pytest.raises(InputError):
        stl.world_positions(cut)


def test_one_record_too_many_bytes_is_not_binary():
    data = _binary([[1, 2, 3]] * 3, tail=b"\x00" * 50)
    with pytest.raises(InputError, match="not a binary STL"):
        stl.rotate(Source(data, None, "stl"), X90, mode="bake", output_name="-")


@pytest.mark.parametrize(
    "text, where",
    [
        (b"solid a\nfacet normal 0 0 1\nouter loop\nvertex 1 2 x\n", "line 4: expected 3 numbers after 'vertex'"),
        (b"solid a\nfacet normal 0 0\n", "line 2: expected 3 numbers after 'facet normal'"),
        (
            b"solid a\nfacet normal 0 0 1\nouter loop\nvertex 1 2 3\nvertex 1 2 3\nendloop\n",
            "line 6: expected 'vertex'",
        ),
        (b"solid a\nfacet normal 0 0 1\nouter loop\nvertex 1 2 3 4\n", "line 4: expected 3 numbers"),
        (
            (b"solid a\nfacet normal 0 0 1\nouter loop\nvertex 1 2 3\nvertex 1 2 3\nvertex 1 2 3\nendloop\nendfacet\n"),
            "the file ends inside the solid opened on line 1",
        ),
        (b"solid a\nfacet normal 0 0 1\nouter loop\n", "the file ends inside the facet opened on line 2"),
        (b"solid a\n\nhello world\nendsolid\n", "line 3: expected 'facet' or 'endsolid'"),
        (b"solid a\nfacet normal nan 0 1\n", "line 2: expected 3 numbers"),
        (b"solid a\nfacet normal 0 0 1\nouter lop\n", "line 3: unexpected text"),
        (b"solid a\nfacet normal 0 0 1e999\n", "line 2: number out of float64 range"),
    ],
)
def test_malformed_ascii_names_the_line(text, where):
    with pytest.raises(InputError, match="^bad.stl: " + re.escape(where)):
        stl.rotate(Source(text, Path("bad.stl"), "stl"), X90, mode="bake", output_name="-")


@pytest.mark.parametrize("data", [b"", b"hello", b"PK\x03\x04" + b"\x00" * 200])
def test_neither_binary_nor_ascii(data):
    with pytest.raises(InputError, match=r"junk\.stl: .*not ASCII STL|junk\.stl: empty"):
        stl.rotate(Source(data, Path("junk.stl"), "stl"), X90, mode="bake", output_name="-")


def test_node_mode_is_a_usage_error():
    source = read_source(corpus_path("stl/teapot.stl"))
    with pytest.raises(UsageError, match="--mode node needs a glTF output; STL/OBJ are always baked"):
        stl.rotate(source, X90, mode="node", output_name="o.stl")


def test_ascii_without_facets():
    text = b"solid empty\nendsolid empty\n"
    source = Source(text, None, "stl")
    assert stl.rotate(source, X90, mode="bake", output_name="-").data == text
    assert stl.world_positions(source).shape == (0, 3)
