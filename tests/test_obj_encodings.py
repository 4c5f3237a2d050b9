"""OBJ in UTF-8 with a byte-order mark and in UTF-16 LE/BE.

Rotated losslessly in their encoding, read by every command.
"""

import json
import os
import shutil
import subprocess
import sys

import pytest

from conftest import corpus_path

#: Byte-order mark and codec of each encoding tested.
ENCODINGS = {
    "utf-8-bom": (b"\xef\xbb\xbf", "utf-8"),
    "utf-16-le": (b"\xff\xfe", "utf-16-le"),
    "utf-16-be": (b"\xfe\xff", "utf-16-be"),
}
#: Non-ASCII text that must survive: accents, a BMP symbol and an astral one (a UTF-16 surrogate pair).
COMMENT = "# Modèle café ☃ 𝄞 — exporté\n"


def rotcli(*args, input=None, cwd=None):
    """The installed rotcli in a subprocess."""
    return subprocess.run(
        [sys.executable, "-m", "rotcli", *map(str, args)], input=input, capture_output=True, cwd=cwd, timeout=120
    )


def _capsule(folder, encoding=None):
    """The corpus capsule (OBJ + .mtl + texture) in ``folder``, its OBJ re-encoded with a comment first."""
    shutil.copytree(corpus_path("obj/capsule"), folder)
    text = COMMENT + (folder / "capsule.obj").read_text(encoding="utf-8")
    if encoding is None:
        (folder / "capsule.obj").write_bytes(text.encode("utf-8"))
        return folder / "capsule.obj"
    bom, codec = ENCODINGS[encoding]
    path = folder / f"capsule-{encoding}.obj"
    path.write_bytes(bom + text.encode(codec))
    return path


def _text(data, encoding):
    """The text of an encoded file (asserting its byte-order mark)."""
    bom, codec = ENCODINGS[encoding]
    assert data.startswith(bom)
    return data[len(bom) :].decode(codec)


@pytest.mark.parametrize("encoding", sorted(ENCODINGS))
@pytest.mark.parametrize("pivot", ["origin", "center", "centroid"])
def test_rotated_in_the_same_encoding(tmp_path, encoding, pivot):
    plain = _capsule(tmp_path / "plain")
    src = _capsule(tmp_path / "encoded", encoding)
    args = ["-r", "x:37", "-r", "z:-12.5", "--pivot", pivot]
    want = rotcli("apply", plain, *args, "-o", tmp_path / "want.obj")
    assert want.returncode == 0, want.stderr
    expected = (tmp_path / "want.obj").read_text(encoding="utf-8")
    assert COMMENT in expected
    out = tmp_path / "out" / "turned.obj"
    result = rotcli("apply", src, *args, "-o", out, "--check")
    assert result.returncode == 0, result.stderr
    assert _text(out.read_bytes(), encoding) == expected
    assert sorted(os.listdir(out.parent)) == ["capsule.mtl", "capsule0.jpg", "turned.obj"]
    # the in-memory path (standard input to standard output) writes the same bytes
    piped = rotcli("apply", "-", "--from", "obj", *args, "-o", "-", input=src.read_bytes(), cwd=src.parent)
    assert piped.returncode == 0, piped.stderr
    assert piped.stdout == out.read_bytes()


@pytest.mark.parametrize("encoding", sorted(ENCODINGS))
def test_identity_keeps_every_byte(tmp_path, encoding):
    src = _capsule(tmp_path / "m", encoding)
    out = tmp_path / "same.obj"
    result = rotcli("apply", src, "-r", "x:0", "-o", out)
    assert result.returncode == 0, result.stderr
    assert out.read_bytes() == src.read_bytes()


@pytest.mark.parametrize("encoding", sorted(ENCODINGS))
def test_info_check_and_conversion_read_them(tmp_path, encoding):
    plain = _capsule(tmp_path / "plain")
    src = _capsule(tmp_path / "encoded", encoding)
    infos = []
    for path in (plain, src):
        result = rotcli("info", path, "--json")
        assert result.returncode == 0, result.stderr
        infos.append(json.loads(result.stdout))
    assert infos[1]["counts"] == infos[0]["counts"]
    assert infos[1]["counts"]["materials"] == 1 and infos[1]["counts"]["textures"] == 1
    assert infos[1]["encoding"] == ("ascii" if encoding == "utf-8-bom" else encoding)
    for path in (plain, src):  # cross-format, through trimesh
        result = rotcli("apply", path, "-r", "y:90", "-o", tmp_path / f"{path.stem}.stl")
        assert result.returncode == 0, result.stderr
    assert (tmp_path / f"{src.stem}.stl").read_bytes() == (tmp_path / "capsule.stl").read_bytes()


