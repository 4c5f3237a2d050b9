"""glTF/GLB through the installed rotcli, as users meet it (a subprocess per run).

- bake refuses non-finite vertex data it would rewrite; node mode carries it through;
- URIs are RFC 3986 percent-decoded and nothing else (spaces are file-name characters);
- ``.gltf`` -> ``.glb`` embeds every buffer and image; ``.glb`` -> ``.gltf`` writes them beside;
- GLB node mode copies the BIN chunk from the input file without holding it, with the
  same bytes and the same refusals as the in-memory path (``-o -``, stdin).

Every glTF written is checked with the Khronos glTF-Validator (``tests/validator.py``).
"""

import json
import os
import resource
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO, corpus_path
from rotcli.ops.render.images import read_rgb
from validator import error_codes, validate_many

OLD = b"old destination bytes\n"


def rotcli(*args, input=None, preexec_fn=None, timeout=120):
    """``python -m rotcli ARGS`` in a child process (bytes in, bytes out)."""
    return subprocess.run(
        [sys.executable, "-m", "rotcli", *map(str, args)],
        input=input,
        capture_output=True,
        timeout=timeout,
        preexec_fn=preexec_fn,
        cwd=REPO,
    )


def error_line(proc):
    """The single ``rotcli: error:`` line of a failed run (asserting that shape)."""
    lines = proc.stderr.decode().strip().splitlines()
    assert lines and lines[-1].startswith("rotcli: error: "), proc.stderr.decode()
    assert "Traceback" not in proc.stderr.decode()
    return lines[-1]


def split_glb(data):
    """(JSON dict, BIN chunk bytes or None) of a GLB, read from the spec."""
    jlen = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + jlen])
    if len(data) <= 20 + jlen:
        return doc, None
    blen = struct.unpack_from("<I", data, 20 + jlen)[0]
    return doc, bytes(data[28 + jlen : 28 + jlen + blen])


def join_glb(doc, bin_chunk):
    """A GLB from a JSON dict and a BIN chunk (both padded as the spec says)."""
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    chunks = struct.pack("<II", len(text), 0x4E4F534A) + text
    if bin_chunk is not None:
        bin_chunk = bin_chunk + b"\0" * (-len(bin_chunk) % 4)
        chunks += struct.pack("<II", len(bin_chunk), 0x004E4942) + bin_chunk
    return struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks


def poke(doc, bin_chunk, accessor, element, values):
    """A copy of ``bin_chunk`` with float32 ``values`` written into element ``element`` of an accessor."""
    acc = doc["accessors"][accessor]
    view = doc["bufferViews"][acc["bufferView"]]
    stride = view.get("byteStride", 4 * len(values))
    at = view.get("byteOffset", 0) + acc.get("byteOffset", 0) + stride * element
    out = bytearray(bin_chunk)
    out[at : at + 4 * len(values)] = np.asarray(values, dtype="<f4").tobytes()
    return bytes(out)


# ---------------------------------------------------------------- issue 11 item 5: non-finite bake data


def _box_with(tmp_path, semantic, values, element=5, drop_bounds=True):
    """Box.glb with ``values`` written into one element of its ``semantic`` accessor."""
    doc, chunk = split_glb(corpus_path("gltf/Box-glb/Box.glb").read_bytes())
    accessor = doc["meshes"][0]["primitives"][0]["attributes"][semantic]
    if drop_bounds:  # NORMAL's min/max are optional; without them the old code baked NaN silently
        doc["accessors"][accessor].pop("min", None)
        doc["accessors"][accessor].pop("max", None)
    path = tmp_path / "in" / f"{semantic.lower()}.glb"
    path.parent.mkdir(exist_ok=True)
    path.write_bytes(join_glb(doc, poke(doc, chunk, accessor, element, values)))
    return path, accessor


