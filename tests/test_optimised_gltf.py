"""Draco, meshopt and quantized glTF (issue 20): decoded the same way by info, --pivot, --check and render.

The fixtures in tests/fixtures/optimised/ were written by @gltf-transform/cli 4.5.1
(tests/fixtures/make_optimised.sh): ``X_plain.glb`` and its ``_draco``, ``_meshopt`` and
``_quantize`` variants, and for each meshopt file ``_meshopt_decoded.glb``, glTF-Transform's
own decoding of it.
"""

import json
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO

FIXTURES = REPO / "tests" / "fixtures" / "optimised"
BASES = ("box", "box_textured", "bracket")
VARIANTS = ("draco", "meshopt", "quantize")
MESHOPT = sorted(p.name for p in FIXTURES.glob("*_meshopt.glb"))


def rotcli(*args, env=None):
    """The installed rotcli in a subprocess (exit codes and stderr as a user sees them)."""
    return subprocess.run(
        [sys.executable, "-m", "rotcli", *map(str, args)], capture_output=True, text=True, env=env, timeout=300
    )


def glb_json(path):
    data = Path(path).read_bytes()
    length = struct.unpack_from("<I", data, 12)[0]
    return json.loads(data[20 : 20 + length])


def info(path):
    proc = rotcli("info", "--json", path)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def quantization_step(path):
    """The largest world-space position step the file declares (0 for float positions)."""
    doc = glb_json(path)
    extent = 0.0
    for node in doc.get("nodes", []):
        extent = max([extent, *map(abs, node.get("scale", [1.0])), 1.0])
    step = 0.0
    for mesh in doc["meshes"]:
        for prim in mesh["primitives"]:
            acc = doc["accessors"][prim["attributes"]["POSITION"]]
            draco = (prim.get("extensions") or {}).get("KHR_draco_mesh_compression")
            if draco is not None:
                # glTF-Transform's default: 14 position bits over the bounding box's largest side
                side = max(h - lo for h, lo in zip(acc["max"], acc["min"], strict=True))
                step = max(step, side / (2**14 - 1))
            elif acc["componentType"] != 5126:
                bits = {5120: 7, 5121: 8, 5122: 15, 5123: 16}[acc["componentType"]]
                step = max(step, extent / (2**bits - 1))
    return step


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("base", BASES)
def test_info_bounds_and_area_equal_the_plain_file_within_the_quantization_step(base, variant):
    plain, other = info(FIXTURES / f"{base}_plain.glb"), info(FIXTURES / f"{base}_{variant}.glb")
    step = quantization_step(FIXTURES / f"{base}_{variant}.glb")
    assert other["geometry"] == "decoded"
    assert other["counts"]["faces"] == plain["counts"]["faces"]
    for key in ("min", "max"):
        # two steps: glTF-Transform's quantized grid is not centred on the plain values (seen: 1.33 steps)
        assert np.allclose(other["bounds"][key], plain["bounds"][key], rtol=0, atol=2 * step + 1e-12), key
    for mesh_plain, mesh_other in zip(plain["meshes"], other["meshes"], strict=True):
        # every corner moves by at most one step: the area by at most its perimeter sum times the step
        assert abs(mesh_other["area"] - mesh_plain["area"]) <= 8 * step * mesh_plain["area"] ** 0.5 + 1e-9
        assert mesh_other["closed"] == mesh_plain["closed"]


def test_info_of_quantized_positions_applies_the_normalized_rule():
    # the bug: int16 positions were reported raw (bounds of tens of thousands)
    found = info(FIXTURES / "bracket_quantize.glb")["bounds"]
    assert np.allclose(found["min"], [0, 0, 0.5], atol=1e-3) and np.allclose(found["max"], [3, 2, 1.5], atol=1e-3)


