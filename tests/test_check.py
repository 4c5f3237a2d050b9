"""``apply --check`` verifier: passes on correctly rotated corpus files, fails on damaged ones.

The rotated files are written here by small test-only writers (numpy for
binary STL, text substitution for ASCII STL and OBJ, a new root node for
glTF/GLB) so that the verifier is tested independently of rotcli's writers.
Draco/meshopt glTF is rotated in node mode too: its positions are checked
through the node matrices, since the geometry is not decoded.
"""

import json
import re
import shutil
import struct

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from conftest import CORPUS, corpus_files, corpus_path
from rotcli.errors import CheckFailed
from rotcli.ops.transform.check import TESTS, verify_rotation

STL_RECORD = np.dtype([("normal", "<f4", (3,)), ("corners", "<f4", (3, 3)), ("attribute", "<u2")])


@pytest.fixture(autouse=True, params=["manifold3d", "edges"])
def topology(request, monkeypatch):
    """Every test runs twice: closedness by manifold3d, and by the edge list big meshes get."""
    monkeypatch.setenv("ROTCLI_MANIFOLD_MAX_FACES", "0" if request.param == "edges" else str(2**62))
    return request.param


def rigid(axis=(1.0, 2.0, 3.0), degrees=37.0, pivot=(0.25, -0.5, 1.0)):
    """A 4x4 rotation about ``axis`` through ``pivot``: T(c) R T(-c)."""
    matrix = np.eye(4)
    axis = np.asarray(axis) / np.linalg.norm(axis)
    matrix[:3, :3] = Rotation.from_rotvec(axis * np.radians(degrees)).as_matrix()
    matrix[:3, 3] = np.asarray(pivot) - matrix[:3, :3] @ np.asarray(pivot)
    return matrix


M = rigid()


# --- test-only writers ---------------------------------------------------------------


def _transform(points, matrix):
    return np.asarray(points, dtype=np.float64) @ matrix[:3, :3].T + matrix[:3, 3]


def stl_records(data):
    count = struct.unpack_from("<I", data, 80)[0]
    return np.frombuffer(data, dtype=STL_RECORD, count=count, offset=84).copy()


def stl_bytes(records, header=b"\0" * 80, tail=b""):
    return header[:80].ljust(80, b"\0") + struct.pack("<I", len(records)) + records.tobytes() + tail


def rotate_stl_binary(data, matrix):
    count = struct.unpack_from("<I", data, 80)[0]
    records = stl_records(data)
    records["corners"] = _transform(records["corners"].reshape(-1, 3), matrix).reshape(-1, 3, 3).astype(np.float32)
    records["normal"] = (records["normal"].astype(np.float64) @ matrix[:3, :3].T).astype(np.float32)
    return data[:84] + records.tobytes() + data[84 + 50 * count :]


def _rotate_text_vertices(data, matrix, pattern):
    def replace(match):
        point = _transform([[float(v) for v in match.group(2, 3, 4)]], matrix)[0]
        return match.group(1) + " ".join(repr(float(v)) for v in point).encode()

    return re.sub(pattern, replace, data)


def rotate_stl_ascii(data, matrix):
    return _rotate_text_vertices(data, matrix, rb"(vertex[ \t]+)(\S+)[ \t]+(\S+)[ \t]+(\S+)")


def rotate_obj(data, matrix):
    return _rotate_text_vertices(data, matrix, rb"(?m)(^[ \t]*v[ \t]+)(\S+)[ \t]+(\S+)[ \t]+(\S+)")


def glb_chunks(data):
    document_length = struct.unpack_from("<I", data, 12)[0]
    document = json.loads(data[20 : 20 + document_length])
    return document, data[20 + document_length :]


def glb_bytes(document, rest):
    text = json.dumps(document).encode()
    text += b" " * (-len(text) % 4)
    body = struct.pack("<II", len(text), 0x4E4F534A) + text + rest
    return b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body


def add_root_node(document, matrix):
    """Node-mode rotation: a new root node with ``matrix`` above every scene's roots."""
    document = json.loads(json.dumps(document))
    nodes = document.setdefault("nodes", [])
    scenes = document.get("scenes") or [
        {"nodes": [i for i in range(len(nodes)) if i not in {c for n in nodes for c in n.get("children", [])}]}
    ]
    for scene in scenes:
        nodes.append(
            {"name": "rotcli-test-root", "matrix": matrix.T.reshape(-1).tolist(), "children": scene.get("nodes", [])}
        )
        scene["nodes"] = [len(nodes) - 1]
    document["scenes"] = scenes
    return document


