"""Tests of rotcli.formats.gltf: node and bake modes on every corpus glTF/GLB.

Results are checked with a small accessor reader written here from the glTF 2.0
spec (JSON + numpy only, no rotcli code), with trimesh as a second opinion, and
with the Khronos glTF-Validator (no new errors).
"""

import base64
import json
import re
import shutil
import struct
import urllib.parse
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from conftest import CORPUS, corpus_files, corpus_path
from rotcli.errors import InputError, RotcliWarning
from rotcli.formats import Source, gltf, read_source
from validator import error_codes, validate_many

X90 = np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]], dtype=np.float64)


@pytest.fixture(autouse=True)
def _bake_in_place_agrees(monkeypatch):
    """Every GLB bake of this module also runs on a writable copy (rewritten in place) and must agree."""
    real = gltf.rotate

    def both(source, matrix, *, mode="node", **options):
        result = real(source, matrix, mode=mode, **options)
        if mode == "bake" and source.format == "glb" and isinstance(source.data, bytes):
            again = real(Source(bytearray(source.data), source.path, "glb"), matrix, mode=mode, **options)
            assert again.data == result.data and again.files == result.files
        return result

    monkeypatch.setattr(gltf, "rotate", both)


def _random_matrix(seed=0):
    rng = np.random.default_rng(seed)
    out = np.eye(4)
    out[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    out[:3, 3] = rng.uniform(-3, 3, 3)
    return out


MATRICES = {"x90": X90, "random": _random_matrix()}
GLTF_FILES = corpus_files("gltf/**/*.gl*")
UNBAKEABLE = {
    "gltf/Fox-glb/Fox.glb": "skinned",
    "gltf/SimpleSkin-gltf/SimpleSkin.gltf": "skinned",
    "gltf/AnimatedCube-gltf/AnimatedCube.gltf": "animates the rotation",
}
COMPRESSED = {"gltf/Box-Draco-gltf/Box.gltf", "gltf/BoxMeshopt-glb/BoxMeshopt.glb"}


# ----------------------------------------------------------------- reference reader (spec, not rotcli)

DTYPES = {5120: "i1", 5121: "u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


class Ref:
    """A glTF file read straight from the spec: JSON, buffers, accessors, world matrices."""

    def __init__(self, data, folder, extra_files=None):
        self.bin = None
        if data[:4] == b"glTF":
            jlen = struct.unpack_from("<I", data, 12)[0]
            self.json = json.loads(data[20 : 20 + jlen])
            if len(data) > 20 + jlen:
                blen = struct.unpack_from("<I", data, 20 + jlen)[0]
                self.bin = data[28 + jlen : 28 + jlen + blen]
        else:
            self.json = json.loads(data)
        self.buffers = []
        for i, buf in enumerate(self.json.get("buffers", [])):
            uri = buf.get("uri")
            if uri is None:
                self.buffers.append(self.bin if i == 0 else None)
            elif uri.startswith("data:"):
                self.buffers.append(base64.b64decode(uri.split(",", 1)[1]))
            elif extra_files and uri in extra_files:
                self.buffers.append(extra_files[uri])
            else:
                self.buffers.append((Path(folder) / urllib.parse.unquote(uri)).read_bytes())

    @classmethod
    def of(cls, path):
        return cls(Path(path).read_bytes(), Path(path).parent)

    def raw(self, index):
        """Accessor values in their stored dtype, (count, ncomp), sparse applied."""
        acc = self.json["accessors"][index]
        dtype, n, count = np.dtype(DTYPES[acc["componentType"]]), NCOMP[acc["type"]], acc["count"]
        out = np.zeros((count, n), dtype)
        if "bufferView" in acc:
            view = self.json["bufferViews"][acc["bufferView"]]
            stride = view.get("byteStride", dtype.itemsize * n)
            base = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
            buf = self.buffers[view["buffer"]]
            if stride == dtype.itemsize * n:
                out = np.frombuffer(buf, dtype, count * n, base).reshape(count, n).copy()
            else:
                out = np.array([np.frombuffer(buf, dtype, n, base + i * stride) for i in range(count)])
        if "sparse" in acc:
            sp = acc["sparse"]
            iv, vv = (
                self.json["bufferViews"][sp["indices"]["bufferView"]],
                self.json["bufferViews"][sp["values"]["bufferView"]],
            )
            idx = np.frombuffer(
                self.buffers[iv["buffer"]],
                DTYPES[sp["indices"]["componentType"]],
                sp["count"],
                iv.get("byteOffset", 0) + sp["indices"].get("byteOffset", 0),
            )
            vals = np.frombuffer(
                self.buffers[vv["buffer"]],
                dtype,
                sp["count"] * n,
                vv.get("byteOffset", 0) + sp["values"].get("byteOffset", 0),
            )
            out[idx.astype(int)] = vals.reshape(-1, n)
        return out

    def local(self, node):
        if "matrix" in node:
            return np.array(node["matrix"], float).reshape(4, 4).T
        t, s = np.eye(4), np.eye(4)
        t[:3, 3] = node.get("translation", [0, 0, 0])
        s[:3, :3] = np.diag(node.get("scale", [1, 1, 1]))
        r = np.eye(4)
        r[:3, :3] = Rotation.from_quat(node.get("rotation", [0, 0, 0, 1])).as_matrix()
        return t @ r @ s

    def instances(self):
        """{(node, primitive): (world matrix, primitive)} for every mesh node under the scenes."""
        out = {}
        nodes = self.json.get("nodes", [])

        worlds = {}

        def walk(n, parent):
            world = worlds[n] = parent @ self.local(nodes[n])
            if "mesh" in nodes[n]:
                for p, prim in enumerate(self.json["meshes"][nodes[n]["mesh"]]["primitives"]):
                    out[(n, p)] = (world, prim)
            for c in nodes[n].get("children", []):
                walk(c, world)

        scenes = self.json.get("scenes")
        roots = (
            [r for s in scenes for r in s.get("nodes", [])]
            if scenes
            else [n for n in range(len(nodes)) if not any(n in m.get("children", []) for m in nodes)]
        )
        for r in dict.fromkeys(roots):
            walk(r, np.eye(4))
        self.worlds = worlds
        return out

    def skinning(self, n, prim):
        """Per-vertex skinning matrices (count, 4, 4) of a skinned node's primitive (glTF §3.7.3.3), or None."""
        node, attributes = self.json["nodes"][n], prim.get("attributes", {})
        if "skin" not in node or "JOINTS_0" not in attributes:
            return None
        skin = self.json["skins"][node["skin"]]
        ibm = self.raw(skin["inverseBindMatrices"]).astype(np.float64).reshape(-1, 4, 4).transpose(0, 2, 1)
        joints = np.stack([self.worlds[j] @ ibm[k] for k, j in enumerate(skin["joints"])])
        weights = self.raw(attributes["WEIGHTS_0"])
        if weights.dtype.kind in "iu":
            weights = weights / np.iinfo(weights.dtype).max
        picked = joints[self.raw(attributes["JOINTS_0"]).astype(int)]
        return np.einsum("nc,ncij->nij", weights.astype(np.float64), picked)

    def world(self, semantic="POSITION", max_nodes=None):
        """{(node, primitive): world-space values} of POSITION (points) or NORMAL (unit directions)."""
        out = {}
        for key, (w, prim) in self.instances().items():
            if max_nodes is not None and key[0] >= max_nodes:
                continue
            if semantic not in prim.get("attributes", {}):
                continue
            v = self.raw(prim["attributes"][semantic]).astype(np.float64)[:, :3]
            skin = self.skinning(key[0], prim)
            if skin is not None:
                if semantic == "POSITION":
                    out[key] = np.einsum("nij,nj->ni", skin[:, :3, :3], v) + skin[:, :3, 3]
                else:
                    d = np.einsum("nji,nj->ni", np.linalg.inv(skin[:, :3, :3]), v)
                    out[key] = d / np.linalg.norm(d, axis=1, keepdims=True).clip(1e-30)
            elif semantic == "POSITION":
                out[key] = v @ w[:3, :3].T + w[:3, 3]
            else:
                d = v @ np.linalg.inv(w[:3, :3])
                out[key] = d / np.linalg.norm(d, axis=1, keepdims=True).clip(1e-30)
        return out


# ----------------------------------------------------------------- helpers


def _rotate(rel, matrix, mode, output_name=None):
    src = read_source(CORPUS / rel)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RotcliWarning)
        return gltf.rotate(src, matrix, mode=mode, output_name=output_name or Path(rel).name)


def _write(result, folder, name):
    """Write a RotatedFile like the apply layer does; return the main output path."""
    folder.mkdir(parents=True, exist_ok=True)
    out = folder / name
    out.write_bytes(result.data)
    for rel, data in result.files.items():
        (folder / rel).write_bytes(data)
    for rel, src in result.copies.items():
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, folder / rel)
    return out