def _refs(doc):
    from rotcli.formats.gltf_accessors import read_accessor

    j = doc.json
    for m, mesh in enumerate(j.get("meshes", [])):
        for p, prim in enumerate(mesh["primitives"]):
            named = list(prim["attributes"].items()) + ([("indices", prim["indices"])] if "indices" in prim else [])
            for t, target in enumerate(prim.get("targets", [])):
                named += [(f"target{t}.{k}", a) for k, a in target.items()]
            for k, a in named:
                yield f"meshes[{m}].primitives[{p}].{k}", read_accessor(doc, a)
    for a, anim in enumerate(j.get("animations", [])):
        for s, sampler in enumerate(anim["samplers"]):
            yield f"animations[{a}].samplers[{s}].input", read_accessor(doc, sampler["input"])
            yield f"animations[{a}].samplers[{s}].output", read_accessor(doc, sampler["output"])
    for s, skin in enumerate(j.get("skins", [])):
        if "inverseBindMatrices" in skin:
            yield f"skins[{s}]", read_accessor(doc, skin["inverseBindMatrices"])


@pytest.mark.parametrize("name", MESHOPT)
def test_meshopt_decoder_matches_gltf_transform(name):
    from rotcli.formats import Source, gltf_document, read_source
    from rotcli.formats.gltf_decode import plain_glb

    path = FIXTURES / name
    ours = gltf_document.load(Source(plain_glb(gltf_document.load(read_source(path))), path, "glb"))
    theirs = gltf_document.load(read_source(FIXTURES / name.replace(".glb", "_decoded.glb")))
    ours, theirs = dict(_refs(ours)), dict(_refs(theirs))
    assert ours.keys() == theirs.keys() and ours
    for key in ours:
        assert ours[key].shape == theirs[key].shape, key
        # exact up to the float32 rewrite of normalised data; the filters are specified to one unit (1/32767)
        assert np.abs(ours[key] - theirs[key]).max() <= 1 / 32767 + 1e-6, key


def test_meshopt_fixtures_cover_every_mode_and_filter_but_indices():
    used = set()
    for name in MESHOPT:
        for view in glb_json(FIXTURES / name)["bufferViews"]:
            ext = (view.get("extensions") or {}).get("EXT_meshopt_compression")
            if ext:
                used.add((ext["mode"], ext.get("filter", "NONE")))
    assert {
        ("ATTRIBUTES", "NONE"),
        ("ATTRIBUTES", "OCTAHEDRAL"),
        ("ATTRIBUTES", "QUATERNION"),
        ("TRIANGLES", "NONE"),
    } <= used


def _varint(value):
    out = bytearray()
    while True:
        byte, value = value & 0x7F, value >> 7
        out.append(byte | (0x80 if value else 0))
        if not value:
            return bytes(out)


def test_meshopt_indices_mode_and_exponential_filter_follow_the_spec():
    from rotcli.formats import meshopt

    # INDICES: varint of (zigzag delta << 1 | baseline); two baselines start at 0
    indices = [5, 6, 7, 100, 4, 2**20]
    last, stream = [0, 0], bytearray(b"\xd1")
    for i, value in enumerate(indices):
        base = i % 2
        delta = value - last[base]
        last[base] = value
        stream += _varint(((delta << 1) ^ (delta >> 31)) << 1 & 0xFFFFFFFF | base)
    stream += b"\0\0\0\0"
    assert np.frombuffer(meshopt.decode(bytes(stream), len(indices), 4, "INDICES"), "<u4").tolist() == indices
    # EXPONENTIAL filter: a top byte exponent e and a 24-bit mantissa m give 2**e * m
    from rotcli.formats.meshopt import _exponential

    pairs = [(-3, 12), (0, -7), (10, 3), (-20, -(2**23))]
    raw = np.array([((e & 0xFF) << 24) | (m & 0xFFFFFF) for e, m in pairs], dtype=np.uint32).astype("<i4")
    got = np.frombuffer(_exponential(raw.tobytes(), len(pairs), 4), "<f4")
    assert got.tolist() == [float(np.ldexp(m, e)) for e, m in pairs]


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("base", ("box_textured", "bracket"))
def test_check_passes_after_decoding_and_pivot_centroid_matches_the_plain_file(tmp_path, base, variant):
    outs = {}
    for kind in ("plain", variant):
        out = tmp_path / f"{kind}.glb"
        proc = rotcli(
            "apply",
            FIXTURES / f"{base}_{kind}.glb",
            "-r",
            "z:90",
            "--pivot",
            "centroid",
            "-o",
            out,
            "--check",
            "--json",
        )
        assert proc.returncode == 0, proc.stderr
        outs[kind] = info(out)["bounds"]
    step = quantization_step(FIXTURES / f"{base}_{variant}.glb")
    for key in ("min", "max", "centroid"):
        assert np.allclose(outs[variant][key], outs["plain"][key], rtol=0, atol=3 * step + 1e-12), key