def rotate_into(tmp_path, relative, matrix):
    """Write ``relative`` (a corpus file) rotated by ``matrix`` under ``tmp_path``; return the output path."""
    source = corpus_path(relative)
    data = source.read_bytes()
    suffix = source.suffix.lower()
    if suffix in (".gltf", ".obj"):
        # Companions (.bin, .mtl, textures) resolve beside the file: rotate a copy of its folder.
        folder = tmp_path / "out"
        shutil.copytree(source.parent, folder)
        output = folder / ("rotated" + source.suffix)
    else:
        output = tmp_path / ("rotated" + source.suffix)
    if suffix == ".stl":
        binary = len(data) >= 84 and 0 <= len(data) - 84 - 50 * struct.unpack_from("<I", data, 80)[0] < 50
        output.write_bytes(rotate_stl_binary(data, matrix) if binary else rotate_stl_ascii(data, matrix))
    elif suffix == ".obj":
        output.write_bytes(rotate_obj(data, matrix))
    elif suffix == ".glb":
        document, rest = glb_chunks(data)
        output.write_bytes(glb_bytes(add_root_node(document, matrix), rest))
    else:
        output.write_text(json.dumps(add_root_node(json.loads(data), matrix)))
    return source, output


def assert_fails(source, output, matrix, test):
    with pytest.raises(CheckFailed) as caught:
        verify_rotation(source, output, matrix)
    message = str(caught.value)
    assert message.startswith(f"{output}: check failed: {test}:"), message
    assert caught.value.report["failed"][0] == test
    assert caught.value.report["passed"] is False
    return caught.value


# --- passing on every family --------------------------------------------------------

GOOD_OBJ = [p for p in corpus_files("obj/**/*.obj") if "number_formats" not in p]
GOOD_GLTF = corpus_files("gltf/*/*.gltf") + corpus_files("gltf/*/*.glb")


@pytest.mark.parametrize("relative", corpus_files("stl/*") + GOOD_OBJ + GOOD_GLTF)
def test_check_passes_on_correctly_rotated_corpus_file(tmp_path, relative):
    source, output = rotate_into(tmp_path, relative, M)
    report = verify_rotation(source, output, M)
    assert report["passed"] is True and report["failed"] == []
    assert set(report["tests"]) == set(TESTS)
    assert "fail" not in report["tests"].values()
    assert report["max_position_error"] <= report["position_tolerance"] or not report["meshes"]
    json.dumps(report, allow_nan=False)


def test_check_numbers_of_a_closed_stl(tmp_path):
    source, output = rotate_into(tmp_path, "stl/cylinder.stl", M)
    report = verify_rotation(source, output, M)
    (mesh,) = report["meshes"]
    assert mesh["closed_before"] and mesh["closed_after"]
    assert 0 < report["max_position_error"] <= report["position_tolerance"] < 1e-5
    assert report["volume_before"] == pytest.approx(25.0924, rel=1e-5)
    assert report["max_volume_rel_error"] < 1e-6 and report["max_area_rel_error"] < 1e-6
    assert report["area_after"] == pytest.approx(report["area_before"], rel=1e-6)
    assert report["tests"]["volume"] == "pass" and report["tests"]["faces"] == "skipped"  # STL: no indices


def test_open_mesh_skips_volume_tests(tmp_path):
    source, output = rotate_into(tmp_path, "stl/teapot.stl", M)
    report = verify_rotation(source, output, M)
    assert report["tests"]["closed"] == report["tests"]["volume"] == "skipped"
    assert report["tests"]["area"] == "pass" and report["meshes"][0]["closed_before"] is False


def test_check_fails_for_the_wrong_matrix(tmp_path):
    source, output = rotate_into(tmp_path, "stl/teapot.stl", M)
    assert_fails(source, output, rigid(degrees=37.01), "positions")


# --- damaged binary STL: a 1x2x3 box --------------------------------------------------