@pytest.mark.parametrize(
    "semantic, values",
    [
        ("NORMAL", [np.nan, 0, 1]),
        ("NORMAL", [0, np.inf, 0]),
        ("POSITION", [np.nan, 0.5, 0.5]),
    ],
)
@pytest.mark.parametrize("spec", ["x:90", "x:33"])  # an exact right-angle turn and the float64 product
def test_bake_refuses_non_finite_data_naming_the_accessor(tmp_path, semantic, values, spec):
    """Bake of NaN/inf in an attribute it rewrites: exit 3, one line naming accessors[N], nothing written."""
    path, accessor = _box_with(tmp_path, semantic, values, drop_bounds=semantic == "NORMAL")
    out = tmp_path / "out.glb"
    out.write_bytes(OLD)
    proc = rotcli("apply", path, "-r", spec, "--mode", "bake", "-o", out)
    assert proc.returncode == 3, proc.stderr.decode()
    line = error_line(proc)
    assert f"accessors[{accessor}] ({semantic})" in line and "element 5" in line and "--mode node" in line, line
    assert out.read_bytes() == OLD
    assert not list(tmp_path.glob(".rotcli-*"))


def test_bake_refuses_non_finite_tangent(tmp_path):
    """A NaN in a TANGENT's xyz (NormalTangentMirrorTest) is refused by bake, named, exit 3."""
    doc, chunk = split_glb(corpus_path("gltf/NormalTangentMirrorTest-glb/NormalTangentMirrorTest.glb").read_bytes())
    prim = next(p for m in doc["meshes"] for p in m["primitives"] if "TANGENT" in p["attributes"])
    accessor = prim["attributes"]["TANGENT"]
    path = tmp_path / "tangent.glb"
    path.write_bytes(join_glb(doc, poke(doc, chunk, accessor, 3, [np.nan, 0, 0, 1])))
    proc = rotcli("apply", path, "-r", "y:90", "--mode", "bake", "-o", tmp_path / "out.glb")
    assert proc.returncode == 3
    assert f"accessors[{accessor}] (TANGENT)" in error_line(proc)
    assert not (tmp_path / "out.glb").exists()


def test_bake_refuses_float32_overflow(tmp_path):
    """Finite input that leaves float32 once rotated (3e38 turned by 45 degrees) is refused, not written as inf."""
    # Box's root node turns the mesh by x:90, so world z:45 turns the mesh's x-z plane
    path, accessor = _box_with(tmp_path, "NORMAL", [3e38, 0, 3e38])
    proc = rotcli("apply", path, "-r", "z:45", "--mode", "bake", "-o", tmp_path / "out.glb")
    assert proc.returncode == 3
    assert f"accessors[{accessor}] (NORMAL): element 5 overflows float32" in error_line(proc)


def test_node_mode_carries_non_finite_data_through(tmp_path):
    """Node mode does not interpret buffers: the NaN file is rotated, its BIN chunk byte-identical.

    No new validator errors.
    """
    path, _ = _box_with(tmp_path, "POSITION", [np.nan, 0.5, 0.5])
    out = tmp_path / "out.glb"
    proc = rotcli("apply", path, "-r", "x:90", "-o", out)
    assert proc.returncode == 0, proc.stderr.decode()
    assert split_glb(out.read_bytes())[1] == split_glb(path.read_bytes())[1]
    before, after = validate_many([path, out])
    assert error_codes(after) == error_codes(before)


# ---------------------------------------------------------------- issue 11 item 6: URIs decoded by RFC 3986 only

#: As the Khronos "Box With Spaces" sample names its files: the buffer with literal spaces
#: (here leading, trailing and repeated too), the image percent-encoded; "+" is no space.
SPACED_BIN = "  Box  With Spaces.bin "
SPACED_PNG = "Box With Spaces+Logo .png"


