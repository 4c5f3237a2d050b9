"""Tests for rotcli.formats.convert: the trimesh path for other formats and cross-format runs."""

import io
import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from conftest import corpus_path
from rotcli.errors import InputError, RotcliWarning
from rotcli.formats import Source, convert, read_source

trimesh = pytest.importorskip("trimesh")

X90 = np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]], dtype=float)


def _matrix():
    from scipy.spatial.transform import Rotation

    m = np.eye(4)
    m[:3, :3] = Rotation.random(random_state=7).as_matrix()
    m[:3, 3] = [1.5, -2.0, 0.25]
    return m


def _convert(rel, to_format, matrix, output_name=None):
    source = read_source(corpus_path(rel))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RotcliWarning)
        name = output_name or f"out.{to_format}"
        return source, convert.convert(source, matrix, to_format=to_format, output_name=name)


def _load(data, fmt, files=None):
    """Load an output, its companion files served from memory."""
    resolver = trimesh.resolvers.ZipResolver(dict(files)) if files else None
    return trimesh.load_scene(io.BytesIO(data), file_type=fmt, resolver=resolver, process=False)


def _triangles(scene):
    return np.concatenate([g.vertices[g.faces] for g in scene.dump() if isinstance(g, trimesh.Trimesh)])


def _same_point_set(a, b, tol=1e-5):
    a = np.unique(np.round(a.reshape(-1, 3) / tol).astype(np.int64), axis=0)
    b = np.unique(np.round(b.reshape(-1, 3) / tol).astype(np.int64), axis=0)
    assert a.shape == b.shape and np.abs(a - b).max() <= 1


@pytest.mark.parametrize("to_format", ["stl", "obj", "glb", "ply", "gltf"])
@pytest.mark.parametrize("rel", ["ply/cube_blender_uv.ply", "ply/fuze.ply"])
def test_ply_positions_follow_the_matrix(rel, to_format):
    m = _matrix()
    source, result = _convert(rel, to_format, m)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RotcliWarning)
        before = _triangles(convert.load_scene(source)).reshape(-1, 3)
        positions = convert.world_positions(source)
    want = before @ m[:3, :3].T + m[:3, 3]
    after = _triangles(_load(result.data, to_format, result.files))
    if to_format == "stl":  # triangle soup in face order: compare one to one (float32)
        np.testing.assert_allclose(after.reshape(-1, 3), want, atol=1e-5)
    else:
        _same_point_set(after, want)
    assert result.counts["faces"] == len(before) // 3
    assert positions.dtype == np.float64 and positions.shape[1] == 3


def test_losses_are_what_the_input_has():
    _source, to_stl = _convert("ply/cube_blender_uv.ply", "stl", X90)
    assert "texture coordinates (UVs)" in to_stl.losses and "vertex normals" in to_stl.losses
    assert "textures" not in to_stl.losses  # no texture file: trimesh's 2x2 stand-in does not count
    _source, to_glb = _convert("ply/cube_blender_uv.ply", "glb", X90)
    assert "texture coordinates (UVs)" not in to_glb.losses
    _source, fuze = _convert("ply/fuze.ply", "stl", X90)
    assert any(loss.startswith("vertex colours") for loss in fuze.losses)
    _source, capsule = _convert("obj/capsule/capsule.obj", "stl", X90)
    assert {"materials", "textures", "texture coordinates (UVs)", "vertex normals"} <= set(capsule.losses)
    _source, box = _convert("obj/box/box.obj", "stl", X90)
    assert "textures" not in box.losses
    assert {"materials", "OBJ object/group names (o/g)", "separate meshes (merged into one)"} <= set(box.losses)
    _source, teapot = _convert("stl/teapot.stl", "obj", X90)
    assert teapot.losses == []
    _source, fox = _convert("gltf/Fox-glb/Fox.glb", "obj", X90)
    assert {"animations (3)", "skins (1)"} <= set(fox.losses)
    assert "cameras" not in " ".join(fox.losses)


def test_stl_through_trimesh_keeps_triangle_order():
    source, result = _convert("stl/teapot.stl", "stl", X90)
    n = int.from_bytes(source.data[80:84], "little")
    before = np.frombuffer(source.data, np.uint8, 50 * n, 84).reshape(n, 50)[:, 12:48].copy().view("<f4").reshape(-1, 3)
    after = np.frombuffer(result.data, np.uint8, 50 * n, 84).reshape(n, 50)[:, 12:48].copy().view("<f4").reshape(-1, 3)
    np.testing.assert_allclose(after, before.astype(np.float64) @ X90[:3, :3].T, atol=1e-5)