@pytest.fixture
def box_stl(tmp_path):
    import trimesh

    box = trimesh.creation.box((1.0, 2.0, 3.0))
    records = np.zeros(len(box.faces), dtype=STL_RECORD)
    records["corners"] = box.vertices[box.faces]
    records["normal"] = box.face_normals
    source = tmp_path / "box.stl"
    source.write_bytes(stl_bytes(records, header=b"solid box, but binary"))
    output = tmp_path / "rotated.stl"
    rotated = stl_records(rotate_stl_binary(source.read_bytes(), M))
    return source, output, rotated


def test_box_stl_rotated_passes(box_stl):
    source, output, rotated = box_stl
    output.write_bytes(stl_bytes(rotated))
    report = verify_rotation(source, output, M)
    assert report["volume_before"] == pytest.approx(6.0) and report["volume_after"] == pytest.approx(6.0, rel=1e-6)
    assert report["area_before"] == pytest.approx(22.0)


def test_box_stl_corrupted_vertex_fails_positions(box_stl):
    source, output, rotated = box_stl
    rotated["corners"][3, 1, 2] += 1e-3
    output.write_bytes(stl_bytes(rotated))
    error = assert_fails(source, output, M, "positions")
    assert "face 3" in str(error)


def test_box_stl_flipped_facet_fails_winding(box_stl):
    source, output, rotated = box_stl
    rotated["corners"][5] = rotated["corners"][5][[0, 2, 1]]
    output.write_bytes(stl_bytes(rotated))
    error = assert_fails(source, output, M, "winding")
    assert "closed" in error.report["failed"]


def test_box_stl_all_facets_flipped_fails_winding_by_signed_volume(box_stl):
    source, output, rotated = box_stl
    rotated["corners"] = rotated["corners"][:, [0, 2, 1]]
    output.write_bytes(stl_bytes(rotated))
    error = assert_fails(source, output, M, "winding")
    assert error.report["meshes"][0]["signed_volume_after"] == pytest.approx(-6.0, rel=1e-6)


def test_box_stl_dropped_facet_fails_counts(box_stl):
    source, output, rotated = box_stl
    output.write_bytes(stl_bytes(rotated[:-1]))
    assert_fails(source, output, M, "counts")


def test_check_passes_across_formats(box_stl, tmp_path):
    import trimesh

    source, _, rotated = box_stl
    output = tmp_path / "rotated.obj"
    corners = rotated["corners"].astype(np.float64).reshape(-1, 3)
    faces = np.arange(len(corners)).reshape(-1, 3)
    output.write_text(trimesh.exchange.obj.export_obj(trimesh.Trimesh(corners, faces, process=True)))
    report = verify_rotation(source, output, M)
    assert report["meshes"][0]["vertices"] == [8, 8] and report["meshes"][0]["closed_after"]
    # Cross-format faces are matched by position: a moved vertex leaves faces without a counterpart.
    text = output.read_text().splitlines()
    first_v = next(i for i, line in enumerate(text) if line.startswith("v "))
    text[first_v] = "v 9 9 9"
    output.write_text("\n".join(text) + "\n")
    error = assert_fails(source, output, M, "positions")
    assert "no counterpart" in str(error)


def test_cross_format_matching_is_order_free_and_keeps_winding():
    from rotcli.ops.transform.correspondence import match_faces as _match_faces

    rng = np.random.default_rng(0)
    want = rng.normal(size=(500, 3, 3))
    order = rng.permutation(500)
    got = want[order][:, [1, 2, 0]] + rng.uniform(-1e-9, 1e-9, size=(500, 3, 3))
    assert np.array_equal(_match_faces(want, got, 1e-8)[order], np.arange(500))
    # A double-sided face (a face and its reversed twin) is matched to the same-winding copy.
    twins = np.concatenate([want[:1], want[:1, [0, 2, 1]]])
    assert _match_faces(twins, twins[::-1], 1e-8).tolist() == [1, 0]
    assert _match_faces(want[:3], want[3:6], 1e-8).tolist() == [-1, -1, -1]


# --- damaged OBJ: fandisk (closed) ----------------------------------------------------


def _edit_obj_line(path, kind, index, edit):
    lines = path.read_bytes().split(b"\n")
    positions = [i for i, line in enumerate(lines) if line.startswith(kind + b" ")]
    if edit is None:
        del lines[positions[index]]
    else:
        lines[positions[index]] = edit(lines[positions[index]])
    path.write_bytes(b"\n".join(lines))