def _out_ref(result, rel):
    return Ref(result.data, (CORPUS / rel).parent, extra_files=result.files)


def _tol(ref_world):
    pts = np.concatenate(list(ref_world.values())) if ref_world else np.zeros((1, 3))
    return 2e-6 * max(float(np.ptp(pts, axis=0).max()), float(np.abs(pts).max()), 1e-3)


def _expect(before, matrix):
    return {k: v @ matrix[:3, :3].T + matrix[:3, 3] for k, v in before.items()}


def _assert_world_equal(actual, expected, tol):
    """Equal within ``tol`` or float32 rounding of the values' own magnitude, whichever is larger."""
    assert actual.keys() == expected.keys()
    if expected:
        tol = max(tol, _tol(expected))
    for key in expected:
        np.testing.assert_allclose(actual[key], expected[key], rtol=0, atol=tol, err_msg=str(key))


# ----------------------------------------------------------------- node mode on the corpus


@pytest.mark.parametrize("rel", GLTF_FILES)
@pytest.mark.parametrize("mname", list(MATRICES))
def test_node_mode_world_positions_and_fidelity(rel, mname):
    matrix = MATRICES[mname]
    before = Ref.of(CORPUS / rel)
    result = _rotate(rel, matrix, "node")
    after = _out_ref(result, rel)
    n_nodes = len(before.json.get("nodes", []))
    if rel not in COMPRESSED:
        pos = before.world("POSITION")
        assert pos, "the corpus file should have geometry"
        _assert_world_equal(after.world("POSITION"), _expect(pos, matrix), _tol(pos))
        nrm = before.world("NORMAL")
        rot = {k: v @ matrix[:3, :3].T for k, v in nrm.items()}
        _assert_world_equal(after.world("NORMAL"), rot, 1e-6)

    # everything but nodes/scenes is identical; old nodes are unchanged, new ones appended
    def strip(j):
        return {k: v for k, v in j.items() if k not in ("nodes", "scenes")}

    assert strip(after.json) == strip(before.json)
    assert list(after.json) == list(before.json)
    assert after.json["nodes"][:n_nodes] == before.json["nodes"]
    new = after.json["nodes"][n_nodes:]
    assert len(new) == len(before.json.get("scenes", [])) >= 1
    for scene_in, scene, node in zip(before.json["scenes"], after.json["scenes"], new, strict=True):
        # Skinned mesh roots stay roots (their joints carry the rotation); the new node replaces the others.
        kept = [n for n in scene_in["nodes"] if "skin" in before.json["nodes"][n]]
        assert sorted(scene["nodes"]) == sorted([*kept, after.json["nodes"].index(node)])
        np.testing.assert_array_equal(np.array(node["matrix"]).reshape(4, 4).T, matrix)
    # binary data untouched
    assert after.bin == before.bin
    for b, buf in enumerate(before.json.get("buffers", [])):
        assert after.json["buffers"][b] == buf
    src_dir = (CORPUS / rel).parent
    expected_copies = {
        urllib.parse.unquote(x["uri"])
        for k in ("buffers", "images")
        for x in before.json.get(k, [])
        if "uri" in x and not x["uri"].startswith("data:")
    }
    assert set(result.copies) == expected_copies
    assert all(p.resolve() == (src_dir / r).resolve() for r, p in result.copies.items())
    assert result.files == {}


