"""rotcli.formats.draco_bitstream.read_quantization: each attribute's quantisation bits, parsed from the bitstream.

The oracle is the encoder: streams written by DracoPy at the bits asked for
(sequential, edgebreaker standard and valence traversal, with and without
attribute seams) and by glTF-Transform (the committed fixtures) must parse to
exactly those bits, and the parse must end on the stream's last byte (a
misread size anywhere before the transform data ends elsewhere or fails).
Damaged streams must give :class:`rotcli.errors.InputError` and nothing else.
"""

import json
import struct
import time

import numpy as np
import pytest

from conftest import REPO, corpus_path
from rotcli.errors import InputError
from rotcli.formats import draco_bitstream
from rotcli.formats.draco_bitstream import Quantization, read_quantization

dracopy = pytest.importorskip("DracoPy", reason="the rotcli[draco] extra is not installed")

FIXTURES = REPO / "tests" / "fixtures" / "optimised"
DRACO = "KHR_draco_mesh_compression"
SEMANTIC_TYPES = {"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 3}
#: glTF-Transform fixtures -> the bits they were written with (tests/fixtures/make_optimised.sh)
GLTF_TRANSFORM_BITS = {
    "box_draco.glb": {"POSITION": 14, "NORMAL": 10},
    "box_textured_draco.glb": {"POSITION": 14, "NORMAL": 10, "TEXCOORD_0": 12},
    "bracket_draco.glb": {"POSITION": 14, "NORMAL": 10, "TEXCOORD_0": 12},
    "bracket_draco_q11.glb": {"POSITION": 11, "NORMAL": 8, "TEXCOORD_0": 10},
    "bracket_draco_fast_q16.glb": {"POSITION": 16, "NORMAL": 12, "TEXCOORD_0": 9},
    "box_textured_draco_sequential_q9.glb": {"POSITION": 9, "NORMAL": 6, "TEXCOORD_0": 14},
}
#: (positions, normals, texcoords): every position bit count 8..20, normals 6..14, texcoords 8..16
BITS = [(8 + i, 6 + i % 9, 8 + (4 * i) % 9) for i in range(13)]


def glb_streams(data):
    """``[(attributes map, stream bytes), ...]`` of a GLB's Draco primitives."""
    length = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + length])
    blob = data[28 + length :]
    out = []
    for mesh in doc["meshes"]:
        for prim in mesh["primitives"]:
            ext = prim["extensions"][DRACO]
            view = doc["bufferViews"][ext["bufferView"]]
            start = view.get("byteOffset", 0)
            out.append((ext["attributes"], blob[start : start + view["byteLength"]]))
    return out


def bits_by_semantic(ids, attributes):
    by_id = {a.unique_id: a for a in attributes}
    return {semantic: by_id[i].quantization.bits for semantic, i in ids.items()}


def parsed(stream):
    """The attributes, once the parse is seen to end exactly at the stream's end."""
    attributes, end = draco_bitstream._parse(stream)
    assert end == len(stream)
    assert read_quantization(stream) == attributes
    return attributes


def surface(rng, k, *, seams):
    """A noisy k x k grid; with ``seams`` every triangle has its own normals and uvs at shared positions."""
    u, v = np.meshgrid(np.linspace(0, 1, k), np.linspace(0, 1, k))
    points = np.stack([u.ravel(), v.ravel(), 0.1 * rng.random(k * k)], axis=1)
    a = (np.arange(k - 1)[:, None] * k + np.arange(k - 1)[None, :]).ravel()
    faces = np.concatenate([np.stack([a, a + 1, a + k], 1), np.stack([a + 1, a + k + 1, a + k], 1)])
    if seams:  # one point per corner: the encoder welds the positions, and the normals and uvs keep seams
        points, faces = points[faces.ravel()], np.arange(faces.size).reshape(-1, 3)
    normals = rng.normal(size=points.shape)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return points.astype(np.float32), faces.astype(np.uint32), normals, rng.random((len(points), 2))


def encode(mesh, bits, level):
    points, faces, normals, uvs = mesh
    return dracopy.encode(
        points,
        faces,
        quantization_bits=bits[0],
        compression_level=level,
        preserve_order=level == 0,
        normals=normals,
        normal_quantization_bits=bits[1],
        tex_coord=uvs,
        tex_coord_quantization_bits=bits[2],
    )


def traversal(stream):
    """``"sequential"``, ``"standard"`` or ``"valence"``: how the stream codes its connectivity."""
    return "sequential" if stream[8] == 0 else {0: "standard", 2: "valence"}[stream[11]]


