"""``apply --mode bake`` of optimised glTF (issue 20 item 4): the output stays optimised.

Each output is judged independently of rotcli's writer: the Khronos
glTF-Validator, its size against the input's, its extensions and component
types, and its world positions decoded twice, by glTF-Transform
(``dequantize`` / ``copy``, which writes plain floats) and by rotcli's own
decoder, read here straight from the glTF spec, against ``M ·`` the decoded
input (scipy builds ``M``; rotcli's core is not the oracle).
"""

import json
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from conftest import REPO
from validator import error_codes, validate_many

FIXTURES = REPO / "tests" / "fixtures" / "optimised"
BASES = ("box", "box_textured", "bracket")
GLTF_TRANSFORM = REPO / "node_modules" / ".bin" / "gltf-transform"
QUANTIZATION = "KHR_mesh_quantization"
DRACO = "KHR_draco_mesh_compression"
#: spec -> the 4x4 it means, built with scipy (the test oracle)
ROTATIONS = {
    "x:90": Rotation.from_euler("x", 90, degrees=True).as_matrix(),
    "axis:1,2,3:37": Rotation.from_rotvec(np.radians(37) * np.array([1, 2, 3]) / np.sqrt(14)).as_matrix(),
    "mirror:y": np.diag([1.0, -1.0, 1.0]),
}
_DTYPES = {5120: "i1", 5121: "u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
_NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}


def rotcli(*args, env=None):
    """The installed rotcli in a subprocess (exit codes and stderr as a user sees them)."""
    return subprocess.run(
        [sys.executable, "-m", "rotcli", *map(str, args)], capture_output=True, text=True, env=env, timeout=300
    )


def matrix4(spec):
    out = np.eye(4)
    out[:3, :3] = ROTATIONS[spec]
    return out


def split_glb(path):
    data = Path(path).read_bytes()
    length = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + length])
    blob = data[28 + length : 28 + length + struct.unpack_from("<I", data, 20 + length)[0]]
    return doc, blob


def write_glb(path, doc, blob):
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    blob = bytes(blob) + b"\0" * (-len(blob) % 4)
    body = struct.pack("<I4s", len(text), b"JSON") + text + struct.pack("<I4s", len(blob), b"BIN\0") + blob
    Path(path).write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body)


def _accessor(doc, blob, index):
    """Accessor ``index`` as float64 (count, ncomp), normalised integers mapped as glTF says."""
    acc = doc["accessors"][index]
    dtype, ncomp = np.dtype(_DTYPES[acc["componentType"]]), _NCOMP[acc["type"]]
    view = doc["bufferViews"][acc["bufferView"]]
    stride = view.get("byteStride", dtype.itemsize * ncomp)
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    rows = np.ndarray((acc["count"], ncomp), dtype, blob, start, (stride, dtype.itemsize)).astype(np.float64)
    if acc.get("normalized"):
        rows = np.maximum(rows / np.iinfo(dtype).max, -1.0)
    return rows


def _local(node):
    if "matrix" in node:
        return np.array(node["matrix"], dtype=np.float64).reshape(4, 4).T
    out = np.eye(4)
    out[:3, :3] = Rotation.from_quat(node.get("rotation", [0, 0, 0, 1])).as_matrix() * node.get("scale", [1, 1, 1])
    out[:3, 3] = node.get("translation", [0, 0, 0])
    return out


def world(path, semantic="POSITION"):
    """``[(world (n, 3) array, world matrix), ...]`` per primitive instance of an uncompressed GLB, scene order."""
    doc, blob = split_glb(path)
    out = []
    stack = [(n, np.eye(4)) for n in reversed(doc["scenes"][doc.get("scene", 0)]["nodes"])]
    while stack:
        n, parent = stack.pop()
        node = doc["nodes"][n]
        matrix = parent @ _local(node)
        for prim in doc["meshes"][node["mesh"]]["primitives"] if "mesh" in node else []:
            values = _accessor(doc, blob, prim["attributes"][semantic])[:, :3]
            if semantic == "POSITION":
                values = values @ matrix[:3, :3].T + matrix[:3, 3]
            else:
                values = values @ np.linalg.inv(matrix[:3, :3])  # the normal matrix, row vectors
                values /= np.linalg.norm(values, axis=1, keepdims=True)
            out.append((values, matrix))
        stack.extend((c, matrix) for c in reversed(node.get("children", [])))
    return out