def test_render_reads_utf16(tmp_path):
    plain = _capsule(tmp_path / "plain")
    src = _capsule(tmp_path / "encoded", "utf-16-be")
    for path, image in ((plain, "plain.png"), (src, "encoded.png")):
        result = rotcli("render", path, "-r", "x:30", "--size", "96", "-o", tmp_path / image)
        assert result.returncode == 0, result.stderr
    # the same pixels (the files differ in their provenance: the input's name)
    from rotcli.ops.render.images import read_rgb

    assert (read_rgb(tmp_path / "encoded.png") == read_rgb(tmp_path / "plain.png")).all()


_LINES = "v 1 2 3\nv 0 1 0\n".encode("utf-16-le")


@pytest.mark.parametrize(
    "data, message",
    [
        (b"\xff\xfe" + _LINES + b"v", "byte 34: not valid UTF-16-LE text (truncated data)"),
        (b"\xff\xfe" + _LINES + b"\x00\xdc" + _LINES, "byte 34: not valid UTF-16-LE text (illegal encoding)"),
        (b"\xff\xfe" + _LINES + b"\x00\xd8" + _LINES, "byte 34: not valid UTF-16-LE text (illegal UTF-16 surrogate)"),
        (
            b"\xfe\xff" + "v 1 2 3\n".encode("utf-16-be") + b"\xd8\x00",
            "byte 18: not valid UTF-16-BE text (unexpected end of data)",
        ),
        (
            b"\xff\xfe\x00\x00" + "v 1 2 3\n".encode("utf-32-le"),
            "UTF-32 text is not supported; save the OBJ as UTF-8 or UTF-16",
        ),
        (
            "v 1 2 3\n".encode("utf-16-le"),
            "contains NUL bytes; not a text OBJ file (UTF-16 text needs a byte-order mark)",
        ),
        (b"\xff\xfe" + "v 1 2\n".encode("utf-16-le"), "line 1: expected 3 numbers after 'v', got 'v 1 2'"),
    ],
    ids=["odd-length", "lone-low-surrogate", "lone-high-surrogate", "truncated-pair", "utf-32", "no-bom", "short-line"],
)
def test_undecodable_is_an_input_error(tmp_path, data, message):
    src = tmp_path / "bad.obj"
    src.write_bytes(data)
    out = tmp_path / "out" / "o.obj"
    out.parent.mkdir()
    for args, name in (([src, "-o", out], str(src)), (["-", "--from", "obj", "-o", out], "<stdin>")):
        result = rotcli("apply", *args, "-r", "x:90", input=data)
        assert result.returncode == 3, result.stderr
        assert result.stderr.decode() == f"rotcli: error: {name}: {message}\n"
        assert os.listdir(out.parent) == []
    info = rotcli("info", src)
    assert info.returncode == 3
    assert info.stderr.decode() == f"rotcli: error: {src}: {message}\n"


def test_info_names_the_line_of_a_short_face_in_utf16(tmp_path):
    src = tmp_path / "short.obj"
    src.write_bytes(b"\xff\xfe" + "# é\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n".encode("utf-16-le"))
    result = rotcli("info", src)
    assert result.returncode == 3
    assert result.stderr.decode() == f"rotcli: error: {src}: malformed OBJ: line 5: a face needs at least 3 vertices\n"


def test_face_checks_read_utf16_text(tmp_path):
    """The checks that guard trimesh (render, info, conversions) read the faces of a UTF-16 OBJ."""
    src = tmp_path / "bad-face.obj"
    src.write_bytes(b"\xfe\xff" + "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n".encode("utf-16-be"))
    message = f"rotcli: error: {src}: malformed OBJ: a face refers to vertex 9, but the file has 3 vertices\n"
    for args in (
        ["render", src, "-o", tmp_path / "p.png", "--size", "64"],
        ["info", src],
        ["apply", src, "-r", "x:1", "-o", tmp_path / "o.stl"],
    ):
        result = rotcli(*args)
        assert result.returncode == 3
        assert result.stderr.decode() == message
    assert sorted(os.listdir(tmp_path)) == ["bad-face.obj"]
