"""rotcli.ops.scene.gltf_scene: glTF read from its accessors, with trimesh (the reader it replaces) as the oracle."""

import json
import random
import re
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from trimesh.util import unique_name as trimesh_unique_name

from conftest import CORPUS, REPO
from rotcli.formats import Source, gltf_document
from rotcli.ops.inspect.info import file_info
from rotcli.ops.scene import gltf_scene, meshes

TESTS = Path(__file__).resolve().parent


def _gltf_files():
    found = []
    for root in (CORPUS, TESTS / "data", TESTS / "fixtures", REPO / "sample_meshes"):
        found += [p for p in root.rglob("*") if p.suffix in (".gltf", ".glb") and p.is_file()]
    return sorted(found)


GEOMETRY_EXTENSIONS = {
    "KHR_draco_mesh_compression",
    "EXT_meshopt_compression",
    "KHR_meshopt_compression",
    "KHR_mesh_quantization",
    "EXT_mesh_gpu_instancing",
}


def _plain_enough(path):
    # What trimesh reads right: no compression or quantisation (trimesh reads zeros or raw integers),
    # no skins or GPU instances (trimesh places them by the node), no sparse POSITION (trimesh ignores it).
    try:
        doc = gltf_document.load(Source(path.read_bytes(), path, "glb" if path.suffix == ".glb" else "gltf"))
    except Exception:
        return False
    js = doc.json
    if set(js.get("extensionsUsed", [])) & GEOMETRY_EXTENSIONS or js.get("skins"):
        return False
    accessors = js.get("accessors", [])
    for mesh in js.get("meshes", []):
        for prim in mesh.get("primitives", []):
            position = (prim.get("attributes") or {}).get("POSITION")
            if position is not None and "sparse" in accessors[position]:
                return False
    return True


PLAIN = [p for p in _gltf_files() if _plain_enough(p)]


def _trimesh_rows(path):
    """(geometry, node, world vertices, faces) of each triangle instance, as trimesh's scene graph gives them."""
    scene = trimesh.load_scene(str(path), process=False)
    rows = []
    for frame in scene.graph.nodes_geometry:
        transform, name = scene.graph[frame]
        geometry = scene.geometry.get(name)
        if not isinstance(geometry, trimesh.Trimesh) or len(geometry.faces) == 0:
            continue
        parent = scene.graph.transforms.parents.get(frame)
        # a multi-primitive node's child frames: "<node>_<6 hex>" (trimesh 4) or "<node>_<n>" (5)
        node = parent if parent and re.fullmatch(re.escape(parent) + r"_(?:[0-9a-f]{6}|[0-9]+)", frame) else frame
        t = np.asarray(transform, dtype=np.float64)
        faces = np.asarray(geometry.faces, dtype=np.int64)
        if np.linalg.det(t[:3, :3]) < 0:
            faces = faces[:, [0, 2, 1]]
        rows.append((str(name), node, np.asarray(geometry.vertices) @ t[:3, :3].T + t[:3, 3], faces))
    return rows


def _same_triangles(a, b):
    # The same triangles with the same orientation: each row up to a cyclic rotation.
    def canonical(faces):
        turns = [faces, faces[:, [1, 2, 0]], faces[:, [2, 0, 1]]]
        first = np.argmin(faces, axis=1)
        return np.choose(first[:, None], turns)

    return a.shape == b.shape and np.array_equal(canonical(a), canonical(b))


def test_the_oracle_covers_many_files():
    if not CORPUS.is_dir():
        pytest.skip(f"corpus folder {CORPUS} is absent")
    assert len(PLAIN) >= 25, [p.name for p in PLAIN]


@pytest.mark.parametrize("path", PLAIN, ids=[p.name for p in PLAIN])
def test_world_meshes_are_trimesh_s(path):
    """Names, nodes, order and triangles exactly as trimesh gave them; positions to rounding."""
    expected = _trimesh_rows(path)
    got = meshes.load(path).meshes
    assert [(m.name, m.node) for m in got] == [(name, node) for name, node, _, _ in expected]
    for mesh, (_, _, vertices, faces) in zip(got, expected, strict=True):
        assert _same_triangles(mesh.faces, faces)
        scale = max(1.0, float(np.abs(vertices).max(initial=0.0)))
        # trimesh repairs a nearly rigid world matrix by SVD (up to 1e-7 relative on OrientationTest)
        np.testing.assert_allclose(mesh.vertices, vertices, rtol=0, atol=1e-6 * scale)


def test_unique_name_is_trimesh_s():
    rng = random.Random(7)
    starts = ["", "a", "a_1", "a_2", "_3", "b_x", "a_", "a_1_2", "GLTF", "world", "a_-1", "a_ 3", "Cube.001"]
    for _ in range(500):
        theirs, ours, their_counts, our_counts = set(), set(), {}, {}
        for _ in range(25):
            start = rng.choice(starts)
            a = trimesh_unique_name(start, theirs, counts=their_counts)
            b = gltf_scene.unique_name(start, ours, our_counts)
            assert a == b, start
            if rng.random() < 0.8:
                theirs.add(a)
                ours.add(b)


# ---------------------------------------------------------------- what trimesh got wrong, and shapes it never met


