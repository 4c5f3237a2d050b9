"""Tests for rotcli.formats.obj: every corpus OBJ, checked by a reader written here."""

import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from conftest import corpus_files, corpus_path
from matrices import X90, about_pivot, random_rotation
from rotcli.errors import InputError, RotcliWarning, UsageError
from rotcli.formats import Source, obj, obj_layout, read_source, textnum

MATRICES = {
    "x90": X90,
    "random": random_rotation(3),
    "pivot": about_pivot(random_rotation(4), [-2.5, 100.0, 0.125]),
}
BAD_NUMBERS = {"obj/number_formats.obj"}  # holds '3.1+e2': an InputError, tested below
OBJ_FILES = [f for f in corpus_files("obj/**/*.obj") + corpus_files("broken/obj/*") if f not in BAD_NUMBERS]


def read_obj(data):
    """Lines (split on \\n) and, per v/vn line: index, keyword, pieces other than xyz, xyz floats."""
    lines = data.decode("latin-1").split("\n")
    entries = []
    for i, line in enumerate(lines):
        pieces = re.findall(r"\s+|\S+", line)
        words = [k for k, p in enumerate(pieces) if not p.isspace()]
        if not words or pieces[words[0]] not in ("v", "vn"):
            continue
        xyz = words[1:4]
        kept = [p for k, p in enumerate(pieces) if k not in xyz]
        entries.append((i, pieces[words[0]], kept, [float(pieces[k]) for k in xyz]))
    return lines, entries


def rotate_quietly(source, matrix):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RotcliWarning)
        return obj.rotate(source, matrix, mode="bake", output_name="out.obj")


@pytest.mark.parametrize("name", sorted(MATRICES))
@pytest.mark.parametrize("rel", OBJ_FILES)
def test_corpus_rotation(rel, name):
    source = read_source(corpus_path(rel))
    m = MATRICES[name]
    result = rotate_quietly(source, m)
    lines0, entries0 = read_obj(source.data)
    lines1, entries1 = read_obj(result.data)
    assert len(lines1) == len(lines0)
    assert result.data.endswith(b"\n") == source.data.endswith(b"\n")
    assert result.data.count(b"\r") == source.data.count(b"\r")
    rewritten = {i for i, *_ in entries0}
    for i, (a, b) in enumerate(zip(lines0, lines1, strict=True)):
        if i not in rewritten:
            assert a == b, f"line {i + 1} changed"
    assert [(i, k, kept) for i, k, kept, _ in entries1] == [(i, k, kept) for i, k, kept, _ in entries0]
    xyz0 = np.array([v for *_, v in entries0])
    xyz1 = np.array([v for *_, v in entries1])
    is_vn = np.array([k == "vn" for _, k, _, _ in entries0])
    r, t = m[:3, :3], m[:3, 3]
    want = np.where(is_vn[:, None], xyz0 @ r.T, xyz0 @ r.T + t)
    scale = max(1.0, np.abs(xyz0).max(), np.abs(t).max())
    np.testing.assert_allclose(xyz1, want, rtol=1e-12, atol=1e-12 * scale)
    assert result.counts["vertices"] == int((~is_vn).sum())
    assert result.counts["normals"] == int(is_vn.sum())
    assert result.counts["faces"] == sum(1 for line in lines0 if line.split()[:1] == ["f"])


@pytest.mark.parametrize("rel", OBJ_FILES)
def test_identity_determinism_positions(rel):
    source = read_source(corpus_path(rel))
    assert rotate_quietly(source, np.eye(4)).data == source.data
    m = MATRICES["random"]
    assert rotate_quietly(source, m).data == rotate_quietly(source, m).data
    _lines, entries = read_obj(source.data)
    want = np.array([v for _, k, _, v in entries if k == "v"])
    assert np.array_equal(obj.world_positions(source), want)


def test_x90_exact_text():
    text = b"# c\r\nv 1 2 3\r\nv 0 0 0\r\nvn 0.0 1.0 0.0\r\nvt 0.5 0.5\r\nf 1/1/1 2/1/1 1/1/1\r\n"
    out = obj.rotate(Source(text, None, "obj"), X90, mode="bake", output_name="-").data
    assert out == b"# c\r\nv 1 -3 2\r\nv 0 0 0\r\nvn 0 0 1\r\nvt 0.5 0.5\r\nf 1/1/1 2/1/1 1/1/1\r\n"