def test_node_mode_x90_writes_exact_matrix():
    result = _rotate("gltf/Box-glb/Box.glb", X90, "node")
    after = _out_ref(result, "gltf/Box-glb/Box.glb")
    assert after.json["nodes"][-1] == {
        "name": "rotcli",
        "matrix": [1, 0, 0, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 0, 0, 1],
        "children": [0],
    }
    assert result.counts["vertices"] == 24 and result.counts["faces"] == 12 and result.counts["nodes"] == 2


def test_compressed_files_node_mode_keep_bytes():
    for rel in sorted(COMPRESSED):
        before = Ref.of(CORPUS / rel)
        result = _rotate(rel, X90, "node")
        after = _out_ref(result, rel)
        assert after.bin == before.bin
        assert after.buffers == before.buffers
        ext = "KHR_draco_mesh_compression" if "Draco" in rel else "EXT_meshopt_compression"
        assert ext in after.json["extensionsRequired"]


# ----------------------------------------------------------------- bake mode on the corpus

# a Draco or meshopt bake is re-encoded (tests/test_bake_optimised.py): this spec reader decodes neither
BAKEABLE = [f for f in GLTF_FILES if f not in UNBAKEABLE and f not in COMPRESSED]
BAKED_SEMANTICS = ("POSITION", "NORMAL", "TANGENT")


@pytest.mark.parametrize("rel", BAKEABLE)
@pytest.mark.parametrize("mname", list(MATRICES))
def test_bake_mode_matches_node_mode(rel, mname):
    matrix = MATRICES[mname]
    before = Ref.of(CORPUS / rel)
    baked = _out_ref(_rotate(rel, matrix, "bake"), rel)
    noded = _out_ref(_rotate(rel, matrix, "node"), rel)
    pos = before.world("POSITION")
    tol = _tol(pos)
    _assert_world_equal(baked.world("POSITION"), _expect(pos, matrix), tol)
    n_nodes = len(before.json.get("nodes", []))
    _assert_world_equal(baked.world("POSITION"), noded.world("POSITION", max_nodes=n_nodes), tol)
    _assert_world_equal(baked.world("NORMAL"), noded.world("NORMAL", max_nodes=n_nodes), 2e-6)
    # node transforms unchanged (only the mesh index may move to a duplicate)
    for a, b in zip(baked.json.get("nodes", []), before.json.get("nodes", []), strict=True):
        assert {k: v for k, v in a.items() if k != "mesh"} == {k: v for k, v in b.items() if k != "mesh"}
    assert len(baked.json.get("nodes", [])) == n_nodes
    # non-baked accessors keep their exact values; baked ones stay float32
    for key, (_, prim) in before.instances().items():
        new_prim = baked.instances()[key][1]
        for sem, acc in prim.get("attributes", {}).items():
            if sem in BAKED_SEMANTICS:
                assert baked.json["accessors"][new_prim["attributes"][sem]]["componentType"] == 5126
                continue
            assert new_prim["attributes"][sem] == acc
            np.testing.assert_array_equal(baked.raw(acc), before.raw(acc))
        if "indices" in prim:
            assert new_prim["indices"] == prim["indices"]
            np.testing.assert_array_equal(baked.raw(prim["indices"]), before.raw(prim["indices"]))
    # min/max of the baked accessors match the stored float32 values exactly
    for mesh in baked.json["meshes"]:
        for prim in mesh["primitives"]:
            refs = [a for s, a in prim["attributes"].items() if s in BAKED_SEMANTICS]
            refs += [a for t in prim.get("targets", []) for s, a in t.items() if s in BAKED_SEMANTICS]
            for a in refs:
                acc = baked.json["accessors"][a]
                if "min" in acc:
                    v = baked.raw(a).astype(np.float64)
                    assert acc["min"] == v.min(axis=0).tolist() and acc["max"] == v.max(axis=0).tolist()
    # the other top-level objects are untouched
    for key in set(before.json) - {"nodes", "meshes", "accessors", "bufferViews", "buffers"}:
        assert baked.json[key] == before.json[key], key


def test_bake_rotates_tangents_keeping_w():
    rel = "gltf/NormalTangentMirrorTest-glb/NormalTangentMirrorTest.glb"
    before = Ref.of(CORPUS / rel)
    after = _out_ref(_rotate(rel, X90, "bake"), rel)
    a = before.json["meshes"][0]["primitives"][0]["attributes"]["TANGENT"]
    t0, t1 = before.raw(a), after.raw(after.json["meshes"][0]["primitives"][0]["attributes"]["TANGENT"])
    w = before.instances()[(0, 0)][0][:3, :3]
    assert np.allclose(w, np.eye(3))
    np.testing.assert_array_equal(t1[:, 3], t0[:, 3])
    assert set(np.unique(t0[:, 3])) == {-1.0, 1.0}
    np.testing.assert_allclose(t1[:, :3], t0[:, :3].astype(np.float64) @ X90[:3, :3].T, atol=1e-7)