def _glb(document, blob):
    document = {"asset": {"version": "2.0"}, "buffers": [{"byteLength": len(blob)}], **document}
    text = json.dumps(document).encode()
    text += b" " * (-len(text) % 4)
    blob += b"\0" * (-len(blob) % 4)
    body = struct.pack("<II", len(text), 0x4E4F534A) + text + struct.pack("<II", len(blob), 0x004E4942) + blob
    return b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body


def _quad(tmp_path, *, mode=4, sparse=None, scenes=True, node=None):
    """A unit square in z=0 (two triangles, or a 4-vertex strip), written as a GLB."""
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], dtype=np.float32)
    indices = np.array([0, 1, 2, 2, 1, 3] if mode == 4 else [0, 1, 2, 3], dtype=np.uint16)
    blob = positions.tobytes() + indices.tobytes()
    views = [
        {"buffer": 0, "byteOffset": 0, "byteLength": 48},
        {"buffer": 0, "byteOffset": 48, "byteLength": indices.nbytes},
    ]
    position = {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]}
    if sparse is not None:
        rows, values = sparse
        start = len(blob) + (-len(blob) % 4)
        blob += b"\0" * (start - len(blob)) + np.asarray(rows, np.uint16).tobytes()
        start2 = len(blob) + (-len(blob) % 4)
        blob += b"\0" * (start2 - len(blob)) + np.asarray(values, np.float32).tobytes()
        views += [
            {"buffer": 0, "byteOffset": start, "byteLength": 2 * len(rows)},
            {"buffer": 0, "byteOffset": start2, "byteLength": 12 * len(rows)},
        ]
        position["sparse"] = {
            "count": len(rows),
            "indices": {"bufferView": 2, "componentType": 5123},
            "values": {"bufferView": 3},
        }
        position["max"] = np.max(np.vstack([positions, values]), axis=0).tolist()
    document = {
        "bufferViews": views,
        "accessors": [position, {"bufferView": 1, "componentType": 5123, "count": len(indices), "type": "SCALAR"}],
        "meshes": [{"name": "quad", "primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "mode": mode}]}],
        "nodes": [{"name": "n", "mesh": 0, **(node or {})}],
    }
    if scenes:
        document["scenes"] = [{"nodes": [0]}]
    path = tmp_path / "quad.glb"
    path.write_bytes(_glb(document, blob))
    return path


def _normals(mesh):
    v, f = mesh.vertices, mesh.faces
    return np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])


def test_a_triangle_strip_keeps_one_orientation(tmp_path):
    (mesh,) = meshes.load(_quad(tmp_path, mode=5)).meshes
    assert len(mesh.faces) == 2
    assert np.all(_normals(mesh)[:, 2] > 0)  # both triangles face +z, as the strip's first does


def test_sparse_positions_are_applied(tmp_path):
    # trimesh ignores "sparse": info would put the corner at (1, 1, 0)
    path = _quad(tmp_path, sparse=([3], [[2.0, 3.0, 4.0]]))
    info = file_info(path)
    assert info["bounds"]["max"] == [2.0, 3.0, 4.0]


def test_a_file_without_scenes_shows_its_parentless_nodes(tmp_path):
    info = file_info(_quad(tmp_path, scenes=False))
    assert info["counts"]["instances"] == 1 and info["meshes"][0]["node"] == "n"


def test_a_camera_node_with_a_mesh_is_placed(tmp_path):
    path = _quad(tmp_path, node={"camera": 0, "translation": [5, 0, 0]})
    document, blob = _split(path.read_bytes())
    document["cameras"] = [{"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.1}}]
    path.write_bytes(_glb({k: v for k, v in document.items() if k not in ("asset", "buffers")}, blob))
    assert file_info(path)["bounds"]["min"] == [5.0, 0.0, 0.0]


def test_a_mirroring_node_keeps_faces_outward(tmp_path):
    # The quad's front (+z) goes where the mirror takes it: z -> -z turns it to -z, x -> -x leaves it
    # at +z (where the mirrored triangles alone would wind clockwise); faces are wound to match.
    (mesh,) = meshes.load(_quad(tmp_path, node={"scale": [1, 1, -1]})).meshes
    assert np.all(_normals(mesh)[:, 2] < 0)
    (mirrored,) = meshes.load(_quad(tmp_path, node={"scale": [-1, 1, 1]})).meshes
    assert np.all(_normals(mirrored)[:, 2] > 0)


def _split(data):
    length = struct.unpack_from("<I", data, 12)[0]
    document = json.loads(data[20 : 20 + length])
    return document, data[28 + length :]


#: info, then apply --check, of the GLB in argv[1] in one process, failing if either imported trimesh.
WITHOUT_TRIMESH = """
import sys
from rotcli.cli import main
from rotcli.ops.inspect.info import file_info

file_info(sys.argv[1])
assert "trimesh" not in sys.modules, "info imported trimesh"
code = main(["apply", sys.argv[1], "-r", "x:90", "-o", sys.argv[2], "--check"])
assert code == 0, code
assert "trimesh" not in sys.modules, "apply --check imported trimesh"
"""


def test_info_and_check_of_a_glb_do_not_import_trimesh(tmp_path):
    out = tmp_path / "out.glb"
    glb = REPO / "sample_meshes" / "bracket.glb"
    done = subprocess.run([sys.executable, "-c", WITHOUT_TRIMESH, str(glb), str(out)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert out.is_file()