@pytest.mark.parametrize("level", range(11))
def test_dracopy_streams_parse_to_the_bits_they_were_encoded_with(level):
    rng = np.random.default_rng(level)
    seen = set()
    # 1682 triangles: Draco's valence traversal needs 1000 (levels 6..10); 32 and 162 stay standard
    for k, seams in ((5, False), (10, True), (30, False), (30, True)):
        for bits in BITS[level % 2 :: 2] if k == 30 else BITS:
            mesh = surface(rng, k, seams=seams)
            stream = encode(mesh, bits, level)
            seen.add(traversal(stream))
            attributes = parsed(stream)
            want = {0: ("quantization", bits[0]), 1: ("octahedron", bits[1]), 3: ("quantization", bits[2])}
            got = {a.attribute_type: (a.quantization.transform, a.quantization.bits) for a in attributes}
            assert got == want, (k, seams, bits)
            position = next(a for a in attributes if a.attribute_type == 0).quantization
            # the stated grid is DracoPy's: the box's corner and its longest side
            assert position.minimum == tuple(mesh[0].min(axis=0).tolist())
            assert position.range == pytest.approx(float(np.ptp(mesh[0], axis=0).max()), rel=1e-6)
            ids = {int(a["attribute_type"]): int(a["unique_id"]) for a in dracopy.decode(stream).attributes}
            assert {a.attribute_type: a.unique_id for a in attributes} == ids
    expected = {"sequential"} if level == 0 else {"standard"} if level < 6 else {"standard", "valence"}
    assert seen == expected


def test_tagged_symbols_of_20_bit_positions_and_unstated_counts_of_seam_attributes_are_read_to_their_end(
    monkeypatch,
):
    # 20-bit residuals may exceed the raw scheme's 18 bits: the tagged scheme, whose rANS tags are
    # decoded; with seams the normals and uvs have per-corner decoders whose value count is unstated
    calls = []
    skip = draco_bitstream._skip_symbols

    def spy(r, values, components, bound, what):
        calls.append((what, r.data[r.pos] == draco_bitstream._TAGGED, values is None))
        return skip(r, values, components, bound, what)

    monkeypatch.setattr(draco_bitstream, "_skip_symbols", spy)
    rng = np.random.default_rng(20)
    for level in (0, 3, 8):
        for bits in ((20, 14, 16), (11, 8, 10)):
            stream = encode(surface(rng, 30, seams=True), bits, level)
            assert sorted(a.quantization.bits for a in parsed(stream)) == sorted(bits)
    values = [(tagged, unstated) for what, tagged, unstated in calls if what == "attribute values"]
    assert {(True, False), (True, True), (False, True)} <= set(values)


@pytest.mark.parametrize("name", sorted(GLTF_TRANSFORM_BITS))
def test_gltf_transform_fixtures_parse_to_the_bits_they_were_written_with(name):
    for ids, stream in glb_streams((FIXTURES / name).read_bytes()):
        attributes = parsed(stream)
        assert bits_by_semantic(ids, attributes) == GLTF_TRANSFORM_BITS[name]
        assert {a.attribute_type for a in attributes} == {SEMANTIC_TYPES[s] for s in ids}
        _assert_on_the_stated_grid(stream, ids, attributes)


def test_corpus_box_draco_parses_to_its_bits():
    path = corpus_path("gltf/Box-Draco-gltf/Box.gltf")
    doc = json.loads(path.read_text())
    blob = (path.parent / "Box.bin").read_bytes()
    ext = doc["meshes"][0]["primitives"][0]["extensions"][DRACO]
    view = doc["bufferViews"][ext["bufferView"]]
    stream = blob[view.get("byteOffset", 0) : view.get("byteOffset", 0) + view["byteLength"]]
    attributes = parsed(stream)
    # the Khronos sample was written by draco_encoder's defaults, not glTF-Transform's
    assert bits_by_semantic(ext["attributes"], attributes) == {"POSITION": 11, "NORMAL": 8}
    _assert_on_the_stated_grid(stream, ext["attributes"], attributes)


def _assert_on_the_stated_grid(stream, ids, attributes):
    """DracoPy's decoded positions lie on the grid the parsed minimum, range and bits describe."""
    by_id = {a.unique_id: a.quantization for a in attributes}
    q = by_id[ids["POSITION"]]
    positions = np.asarray(dracopy.decode(stream).get_attribute_by_unique_id(ids["POSITION"])["data"], np.float64)
    cells = (positions.reshape(-1, 3) - np.array(q.minimum)) / (q.range / (2**q.bits - 1))
    assert np.abs(cells - np.rint(cells)).max() < 1e-2
    assert cells.min() > -0.5 and cells.max() < 2**q.bits - 0.5