@pytest.mark.parametrize(
    "rel",
    ["gltf/AnimatedMorphCube-glb/AnimatedMorphCube.glb", "gltf/SparseMorphCube-glb/singleBlendshapeCube_sparse.glb"],
)
def test_bake_rotates_morph_deltas_without_translation(rel):
    matrix = MATRICES["random"]
    before = Ref.of(CORPUS / rel)
    after = _out_ref(_rotate(rel, matrix, "bake"), rel)
    checked = 0
    for key, (world, prim) in before.instances().items():
        new_prim = after.instances()[key][1]
        local = np.linalg.inv(world) @ matrix @ world
        for t, target in enumerate(prim.get("targets", [])):
            for sem in ("POSITION", "NORMAL", "TANGENT"):
                if sem in target:
                    d0 = before.raw(target[sem]).astype(np.float64)
                    d1 = after.raw(new_prim["targets"][t][sem]).astype(np.float64)
                    np.testing.assert_allclose(d1, d0 @ local[:3, :3].T, atol=1e-6)
                    checked += 1
    assert checked >= 1
    if "sparse" in rel:
        assert any("sparse" in a for a in after.json["accessors"])


def test_bake_duplicates_mesh_shared_by_different_transforms():
    rel = "gltf/TextureTransformTest-gltf/TextureTransformTest.gltf"
    before = Ref.of(CORPUS / rel)
    result = _rotate(rel, X90, "bake")
    after = _out_ref(result, rel)
    positions = {
        after.json["meshes"][after.json["nodes"][n]["mesh"]]["primitives"][0]["attributes"]["POSITION"]
        for n, _ in after.instances()
    }
    # one copy per distinct mesh-space matrix N^-1 M N (nodes in one row share it)
    locals_ = {np.round(np.linalg.inv(w) @ X90 @ w, 9).tobytes() for w, _ in before.instances().values()}
    assert len(positions) == len(locals_) > 1
    assert len(after.json["meshes"]) > len(before.json["meshes"])
    # the new .bin keeps the old bytes as its prefix where nothing was rewritten in place
    assert list(result.files) == ["TextureTransformTest_0.bin"]
    assert after.json["buffers"][0]["uri"] == "TextureTransformTest_0.bin"


@pytest.mark.parametrize("rel", sorted(UNBAKEABLE))
def test_bake_refusals_suggest_node_mode(rel):
    with pytest.raises(InputError) as info:
        _rotate(rel, X90, "bake")
    message = str(info.value)
    assert "--mode node" in message and UNBAKEABLE[rel] in message and str(CORPUS / rel) in message
    assert "\n" not in message


def test_bake_glb_bin_keeps_unbaked_bytes():
    rel = "gltf/BoxInterleaved-glb/BoxInterleaved.glb"
    before = Ref.of(CORPUS / rel)
    after = _out_ref(_rotate(rel, X90, "bake"), rel)
    assert len(after.bin) == len(before.bin)
    changed = np.frombuffer(after.bin, np.uint8) != np.frombuffer(before.bin, np.uint8)
    view = before.json["bufferViews"][before.json["accessors"][1]["bufferView"]]
    assert view.get("byteStride") == 24
    assert not changed[: view.get("byteOffset", 0)].any()
    assert not changed[view.get("byteOffset", 0) + view["byteLength"] :].any()


# ----------------------------------------------------------------- synthetic documents


def _glb(doc, bin_bytes):
    j = json.dumps(doc).encode()
    j += b" " * (-len(j) % 4)
    bin_bytes += b"\0" * (-len(bin_bytes) % 4)
    body = struct.pack("<II", len(j), 0x4E4F534A) + j + struct.pack("<II", len(bin_bytes), 0x004E4942) + bin_bytes
    return struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body


def _tri_doc(nodes, positions_shared_by=1, component=5126, extra_accessor=False):
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 2, 0]], np.float32)
    nrm = np.array([[0, 0, 1]] * 3, np.float32)
    data = pos.tobytes() + nrm.tobytes()
    doc = {
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": len(data)}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 36},
            {"buffer": 0, "byteOffset": 36, "byteLength": 36},
        ],
        "accessors": [
            {
                "bufferView": 0,
                "componentType": component,
                "count": 3,
                "type": "VEC3",
                "min": [0, 0, 0],
                "max": [1, 2, 0],
            },
            {"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC3"},
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1}}]} for _ in range(positions_shared_by)],
        "nodes": nodes,
        "scenes": [{"nodes": [i for i, n in enumerate(nodes) if not n.get("_child")]}],
    }
    for n in nodes:
        n.pop("_child", None)
    return Source(_glb(doc, data), Path("/tmp/synthetic.glb"), "glb")


def test_bake_nonuniform_scale_keeps_normals_perpendicular():
    src = _tri_doc([{"mesh": 0, "scale": [3, 1, 0.5], "rotation": [0, 0.3826834, 0, 0.9238795]}])
    matrix = MATRICES["random"]
    before = Ref(src.data, "/tmp")
    after = Ref(gltf.rotate(src, matrix, mode="bake").data, "/tmp")
    _assert_world_equal(after.world("POSITION"), _expect(before.world("POSITION"), matrix), 1e-5)
    rot = {k: v @ matrix[:3, :3].T for k, v in before.world("NORMAL").items()}
    _assert_world_equal(after.world("NORMAL"), rot, 1e-6)
    n = after.raw(1).astype(np.float64)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1, atol=1e-6)