def decoded_by_gltf_transform(path, tmp_path):
    """glTF-Transform's plain-float rewrite of ``path`` (``dequantize``; ``copy`` decodes Draco and meshopt)."""
    if not GLTF_TRANSFORM.exists() or shutil.which("node") is None:
        pytest.skip("@gltf-transform/cli is not installed (run npm ci)")
    doc, _ = split_glb(path)
    command = "dequantize" if QUANTIZATION in doc.get("extensionsUsed", []) else "copy"
    out = tmp_path / f"{Path(path).stem}_gt_{command}.glb"
    proc = subprocess.run([str(GLTF_TRANSFORM), command, str(path), str(out)], capture_output=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert not {QUANTIZATION, DRACO} & set(split_glb(out)[0].get("extensionsUsed", []))
    return out


def decoded_by_rotcli(path, tmp_path):
    from rotcli.formats import gltf_document, read_source
    from rotcli.formats.gltf_decode import plain_glb

    out = tmp_path / f"{Path(path).stem}_rotcli_plain.glb"
    out.write_bytes(plain_glb(gltf_document.load(read_source(path))))
    return out


def quantization_step(path):
    """The largest world-space step of a KHR_mesh_quantization file's POSITION integers."""
    doc, _ = split_glb(path)
    step = 0.0
    stack = [(n, np.eye(4)) for n in doc["scenes"][doc.get("scene", 0)]["nodes"]]
    while stack:
        n, parent = stack.pop()
        matrix = parent @ _local(doc["nodes"][n])
        for prim in doc["meshes"][doc["nodes"][n]["mesh"]]["primitives"] if "mesh" in doc["nodes"][n] else []:
            acc = doc["accessors"][prim["attributes"]["POSITION"]]
            unit = 1 / np.iinfo(_DTYPES[acc["componentType"]]).max if acc.get("normalized") else 1.0
            step = max(step, unit * float(np.linalg.norm(matrix[:3, :3], axis=0).max()))
        stack.extend((c, matrix) for c in doc["nodes"][n].get("children", []))
    return step


def assert_positions(got, want, tolerance, ordered=True):
    """Per-instance world positions equal within ``tolerance`` (max-norm); by index, or as point sets."""
    assert len(got) == len(want)
    for (g, _), (w, _) in zip(got, want, strict=True):
        if ordered:
            assert g.shape == w.shape
            error = np.abs(g - w).max()
        else:
            error = max(cKDTree(g).query(w, p=np.inf)[0].max(), cKDTree(w).query(g, p=np.inf)[0].max())
        assert error <= tolerance, (error, tolerance)


def turned(instances, spec):
    m = matrix4(spec)
    return [(v @ m[:3, :3].T + m[:3, 3], m @ w) for v, w in instances]


def attribute_types(doc):
    return [
        {
            sem: (doc["accessors"][a]["componentType"], doc["accessors"][a].get("normalized", False))
            for sem, a in p["attributes"].items()
        }
        for mesh in doc["meshes"]
        for p in mesh["primitives"]
    ]


def bake_checked(tmp_path, source, spec, extensions):
    """``apply -r SPEC --mode bake --check`` of ``source``; the output (path, JSON) once it is validator-clean as
    the input, at most 1.25x its size and still declaring ``extensions`` (used and required)."""
    out = tmp_path / "out.glb"
    proc = rotcli("apply", source, "-r", spec, "--mode", "bake", "-o", out, "--check")
    assert proc.returncode == 0, proc.stderr
    report_in, report_out = validate_many([source, out])
    assert error_codes(report_out) == error_codes(report_in) == {}
    assert out.stat().st_size <= 1.25 * source.stat().st_size
    doc = split_glb(out)[0]
    for key in ("extensionsUsed", "extensionsRequired"):
        assert all(extension in doc[key] for extension in extensions)
    return out, doc


# ---------------------------------------------------------------- KHR_mesh_quantization


@pytest.mark.parametrize("spec", list(ROTATIONS))
@pytest.mark.parametrize("base", BASES)
def test_bake_of_quantized_file_stays_quantized_valid_small_and_within_one_step(tmp_path, base, spec):
    source = FIXTURES / f"{base}_quantize.glb"
    out, doc_out = bake_checked(tmp_path, source, spec, [QUANTIZATION])
    doc_in = split_glb(source)[0]
    assert attribute_types(doc_out) == attribute_types(doc_in)  # same component types and normalized flags
    step = quantization_step(out)
    expected = turned(world(decoded_by_gltf_transform(source, tmp_path)), spec)
    for decoded in (decoded_by_gltf_transform(out, tmp_path), decoded_by_rotcli(out, tmp_path)):
        assert_positions(world(decoded), expected, step)
        # the plain original: the input's own quantisation error on top (glTF-Transform's grid is not
        # centred on the plain values: up to 1.33 of its steps seen, so two)
        assert_positions(
            world(decoded), turned(world(FIXTURES / f"{base}_plain.glb"), spec), step + 2 * quantization_step(source)
        )
        normals_in = turned(world(decoded_by_gltf_transform(source, tmp_path), "NORMAL"), spec)
        # unit vectors rounded to 1/32767 twice: well inside 1e-3
        assert_positions(world(decoded, "NORMAL"), normals_in, 1e-3)


@pytest.mark.parametrize("variant", ["quantize", "meshopt"])
def test_bake_of_a_quantized_mesh_drawn_twice_gives_each_node_its_dequantisation(tmp_path, variant):
    doc, blob = split_glb(FIXTURES / f"box_{variant}.glb")
    doc["nodes"].append({"mesh": 0, "translation": [2, 0, 0], "scale": [0.25, 0.25, 0.25]})
    doc["scenes"][0]["nodes"].append(len(doc["nodes"]) - 1)
    source, out = tmp_path / "twice.glb", tmp_path / "out.glb"
    write_glb(source, doc, blob)
    spec = "axis:1,2,3:37"
    proc = rotcli("apply", source, "-r", spec, "--mode", "bake", "-o", out, "--check")
    assert proc.returncode == 0, proc.stderr
    report_in, report_out = validate_many([source, out])
    assert error_codes(report_out) == error_codes(report_in) == {}
    after = split_glb(out)[0]
    # two world transforms, two baked meshes, each node with its own new dequantisation
    assert len(after["meshes"]) == 2 and {n["mesh"] for n in after["nodes"] if "mesh" in n} == {0, 1}
    expected = turned(world(decoded_by_gltf_transform(source, tmp_path)), spec)
    assert_positions(world(decoded_by_gltf_transform(out, tmp_path)), expected, quantization_step(out))


def test_bake_refuses_a_quantized_mesh_on_a_node_with_children_and_leaves_the_destination(tmp_path):
    doc, blob = split_glb(FIXTURES / "box_quantize.glb")
    doc["nodes"].append({"translation": [0, 1, 0]})
    doc["nodes"][1]["children"] = [len(doc["nodes"]) - 1]
    source, out = tmp_path / "children.glb", tmp_path / "out" / "out.glb"
    write_glb(source, doc, blob)
    out.parent.mkdir()
    out.write_bytes(b"old")
    proc = rotcli("apply", source, "-r", "x:90", "--mode", "bake", "-o", out)
    assert proc.returncode == 3
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("rotcli: error: "), lines
    assert "nodes[1]" in lines[0] and "children" in lines[0] and "--mode node" in lines[0]
    assert out.read_bytes() == b"old" and [p.name for p in out.parent.iterdir()] == ["out.glb"]
    assert rotcli("apply", source, "-r", "x:90", "-o", out).returncode == 0  # node mode: the lossless default


# ---------------------------------------------------------------- KHR_draco_mesh_compression


def draco_step(path, bits=14):
    """One step of ``bits``-bit quantisation (what bake writes for a stream at glTF-Transform's default)
    over each POSITION box's longest side, in world units."""
    doc, _ = split_glb(path)
    step = 0.0
    stack = [(n, np.eye(4)) for n in doc["scenes"][doc.get("scene", 0)]["nodes"]]
    while stack:
        n, parent = stack.pop()
        matrix = parent @ _local(doc["nodes"][n])
        for prim in doc["meshes"][doc["nodes"][n]["mesh"]]["primitives"] if "mesh" in doc["nodes"][n] else []:
            acc = doc["accessors"][prim["attributes"]["POSITION"]]
            side = max(h - lo for h, lo in zip(acc["max"], acc["min"], strict=True))
            step = max(step, side / (2**bits - 1) * float(np.linalg.norm(matrix[:3, :3], axis=0).max()))
        stack.extend((c, matrix) for c in doc["nodes"][n].get("children", []))
    return step


def vertex_rows(path, spec=None):
    """Per instance: each vertex as (world position, world normal, uv) rows, turned by ``spec`` when given."""
    positions, normals = world(path), world(path, "NORMAL")
    doc, blob = split_glb(path)
    uvs = [
        _accessor(doc, blob, p["attributes"]["TEXCOORD_0"]) if "TEXCOORD_0" in p["attributes"] else np.zeros((0, 2))
        for n in _scene_nodes(doc)
        for p in doc["meshes"][doc["nodes"][n]["mesh"]]["primitives"]
    ]
    m = matrix4(spec) if spec else np.eye(4)
    return [
        (p @ m[:3, :3].T + m[:3, 3], nrm @ m[:3, :3].T, uv if len(uv) else np.zeros((len(p), 0)))
        for (p, _), (nrm, _), uv in zip(positions, normals, uvs, strict=True)
    ]


def _scene_nodes(doc):
    out, stack = [], list(reversed(doc["scenes"][doc.get("scene", 0)]["nodes"]))
    while stack:
        n = stack.pop()
        if "mesh" in doc["nodes"][n]:
            out.append(n)
        stack.extend(reversed(doc["nodes"][n].get("children", [])))
    return out


def assert_same_vertices(got, want, tolerances):
    """Every vertex of each side has one on the other within ``tolerances`` (position, normal, uv) at once.

    The Draco encoder may reorder and merge vertices, so the vertices are matched as sets of
    (position, normal, uv) rows, each part scaled by its tolerance (max-norm).
    """
    assert len(got) == len(want)
    for g, w in zip(got, want, strict=True):
        scaled = [np.hstack([part / tol for part, tol in zip(side, tolerances, strict=True)]) for side in (g, w)]
        error = max(
            cKDTree(scaled[0]).query(scaled[1], p=np.inf)[0].max(),
            cKDTree(scaled[1]).query(scaled[0], p=np.inf)[0].max(),
        )
        assert error <= 1.0, error


@pytest.mark.parametrize("spec", list(ROTATIONS))
@pytest.mark.parametrize("base", BASES)
def test_bake_of_draco_file_stays_draco_valid_small_and_within_one_step(tmp_path, base, spec):
    source = FIXTURES / f"{base}_draco.glb"
    out, doc = bake_checked(tmp_path, source, spec, [DRACO])
    for mesh in doc["meshes"]:
        for prim in mesh["primitives"]:
            assert DRACO in prim["extensions"]
            assert all("bufferView" not in doc["accessors"][a] for a in prim["attributes"].values())
    expected = vertex_rows(decoded_by_gltf_transform(source, tmp_path), spec)
    # positions within one 14-bit step; normals (10 bits, octahedral) and uvs (12 bits) within a few of theirs
    tolerances = (draco_step(out), 4e-3, 1e-3)
    for decoded in (decoded_by_gltf_transform(out, tmp_path), decoded_by_rotcli(out, tmp_path)):
        assert_same_vertices(vertex_rows(decoded), expected, tolerances)
        faces_in = split_glb(decoded_by_gltf_transform(source, tmp_path))[0]["accessors"][0]["count"]
        assert split_glb(decoded)[0]["accessors"][0]["count"] == faces_in  # no triangle lost


def draco_streams(path):
    """``[(attributes map, stream bytes), ...]`` of a GLB's Draco primitives."""
    doc, blob = split_glb(path)
    out = []
    for mesh in doc["meshes"]:
        for prim in mesh["primitives"]:
            ext = prim["extensions"][DRACO]
            view = doc["bufferViews"][ext["bufferView"]]
            start = view.get("byteOffset", 0)
            out.append((ext["attributes"], bytes(blob[start : start + view["byteLength"]])))
    return out


def stated_bits(path):
    """Per Draco primitive: ``{semantic: bits}`` as its stream states them (rotcli's bitstream parser)."""
    from rotcli.formats.draco_bitstream import read_quantization

    out = []
    for ids, stream in draco_streams(path):
        by_id = {a.unique_id: a.quantization.bits for a in read_quantization(stream)}
        out.append({semantic: by_id[i] for semantic, i in ids.items()})
    return out


#: glTF-Transform fixtures at other bits than its defaults (tests/fixtures/make_optimised.sh):
#: (positions, normals, texcoords) and how their streams are coded
OTHER_BITS = {
    "bracket_draco_q11.glb": (11, 8, 10),  # edgebreaker, standard traversal
    "bracket_draco_fast_q16.glb": (16, 12, 9),  # edgebreaker at encode speed 7
    "box_textured_draco_sequential_q9.glb": (9, 6, 14),  # sequential
}


@pytest.mark.parametrize("spec", list(ROTATIONS))
@pytest.mark.parametrize("name", sorted(OTHER_BITS))
def test_bake_of_draco_file_keeps_its_own_quantisation_bits(tmp_path, name, spec):
    source = FIXTURES / name
    positions, normals, texcoords = OTHER_BITS[name]
    want = {"POSITION": positions, "NORMAL": normals, "TEXCOORD_0": texcoords}
    assert stated_bits(source) == [want]  # the fixture is what the test says it is
    # --check (in bake_checked) judges the output on its stream's own grid: at 9 bits the 11 bits
    # check.py assumes for an unparsed stream would fail it
    out, _ = bake_checked(tmp_path, source, spec, [DRACO])
    assert stated_bits(out) == [want]
    expected = vertex_rows(decoded_by_gltf_transform(source, tmp_path), spec)
    # positions within one step of the kept bits; normals and uvs within a few of theirs
    tolerances = (draco_step(out, positions), 8 / (2**normals - 1), 4 / (2**texcoords - 1))
    for decoded in (decoded_by_gltf_transform(out, tmp_path), decoded_by_rotcli(out, tmp_path)):
        assert_same_vertices(vertex_rows(decoded), expected, tolerances)
    if positions < 14:  # fewer bits than the defaults: the stream is smaller than one at 14/10/12 would be
        sequential = draco_streams(source)[0][1][8] == 0
        kept = draco_streams(out)[0][1]
        assert len(kept) < len(_encoded_at_default_bits(kept, sequential))


def _encoded_at_default_bits(stream, sequential):
    from rotcli.formats.gltf_reencode import EDGEBREAKER_LEVEL

    dracopy = pytest.importorskip("DracoPy")
    mesh = dracopy.decode(stream)
    return dracopy.encode(
        np.asarray(mesh.points, dtype=np.float64),
        np.asarray(mesh.faces),
        quantization_bits=14,
        compression_level=0 if sequential else EDGEBREAKER_LEVEL,
        preserve_order=sequential,
        normals=np.asarray(mesh.normals, dtype=np.float64),
        normal_quantization_bits=10,
        tex_coord=np.asarray(mesh.tex_coord, dtype=np.float64),
        tex_coord_quantization_bits=12,
    )


def test_the_bits_to_encode_with_fall_back_to_the_defaults_only_where_the_stream_states_none():
    from rotcli.formats.gltf_reencode import DEFAULT_BITS, MAX_BITS, stream_bits

    dracopy = pytest.importorskip("DracoPy")
    ids, stream = draco_streams(FIXTURES / "bracket_draco_q11.glb")[0]
    assert stream_bits(stream, ids) == {"POSITION": 11, "NORMAL": 8, "TEXCOORD_0": 10}
    # a stream the parser refuses (here: another bitstream version) keeps every default
    assert (
        stream_bits(stream[:6] + b"\x01" + stream[7:], ids)
        == DEFAULT_BITS
        == {
            "POSITION": 14,
            "NORMAL": 10,
            "TEXCOORD_0": 12,
        }
    )
    # an unquantised attribute (DracoPy without texcoord bits) gets its default, the others their own
    mesh = dracopy.decode(stream)
    unquantised = dracopy.encode(
        np.asarray(mesh.points, dtype=np.float64),
        np.asarray(mesh.faces),
        quantization_bits=9,
        normals=np.asarray(mesh.normals, dtype=np.float64),
        normal_quantization_bits=7,
        tex_coord=np.asarray(mesh.tex_coord, dtype=np.float64),
    )
    types = {0: "POSITION", 1: "NORMAL", 3: "TEXCOORD_0"}
    ids = {types[a["attribute_type"]]: a["unique_id"] for a in dracopy.decode(unquantised).attributes}
    assert stream_bits(unquantised, ids) == {"POSITION": 9, "NORMAL": 7, "TEXCOORD_0": 12}
    # more than MAX_BITS (a stream may state 30, which DracoPy takes seconds to encode): MAX_BITS
    fine = dracopy.encode(
        np.asarray(mesh.points, dtype=np.float64),
        np.asarray(mesh.faces),
        quantization_bits=22,
        normals=np.asarray(mesh.normals, dtype=np.float64),
        normal_quantization_bits=21,
        tex_coord=np.asarray(mesh.tex_coord, dtype=np.float64),
        tex_coord_quantization_bits=20,
    )
    ids = {types[a["attribute_type"]]: a["unique_id"] for a in dracopy.decode(fine).attributes}
    assert MAX_BITS == 20 and stream_bits(fine, ids) == {"POSITION": 20, "NORMAL": 20, "TEXCOORD_0": 20}


def _without_dracopy(tmp_path):
    import os

    blocker = tmp_path / "no_draco"
    blocker.mkdir()
    (blocker / "DracoPy.py").write_text("raise ImportError('blocked by the test')\n")
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(blocker), *sys.path])}