def test_companion_files_named_after_output():
    _source, gltf = _convert("ply/cube_blender_uv.ply", "gltf", X90, output_name="dir/turned.gltf")
    document = json.loads(gltf.data)
    assert [b["uri"] for b in document["buffers"]] == ["turned.bin"]
    assert set(gltf.files) == {"turned.bin"}
    _source, objs = _convert("obj/capsule/capsule.obj", "obj", X90, output_name="turned.obj")
    assert "mtllib turned.mtl" in objs.data.decode()
    textures = [k for k in objs.files if k != "turned.mtl"]
    assert textures and all(k.startswith("turned_") for k in textures)
    assert f"map_Kd {textures[0]}".encode() in objs.files["turned.mtl"]


@pytest.mark.parametrize(
    "rel, kind",
    [("gltf/Box-Draco-gltf/Box.gltf", "Draco"), ("gltf/BoxMeshopt-glb/BoxMeshopt.glb", "meshopt")],
)
def test_compressed_gltf_is_refused(rel, kind):
    source = read_source(corpus_path(rel))
    message = f"is {kind}-compressed .*trimesh would load it as zeros; use --mode node with a glTF output"
    with pytest.raises(InputError, match=message):
        convert.convert(source, X90, to_format="stl", output_name="o.stl")
    with pytest.raises(InputError, match=message):
        convert.world_positions(source)


@pytest.mark.parametrize(
    "data, fmt",
    [
        (b"ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n", "ply"),
        (b"\x00\x01junk" * 10, "off"),
        (b"{not json", "gltf"),
    ],
)
def test_junk_is_one_clean_input_error(data, fmt):
    with pytest.raises(InputError, match=f"^junk.{fmt}: ") as info, warnings.catch_warnings():
        warnings.simplefilter("ignore", RotcliWarning)
        convert.convert(Source(data, Path(f"junk.{fmt}"), fmt), X90, to_format="stl", output_name="o.stl")
    assert "\n" not in str(info.value)


def test_broken_glb_and_no_mesh():
    broken = read_source(corpus_path("broken/glb-WrongJsonLength/WrongJsonLength.glb"))
    with pytest.raises(InputError, match=r"WrongJsonLength\.glb: (cannot load as GLB|malformed GLB: chunk)"):
        convert.convert(broken, X90, to_format="stl", output_name="o.stl")
    wire = read_source(corpus_path("broken/obj/obj_wireframe.obj"))
    with pytest.raises(InputError, match="no triangle mesh"):
        convert.convert(wire, X90, to_format="stl", output_name="o.stl")


def test_unknown_output_format_is_a_usage_error():
    from rotcli.errors import UsageError

    source = read_source(corpus_path("stl/teapot.stl"))
    with pytest.raises(UsageError, match="cannot write 'dae' output"):
        convert.convert(source, X90, to_format="dae", output_name="o.dae")


def test_trimesh_log_becomes_a_warning():
    source = read_source(corpus_path("ply/fuze.ply"))  # names a texture that is absent
    with pytest.warns(RotcliWarning, match="fuze.ply: trimesh: "):
        convert.convert(source, X90, to_format="glb", output_name="o.glb")


def test_deterministic():
    one = _convert("ply/fuze.ply", "glb", _matrix())[1].data
    two = _convert("ply/fuze.ply", "glb", _matrix())[1].data
    assert one == two


def test_stl_input_uses_rotcli_reader():
    source = read_source(corpus_path("stl/angle_block.STL"))  # 'solid' header, binary
    tricky = Source(source.data + b"\x00\x01\x02", source.path, "stl")  # trimesh fails on this
    result = convert.convert(tricky, X90, to_format="obj", output_name="o.obj")
    assert result.counts == {"vertices": 2112, "faces": 704}
    assert result.losses == []
    _source, multi = _convert("stl/multibody.stl", "glb", X90)
    assert multi.losses == ["separate STL solids (2, merged into one mesh)"]
    header = b"\x00" * 80 + (1).to_bytes(4, "little")
    coloured = header + np.array([0, 0, 1, 1, 2, 3, 4, 5, 6, 7, 8, 9], "<f4").tobytes() + b"\x1f\x7c"
    lossy = convert.convert(Source(coloured, None, "stl"), X90, to_format="ply", output_name="o.ply")
    assert lossy.losses == ["STL facet attribute words (colours in some dialects)"]
    assert np.array_equal(convert.world_positions(Source(coloured, None, "stl")), [[1, 2, 3], [4, 5, 6], [7, 8, 9]])