def test_bake_aliased_accessors_rotated_once():
    src = _tri_doc([{"mesh": 0}, {"mesh": 1}], positions_shared_by=2)
    doc = json.loads(src.data[20 : 20 + struct.unpack_from("<I", src.data, 12)[0]])
    doc["accessors"].append(dict(doc["accessors"][0]))  # same bytes, another accessor (trimesh dedupe)
    doc["meshes"][1]["primitives"][0]["attributes"]["POSITION"] = 2
    data = src.data[28 + struct.unpack_from("<I", src.data, 12)[0] :]
    src = Source(_glb(doc, data), None, "glb")
    after = Ref(gltf.rotate(src, X90, mode="bake").data, "/tmp")
    assert len(after.json["accessors"]) == 3 and len(after.json["bufferViews"]) == 2
    expected = np.array([[0, 0, 0], [1, 0, 0], [0, 0, 2]], np.float32)
    np.testing.assert_array_equal(after.raw(0), expected)
    np.testing.assert_array_equal(after.raw(2), expected)
    assert after.json["accessors"][2]["max"] == [1, 0, 2]


def test_bake_two_instances_same_transform_share_mesh_and_different_duplicate():
    same = _tri_doc([{"mesh": 0, "translation": [1, 0, 0]}, {"mesh": 0, "translation": [1, 0, 0]}])
    out = Ref(gltf.rotate(same, X90, mode="bake").data, "/tmp")
    assert len(out.json["meshes"]) == 1 and len(out.json["accessors"]) == 2
    diff = _tri_doc([{"mesh": 0, "translation": [1, 0, 0]}, {"mesh": 0, "translation": [0, 5, 0]}])
    before = Ref(diff.data, "/tmp")
    out = Ref(gltf.rotate(diff, X90, mode="bake").data, "/tmp")
    assert len(out.json["meshes"]) == 2 and out.json["nodes"][1]["mesh"] == 1
    assert len(out.json["accessors"]) == 4
    _assert_world_equal(out.world("POSITION"), _expect(before.world("POSITION"), X90), 1e-6)


def test_bake_refuses_quantized_and_singular():
    with pytest.raises(InputError, match=r"quantised.*--mode node"):
        gltf.rotate(_tri_doc([{"mesh": 0}], component=5122), X90, mode="bake")
    with pytest.raises(InputError, match=r"singular.*--mode node"):
        gltf.rotate(_tri_doc([{"mesh": 0, "scale": [1, 0, 1]}]), X90, mode="bake")


def test_cycle_and_two_parents_are_input_errors():
    src = _tri_doc([{"mesh": 0, "children": [1]}, {"children": [0], "_child": True}])
    with pytest.raises(InputError, match=r"more than one parent|cycle"):
        gltf.rotate(src, X90, mode="node")
    cyc = _tri_doc([{"mesh": 0}, {"children": [2], "_child": True}, {"children": [1], "_child": True}])
    with pytest.raises(InputError, match="cycle"):
        gltf.world_positions(cyc)


def test_no_scenes_wraps_parentless_nodes():
    src = _tri_doc([{"mesh": 0, "children": [1]}, {"mesh": 0, "_child": True}, {"mesh": 0}])
    doc = json.loads(src.data[20 : 20 + struct.unpack_from("<I", src.data, 12)[0]])
    del doc["scenes"]
    data = src.data[28 + struct.unpack_from("<I", src.data, 12)[0] :]
    out = Ref(gltf.rotate(Source(_glb(doc, data), None, "glb"), X90, mode="node").data, "/tmp")
    assert "scenes" not in out.json
    assert out.json["nodes"][3]["children"] == [0, 2]


# ----------------------------------------------------------------- broken files, URIs


@pytest.mark.parametrize(
    "rel, pattern",
    [
        ("broken/glb-WrongJsonLength/WrongJsonLength.glb", "chunk"),
        ("broken/gltf-MissingBin/BoxTextured.gltf", "BoxTextured0.bin.*missing"),
        (
            "broken/gltf-invalid-primitive-indices/invalid-primitive-indices.gltf",
            r"meshes\[0\].primitives\[0\].indices",
        ),
    ],
)
@pytest.mark.parametrize("mode", ["node", "bake"])
def test_broken_files_are_input_errors(rel, pattern, mode):
    path = corpus_path(rel)
    with pytest.raises(InputError, match=pattern) as info:
        gltf.rotate(read_source(path), X90, mode=mode, output_name="x")
    assert str(info.value).startswith(str(path)) and "\n" not in str(info.value)


def test_empty_nodes_file():
    path = corpus_path("broken/glb-empty_nodes/empty_nodes.glb")
    src = read_source(path)
    assert gltf.world_positions(src).shape == (0, 3)
    node = Ref(gltf.rotate(src, X90, mode="node").data, path.parent)
    assert node.json["scenes"][0]["nodes"] == [3] and node.json["nodes"][3]["name"] == "rotcli"
    bake = gltf.rotate(src, X90, mode="bake")
    assert Ref(bake.data, path.parent).json == Ref(src.data, path.parent).json
    assert bake.counts["vertices"] == 0


def test_glb_header_checks():
    good = (CORPUS / "gltf/Box-glb/Box.glb").read_bytes() if CORPUS.is_dir() else pytest.skip("no corpus")
    for bad, pattern in [
        (good[:10], "too short"),
        (b"glTX" + good[4:], "magic"),
        (good[:4] + struct.pack("<I", 1) + good[8:], "version 1"),
        (good[:-4], "header says"),
        (good[:8] + struct.pack("<I", 9999) + good[12:], "header says"),
    ]:
        with pytest.raises(InputError, match=pattern):
            gltf.rotate(Source(bad, None, "glb"), X90, mode="node")


