"""``rotcli info`` and :func:`rotcli.ops.inspect.info.file_info` on corpus files of every family."""

import json
import struct

import numpy as np
import pytest

from conftest import assert_one_error_line, corpus_files, corpus_path, run
from rotcli.ops.inspect.info import COUNT_KEYS, file_info
from rotcli.ops.scene import meshes
from rotcli.ops.scene.pivot import pivot_point

MESH_KEYS = {
    "name",
    "node",
    "vertices",
    "faces",
    "closed",
    "volume",
    "signed_volume",
    "area",
    "genus",
    "components",
    "status",
    "topology",
}


def binary_stl(corners, header=b"", tail=b""):
    corners = np.asarray(corners, dtype="<f4").reshape(-1, 3, 3)
    records = b"".join(b"\0" * 12 + c.tobytes() + b"\0\0" for c in corners)
    return header[:80].ljust(80, b"\0") + struct.pack("<I", len(corners)) + records + tail


def tetrahedron():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
    faces = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    return v[faces]


def test_json_schema_for_a_glb():
    result = run("info", corpus_path("gltf/Box-glb/Box.glb"), "--json")
    assert result.code == 0, result.stderr
    info = json.loads(result.stdout)
    assert set(info) == {"file", "format", "encoding", "geometry", "counts", "bounds", "meshes"}
    assert (info["format"], info["encoding"], info["geometry"]) == ("glb", "binary", "decoded")
    assert set(info["counts"]) == set(COUNT_KEYS)
    assert info["counts"] | {} == {
        "vertices": 24,
        "faces": 12,
        "meshes": 1,
        "instances": 1,
        "nodes": 2,
        "materials": 1,
        "textures": 0,
        "animations": 0,
        "skins": 0,
    }
    assert info["bounds"] == {"min": [-0.5] * 3, "max": [0.5] * 3, "center": [0.0] * 3, "centroid": [0.0] * 3}
    (mesh,) = info["meshes"]
    assert set(mesh) == MESH_KEYS
    assert mesh["closed"] and mesh["genus"] == 0 and mesh["volume"] == pytest.approx(1.0)
    assert mesh["area"] == pytest.approx(6.0)


def test_world_space_bounds_follow_node_transforms():
    # Box.glb's root node turns Z-up into Y-up; OrientationTest places 13 meshes by their nodes.
    info = file_info(corpus_path("gltf/OrientationTest-glb/OrientationTest.glb"))
    assert info["counts"]["instances"] == 13 and info["counts"]["nodes"] == 13
    positions = meshes.all_positions(meshes.load(corpus_path("gltf/OrientationTest-glb/OrientationTest.glb")).meshes)
    assert info["bounds"]["centroid"] == pytest.approx(pivot_point("centroid", positions).tolist(), abs=0)
    assert info["bounds"]["max"][0] == pytest.approx(5.33065, rel=1e-5)
    assert all(row["closed"] for row in info["meshes"])


def test_gltf_counts_come_from_the_json():
    info = file_info(corpus_path("gltf/Fox-glb/Fox.glb"))
    assert info["counts"]["skins"] == 1 and info["counts"]["animations"] == 3
    assert info["counts"]["textures"] == 1 and info["counts"]["vertices"] == 1728
    cube = file_info(corpus_path("gltf/AnimatedCube-gltf/AnimatedCube.gltf"))
    assert (cube["encoding"], cube["counts"]["animations"], cube["counts"]["textures"]) == ("json", 1, 2)


@pytest.mark.parametrize(
    "relative, extension",
    [
        ("gltf/Box-Draco-gltf/Box.gltf", "KHR_draco_mesh_compression"),
        ("gltf/BoxMeshopt-glb/BoxMeshopt.glb", "EXT_meshopt_compression"),
    ],
)
def test_compressed_gltf_is_decoded(relative, extension):
    info = file_info(corpus_path(relative))
    assert info["geometry"] == "decoded"
    assert info["counts"]["vertices"] == 24 and info["counts"]["faces"] == 12
    assert info["bounds"]["min"] == pytest.approx([-0.5] * 3) and info["bounds"]["max"] == pytest.approx([0.5] * 3)
    (mesh,) = info["meshes"]
    assert mesh["closed"] and mesh["volume"] == pytest.approx(1.0) and mesh["area"] == pytest.approx(6.0)