def spaced_box(folder):
    """BoxTextured's data under file names with spaces; returns the .gltf path."""
    source = corpus_path("gltf/BoxTextured-gltf/BoxTextured.gltf")
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy(source.with_name("BoxTextured0.bin"), folder / SPACED_BIN)
    shutil.copy(source.with_name("CesiumLogoFlat.png"), folder / SPACED_PNG)
    doc = json.loads(source.read_text())
    doc["buffers"][0]["uri"] = SPACED_BIN
    doc["images"][0]["uri"] = "Box%20With%20Spaces+Logo%20.png"
    path = folder / "Box With Spaces.gltf"
    path.write_text(json.dumps(doc, indent=2))
    return path


@pytest.mark.parametrize(
    "argv",
    [
        ["-r", "x:90", "-o", "{out}/node.gltf"],
        ["-r", "x:90", "--mode", "bake", "-o", "{out}/bake.gltf"],
        ["-r", "x:90", "--check", "-o", "{out}/checked.gltf"],
        ["-r", "x:90", "-o", "{out}/cross.obj"],
    ],
    ids=["node", "bake", "check", "cross-format"],
)
def test_uris_with_spaces_are_file_names(tmp_path, argv):
    """Leading, trailing and repeated spaces, %20 and '+' name the files as written; every apply path reads them."""
    path = spaced_box(tmp_path / "asset")
    out = tmp_path / "out"
    proc = rotcli("apply", path, *[a.format(out=out) for a in argv])
    assert proc.returncode == 0, proc.stderr.decode()
    if argv[-1].endswith(".gltf"):
        written = Path(argv[-1].format(out=out))
        assert (out / SPACED_PNG).read_bytes() == (path.parent / SPACED_PNG).read_bytes()
        (report,) = validate_many([written])
        assert not error_codes(report), report["issues"]["messages"][:3]
        assert report["info"]["resources"] and all(r.get("storage") != "missing" for r in report["info"]["resources"])


def test_info_and_render_read_spaced_uris(tmp_path):
    """info reads the buffer; render draws the texture exactly as for the same asset under plain names."""
    path = spaced_box(tmp_path / "asset")
    proc = rotcli("info", "--json", path)
    assert proc.returncode == 0, proc.stderr.decode()
    assert json.loads(proc.stdout)["meshes"][0]["vertices"] == 24
    plain = corpus_path("gltf/BoxTextured-gltf/BoxTextured.gltf")
    pictures = []
    for source, name in ((path, "spaced.png"), (plain, "plain.png")):
        proc = rotcli("render", source, "-r", "y:30", "--size", "96", "-o", tmp_path / name)
        assert proc.returncode == 0, proc.stderr.decode()
        pictures.append(read_rgb(tmp_path / name))
    # the same pixels (the files differ in their provenance: the input's name)
    assert (pictures[0] == pictures[1]).all()


def test_a_space_is_not_trimmed_into_another_file(tmp_path):
    """A URI ' Box.bin' never reads 'Box.bin': with only the trimmed name present, the file is missing (exit 3)."""
    path = spaced_box(tmp_path / "asset")
    (path.parent / SPACED_BIN).rename(path.parent / SPACED_BIN.strip())
    proc = rotcli("apply", path, "-r", "x:90", "-o", tmp_path / "out.gltf")
    assert proc.returncode == 3
    assert f"referenced file {SPACED_BIN!r} is missing" in error_line(proc)


# ---------------------------------------------------------------- issue 11 item 9: a GLB is one file


def gltf_buffers(path):
    """(JSON, list of buffer bytes) of a .gltf or .glb, read from the spec (external files, data: URIs, BIN)."""
    import base64
    import urllib.parse

    data = Path(path).read_bytes()
    doc, chunk = split_glb(data) if data[:4] == b"glTF" else (json.loads(data), None)
    buffers = []
    for b, buf in enumerate(doc.get("buffers", [])):
        uri = buf.get("uri")
        if uri is None:
            buffers.append(chunk if b == 0 else None)
        elif uri.startswith("data:"):
            buffers.append(base64.b64decode(uri.split(",", 1)[1]))
        else:
            buffers.append((Path(path).parent / urllib.parse.unquote(uri)).read_bytes())
    return doc, buffers