def _gltf_with_uri(folder, uri, extra=None):
    data = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32).tobytes()
    doc = {
        "asset": {"version": "2.0"},
        "buffers": [{"uri": uri, "byteLength": 36}],
        "bufferViews": [{"buffer": 0, "byteLength": 36}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]}
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "nodes": [{"mesh": 0}],
        "scenes": [{"nodes": [0]}],
        "scene": 0,
    }
    doc.update(extra or {})
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "a.gltf"
    path.write_text(json.dumps(doc))
    return path, data


@pytest.mark.parametrize("kind", ["dotdot", "encoded", "absolute", "file-scheme", "http", "symlink"])
def test_unsafe_uris_are_refused_and_never_read(tmp_path, monkeypatch, kind):
    secret = tmp_path / "secret.bin"
    secret.write_bytes(b"\0" * 36)
    asset = tmp_path / "asset"
    uri = {
        "dotdot": "../secret.bin",
        "encoded": "%2e%2e/secret.bin",
        "absolute": str(secret),
        "file-scheme": secret.as_uri(),
        "http": "http://example.com/secret.bin",
        "symlink": "link.bin",
    }[kind]
    path, _ = _gltf_with_uri(asset, uri)
    if kind == "symlink":
        (asset / "link.bin").symlink_to(secret)
    reads = []
    original = Path.read_bytes
    monkeypatch.setattr(Path, "read_bytes", lambda self: reads.append(self) or original(self))
    src = read_source(path)
    for mode in ("node", "bake"):
        with pytest.raises(InputError, match="refusing URI"):
            gltf.rotate(src, X90, mode=mode, output_name="out.gltf")
    with pytest.raises(InputError, match="refusing URI"):
        gltf.world_positions(src)
    assert all(p.resolve() != secret.resolve() for p in reads)


def test_bad_base64_and_gltf1(tmp_path):
    path, _ = _gltf_with_uri(tmp_path, "data:application/octet-stream;base64,@@@")
    with pytest.raises(InputError, match="base64"):
        gltf.rotate(read_source(path), X90, mode="node")
    path.write_text(json.dumps({"asset": {"version": "1.0"}}))
    with pytest.raises(InputError, match=re.escape("not glTF 2.0")):
        gltf.rotate(read_source(path), X90, mode="node")
    path.write_text("{not json")
    with pytest.raises(InputError, match="malformed glTF JSON"):
        gltf.rotate(read_source(path), X90, mode="node")


def test_accessor_past_buffer_view_is_input_error(tmp_path):
    path, data = _gltf_with_uri(tmp_path, "a.bin")
    (tmp_path / "a.bin").write_bytes(data)
    doc = json.loads(path.read_text())
    doc["accessors"][0]["count"] = 4
    path.write_text(json.dumps(doc))
    with pytest.raises(InputError, match=r"accessors\[0\]: 4 elements"):
        gltf.rotate(read_source(path), X90, mode="node")
    doc["accessors"][0]["count"] = 3
    doc["buffers"][0]["byteLength"] = 40
    path.write_text(json.dumps(doc))
    with pytest.raises(InputError, match=r"buffers\[0\]: byteLength is 40 but only 36"):
        gltf.rotate(read_source(path), X90, mode="node")


def test_gltf_bake_writes_new_bin_never_the_input_one(tmp_path):
    path, data = _gltf_with_uri(tmp_path, "a%20b.bin")
    (tmp_path / "a b.bin").write_bytes(data)
    src = read_source(path)
    result = gltf.rotate(src, X90, mode="bake", output_name=str(tmp_path / "a b.gltf"))
    assert list(result.files) == ["a b_0.bin"]
    assert json.loads(result.data)["buffers"][0]["uri"] == "a%20b_0.bin"  # RFC 3986: a space is %20
    assert result.copies == {}
    stdout = gltf.rotate(src, X90, mode="bake", output_name="-")
    doc = json.loads(stdout.data)
    assert doc["buffers"][0]["uri"].startswith("data:application/octet-stream;base64,")
    assert stdout.files == {}
    got = np.frombuffer(base64.b64decode(doc["buffers"][0]["uri"].split(",")[1]), np.float32).reshape(3, 3)
    np.testing.assert_array_equal(got, [[0, 0, 0], [1, 0, 0], [0, 0, 1]])
    node = gltf.rotate(src, X90, mode="node", output_name="-")
    assert json.loads(node.data)["buffers"] == [{"uri": "a%20b.bin", "byteLength": 36}]
    assert node.copies == {"a b.bin": (tmp_path / "a b.bin").resolve()}


# ----------------------------------------------------------------- world positions, determinism, validator


@pytest.mark.parametrize("rel", [f for f in GLTF_FILES if f not in COMPRESSED])
def test_world_positions_match_reference(rel):
    ref = Ref.of(CORPUS / rel).world("POSITION")
    got = gltf.world_positions(read_source(CORPUS / rel))
    want = np.concatenate(list(ref.values()))
    assert got.shape == want.shape and got.dtype == np.float64
    np.testing.assert_allclose(np.sort(got, axis=0), np.sort(want, axis=0), atol=_tol(ref))


@pytest.mark.parametrize(
    "rel", ["gltf/Box-glb/Box.glb", "gltf/Suzanne-gltf/Suzanne.gltf", "gltf/OrientationTest-glb/OrientationTest.glb"]
)
def test_world_positions_agree_with_trimesh(rel):
    trimesh = pytest.importorskip("trimesh")
    scene = trimesh.load_scene(CORPUS / rel, process=False)
    want = scene.to_geometry().vertices
    got = gltf.world_positions(read_source(CORPUS / rel))
    np.testing.assert_allclose(got.min(axis=0), want.min(axis=0), atol=1e-5)
    np.testing.assert_allclose(got.max(axis=0), want.max(axis=0), atol=1e-5)
    np.testing.assert_allclose(got.mean(axis=0), want.mean(axis=0), atol=1e-5)