def test_obj_corrupted_vertex_fails_positions(tmp_path):
    source, output = rotate_into(tmp_path, "obj/fandisk.obj", M)
    _edit_obj_line(output, b"v", 100, lambda line: b"v 0.5 0.5 0.5")
    assert_fails(source, output, M, "positions")


def test_obj_flipped_face_fails_winding(tmp_path):
    source, output = rotate_into(tmp_path, "obj/fandisk.obj", M)
    _edit_obj_line(output, b"f", 7, lambda line: b" ".join([b"f"] + line.split()[1:][::-1]))
    error = assert_fails(source, output, M, "winding")
    assert {"closed", "faces"} <= set(error.report["failed"])


def test_obj_dropped_face_fails_counts(tmp_path):
    source, output = rotate_into(tmp_path, "obj/fandisk.obj", M)
    _edit_obj_line(output, b"f", 0, None)
    assert_fails(source, output, M, "counts")


def _coincident_copies(tmp_path):
    """An OBJ of three tori on the same positions (read as one copy's points and a map), rotated by M."""
    from test_manifold import torus
    from test_plain_obj import write_obj

    vertices, faces = torus(rings=9, sides=5)
    copies = np.concatenate([faces + k * len(vertices) for k in range(3)])
    source = write_obj(tmp_path / "x3.obj", np.concatenate([vertices] * 3), copies, "{v}//{n}")
    output = tmp_path / "x3-out.obj"
    output.write_bytes(rotate_obj(source.read_bytes(), M))
    return source, output, len(vertices)


def test_obj_of_coincident_copies_is_checked_per_stored_vertex(tmp_path):
    source, output, count = _coincident_copies(tmp_path)
    (record,) = verify_rotation(source, output, M)["meshes"]
    assert record["vertices"] == [3 * count, 3 * count]  # as stored, not the distinct points
    assert record["closed_before"] and record["closed_after"]
    # A vertex of the second copy moved: named by its stored index, though its twin is in place.
    _edit_obj_line(output, b"v", count + 4, lambda line: b"v 0.5 0.5 0.5")
    error = assert_fails(source, output, M, "positions")
    assert f"vertex {count + 4} " in str(error)


def test_obj_face_pointing_at_a_coincident_twin_fails_faces(tmp_path):
    # The same positions, another stored vertex: the geometry is intact, the indices are not.
    source, output, count = _coincident_copies(tmp_path)
    _edit_obj_line(
        output,
        b"f",
        0,
        lambda line: (
            b"f " + b" ".join(b"//".join([str(int(i) + count).encode()] * 2) for i in re.findall(rb"(\d+)//", line))
        ),
    )
    error = assert_fails(source, output, M, "faces")
    assert error.report["failed"] == ["faces"]


# --- damaged glTF/GLB -----------------------------------------------------------------


def test_glb_wrong_root_matrix_fails_positions(tmp_path):
    source, output = rotate_into(tmp_path, "gltf/Box-glb/Box.glb", M)
    document, rest = glb_chunks(output.read_bytes())
    document["nodes"][-1]["matrix"] = rigid(degrees=38.0).T.reshape(-1).tolist()
    output.write_bytes(glb_bytes(document, rest))
    assert_fails(source, output, M, "positions")


def test_glb_flipped_triangle_in_buffer_fails_winding(tmp_path):
    source, output = rotate_into(tmp_path, "gltf/Box-glb/Box.glb", M)
    document, rest = glb_chunks(output.read_bytes())
    accessor = document["accessors"][document["meshes"][0]["primitives"][0]["indices"]]
    assert accessor["componentType"] == 5123
    view = document["bufferViews"][accessor["bufferView"]]
    start = 8 + view.get("byteOffset", 0) + accessor.get("byteOffset", 0)  # 8: BIN chunk header
    body = bytearray(rest)
    a, b = struct.unpack_from("<HH", body, start + 2)
    struct.pack_into("<HH", body, start + 2, b, a)
    output.write_bytes(glb_bytes(document, bytes(body)))
    error = assert_fails(source, output, M, "winding")
    assert "faces" in error.report["failed"]