def view_bytes(doc, buffers, v):
    view = doc["bufferViews"][v]
    start = view.get("byteOffset", 0)
    return buffers[view["buffer"]][start : start + view["byteLength"]]


def image_file_bytes(doc, buffers, folder, i):
    import base64
    import urllib.parse

    image = doc["images"][i]
    if "bufferView" in image:
        return view_bytes(doc, buffers, image["bufferView"])
    if image["uri"].startswith("data:"):
        return base64.b64decode(image["uri"].split(",", 1)[1])
    return (Path(folder) / urllib.parse.unquote(image["uri"])).read_bytes()


def assert_same_asset(before_path, after_path, mode):
    """Every original bufferView and image holds the same bytes; every other JSON member is unchanged."""
    before, bufs_before = gltf_buffers(before_path)
    after, bufs_after = gltf_buffers(after_path)
    views = len(before.get("bufferViews", []))
    for v in range(views):
        old, new = before["bufferViews"][v], after["bufferViews"][v]
        assert {k: x for k, x in old.items() if k not in ("buffer", "byteOffset")} == {
            k: x for k, x in new.items() if k not in ("buffer", "byteOffset")
        }
        if mode == "node":
            assert view_bytes(after, bufs_after, v) == view_bytes(before, bufs_before, v), v
    for i in range(len(before.get("images", []))):
        assert image_file_bytes(after, bufs_after, Path(after_path).parent, i) == image_file_bytes(
            before, bufs_before, Path(before_path).parent, i
        )
        assert {k: x for k, x in before["images"][i].items() if k not in ("uri", "bufferView", "mimeType")} == {
            k: x for k, x in after["images"][i].items() if k not in ("uri", "bufferView", "mimeType")
        }
    moved = {"buffers", "bufferViews", "images", "nodes", "scenes", "accessors", "meshes", "asset"}
    assert {k: v for k, v in before.items() if k not in moved} == {k: v for k, v in after.items() if k not in moved}
    if mode == "node":
        assert after["accessors"] == before["accessors"] and after["meshes"] == before["meshes"]
        assert after["nodes"][: len(before["nodes"])] == before["nodes"]  # node mode only appends its root


TO_GLB = [
    "gltf/BoxTextured-gltf/BoxTextured.gltf",
    "gltf/SimpleSkin-gltf/SimpleSkin.gltf",
    "gltf/Suzanne-gltf/Suzanne.gltf",
    "gltf/TextureCoordinateTest-embedded/TextureCoordinateTest.gltf",
    "gltf/TestScene-gltf/TestScene.gltf",
    "gltf/TextureTransformTest-gltf/TextureTransformTest.gltf",
]


@pytest.mark.parametrize(
    "rel, mode", [(rel, mode) for rel in TO_GLB for mode in ("node", "bake") if not (mode == "bake" and "Skin" in rel)]
)  # skins cannot be baked
def test_gltf_to_glb_embeds_every_buffer_and_image(tmp_path, rel, mode):
    """.gltf -> .glb in another folder writes one self-contained file.

    No uri left, bytes kept, no new validator errors.
    """
    source = corpus_path(rel)
    out = tmp_path / "out" / "asset.glb"
    proc = rotcli("apply", source, "-r", "x:90", "--mode", mode, "-o", out)
    assert proc.returncode == 0, proc.stderr.decode()
    assert sorted(p.name for p in out.parent.iterdir()) == ["asset.glb"]
    doc, chunk = split_glb(out.read_bytes())
    assert "uri" not in json.dumps(doc.get("buffers", [])) and all("uri" not in i for i in doc.get("images", []))
    assert (
        len(doc["buffers"]) == 1 and doc["buffers"][0]["byteLength"] <= len(chunk) < doc["buffers"][0]["byteLength"] + 4
    )
    assert_same_asset(source, out, mode)
    before, after = validate_many([source, out])
    assert not set(error_codes(after)) - set(error_codes(before)), after["issues"]["messages"][:5]
    assert all(r["storage"] in ("glb", "buffer-view") for r in after["info"]["resources"]), after["info"]["resources"]