def test_separators_w_and_colours_kept():
    text = b"  v\t1.5  2.0   3 0.5 # weight\nv 1 2 3 0.1 0.2 0.3\nvn 0 0 1\n\tvn  1 0 0\nf 1 2 1"
    out = obj.rotate(Source(text, None, "obj"), X90, mode="bake", output_name="-").data
    assert out == b"  v\t1.5  -3   2 0.5 # weight\nv 1 -3 2 0.1 0.2 0.3\nvn 0 -1 0\n\tvn  1 0 0\nf 1 2 1"


def test_number_formats():
    source = read_source(corpus_path("obj/number_formats.obj"))
    expected = r"number_formats.obj: line 11: expected 3 numbers after 'v', got 'v 1e\+2 2.e\+1 3.1\+e2'"
    with pytest.raises(InputError, match=expected):
        obj.rotate(source, X90, mode="bake", output_name="o.obj")
    good = b"".join(line for line in source.data.splitlines(True) if b"+e" not in line and b"-e" not in line)
    positions = obj.world_positions(Source(good, None, "obj"))
    assert positions[:4].tolist() == [[0, 0, 0], [1, 2, 3], [1, 2, 3], [-1, -2, -3]]
    assert positions[4].tolist() == [100, 20, 310]
    assert positions[-1].tolist() == [100, 20, 310]  # 1E2 2.E1 3.1E2


def test_companions_capsule_and_box():
    capsule = rotate_quietly(read_source(corpus_path("obj/capsule/capsule.obj")), X90)
    folder = corpus_path("obj/capsule").resolve()
    resolved = {name: path.resolve() for name, path in capsule.copies.items()}
    assert resolved == {"capsule.mtl": folder / "capsule.mtl", "capsule0.jpg": folder / "capsule0.jpg"}
    box = rotate_quietly(read_source(corpus_path("obj/box/box.obj")), X90)
    assert {name: path.resolve() for name, path in box.copies.items()} == {
        "box.mtl": corpus_path("obj/box/box.mtl").resolve()
    }


@pytest.mark.parametrize("rel, mtl", [("obj/jacked.obj", "nonexistent.mtl"), ("obj/polygonfaces.obj", "surface.mtl")])
def test_missing_mtl_warns(rel, mtl):
    source = read_source(corpus_path(rel))
    with pytest.warns(RotcliWarning, match=f"mtllib '{mtl}' not found; the output will lack materials"):
        result = obj.rotate(source, X90, mode="bake", output_name="o.obj")
    assert result.copies == {}


def test_companion_references(tmp_path):
    (tmp_path / "maps").mkdir()
    (tmp_path / "maps" / "my wood.png").write_bytes(b"png")
    (tmp_path / "bump.png").write_bytes(b"png")
    (tmp_path / "a.mtl").write_bytes(
        b"newmtl m\r\nmap_Kd -s 1 1 1 -o 0.5 maps/my wood.png\r\nmap_Bump -bm 0.3 bump.png\r\n"
        b"map_Ks gone.png\r\nmap_d ../outside.png\r\nbump /abs/b.png\r\n"
    )
    (tmp_path / "b.mtl").write_bytes(b"newmtl n\nKd 1 1 1\n")
    (tmp_path.parent / "up.mtl").write_bytes(b"newmtl u\n")
    model = tmp_path / "m.obj"
    model.write_bytes(b"mtllib a.mtl b.mtl\nmtllib ../up.mtl\nv 0 0 0\n")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = obj.rotate(read_source(model), X90, mode="bake", output_name="o.obj")
    assert result.copies == {
        "a.mtl": (tmp_path / "a.mtl").resolve(),
        "maps/my wood.png": (tmp_path / "maps" / "my wood.png").resolve(),
        "bump.png": (tmp_path / "bump.png").resolve(),
        "b.mtl": (tmp_path / "b.mtl").resolve(),
    }
    messages = sorted(str(w.message) for w in caught if issubclass(w.category, RotcliWarning))
    assert len(messages) == 4
    assert any("'gone.png' not found" in m for m in messages)
    assert any("'../outside.png' is outside the input folder" in m for m in messages)
    assert any("'/abs/b.png' is an absolute path" in m for m in messages)
    assert any("mtllib '../up.mtl' is outside the input folder" in m for m in messages)