def _without_dracopy(tmp_path):
    import os

    blocker = tmp_path / "no_draco"
    blocker.mkdir()
    (blocker / "DracoPy.py").write_text("raise ImportError('blocked by the test')\n")
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(blocker), *sys.path])}


def test_check_fails_naming_the_primitive_when_the_draco_extra_is_missing(tmp_path):
    env = _without_dracopy(tmp_path)
    source = FIXTURES / "bracket_draco.glb"
    out = tmp_path / "out.glb"
    proc = rotcli("apply", source, "-r", "x:30", "-o", out, env=env)
    assert proc.returncode == 0, proc.stderr  # node mode needs no decoder
    proc = rotcli("apply", source, "-r", "x:30", "-o", tmp_path / "checked.glb", "--check", env=env)
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "meshes[0].primitives[0]" in lines[0] and "rotcli[draco]" in lines[0], lines
    assert "not checked" in lines[0]
    proc = rotcli("info", source, env=env)
    assert proc.returncode == 0 and "not decoded" in proc.stdout and "rotcli[draco]" in proc.stdout
    proc = rotcli("apply", source, "-r", "x:30", "--pivot", "centroid", "-o", tmp_path / "p.glb", env=env)
    assert proc.returncode == 3 and "rotcli[draco]" in proc.stderr and len(proc.stderr.splitlines()) == 1
    proc = rotcli("render", source, "-o", tmp_path / "x.png", env=env)
    assert proc.returncode == 3 and "rotcli[draco]" in proc.stderr and len(proc.stderr.splitlines()) == 1
    assert not (tmp_path / "x.png").exists()


def _stream_of(path, view_index):
    data = bytearray(Path(path).read_bytes())
    length = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + length])
    bin_start = 20 + length + 8
    view = doc["bufferViews"][view_index]
    ext = (view.get("extensions") or {}).get("EXT_meshopt_compression")
    if ext:
        start = bin_start + ext.get("byteOffset", 0)
        return data, start, ext["byteLength"], doc
    return data, bin_start + view.get("byteOffset", 0), view["byteLength"], doc