def test_binary_stl_with_solid_header_and_trailing_byte(tmp_path):
    path = tmp_path / "tricky.stl"
    path.write_bytes(binary_stl(tetrahedron(), header=b"solid but binary", tail=b"\n"))
    info = file_info(path)
    assert (info["format"], info["encoding"]) == ("stl", "binary")
    assert info["counts"]["faces"] == 4 and info["counts"]["vertices"] == 4  # welded corners
    (mesh,) = info["meshes"]
    assert mesh["closed"] and mesh["volume"] == pytest.approx(1 / 6)
    assert info["bounds"]["centroid"] == pytest.approx([0.25, 0.25, 0.25])
    assert info["bounds"]["center"] == pytest.approx([0.5, 0.5, 0.5])


@pytest.mark.parametrize(
    "relative, encoding",
    [
        ("stl/angle_block.STL", "binary"),  # header starts with 'solid'
        ("stl/StarWithEmptyHeader.stl", "binary"),
        ("stl/HalfDonut.stl", "ascii"),
        ("stl/1002_tray_bottom.STL", "ascii"),
    ],
)
def test_stl_encoding(relative, encoding):
    info = file_info(corpus_path(relative))
    assert info["encoding"] == encoding and info["counts"]["faces"] > 0
    assert info["counts"]["vertices"] < 3 * info["counts"]["faces"]  # the soup was welded


def test_multibody_stl_has_one_row_per_solid():
    info = file_info(corpus_path("stl/multibody.stl"))
    assert [(m["name"], m["faces"]) for m in info["meshes"]] == [("bodyB", 12), ("bodyA", 20)]


def test_obj_objects_and_materials():
    info = file_info(corpus_path("obj/box/box.obj"))
    assert (info["format"], info["encoding"]) == ("obj", "ascii")
    assert info["counts"]["materials"] == 2 and len(info["meshes"]) == 2
    assert info["bounds"]["min"] == [-1.0] * 3 and info["bounds"]["max"] == [1.0] * 3


def test_closed_obj_known_answer():
    (mesh,) = file_info(corpus_path("obj/quadknot.obj"))["meshes"]
    assert mesh["closed"] and mesh["genus"] == 1 and mesh["faces"] == 2880


@pytest.mark.parametrize(
    "relative",
    [
        "broken/stl/stl_empty_bin.stl",
        "broken/glb-empty_nodes/empty_nodes.glb",
        "broken/obj/obj_wireframe.obj",
    ],
)
def test_edge_cases_give_zero_counts(relative):
    result = run("info", corpus_path(relative), "--json")
    assert result.code == 0, result.stderr
    info = json.loads(result.stdout)
    assert info["counts"]["vertices"] == 0 and info["counts"]["faces"] == 0
    assert info["meshes"] == [] and info["bounds"] is None
    assert "none (no vertices)" in run("info", corpus_path(relative)).stdout


@pytest.mark.parametrize(
    "relative",
    [
        "broken/glb-WrongJsonLength/WrongJsonLength.glb",
        "broken/gltf-MissingBin/BoxTextured.gltf",
        "broken/gltf-invalid-primitive-indices/invalid-primitive-indices.gltf",
        "broken/obj/notenoughindices.obj",
        "obj/number_formats.obj",  # 'v 1e+2 2.e+1 3.1+e2' is refused as apply refuses it
    ],
)
def test_broken_input_exits_3_with_one_line(relative):
    path = corpus_path(relative)
    result = run("info", path)
    assert_one_error_line(result, 3)
    assert str(path) in result.stderr