def test_two_vertex_face_passes_through():
    source = read_source(corpus_path("broken/obj/notenoughindices.obj"))
    result = rotate_quietly(source, X90)
    assert b"\nf 1// 2//\n" in result.data
    assert result.counts["faces"] == 2


@pytest.mark.parametrize(
    "data, message",
    [
        (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "contains NUL bytes"),
        (b"# only a comment\nf 1 2 3\n", r"no vertices \('v' lines\)"),
        (b"v 1 2 3\nv 1 2\n", "line 2: expected 3 numbers after 'v', got 'v 1 2'"),
        (b"v 1 2 3\nvn 1 x 3\r\n", "line 2: expected 3 numbers after 'vn', got 'vn 1 x 3'"),
        (b"v 1 2 3\nv nan 0 0\n", "line 2: expected 3 numbers"),
        (b"v 1 2 3\nv 1e999 0 0\n", "line 2: number out of float64 range"),
    ],
)
def test_junk_is_an_input_error(data, message):
    with pytest.raises(InputError, match="^junk.obj: " + message):
        obj.rotate(Source(data, Path("junk.obj"), "obj"), X90, mode="bake", output_name="-")


def test_node_mode_is_a_usage_error():
    with pytest.raises(UsageError, match="--mode node needs a glTF output"):
        obj.rotate(Source(b"v 1 2 3\n", None, "obj"), X90, mode="node", output_name="-")


def test_format_numbers():
    values = np.array([1.0, -0.0, 0.1 + 0.2, 1e16, 1e-5, -3.0, 123456.789, 2.0**-30])
    assert textnum.format_numbers(values) == [
        b"1",
        b"0",
        b"0.30000000000000004",
        b"1e+16",
        b"1e-05",
        b"-3",
        b"123456.789",
        b"9.313225746154785e-10",
    ]
    assert [float(x) for x in textnum.format_numbers(values)] == values.tolist()


@pytest.mark.parametrize("rel", OBJ_FILES)
def test_fast_path_equals_general_path(rel, monkeypatch):
    source = read_source(corpus_path(rel))
    m = MATRICES["pivot"]
    fast = rotate_quietly(source, m).data
    monkeypatch.setattr(obj_layout, "_simple_values", lambda block, count: None)
    assert rotate_quietly(source, m).data == fast


def test_byte_order_mark_kept_and_first_line_rotated():
    text = b"\xef\xbb\xbfv 1 2 3\nvn 0 1 0\n"
    out = obj.rotate(Source(text, None, "obj"), X90, mode="bake", output_name="-").data
    assert out == b"\xef\xbb\xbfv 1 -3 2\nvn 0 0 1\n"


def test_weight_scales_the_translation():
    m = X90.copy()
    m[:3, 3] = [10, 20, 30]
    text = b"v 1 2 3 0.5\nv 1 2 3 0.1 0.2 0.3\nv 1 2 3\nvn 0 1 0 2\n"
    out = obj.rotate(Source(text, None, "obj"), m, mode="bake", output_name="-").data
    # (1,2,3)/0.5 = (2,4,6) -> (12,14,34), written back with w = 0.5 as (6,7,17)
    assert out == b"v 6 7 17 0.5\nv 11 17 32 0.1 0.2 0.3\nv 11 17 32\nvn 0 0 1 2\n"
    assert obj.world_positions(Source(text, None, "obj")).tolist() == [[2, 4, 6], [1, 2, 3], [1, 2, 3]]


@pytest.mark.parametrize("end", [b"", b"\n", b"\r\n"])
def test_weight_on_the_last_line_of_the_file(end):
    m = X90.copy()
    m[:3, 3] = [0, 1, -1]
    text = b"v 0 0 0\nv 1 2 3 4" + end
    out = obj.rotate(Source(text, None, "obj"), m, mode="bake", output_name="-").data
    # (1,2,3) -> (1,-3,2), plus w = 4 times the translation (a single-digit w used to be missed here)
    assert out == b"v 0 1 -1\nv 1 1 -2 4" + end
    assert obj.world_positions(Source(text, None, "obj")).tolist() == [[0, 0, 0], [0.25, 0.5, 0.75]]