def test_gltf_to_glb_with_spaced_names(tmp_path):
    """The Box With Spaces layout embeds into one GLB too, and a spaced output name is fine."""
    path = spaced_box(tmp_path / "asset")
    out = tmp_path / "out" / "my box.glb"
    proc = rotcli("apply", path, "-r", "z:90", "-o", out)
    assert proc.returncode == 0, proc.stderr.decode()
    assert sorted(p.name for p in out.parent.iterdir()) == ["my box.glb"]
    assert_same_asset(path, out, "node")
    (report,) = validate_many([out])
    assert not error_codes(report)


def test_glb_to_gltf_writes_bin_and_images_beside(tmp_path):
    """Fox.glb (embedded PNG) -> .gltf: the BIN chunk and the image become files beside it.

    The round trip to GLB keeps the bytes.
    """
    source = corpus_path("gltf/Fox-glb/Fox.glb")
    out = tmp_path / "out" / "fox rotated.gltf"
    proc = rotcli("apply", source, "-r", "y:90", "-o", out)
    assert proc.returncode == 0, proc.stderr.decode()
    names = sorted(p.name for p in out.parent.iterdir())
    assert names == ["fox rotated.bin", "fox rotated.gltf", "fox rotated_image0.png"], names
    doc = json.loads(out.read_text())
    assert doc["images"][0]["uri"] == "fox%20rotated_image0.png" and "bufferView" not in doc["images"][0]
    assert doc["buffers"][0]["uri"] == "fox%20rotated.bin"
    assert_same_asset(source, out, "node")
    again = tmp_path / "again.glb"
    assert rotcli("apply", out, "-r", "y:-90", "-o", again).returncode == 0
    assert_same_asset(source, again, "node")
    before, after, back = validate_many([source, out, again])
    assert not error_codes(after) and not error_codes(back) and not error_codes(before)


def test_glb_to_gltf_on_stdout_embeds_data_uris(tmp_path):
    """glb -> gltf on standard output: one document, BIN and image as data: URIs with the image's MIME type."""
    source = corpus_path("gltf/Fox-glb/Fox.glb")
    proc = rotcli("apply", source, "-r", "y:90", "--to", "gltf", "-o", "-")
    assert proc.returncode == 0, proc.stderr.decode()
    (tmp_path / "fox.gltf").write_bytes(proc.stdout)
    doc = json.loads(proc.stdout)
    assert doc["images"][0]["uri"].startswith("data:image/png;base64,")
    assert_same_asset(source, tmp_path / "fox.gltf", "node")
    (report,) = validate_many([tmp_path / "fox.gltf"])
    assert not error_codes(report)


# ---------------------------------------------------------------- issue 14 item 3: GLB node mode as a copy

CORPUS_GLBS = [
    "gltf/Box-glb/Box.glb",
    "gltf/BoxMeshopt-glb/BoxMeshopt.glb",
    "gltf/Fox-glb/Fox.glb",
    "gltf/ClearCoatTest-glb/ClearCoatTest.glb",
    "gltf/SparseMorphCube-glb/singleBlendshapeCube_sparse.glb",
    "gltf/NormalTangentMirrorTest-glb/NormalTangentMirrorTest.glb",
]