def test_missing_truncated_and_unknown_inputs(tmp_path):
    assert_one_error_line(run("info", tmp_path / "nope.stl"), 3)
    truncated = tmp_path / "cut.stl"
    truncated.write_bytes(binary_stl(tetrahedron())[:-60])
    result = run("info", truncated)
    assert_one_error_line(result, 3)
    assert "malformed binary STL" in result.stderr
    no_end = tmp_path / "no_end.stl"
    no_end.write_text(
        "solid x\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 0\n"
        "   vertex 0 1 0\n  endloop\n endfacet\n"
    )
    assert "no 'endsolid'" in run("info", no_end).stderr  # the message apply gives
    (tmp_path / "x.xyz").write_text("1 2 3")
    assert_one_error_line(run("info", tmp_path / "x.xyz"), 3)


@pytest.mark.parametrize(
    "relative",
    corpus_files("stl/*")
    + [f for f in corpus_files("obj/**/*.obj") if f != "obj/number_formats.obj"]
    + corpus_files("gltf/*/*.gl*")
    + corpus_files("ply/*.ply"),
)
def test_every_good_corpus_file_reports(relative):
    result = run("info", corpus_path(relative), "--json")
    assert result.code == 0, result.stderr
    info = json.loads(result.stdout)
    assert info["counts"]["instances"] == len(info["meshes"])
    assert info["counts"]["faces"] == sum(m["faces"] for m in info["meshes"])


def test_text_output_is_aligned_and_has_mesh_rows():
    result = run("info", corpus_path("stl/cylinder.stl"))
    assert result.code == 0, result.stderr
    lines = result.stdout.splitlines()
    head = lines[: lines.index("")]
    keys = [line.split(":", 1)[0] for line in head]
    assert "format" in keys and "centroid" in keys and len(set(map(len, keys))) > 1
    value_columns = {len(line) - len(line.split(":", 1)[1].lstrip()) for line in head}
    assert len(value_columns) == 1  # keys of different lengths, values in one column
    assert head[keys.index("format")].endswith("stl (binary)")
    table = lines[lines.index("") + 1 :]
    assert table[0].split() == [
        "#",
        "name",
        "vertices",
        "faces",
        "closed",
        "volume",
        "area",
        "genus",
        "status",
        "topology",
    ]
    cells = table[1].split()
    assert cells[0] == "0" and cells[-6:] == ["yes", "25.09238753", "56.518395", "0", "NoError", "manifold3d"]
    for header, value in (("volume", "25.09238753"), ("faces", "416")):  # numbers right-aligned
        assert table[0].index(header) + len(header) == table[1].index(value) + len(value)
    assert cells[1] == "-"  # a binary STL's solid has no name


def test_text_output_is_deterministic():
    path = corpus_path("gltf/TestScene-gltf/TestScene.gltf")
    assert run("info", path).stdout_bytes == run("info", path).stdout_bytes


def test_help_has_an_example():
    result = run("info", "--help")
    assert result.code == 0 and "Example:" in result.stdout and "--json" in result.stdout


def test_mirroring_node_keeps_the_surface_outward(tmp_path):
    # A node with scale -1 mirrors the box; glTF then reverses the winding, so the world-space
    # mesh is still a closed surface with positive volume.
    source = corpus_path("gltf/Box-glb/Box.glb")
    data = source.read_bytes()
    length = struct.unpack_from("<I", data, 12)[0]
    document = json.loads(data[20 : 20 + length])
    document["nodes"][0].pop("matrix", None)
    document["nodes"][0]["scale"] = [-1.0, 2.0, 1.0]
    text = json.dumps(document).encode()
    text += b" " * (-len(text) % 4)
    body = struct.pack("<II", len(text), 0x4E4F534A) + text + data[20 + length :]
    path = tmp_path / "mirrored.glb"
    path.write_bytes(b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body)
    (mesh,) = file_info(path)["meshes"]
    assert mesh["closed"] and mesh["volume"] == pytest.approx(2.0) and mesh["signed_volume"] == pytest.approx(2.0)