@pytest.mark.parametrize("level", [0, 3, 8])
def test_a_stream_with_metadata_parses_past_it(level):
    rng = np.random.default_rng(level)
    points, faces, normals, uvs = surface(rng, 30, seams=False)
    stream = dracopy.encode(
        points,
        faces,
        quantization_bits=13,
        compression_level=level,
        preserve_order=level == 0,
        create_metadata=True,
        normals=normals,
        normal_quantization_bits=9,
        tex_coord=uvs,
        tex_coord_quantization_bits=11,
    )
    assert int.from_bytes(stream[9:11], "little") & 0x8000  # the metadata flag
    got = {a.attribute_type: a.quantization.bits for a in parsed(stream)}
    assert got == {0: 13, 1: 9, 3: 11}


def test_other_geometries_and_versions_are_input_errors():
    rng = np.random.default_rng(0)
    cloud = dracopy.encode(rng.random((50, 3)).astype(np.float32))
    with pytest.raises(InputError, match="not a triangle mesh"):
        read_quantization(cloud)
    stream = glb_streams((FIXTURES / "bracket_draco.glb").read_bytes())[0][1]
    with pytest.raises(InputError, match=r"version 2\.1"):
        read_quantization(stream[:6] + b"\x01" + stream[7:])
    with pytest.raises(InputError, match="not Draco"):
        read_quantization(b"DRACX" + stream[5:])
    with pytest.raises(InputError, match="traversal 1"):
        read_quantization(stream[:11] + b"\x01" + stream[12:])


def test_an_unquantised_attribute_has_no_quantization():
    rng = np.random.default_rng(1)
    points, faces, _, uvs = surface(rng, 5, seams=False)
    # DracoPy leaves texture coordinates unquantised without their bits: a generic (raw float) decoder
    stream = dracopy.encode(
        points, faces, quantization_bits=12, compression_level=0, preserve_order=True, tex_coord=uvs
    )
    got = {a.attribute_type: a.quantization for a in parsed(stream)}
    assert got[3] is None and got[0].bits == 12


def _samples():
    rng = np.random.default_rng(7)
    streams = [s for name in GLTF_TRANSFORM_BITS for _, s in glb_streams((FIXTURES / name).read_bytes())]
    streams += [encode(surface(rng, 4, seams=True), (20, 12, 16), level) for level in (0, 3)]
    return streams


@pytest.mark.parametrize("index", range(8))
def test_truncated_and_bit_flipped_streams_give_input_error_only(index):
    stream = _samples()[index]
    started = time.perf_counter()
    for length in range(len(stream)):
        with pytest.raises(InputError):
            read_quantization(stream[:length])
    for bit in range(8 * len(stream)):
        flipped = bytearray(stream)
        flipped[bit // 8] ^= 1 << (bit % 8)
        try:
            attributes = read_quantization(bytes(flipped))
        except InputError:
            continue
        for a in attributes:  # what still parses is well formed
            assert a.quantization is None or isinstance(a.quantization, Quantization)
            assert a.quantization is None or 1 <= a.quantization.bits <= 30
    rng = np.random.default_rng(index)
    for _ in range(300):  # several bytes at once, large values included
        mangled = bytearray(stream)
        for at in rng.integers(11, len(stream), size=rng.integers(1, 6)):
            mangled[at] = int(rng.choice([0, 0x7F, 0x80, 0xFF, rng.integers(256)]))
        try:
            read_quantization(bytes(mangled))
        except InputError:
            pass
    assert time.perf_counter() - started < 120


def test_a_count_or_size_past_the_stream_is_refused_before_it_is_used():
    stream = glb_streams((FIXTURES / "bracket_draco.glb").read_bytes())[0][1]
    # edgebreaker, no metadata: byte 12 starts the vertex count; 2^35 - 1 vertices in five varint bytes
    with pytest.raises(InputError):
        read_quantization(stream[:12] + b"\xff\xff\xff\xff\x7f" + stream[13:])
    huge_faces = stream[:12] + bytes([stream[12]]) + b"\xff\xff\xff\xff\x0f" + stream[14:]
    with pytest.raises(InputError):
        read_quantization(huge_faces)
