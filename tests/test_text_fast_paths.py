"""The bulk paths for ASCII STL and OBJ give the general paths' values, bytes and errors."""

import numpy as np
import pytest

from conftest import corpus_files, corpus_path
from rotcli.errors import InputError
from rotcli.formats import Source, obj, obj_layout, read_source, stl, stl_ascii, textnum

MATRIX = np.array([[0.36, 0.48, -0.8, 1.5], [-0.8, 0.6, 0.0, -2.0], [0.48, 0.64, 0.6, 0.25], [0, 0, 0, 1]])


def _ascii_stl(facets=5, seed=0, indent=(b"", b"  ", b"    "), eol=b"\n", keyword=b"vertex"):
    rng = np.random.default_rng(seed)
    numbers = rng.standard_normal((facets, 4, 3)) * 10.0 ** rng.integers(-6, 6, (facets, 4, 3))
    numbers[rng.random(numbers.shape) < 0.2] = 0.0
    out = [b"solid test" + eol]
    for facet in numbers:
        text = [repr(float(v)).encode() for v in facet.ravel()]
        out.append(indent[0] + b"facet normal " + b" ".join(text[:3]) + eol + indent[1] + b"outer loop" + eol)
        for k in (3, 6, 9):
            out.append(indent[2] + keyword + b" " + b" ".join(text[k : k + 3]) + eol)
        out.append(indent[1] + b"endloop" + eol + indent[0] + b"endfacet" + eol)
    out.append(b"endsolid test" + eol)
    return b"".join(out)


def _both_ascii(data):
    source = Source(data, None, "stl")
    return stl_ascii._RegularAscii.parse(source, 0), source


@pytest.mark.skipif(textnum._orjson is None, reason="the regular ASCII STL path needs orjson")
@pytest.mark.parametrize(
    "variant",
    [
        {},
        {"eol": b"\r\n"},
        {"indent": (b"\t", b"\t\t", b"\t\t\t")},
        {"keyword": b"VERTEX"},
        {"facets": 2},
    ],
)
def test_regular_ascii_equals_general(variant):
    data = _ascii_stl(**variant)
    fast, source = _both_ascii(data)
    assert fast is not None
    slow = stl_ascii._Ascii(source, 0)
    assert fast.values.tobytes() == slow.values.tobytes()
    assert (fast.facets, fast.solids) == (slow.facets, slow.solids)
    assert fast.rewrite(MATRIX) == slow.rewrite(MATRIX)


@pytest.mark.parametrize("rel", corpus_files("stl/*"))
def test_corpus_ascii_fast_path_agrees(rel):
    source = read_source(corpus_path(rel))
    if stl.binary_count(source.data) is not None:
        pytest.skip("binary STL")
    fast = stl_ascii._RegularAscii.parse(source, 0)
    if fast is None:
        pytest.skip("layout not regular; the general path reads it")
    slow = stl_ascii._Ascii(source, 0)
    assert fast.values.tobytes() == slow.values.tobytes()
    assert fast.rewrite(MATRIX) == slow.rewrite(MATRIX)


def _irregular(kind):
    data = _ascii_stl(facets=6)
    lines = data.split(b"\n")
    if kind == "indent":
        lines[10] = b" " + lines[10]
    elif kind == "four numbers":
        lines[9] += b" 1"
        lines[10] = lines[10].rsplit(b" ", 1)[0]
    elif kind == "swapped lines":
        lines[8], lines[9] = lines[9], lines[8]
    elif kind == "plus sign":
        lines[3] = lines[3].replace(b"vertex ", b"vertex +", 1)
    elif kind == "negative zero":
        lines[3] = lines[3].replace(b"vertex ", b"vertex -0 ", 1).rsplit(b" ", 1)[0]
    elif kind == "missing endloop":
        del lines[13]
    elif kind == "two solids":
        lines.insert(22, b"endsolid test\nsolid again")
    elif kind == "huge":
        lines[4] = lines[4].rsplit(b" ", 1)[0] + b" 1e999"
    return b"\n".join(lines)


@pytest.mark.parametrize(
    "kind",
    ["indent", "four numbers", "swapped lines", "plus sign", "negative zero", "missing endloop", "two solids", "huge"],
)
def test_irregular_ascii_takes_the_general_path(kind):
    data = _irregular(kind)
    fast, source = _both_ascii(data)
    assert fast is None
    try:
        general = stl.rotate(source, MATRIX, mode="bake", output_name="o.stl").data
    except InputError as error:
        with pytest.raises(InputError, match=str(error).split(": ", 1)[1][:20]):
            stl.rotate(source, MATRIX, mode="bake", output_name="o.stl")
    else:
        assert general == stl_ascii._Ascii(source, 0).rewrite(MATRIX)


def _obj_text(rows=50, seed=0, eol=b"\n", interleave=False):
    rng = np.random.default_rng(seed)
    v = rng.standard_normal((rows, 3))
    n = rng.standard_normal((rows, 3))
    out = [b"# made by a test", b"mtllib none.mtl"]
    vl = [b"v " + b" ".join(repr(float(x)).encode() for x in row) for row in v]
    nl = [b"vn " + b" ".join(repr(float(x)).encode() for x in row) for row in n]
    if interleave:
        for a, b in zip(vl, nl, strict=True):
            out += [a, b]
    else:
        out += vl + [b"g group"] + nl
    out += [b"f 1//1 2//2 3//3"]
    return eol.join(out) + eol


@pytest.mark.parametrize("variant", [{}, {"eol": b"\r\n"}, {"interleave": True}])
def test_obj_block_path_equals_line_path(variant, monkeypatch):
    data = _obj_text(**variant)
    source = Source(data, None, "obj")
    fast = obj_layout.Layout(source)
    assert fast.runs is not None
    out = fast.rewrite(MATRIX)
    monkeypatch.setattr(obj_layout.Layout, "MAX_RUNS", -1)
    slow = obj_layout.Layout(source)
    assert slow.runs is None
    assert slow.values.tobytes() == fast.values.tobytes()
    assert slow.rewrite(MATRIX) == out
    assert slow.counts == fast.counts and slow.mtllibs == fast.mtllibs


@pytest.mark.parametrize(
    "line",
    [b"v 1 2 3 4", b"v  1 2 3", b"v 1 2", b"v +1 .5 2.", b"v 1n 2 3", b"v -0 1 2", b"v 1e999 1 2", b"v 1 2 3 # c"],
)
def test_obj_unusual_lines_keep_the_general_behaviour(line, monkeypatch):
    data = b"v 0 0 0\n" + line + b"\nvn 0 1 0\nf 1 2 3\n"
    source = Source(data, None, "obj")

    def outcome():
        try:
            return obj.rotate(source, MATRIX, mode="bake", output_name="-").data
        except InputError as error:
            return str(error)

    fast = outcome()
    monkeypatch.setattr(obj_layout.Layout, "MAX_RUNS", -1)
    monkeypatch.setattr(obj_layout, "_json_values", lambda block, count: None)
    assert outcome() == fast