@pytest.mark.parametrize("name", ("bracket_meshopt.glb", "box_meshopt.glb"))
def test_check_fails_when_the_output_compressed_positions_were_corrupted(tmp_path, name):
    from rotcli.core.spec import parse_specs
    from rotcli.errors import CheckFailed
    from rotcli.ops.transform.check import verify_rotation

    source = FIXTURES / name
    out = tmp_path / "out.glb"
    assert rotcli("apply", source, "-r", "x:30", "-o", out).returncode == 0
    matrix = parse_specs(["x:30"])
    assert verify_rotation(source, out, matrix)["passed"]
    doc = glb_json(out)
    view = doc["accessors"][doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"]]["bufferView"]
    data, start, length, _ = _stream_of(out, view)
    # the tail's baseline element (the last byteStride bytes): every vertex moves, the stream still decodes
    stride = doc["bufferViews"][view]["extensions"]["EXT_meshopt_compression"]["byteStride"]
    data[start + length - stride + 1] ^= 0x10
    out.write_bytes(bytes(data))
    with pytest.raises(CheckFailed, match="positions"):
        verify_rotation(source, out, matrix)


@pytest.mark.render
@pytest.mark.parametrize("base", ("box_textured", "bracket"))
def test_render_of_every_variant_equals_the_plain_picture(gl, tmp_path, base):
    pictures = {}
    for kind in ("plain", *VARIANTS):
        pictures[kind] = tmp_path / f"{kind}.png"
        proc = rotcli("render", FIXTURES / f"{base}_{kind}.glb", "-r", "x:30", "-o", pictures[kind])
        assert proc.returncode == 0, proc.stderr
    for variant in VARIANTS:
        proc = rotcli("compare", pictures["plain"], pictures[variant])
        assert proc.returncode == 0, (variant, proc.stdout, proc.stderr)


def _split_glb(path):
    data = Path(path).read_bytes()
    length = struct.unpack_from("<I", data, 12)[0]
    return json.loads(data[20 : 20 + length]), bytearray(data[20 + length + 8 :])


def _glb(doc, blob):
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    blob = bytes(blob) + b"\0" * (-len(blob) % 4)
    return (
        struct.pack("<4sII", b"glTF", 2, 28 + len(text) + len(blob))
        + struct.pack("<II", len(text), 0x4E4F534A)
        + text
        + struct.pack("<II", len(blob), 0x004E4942)
        + blob
    )


def _lying_meshopt_count(doc, blob):
    view = next(v for v in doc["bufferViews"] if "extensions" in v)
    ext = view["extensions"]["EXT_meshopt_compression"]
    ext["count"] = 2**31
    view["byteLength"], view["byteOffset"] = 2**31 * ext["byteStride"], 0
    doc["buffers"][view["buffer"]]["byteLength"] = view["byteLength"]  # the fallback buffer lies too


def _truncated_meshopt(doc, blob):
    next(v for v in doc["bufferViews"] if "extensions" in v)["extensions"]["EXT_meshopt_compression"]["byteLength"] -= 9


def _flipped_meshopt_header(doc, blob):
    ext = next(v for v in doc["bufferViews"] if "extensions" in v)["extensions"]["EXT_meshopt_compression"]
    blob[ext.get("byteOffset", 0)] ^= 0x01


def _truncated_draco(doc, blob):
    doc["bufferViews"][doc["meshes"][0]["primitives"][0]["extensions"]["KHR_draco_mesh_compression"]["bufferView"]][
        "byteLength"
    ] //= 2


@pytest.mark.parametrize(
    "base, damage, needle",
    [
        ("bracket_meshopt.glb", _lying_meshopt_count, "more than"),
        ("bracket_meshopt.glb", _truncated_meshopt, "truncated"),
        ("bracket_meshopt.glb", _flipped_meshopt_header, "not an attribute stream"),
        ("bracket_draco.glb", _truncated_draco, "Draco stream does not decode"),
    ],
)
def test_hostile_compressed_data_is_an_input_error(tmp_path, base, damage, needle):
    import resource

    doc, blob = _split_glb(FIXTURES / base)
    damage(doc, blob)
    path = tmp_path / "hostile.glb"
    path.write_bytes(_glb(doc, blob))

    def limit():  # a decoder that believed 2**31 elements would need far more than this
        resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))

    for args in (("info", path), ("apply", path, "-r", "x:30", "-o", tmp_path / "o.glb", "--check")):
        proc = subprocess.run(
            [sys.executable, "-m", "rotcli", *map(str, args)],
            capture_output=True,
            text=True,
            timeout=300,
            preexec_fn=limit,
        )
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == 3 and len(lines) == 1 and lines[0].startswith("rotcli: error: "), proc.stderr
        assert needle in lines[0]