@pytest.mark.parametrize(
    "options", [[], ["--pivot", "center"], ["--pivot", "1,2,3"]], ids=["origin", "center", "point"]
)
@pytest.mark.parametrize("rel", CORPUS_GLBS)
def test_node_copy_equals_stdout_and_stdin(tmp_path, rel, options):
    """File -> file (the BIN chunk copied in the kernel) gives the bytes of -o - and of stdin -> stdout."""
    source = corpus_path(rel)
    out = tmp_path / "out.glb"
    proc = rotcli("apply", source, "-r", "axis:1,2,3:37", *options, "-o", out)
    to_stdout = rotcli("apply", source, "-r", "axis:1,2,3:37", *options, "-o", "-")
    assert (proc.returncode, proc.stderr) == (to_stdout.returncode, to_stdout.stderr)
    if proc.returncode:  # a pivot from compressed geometry: refused alike
        assert proc.returncode == 3 and not out.exists()
        return
    assert to_stdout.stdout == out.read_bytes()
    if options != ["--pivot", "center"]:  # a pivot from the geometry needs a file it can read twice
        piped = rotcli(
            "apply", "-", "--from", "glb", "-r", "axis:1,2,3:37", *options, "-o", "-", input=source.read_bytes()
        )
        assert piped.returncode == 0 and piped.stdout == out.read_bytes()
    assert split_glb(out.read_bytes())[1] == split_glb(source.read_bytes())[1]
    before, after = validate_many([source, out])
    assert not set(error_codes(after)) - set(error_codes(before))


def _big_glb(path, extra_bytes):
    """Box.glb whose one buffer ends in ``extra_bytes`` more bytes that nothing refers to (a big, valid BIN chunk)."""
    doc, chunk = split_glb(corpus_path("gltf/Box-glb/Box.glb").read_bytes())
    doc["buffers"][0]["byteLength"] = len(chunk) + extra_bytes
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    with open(path, "wb") as out:
        out.write(struct.pack("<4sII", b"glTF", 2, 12 + 8 + len(text) + 8 + len(chunk) + extra_bytes))
        out.write(struct.pack("<II", len(text), 0x4E4F534A) + text)
        out.write(struct.pack("<II", len(chunk) + extra_bytes, 0x004E4942) + chunk)
        out.truncate(out.tell() + extra_bytes)  # zeros (sparse on disk)
    return path