def test_bake_of_draco_without_the_encoder_is_one_line_exit_2_before_writing(tmp_path):
    env = _without_dracopy(tmp_path)
    source = FIXTURES / "bracket_draco.glb"
    folder = tmp_path / "out"
    folder.mkdir()
    out = folder / "out.glb"
    out.write_bytes(b"old")
    proc = rotcli("apply", source, "-r", "x:90", "--mode", "bake", "-o", out, env=env)
    assert proc.returncode == 2
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, lines
    assert lines[0] == (
        f"rotcli: error: {source}: meshes[0].primitives[0]: baking a Draco-compressed file needs the Draco "
        "encoder: pip install 'rotcli[draco]'"
    )
    assert out.read_bytes() == b"old" and [p.name for p in folder.iterdir()] == ["out.glb"]
    proc = rotcli("apply", source, "-r", "x:90", "-o", out, env=env)  # node mode: the lossless default
    assert proc.returncode == 0, proc.stderr


def test_bake_refuses_a_draco_attribute_the_encoder_cannot_write(tmp_path):
    doc, blob = split_glb(FIXTURES / "box_textured_draco.glb")
    prim = doc["meshes"][0]["primitives"][0]
    doc["accessors"].append(dict(doc["accessors"][prim["attributes"]["TEXCOORD_0"]]))
    prim["attributes"]["TEXCOORD_1"] = len(doc["accessors"]) - 1
    prim["extensions"][DRACO]["attributes"]["TEXCOORD_1"] = prim["extensions"][DRACO]["attributes"]["TEXCOORD_0"]
    source, out = tmp_path / "two_uvs.glb", tmp_path / "out.glb"
    write_glb(source, doc, blob)
    proc = rotcli("apply", source, "-r", "x:90", "--mode", "bake", "-o", out)
    assert proc.returncode == 3
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and "TEXCOORD_1" in lines[0] and "--mode node" in lines[0], lines
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["two_uvs.glb"]