def test_draco_gltf_checked_after_decoding(tmp_path):
    source, output = rotate_into(tmp_path, "gltf/Box-Draco-gltf/Box.gltf", M)
    report = verify_rotation(source, output, M)
    assert report["tests"]["positions"] == "pass" and report["tests"]["volume"] == "pass"
    assert report["volume_before"] == pytest.approx(1.0)
    document = json.loads(output.read_text())
    document["nodes"][-1]["matrix"] = rigid(degrees=36.0).T.reshape(-1).tolist()
    output.write_text(json.dumps(document))
    assert_fails(source, output, M, "positions")


def test_unreadable_output_is_an_input_error(tmp_path):
    from rotcli.errors import InputError

    output = tmp_path / "rotated.glb"
    shutil.copy(CORPUS / "broken/glb-WrongJsonLength/WrongJsonLength.glb", output)
    with pytest.raises(InputError, match=re.escape("rotated.glb")):
        verify_rotation(corpus_path("gltf/Box-glb/Box.glb"), output, M)


# --- rotcli's own native writers, checked by the independent reader ---------------------

NATIVE_CASES = [
    ("stl/angle_block.STL", "bake"),
    ("stl/1002_tray_bottom.STL", "bake"),
    ("stl/multibody.stl", "bake"),
    ("obj/box/box.obj", "bake"),
    ("obj/cube_with_vertexcolors.obj", "bake"),
    ("obj/quadknot.obj", "bake"),
    ("gltf/OrientationTest-glb/OrientationTest.glb", "node"),
    ("gltf/OrientationTest-glb/OrientationTest.glb", "bake"),
    ("gltf/TestScene-gltf/TestScene.gltf", "bake"),
    ("gltf/BoxMeshopt-glb/BoxMeshopt.glb", "node"),
]


@pytest.mark.filterwarnings("ignore::rotcli.errors.RotcliWarning")
@pytest.mark.parametrize("relative, mode", NATIVE_CASES)
def test_check_passes_on_native_writer_output(tmp_path, relative, mode):
    from rotcli.formats import native_module, read_source

    source = read_source(corpus_path(relative))
    try:
        module = native_module(source.format)
    except ImportError as exc:
        pytest.skip(f"native writer not available: {exc}")
    output = tmp_path / ("rotated" + source.path.suffix)
    rotated = module.rotate(source, M, mode=mode, output_name=output.name)
    output.write_bytes(rotated.data)
    for name, data in rotated.files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_bytes(data)
    for name, path in rotated.copies.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(path, tmp_path / name)
    report = verify_rotation(source.path, output, M)
    assert report["passed"] is True
    assert report["meshes"]


def test_apply_check_through_the_cli(tmp_path):
    from conftest import run

    output = tmp_path / "turned.stl"
    result = run(
        "apply",
        corpus_path("stl/cylinder.stl"),
        "-r",
        "axis:1,2,3:37",
        "--pivot",
        "centroid",
        "-o",
        output,
        "--check",
        "--json",
    )
    assert result.code == 0, result.stderr
    record = json.loads(result.stdout.splitlines()[0])
    assert record["check"]["passed"] is True and record["check"]["tests"]["volume"] == "pass"


def test_the_report_says_how_closedness_was_decided(tmp_path, topology):
    from conftest import run

    output = tmp_path / "turned.obj"
    result = run("apply", corpus_path("obj/fandisk.obj"), "-r", "x:90", "-o", output, "--check", "--json")
    assert result.code == 0, result.stderr
    (mesh,) = json.loads(result.stdout.splitlines()[0])["check"]["meshes"]
    assert mesh["topology"] == [topology, topology] and mesh["closed_before"] and mesh["closed_after"]


def test_a_torn_mesh_fails_closed_naming_the_judge(tmp_path, topology):
    from rotcli.ops.transform import check

    source, output = rotate_into(tmp_path, "obj/fandisk.obj", M)
    # Re-point one corner of one face at another vertex: counts and positions stay, the surface tears.
    _edit_obj_line(output, b"f", 3, lambda line: b" ".join(line.split()[:3] + [b"1//1"]))
    failures = {}
    check._check_meshes(check.mesh_io.load(source), check.mesh_io.load(output), M, failures, set())
    judge = {"manifold3d": "manifold3d", "edges": "edge list"}[topology]
    assert failures["closed"].endswith(f"was a closed manifold and is not any more ({judge}: NotManifold)")