def _peak_rss_mib(*args):
    proc = subprocess.Popen(
        [sys.executable, "-m", "rotcli", *map(str, args)], cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    _, status, usage = os.wait4(proc.pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0, proc.stderr.read().decode()
    proc.stderr.close()
    return usage.ru_maxrss / 1024


def test_node_mode_does_not_hold_the_bin_chunk(tmp_path):
    """A GLB with a 96 MiB BIN chunk: node mode peaks within 24 MiB of `rotcli matrix` (reading it would add 96)."""
    big = _big_glb(tmp_path / "big.glb", 96 << 20)
    floor = _peak_rss_mib("matrix", "x:90")
    node = _peak_rss_mib("apply", big, "-r", "x:90", "-o", tmp_path / "out.glb")
    assert node < floor + 24, (node, floor)
    assert split_glb((tmp_path / "out.glb").read_bytes())[1] == split_glb(big.read_bytes())[1]
    (report,) = validate_many([tmp_path / "out.glb"])
    assert not error_codes(report)


def test_node_copy_in_place_and_dry_run(tmp_path):
    """--in-place copies from the file it replaces; --dry-run writes nothing; both give what -o - gives."""
    source = corpus_path("gltf/Fox-glb/Fox.glb")
    expected = rotcli("apply", source, "-r", "z:90", "-o", "-").stdout
    target = tmp_path / "fox.glb"
    shutil.copy(source, target)
    dry = rotcli("apply", target, "-r", "z:90", "--dry-run", "--json", "-o", tmp_path / "never.glb")
    assert dry.returncode == 0 and not (tmp_path / "never.glb").exists()
    assert json.loads(dry.stdout)["counts"]["skins"] == 1
    proc = rotcli("apply", target, "-r", "z:90", "--in-place")
    assert proc.returncode == 0, proc.stderr.decode()
    assert target.read_bytes() == expected
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fox.glb"]


def _truncated_bin():
    data = corpus_path("gltf/Box-glb/Box.glb").read_bytes()
    return data[:-8]


def _declared_short():
    data = bytearray(corpus_path("gltf/Box-glb/Box.glb").read_bytes())
    struct.pack_into("<I", data, 8, len(data) + 4)
    return bytes(data)


def _bin_chunk_past_end():
    data = bytearray(corpus_path("gltf/Box-glb/Box.glb").read_bytes())
    jlen = struct.unpack_from("<I", data, 12)[0]
    struct.pack_into("<I", data, 20 + jlen, 0xFFFFFFF0)
    return bytes(data)


def _buffer_longer_than_bin():
    doc, chunk = split_glb(corpus_path("gltf/Box-glb/Box.glb").read_bytes())
    doc["buffers"][0]["byteLength"] = len(chunk) + 64
    return join_glb(doc, chunk)


def _two_bin_chunks():
    data = corpus_path("gltf/Box-glb/Box.glb").read_bytes()
    tail = struct.pack("<II", 4, 0x004E4942) + b"\0" * 4
    out = bytearray(data + tail)
    struct.pack_into("<I", out, 8, len(out))
    return bytes(out)


def _external_bin_missing():
    doc, chunk = split_glb(corpus_path("gltf/Box-glb/Box.glb").read_bytes())
    doc["buffers"].append({"byteLength": 4, "uri": "absent.bin"})
    return join_glb(doc, chunk)


MALFORMED_GLB = {
    "truncated": _truncated_bin,
    "header-length-wrong": _declared_short,
    "bin-chunk-past-end": _bin_chunk_past_end,
    "buffer-longer-than-bin": _buffer_longer_than_bin,
    "two-bin-chunks": _two_bin_chunks,
    "external-bin-missing": _external_bin_missing,
    "empty": lambda: b"",
    "corpus-WrongJsonLength": lambda: corpus_path("broken/glb-WrongJsonLength/WrongJsonLength.glb").read_bytes(),
}


@pytest.mark.parametrize("case", sorted(MALFORMED_GLB))
def test_node_copy_refuses_what_the_in_memory_path_refuses(tmp_path, case):
    """File -> file, -o - and stdin give one and the same exit 3 message; the destination keeps its bytes."""
    path = tmp_path / "in" / "bad.glb"
    path.parent.mkdir()
    path.write_bytes(MALFORMED_GLB[case]())
    out = tmp_path / "out.glb"
    out.write_bytes(OLD)
    to_file = rotcli("apply", path, "-r", "x:90", "-o", out)
    to_stdout = rotcli("apply", path, "-r", "x:90", "-o", "-")
    assert to_file.returncode == to_stdout.returncode == 3, (to_file.stderr, to_stdout.stderr)
    assert error_line(to_file) == error_line(to_stdout)
    assert out.read_bytes() == OLD and not to_stdout.stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in", "out.glb"]


def _limit_file_size():
    resource.setrlimit(resource.RLIMIT_FSIZE, (1 << 20, 1 << 20))


def test_node_copy_full_disk_is_exit_4(tmp_path):
    """A copy cut short by RLIMIT_FSIZE (as a full disk): exit 4, one line, the destination untouched, no temporary."""
    big = _big_glb(tmp_path / "big.glb", 4 << 20)
    out = tmp_path / "out" / "big.glb"
    out.parent.mkdir()
    out.write_bytes(OLD)
    proc = rotcli("apply", big, "-r", "x:90", "-o", out, preexec_fn=_limit_file_size)
    assert proc.returncode == 4, proc.stderr.decode()
    assert error_line(proc).startswith(f"rotcli: error: cannot write {out}")
    assert out.read_bytes() == OLD and sorted(p.name for p in out.parent.iterdir()) == ["big.glb"]


def test_node_stream_notices_a_file_that_shrinks(tmp_path):
    """The BIN chunk is copied after the checks: a file cut short in between is an InputError, not a short GLB."""
    from rotcli.errors import InputError
    from rotcli.formats import gltf

    path = tmp_path / "box.glb"
    shutil.copy(corpus_path("gltf/Box-glb/Box.glb"), path)
    stream = gltf.open_node_stream(path, "glb")
    os.truncate(path, path.stat().st_size - 100)
    with open(tmp_path / "out.glb", "wb") as handle, pytest.raises(InputError, match="changed while rotcli read it"):
        stream.write_rotated(handle, np.eye(4))


# ---------------------------------------------------------------- issue 11 item 8b: one parser, one message


@pytest.mark.parametrize("case", sorted(set(MALFORMED_GLB) - {"external-bin-missing"}) + ["nan-literal"])
def test_every_command_words_a_malformed_glb_alike(tmp_path, case):
    """apply, render and info refuse a malformed GLB with exit 3 and the very same line."""
    path = tmp_path / "bad.glb"
    if case == "nan-literal":
        doc, chunk = split_glb(corpus_path("gltf/Box-glb/Box.glb").read_bytes())
        doc["nodes"][1]["translation"] = [0, 0, 0]
        path.write_bytes(join_glb(doc, chunk).replace(b"[0, 0, 0]", b"[NaN, 0, 0]"))
    else:
        path.write_bytes(MALFORMED_GLB[case]())
    runs = [
        rotcli("apply", path, "-r", "x:90", "-o", tmp_path / "out.glb"),
        rotcli("render", path, "--size", "32", "-o", tmp_path / "out.png"),
        rotcli("info", path),
    ]
    assert [r.returncode for r in runs] == [3, 3, 3], [r.stderr for r in runs]
    lines = {error_line(r) for r in runs}
    assert len(lines) == 1, lines
    assert not (tmp_path / "out.glb").exists() and not (tmp_path / "out.png").exists()


# ---------------------------------------------------------------- issue 12 item 6: a zero-length BIN chunk


def _zero_bin(variant):
    doc, _chunk = split_glb(corpus_path("gltf/Box-glb/Box.glb").read_bytes())
    if variant == "buffer-needs-bin":
        pass  # buffers[0] (648 bytes) is the BIN chunk, which holds nothing
    elif variant == "accessors-without-data":
        doc.pop("buffers"), doc.pop("bufferViews")
        doc["meshes"][0]["primitives"][0].pop("indices")
        doc["accessors"] = [
            {k: v for k, v in a.items() if k not in ("bufferView", "byteOffset")} for a in doc["accessors"]
        ]
        doc["meshes"][0]["primitives"][0]["attributes"] = {"NORMAL": 1, "POSITION": 2}
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    body = struct.pack("<II", len(text), 0x4E4F534A) + text + struct.pack("<II", 0, 0x004E4942)
    return struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body


@pytest.mark.parametrize("variant", ["buffer-needs-bin", "accessors-without-data"])
def test_zero_length_bin_chunk_is_exit_3_before_any_write(tmp_path, variant):
    """render and info refuse a GLB whose empty BIN chunk leaves its geometry without bytes.

    Exit 3, one line, no picture.
    """
    path = tmp_path / "zero.glb"
    path.write_bytes(_zero_bin(variant))
    for argv in (
        ["render", path, "--size", "32", "-o", tmp_path / "out.png"],
        ["info", path],
        ["apply", path, "-r", "x:90", "-o", tmp_path / "out.obj"],
    ):
        proc = rotcli(*argv)
        assert proc.returncode == 3, (argv[0], proc.stderr.decode())
        line = error_line(proc)
        assert "Traceback" not in proc.stderr.decode() and "internal error" not in line
        assert ("only 0 bytes are present" if variant == "buffer-needs-bin" else "has no bufferView") in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["zero.glb"]