@pytest.mark.parametrize("mode", ["node", "bake"])
def test_deterministic(mode):
    for rel in ["gltf/TestScene-gltf/TestScene.gltf", "gltf/ClearCoatTest-glb/ClearCoatTest.glb"]:
        a = _rotate(rel, MATRICES["random"], mode)
        b = _rotate(rel, MATRICES["random"], mode)
        assert a.data == b.data and a.files == b.files


def test_validator_reports_no_new_errors(tmp_path):
    jobs = []
    for i, rel in enumerate(GLTF_FILES):
        for mode in ("node", "bake"):
            if mode == "bake" and rel in UNBAKEABLE:
                continue
            result = _rotate(rel, MATRICES["random"], mode, output_name="out" + Path(rel).suffix)
            jobs.append((rel, mode, _write(result, tmp_path / f"{i}-{mode}", "out" + Path(rel).suffix)))
    inputs = validate_many([CORPUS / rel for rel in GLTF_FILES])
    before = dict(zip(GLTF_FILES, (error_codes(r) for r in inputs), strict=True))
    assert before["gltf/TestScene-gltf/TestScene.gltf"] == {"ACCESSOR_TOTAL_OFFSET_ALIGNMENT": 3}
    outputs = validate_many([path for _, _, path in jobs])
    problems = []
    for (rel, mode, _), report in zip(jobs, outputs, strict=True):
        new = error_codes(report) - before[rel]
        if new:
            problems.append((rel, mode, dict(new), [m for m in report["issues"]["messages"] if m["severity"] == 0][:3]))
    assert not problems
    assert len(jobs) == 2 * len(GLTF_FILES) - len(UNBAKEABLE)


def _split(src):
    jlen = struct.unpack_from("<I", src.data, 12)[0]
    return json.loads(src.data[20 : 20 + jlen]), src.data[28 + jlen :]


def test_bake_relocates_accessor_whose_bytes_another_accessor_uses():
    doc, data = _split(_tri_doc([{"mesh": 0}]))
    doc["accessors"].append({"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"})
    doc["meshes"][0]["primitives"][0]["attributes"]["COLOR_0"] = 2  # aliases the POSITION bytes
    before = Ref(_glb(doc, data), "/tmp")
    out = Ref(gltf.rotate(Source(_glb(doc, data), None, "glb"), X90, mode="bake").data, "/tmp")
    np.testing.assert_array_equal(out.raw(2), before.raw(2))
    assert out.bin[:36] == before.bin[:36]  # the shared POSITION/COLOR_0 bytes
    assert out.json["accessors"][0]["bufferView"] == 2 and out.json["buffers"][0]["byteLength"] == len(out.bin)
    _assert_world_equal(out.world("POSITION"), _expect(before.world("POSITION"), X90), 1e-6)


def test_bake_sparse_position_without_buffer_view_gets_translation():
    doc, data = _split(_tri_doc([{"mesh": 0}]))
    idx = np.array([1], np.uint16).tobytes() + b"\0\0"
    val = np.array([[4, 5, 6]], np.float32).tobytes()
    doc["bufferViews"] += [
        {"buffer": 0, "byteOffset": 72, "byteLength": 2},
        {"buffer": 0, "byteOffset": 76, "byteLength": 12},
    ]
    doc["buffers"][0]["byteLength"] = 88
    doc["accessors"][0] = {
        "componentType": 5126,
        "count": 3,
        "type": "VEC3",
        "min": [0, 0, 0],
        "max": [4, 5, 6],
        "sparse": {"count": 1, "indices": {"bufferView": 2, "componentType": 5123}, "values": {"bufferView": 3}},
    }
    src = Source(_glb(doc, data + idx + val), None, "glb")
    matrix = MATRICES["random"]
    want = np.array([[0, 0, 0], [4, 5, 6], [0, 0, 0]]) @ matrix[:3, :3].T + matrix[:3, 3]
    np.testing.assert_allclose(gltf.world_positions(src), [[0, 0, 0], [4, 5, 6], [0, 0, 0]])
    out = Ref(gltf.rotate(src, matrix, mode="bake").data, "/tmp")
    np.testing.assert_allclose(out.world("POSITION")[(0, 0)], want, atol=1e-5)
    assert out.json["accessors"][0]["min"] == out.raw(0).astype(float).min(axis=0).tolist()


def test_bake_keeps_glb_image_bytes():
    rel = "gltf/ClearCoatTest-glb/ClearCoatTest.glb"
    before = Ref.of(CORPUS / rel)
    after = _out_ref(_rotate(rel, MATRICES["random"], "bake"), rel)
    images = [im["bufferView"] for im in before.json["images"] if "bufferView" in im]
    assert images
    for v in images:
        view = before.json["bufferViews"][v]
        assert after.json["bufferViews"][v] == view
        s, e = view.get("byteOffset", 0), view.get("byteOffset", 0) + view["byteLength"]
        assert after.bin[s:e] == before.bin[s:e]


def test_container_conversion(tmp_path):
    box = corpus_path("gltf/Box-glb/Box.glb")
    before = Ref.of(box)
    for mode in ("node", "bake"):
        out = gltf.rotate(read_source(box), X90, mode=mode, output_name="sub/Box.gltf", output_format="gltf")
        assert list(out.files) == ["Box.bin"] and json.loads(out.data)["buffers"][0]["uri"] == "Box.bin"
        after = _write(out, tmp_path / mode, "Box.gltf")
        _assert_world_equal(Ref.of(after).world("POSITION"), _expect(before.world("POSITION"), X90), 1e-6)
        if mode == "node":
            assert out.files["Box.bin"] == before.bin
        assert not error_codes(validate_many([after])[0])
    rel = "gltf/TextureCoordinateTest-embedded/TextureCoordinateTest.gltf"
    before = Ref.of(CORPUS / rel)
    out = gltf.rotate(read_source(CORPUS / rel), X90, mode="bake", output_format="glb")
    assert out.data[:4] == b"glTF"
    after = Ref(out.data, "/tmp")
    _assert_world_equal(after.world("POSITION"), _expect(before.world("POSITION"), X90), 1e-6)