def test_bake_of_a_draco_stream_that_decodes_to_nan_is_one_line_and_no_encoder_noise(tmp_path):
    # tests/fixtures/draco_nan_texcoord.glb: a fuzz mutant of box_textured_draco.glb whose TEXCOORD_0
    # decodes to NaN; DracoPy's encoder printed "Draco encoding error: ..." on stderr before raising
    source, out = FIXTURES.parent / "draco_nan_texcoord.glb", tmp_path / "out.glb"
    proc = rotcli("apply", source, "-r", "x:90", "--mode", "bake", "-o", out)
    assert proc.returncode == 3
    expected = (
        f"rotcli: error: {source}: meshes[0].primitives[0]: its decoded TEXCOORD_0 holds NaN or infinite values, "
        "which the Draco encoder cannot write; use --mode node, which keeps the data untouched"
    )
    assert proc.stderr.splitlines() == [expected]
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_native_stderr_is_silenced_only_inside_the_block():
    code = (
        "import os, sys\n"
        "from rotcli.confined import native_stderr_silenced\n"
        "sys.stderr.write('before ')\n"
        "with native_stderr_silenced():\n"
        "    os.write(2, b'native noise ')\n"
        "os.write(2, b'after')\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stderr == "before after"


def test_bake_of_a_draco_mesh_drawn_twice_encodes_each_placement(tmp_path):
    doc, blob = split_glb(FIXTURES / "bracket_draco.glb")
    doc["nodes"].append({"mesh": 0, "translation": [0, 4, 0]})
    doc["scenes"][0]["nodes"].append(len(doc["nodes"]) - 1)
    source, out = tmp_path / "twice.glb", tmp_path / "out.glb"
    write_glb(source, doc, blob)
    spec = "axis:1,2,3:37"
    proc = rotcli("apply", source, "-r", spec, "--mode", "bake", "-o", out, "--check")
    assert proc.returncode == 0, proc.stderr
    report_in, report_out = validate_many([source, out])
    assert error_codes(report_out) == error_codes(report_in) == {}
    after = split_glb(out)[0]
    streams = {p["extensions"][DRACO]["bufferView"] for m in after["meshes"] for p in m["primitives"]}
    assert len(after["meshes"]) == 2 and len(streams) == 2
    expected = vertex_rows(decoded_by_gltf_transform(source, tmp_path), spec)
    assert_same_vertices(vertex_rows(decoded_by_gltf_transform(out, tmp_path)), expected, (draco_step(out), 4e-3, 1e-3))


# ---------------------------------------------------------------- EXT_meshopt_compression

MESHOPT = "EXT_meshopt_compression"


def _streams(path):
    """{view index: (mode, compressed bytes)} of a GLB's meshopt views."""
    doc, blob = split_glb(path)
    out = {}
    for v, view in enumerate(doc["bufferViews"]):
        ext = (view.get("extensions") or {}).get(MESHOPT)
        if ext:
            start = ext.get("byteOffset", 0)
            out[v] = (ext["mode"], blob[start : start + ext["byteLength"]])
    return out


@pytest.mark.parametrize("spec", list(ROTATIONS))
@pytest.mark.parametrize("base", BASES)
def test_bake_of_meshopt_file_stays_compressed_valid_small_and_within_one_step(tmp_path, base, spec):
    source = FIXTURES / f"{base}_meshopt.glb"
    out, doc_out = bake_checked(tmp_path, source, spec, [MESHOPT, QUANTIZATION])
    doc_in = split_glb(source)[0]
    streams_in, streams_out = _streams(source), _streams(out)
    assert streams_out.keys() == streams_in.keys()  # every compressed view still compressed
    texcoords = {
        doc_in["accessors"][p["attributes"]["TEXCOORD_0"]]["bufferView"]
        for m in doc_in["meshes"]
        for p in m["primitives"]
        if "TEXCOORD_0" in p["attributes"]
    }
    for v in texcoords & streams_in.keys():
        assert streams_out[v] == streams_in[v]  # what the bake does not change keeps its compressed bytes
    assert attribute_types(doc_out) == attribute_types(doc_in)
    step = quantization_step(out)
    expected = turned(world(decoded_by_gltf_transform(source, tmp_path)), spec)
    for decoded in (decoded_by_gltf_transform(out, tmp_path), decoded_by_rotcli(out, tmp_path)):
        assert_positions(world(decoded), expected, step)
        normals = turned(world(decoded_by_gltf_transform(source, tmp_path), "NORMAL"), spec)
        assert_positions(world(decoded, "NORMAL"), normals, 2e-2)  # 8-bit octahedral normals, rounded again


def _as(path, suffix, tmp_path):
    """``path`` rewritten as ``suffix`` (``.gltf`` with its buffers in files, or ``.glb``) by node mode with the
    identity, which copies every buffer byte for byte (glTF-Transform's ``copy`` drops meshopt without its encoder)."""
    out = tmp_path / f"{Path(path).stem}_as{suffix}" / f"{Path(path).stem}{suffix}"
    proc = rotcli("apply", path, "-r", "x:0", "-o", out)
    assert proc.returncode == 0, proc.stderr
    return out


def _files_size(gltf_file):
    """Bytes of a .gltf and every file beside it (its buffers)."""
    return sum(p.stat().st_size for p in Path(gltf_file).parent.iterdir())


@pytest.mark.parametrize("shared", [False, True], ids=["one-placement", "mesh-shared-by-two-placements"])
@pytest.mark.parametrize("base", BASES)
def test_bake_of_a_meshopt_gltf_with_buffer_files_stays_compressed(tmp_path, base, shared):
    """A .gltf whose meshopt streams live in a .bin is baked as the GLB is: compressed, valid, within one step."""
    glb = FIXTURES / f"{base}_meshopt.glb"
    if shared:  # a second placement of the first mesh, turned: the bake must duplicate it into new views
        doc, blob = split_glb(glb)
        mesh = next(node["mesh"] for node in doc["nodes"] if "mesh" in node)
        doc["nodes"].append({"mesh": mesh, "rotation": [0, 0, 0.38268343, 0.92387953], "translation": [3, 0, 0]})
        doc["scenes"][doc.get("scene", 0)]["nodes"].append(len(doc["nodes"]) - 1)
        glb = tmp_path / f"{base}_shared.glb"
        write_glb(glb, doc, blob)
    source = _as(glb, ".gltf", tmp_path)
    assert MESHOPT in json.loads(source.read_text())["extensionsRequired"]
    spec = "axis:1,2,3:37"
    out = tmp_path / "out" / "out.gltf"
    proc = rotcli("apply", source, "-r", spec, "--mode", "bake", "-o", out, "--check")
    assert proc.returncode == 0, proc.stderr
    report_in, report_out = validate_many([source, out])
    assert error_codes(report_out) == error_codes(report_in) == {}
    if not shared:  # a duplicated mesh is written plain beside the streams: more bytes, as in a GLB
        assert _files_size(out) <= 1.25 * _files_size(source)
    doc_in, doc_out = json.loads(source.read_text()), json.loads(out.read_text())
    assert MESHOPT in doc_out["extensionsRequired"]
    compressed = [v for v, view in enumerate(doc_in["bufferViews"]) if MESHOPT in (view.get("extensions") or {})]
    assert all(MESHOPT in (doc_out["bufferViews"][v].get("extensions") or {}) for v in compressed)
    assert len(doc_out["meshes"]) == len(doc_in["meshes"]) + shared  # the shared mesh duplicated, not moved
    expected = turned(world(decoded_by_gltf_transform(glb, tmp_path)), spec)
    out_glb = _as(out, ".glb", tmp_path)
    assert_positions(world(decoded_by_gltf_transform(out_glb, tmp_path)), expected, quantization_step(out_glb))


def _target_deltas(path):
    """Per primitive instance and morph target: its world-space POSITION deltas (the world matrix's linear part)."""
    doc, blob = split_glb(path)
    deltas = []
    for node, (_, matrix) in zip(_scene_nodes(doc), world(path), strict=True):  # one primitive per mesh here
        for target in doc["meshes"][doc["nodes"][node]["mesh"]]["primitives"][0].get("targets", []):
            deltas.append((_accessor(doc, blob, target["POSITION"]) @ matrix[:3, :3].T, matrix))
    return deltas


@pytest.mark.parametrize("spec", list(ROTATIONS))
def test_bake_of_quantized_morph_targets_and_tangents_in_a_meshopt_file(tmp_path, spec):
    source = FIXTURES / "morph_cube_meshopt.glb"
    out = tmp_path / "out.glb"
    proc = rotcli("apply", source, "-r", spec, "--mode", "bake", "-o", out, "--check")
    assert proc.returncode == 0, proc.stderr
    report_in, report_out = validate_many([source, out])
    assert error_codes(report_out) == error_codes(report_in) == {}
    assert out.stat().st_size <= 1.25 * source.stat().st_size
    assert attribute_types(split_glb(out)[0]) == attribute_types(split_glb(source)[0])
    before, after = decoded_by_gltf_transform(source, tmp_path), decoded_by_gltf_transform(out, tmp_path)
    step = quantization_step(out)
    assert_positions(world(after), turned(world(before), spec), step)
    m = matrix4(spec)
    want = [(d @ m[:3, :3].T, w) for d, w in _target_deltas(before)]
    assert_positions(_target_deltas(after), want, step)  # deltas are rounded once, to the output's step
    doc_in, blob_in = split_glb(before)
    doc_out, blob_out = split_glb(after)
    w_in = _accessor(doc_in, blob_in, doc_in["meshes"][0]["primitives"][0]["attributes"]["TANGENT"])[:, 3]
    w_out = _accessor(doc_out, blob_out, doc_out["meshes"][0]["primitives"][0]["attributes"]["TANGENT"])[:, 3]
    assert np.array_equal(w_out, -w_in if spec.startswith("mirror") else w_in)


def _gltfpack_style(path, out):
    """``path`` (a plain GLB of one mesh) with 14-bit UNSIGNED_SHORT positions, not normalised, as gltfpack
    writes them: the dequantisation (offset, uniform scale) in the node's ``matrix``."""
    doc, blob = split_glb(path)
    prim = doc["meshes"][0]["primitives"][0]
    positions = _accessor(doc, blob, prim["attributes"]["POSITION"])
    low, side = positions.min(axis=0), float(np.ptp(positions, axis=0).max())
    ints = np.rint((positions - low) / side * 16383).astype("<u2")
    rows = np.zeros((len(ints), 4), "<u2")
    rows[:, :3] = ints
    data = bytes(blob) + b"\0" * (-len(blob) % 4)
    doc["bufferViews"].append({"buffer": 0, "byteOffset": len(data), "byteLength": rows.nbytes, "byteStride": 8})
    data += rows.tobytes()
    doc["accessors"].append(
        {
            "bufferView": len(doc["bufferViews"]) - 1,
            "componentType": 5123,
            "count": len(ints),
            "type": "VEC3",
            "min": ints.min(axis=0).tolist(),
            "max": ints.max(axis=0).tolist(),
        }
    )
    prim["attributes"]["POSITION"] = len(doc["accessors"]) - 1
    dequantize = np.diag([side / 16383] * 3 + [1.0])
    dequantize[:3, 3] = low
    node = next(n for n in doc["nodes"] if n.get("mesh") == 0)
    node["matrix"] = (_local(node) @ dequantize).T.reshape(16).tolist()
    for key in ("translation", "rotation", "scale"):
        node.pop(key, None)
    doc["buffers"][0]["byteLength"] = len(data)
    for key in ("extensionsUsed", "extensionsRequired"):
        doc[key] = [*doc.get(key, []), QUANTIZATION]
    write_glb(out, doc, data)


def test_bake_keeps_14_bit_unnormalised_positions_and_a_matrix_node(tmp_path):
    source, out = tmp_path / "packed.glb", tmp_path / "out.glb"
    _gltfpack_style(FIXTURES / "bracket_plain.glb", source)
    spec = "axis:1,2,3:37"
    proc = rotcli("apply", source, "-r", spec, "--mode", "bake", "-o", out, "--check")
    assert proc.returncode == 0, proc.stderr
    report_in, report_out = validate_many([source, out])
    assert error_codes(report_out) == error_codes(report_in) == {}
    doc, blob = split_glb(out)
    acc = doc["accessors"][doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"]]
    assert acc["componentType"] == 5123 and not acc.get("normalized")
    ints = _accessor(doc, blob, doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"])
    assert ints.min() == 0 and ints.max() == 16383  # the same 14 bits, filled again
    assert [acc["min"], acc["max"]] == [ints.min(axis=0).tolist(), ints.max(axis=0).tolist()]
    assert "matrix" in next(n for n in doc["nodes"] if n.get("mesh") == 0)
    step = max(float(np.linalg.norm(w[:3, :3], axis=0).max()) for _, w in world(out))
    assert_positions(world(out), turned(world(source), spec), step)


@pytest.mark.parametrize("name", ["bracket_quantize.glb", "box_textured_draco_sequential_q9.glb"])
def test_check_of_a_quantised_bake_still_fails_a_rotation_off_by_two_degrees(tmp_path, name):
    # the tolerance of one grid step (a 9-bit Draco grid is coarse) must not hide a wrong rotation
    from rotcli.core.spec import parse_specs
    from rotcli.errors import CheckFailed
    from rotcli.ops.transform.check import verify_rotation

    source, out = FIXTURES / name, tmp_path / "out.glb"
    assert rotcli("apply", source, "-r", "z:30", "--mode", "bake", "-o", out).returncode == 0
    assert verify_rotation(source, out, parse_specs(["z:30"]))["passed"]
    with pytest.raises(CheckFailed, match="positions"):
        verify_rotation(source, out, parse_specs(["z:32"]))


def test_bake_of_a_sequential_draco_stream_stays_sequential_with_every_vertex_in_place(tmp_path):
    dracopy = pytest.importorskip("DracoPy")
    doc, blob = split_glb(FIXTURES / "bracket_draco.glb")
    prim = doc["meshes"][0]["primitives"][0]
    view = doc["bufferViews"][prim["extensions"][DRACO]["bufferView"]]
    mesh = dracopy.decode(bytes(blob[view["byteOffset"] : view["byteOffset"] + view["byteLength"]]))
    stream = dracopy.encode(
        np.asarray(mesh.points, dtype=np.float64),
        np.asarray(mesh.faces),
        compression_level=0,
        preserve_order=True,
        normals=np.asarray(mesh.normals, dtype=np.float64),
        tex_coord=np.asarray(mesh.tex_coord, dtype=np.float64),
    )
    types = {0: "POSITION", 1: "NORMAL", 3: "TEXCOORD_0"}
    prim["extensions"][DRACO]["attributes"] = {
        types[a["attribute_type"]]: a["unique_id"] for a in dracopy.decode(stream).attributes
    }
    data = bytes(blob) + b"\0" * (-len(blob) % 4)
    view.update(byteOffset=len(data), byteLength=len(stream))
    data += stream
    doc["buffers"][0]["byteLength"] = len(data)
    source, out = tmp_path / "sequential.glb", tmp_path / "out.glb"
    write_glb(source, doc, data)
    spec = "axis:1,2,3:37"
    proc = rotcli("apply", source, "-r", spec, "--mode", "bake", "-o", out, "--check")
    assert proc.returncode == 0, proc.stderr
    after, blob_out = split_glb(out)
    view_out = after["bufferViews"][after["meshes"][0]["primitives"][0]["extensions"][DRACO]["bufferView"]]
    assert blob_out[view_out["byteOffset"] + 8] == 0  # the method byte: sequential
    assert [a["count"] for a in after["accessors"]] == [a["count"] for a in doc["accessors"]]
    # every vertex in place: compared by index, not as sets
    tolerance = draco_step(out)
    assert_positions(
        world(decoded_by_gltf_transform(out, tmp_path)),
        turned(world(decoded_by_gltf_transform(source, tmp_path)), spec),
        tolerance,
    )