@pytest.mark.parametrize("rel", sorted(COMPRESSED))
def test_world_positions_of_compressed_files_are_decoded(rel):
    plain = gltf.world_positions(read_source(corpus_path("gltf/Box-glb/Box.glb")))
    found = gltf.world_positions(read_source(corpus_path(rel)))
    assert np.allclose(np.sort(found, axis=0), np.sort(plain, axis=0), atol=1e-6)


def test_huge_accessor_without_data_is_refused_before_allocating():
    doc, data = _split(_tri_doc([{"mesh": 0}]))
    doc["accessors"][0] = {"componentType": 5126, "count": 2**40, "type": "VEC3", "min": [0, 0, 0], "max": [0, 0, 0]}
    with pytest.raises(InputError, match=r"accessors\[0\]: count 1099511627776 is implausibly large"):
        gltf.world_positions(Source(_glb(doc, data), None, "glb"))


def test_malformed_node_transform_and_nan_are_input_errors(tmp_path):
    path, data = _gltf_with_uri(tmp_path, "a.bin", {"nodes": [{"mesh": 0, "matrix": [1, 0, 0]}]})
    (tmp_path / "a.bin").write_bytes(data)
    with pytest.raises(InputError, match=r"nodes\[0\].matrix: must be an array of 16 numbers"):
        gltf.rotate(read_source(path), X90, mode="node")
    path.write_text(path.read_text().replace('"matrix": [1, 0, 0]', '"translation": [NaN, 0, 0]'))
    with pytest.raises(InputError, match="malformed glTF JSON"):
        gltf.rotate(read_source(path), X90, mode="node")


def test_scenes_with_same_roots_share_one_rotation_node():
    doc, data = _split(_tri_doc([{"mesh": 0}, {"mesh": 0}]))
    doc["scenes"] = [{"nodes": [0, 1]}, {"nodes": [0, 1], "name": "again"}, {"nodes": [1]}]
    with pytest.raises(InputError, match="different root lists"):
        gltf.rotate(Source(_glb(doc, data), None, "glb"), X90, mode="node")
    doc["scenes"] = [{"nodes": [0, 1]}, {"nodes": [0, 1], "name": "again"}, {"name": "empty"}]
    out = Ref(gltf.rotate(Source(_glb(doc, data), None, "glb"), X90, mode="node").data, "/tmp")
    assert [s["nodes"] for s in out.json["scenes"]] == [[2], [2], [3]]
    assert out.json["nodes"][2]["children"] == [0, 1] and "children" not in out.json["nodes"][3]


@pytest.mark.parametrize("writable", [False, True])
def test_edited_buffer_equals_edits_of_a_full_copy(writable):
    from rotcli.formats.gltf_bake import _EditedBuffer

    rng = np.random.default_rng(11)
    for _ in range(200):
        original = rng.integers(0, 256, int(rng.integers(1, 200)), dtype=np.uint8).tobytes()
        edited, reference = _EditedBuffer(bytearray(original) if writable else original), bytearray(original)
        assert edited.in_place == writable
        for _ in range(int(rng.integers(0, 6))):
            start = int(rng.integers(0, len(original)))
            stop = int(rng.integers(start, len(original) + 1))
            region, offset = edited.region(start, stop)
            assert bytes(region[offset : offset + stop - start]) == bytes(reference[start:stop])
            new = rng.integers(0, 256, stop - start, dtype=np.uint8).tobytes()
            region[offset : offset + stop - start] = new
            reference[start:stop] = new
            if rng.random() < 0.3:
                extra = rng.integers(0, 256, 5, dtype=np.uint8).tobytes()
                edited.extend(extra)
                reference.extend(extra)
        assert len(edited) == len(reference)
        assert b"".join(edited.pieces()) == bytes(reference)


@pytest.mark.parametrize("kind, ncomp", [("POSITION", 3), ("NORMAL", 3), ("TANGENT", 4), ("d:POSITION", 3)])
@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # inf * 0 in the float64 reference
def test_bake_right_angle_fast_path_gives_the_float64_bits(monkeypatch, kind, ncomp):
    import itertools

    from rotcli.formats import gltf_bake

    rng = np.random.default_rng(4)
    values = rng.standard_normal((3000, ncomp)).astype(np.float32) * 10.0 ** rng.integers(-30, 30, (3000, ncomp))
    values[rng.random(values.shape) < 0.15] = 0.0
    values[rng.random(values.shape) < 0.15] = -0.0
    special = values.copy()
    special[7, 1], special[2500, 0] = np.nan, -np.inf  # blocks with them take the float64 path, which refuses them
    monkeypatch.setattr(gltf_bake, "_PRODUCT_ROWS", 1024)
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            local = np.eye(4)
            local[:3, :3] = 0
            local[np.arange(3), perm] = signs
            fast = gltf_bake._apply(values, kind, local)
            with pytest.raises(gltf_bake.NonFiniteValues) as found:
                gltf_bake._apply(special, kind, local)
            assert found.value.row == 7 and not found.value.overflow
            with monkeypatch.context() as m:
                m.setattr(gltf_bake, "signed_permutation", lambda linear: None)
                general = gltf_bake._apply(values, kind, local)
                with pytest.raises(gltf_bake.NonFiniteValues) as found:
                    gltf_bake._apply(special, kind, local)
                assert found.value.row == 7
            assert fast.tobytes() == general.tobytes()
