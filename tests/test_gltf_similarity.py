"""glTF under scales and mirrors, read back with the spec reader of tests/test_gltf.py.

Bake: positions ``L p``, normals ``normalise(L⁻ᵀ n)``, TANGENT xyz ``normalise(L t)`` with w
negated under a mirror, triangle indices ``(a, b, c) → (a, c, b)``, non-indexed triangle lists
given indices that say so, strips and fans refused. Node mode: the new root node carries the
similarity matrix. Both validator-clean.
"""

import json
import struct

import numpy as np
import pytest

from conftest import CORPUS, corpus_path, run
from test_gltf import Ref, _glb, _out_ref, _rotate, _tri_doc
from validator import error_codes, validate_many

MIRROR = np.diag([1.0, 1.0, -1.0, 1.0])
SIMILARITY = np.array([[0.0, -2.0, 0.0, 1.0], [-2.0, 0.0, 0.0, 0.5], [0.0, 0.0, 2.0, 0.0], [0, 0, 0, 1.0]])  # det -8


def _faces(ref, prim, count):
    if "indices" in prim:
        return ref.raw(prim["indices"]).reshape(-1, 3).astype(np.int64)
    return np.arange(count).reshape(-1, 3)


@pytest.mark.parametrize("matrix", [MIRROR, SIMILARITY], ids=["mirror", "mirror-scale"])
@pytest.mark.parametrize(
    "rel",
    [
        "gltf/NormalTangentMirrorTest-glb/NormalTangentMirrorTest.glb",
        "gltf/Box-glb/Box.glb",
        "gltf/TriangleWithoutIndices-gltf/TriangleWithoutIndices.gltf",
        "gltf/BoxInterleaved-glb/BoxInterleaved.glb",
    ],
)
def test_bake_reverses_winding_and_tangent_handedness(rel, matrix):
    corpus_path(rel)
    before = Ref.of(CORPUS / rel)
    result = _rotate(rel, matrix, "bake")
    after = _out_ref(result, rel)
    for key, (world, prim) in before.instances().items():
        new_world, new_prim = after.instances()[key]
        np.testing.assert_array_equal(new_world, world)  # node transforms unchanged
        local = np.linalg.inv(world) @ matrix @ world
        lin = local[:3, :3]
        p0 = before.raw(prim["attributes"]["POSITION"]).astype(np.float64)
        p1 = after.raw(new_prim["attributes"]["POSITION"]).astype(np.float64)
        np.testing.assert_allclose(p1, p0 @ lin.T + local[:3, 3], atol=1e-5)
        # the winding: every output triangle is the input triangle (a, c, b)
        f0, f1 = _faces(before, prim, len(p0)), _faces(after, new_prim, len(p1))
        np.testing.assert_array_equal(f1, f0[:, [0, 2, 1]])
        attrs = prim["attributes"]
        # unit-length data stays as stored under an orthogonal L; a scaled L renormalises
        orthogonal = np.allclose(lin @ lin.T, np.eye(3), atol=1e-12)

        def unit(v, orthogonal=orthogonal):
            return v if orthogonal else v / np.linalg.norm(v, axis=1, keepdims=True)

        if "NORMAL" in attrs:
            n0 = before.raw(attrs["NORMAL"]).astype(np.float64)
            n1 = after.raw(new_prim["attributes"]["NORMAL"]).astype(np.float64)
            np.testing.assert_allclose(n1, unit(n0 @ np.linalg.inv(lin)), atol=1e-6)
        if "TANGENT" in attrs:
            t0 = before.raw(attrs["TANGENT"]).astype(np.float64)
            t1 = after.raw(new_prim["attributes"]["TANGENT"]).astype(np.float64)
            np.testing.assert_allclose(t1[:, :3], unit(t0[:, :3] @ lin.T), atol=1e-6)
            np.testing.assert_array_equal(t1[:, 3], -t0[:, 3])
            assert set(np.unique(t0[:, 3])) <= {-1.0, 1.0}
        # POSITION min/max recomputed
        acc = after.json["accessors"][new_prim["attributes"]["POSITION"]]
        np.testing.assert_allclose(acc["min"], p1.min(axis=0), atol=0)
        np.testing.assert_allclose(acc["max"], p1.max(axis=0), atol=0)


def test_bake_mirror_validator_clean_and_checked(tmp_path):
    rels = [
        "gltf/NormalTangentMirrorTest-glb/NormalTangentMirrorTest.glb",
        "gltf/TriangleWithoutIndices-gltf/TriangleWithoutIndices.gltf",
        "gltf/BoxTextured-gltf/BoxTextured.gltf",
    ]
    outs = []
    for rel in rels:
        src = corpus_path(rel)
        for mode in ("bake", "node"):
            out = tmp_path / mode / src.name
            result = run("apply", src, "-t", "mirror:x", "-t", "scale:0.01", "--mode", mode, "-o", out, "--check")
            assert result.code == 0, result.stderr
            outs.append((src, out))
    reports = validate_many([p for pair in outs for p in pair])
    for (_, out), before, after in zip(outs, reports[::2], reports[1::2], strict=True):
        assert not error_codes(after) - error_codes(before), (out, error_codes(after))


def test_node_mode_carries_the_similarity_matrix(tmp_path):
    src = corpus_path("gltf/Box-glb/Box.glb")
    out = tmp_path / "o.glb"
    assert run("apply", src, "-t", "mirror:z", "-t", "scale:0.01", "-o", out).code == 0
    ref = Ref.of(out)
    root = ref.json["nodes"][ref.json["scenes"][0]["nodes"][0]]
    assert root["matrix"] == [0.01, 0, 0, 0, 0, 0.01, 0, 0, 0, 0, -0.01, 0, 0, 0, 0, 1]
    # buffers untouched in node mode
    assert ref.bin == Ref.of(src).bin


def _strip_glb(mode):
    data = _tri_doc([{"mesh": 0}]).data
    length = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + length])
    doc["meshes"][0]["primitives"][0]["mode"] = mode
    bin_chunk = data[28 + length :]
    return _glb(doc, bin_chunk)


@pytest.mark.parametrize("mode", [5, 6])
def test_bake_mirror_refuses_strips_and_fans_suggesting_node_mode(tmp_path, mode):
    src = tmp_path / "strip.glb"
    src.write_bytes(_strip_glb(mode))
    out = tmp_path / "o.glb"
    result = run("apply", src, "-t", "mirror:x", "--mode", "bake", "-o", out)
    assert result.code == 3 and "triangle strip or fan" in result.stderr and "--mode node" in result.stderr
    assert not out.exists()
    # a rotation bakes it, a mirror in node mode carries it
    assert run("apply", src, "-r", "x:90", "--mode", "bake", "-o", out).code == 0
    assert run("apply", src, "-t", "mirror:x", "-o", out).code == 0


def test_bake_scale_keeps_normals_unit_and_scales_morph_deltas_linearly():
    rel = "gltf/AnimatedMorphCube-glb/AnimatedMorphCube.glb"
    corpus_path(rel)
    matrix = np.diag([3.0, 3.0, 3.0, 1.0])
    before = Ref.of(CORPUS / rel)
    after = _out_ref(_rotate(rel, matrix, "bake"), rel)
    checked = 0
    for key, (world, prim) in before.instances().items():
        new_prim = after.instances()[key][1]
        n1 = after.raw(new_prim["attributes"]["NORMAL"]).astype(np.float64)
        np.testing.assert_allclose(np.linalg.norm(n1, axis=1), 1.0, atol=1e-6)
        local = np.linalg.inv(world) @ matrix @ world
        k = local[:3, :3] / 3.0  # the similarity without its scale
        for t, target in enumerate(prim.get("targets", [])):
            for sem, lin in (("POSITION", local[:3, :3]), ("NORMAL", np.linalg.inv(k).T), ("TANGENT", k)):
                if sem in target:
                    d0 = before.raw(target[sem]).astype(np.float64)
                    d1 = after.raw(new_prim["targets"][t][sem]).astype(np.float64)
                    np.testing.assert_allclose(d1, d0 @ lin.T, atol=1e-6, err_msg=sem)
                    checked += 1
    assert checked >= 2


def test_check_fails_a_mirror_bake_whose_tangent_w_was_not_negated(tmp_path):
    from rotcli.errors import CheckFailed
    from rotcli.ops.transform.check import verify_rotation

    src = corpus_path("gltf/NormalTangentMirrorTest-glb/NormalTangentMirrorTest.glb")
    out = tmp_path / "o.glb"
    assert run("apply", src, "-t", "mirror:y", "--mode", "bake", "-o", out, "--check").code == 0
    data = bytearray(out.read_bytes())
    ref = Ref(bytes(data), tmp_path)
    acc_index = ref.json["meshes"][0]["primitives"][0]["attributes"]["TANGENT"]
    acc = ref.json["accessors"][acc_index]
    view = ref.json["bufferViews"][acc["bufferView"]]
    stride = view.get("byteStride", 16)
    json_length = struct.unpack_from("<I", data, 12)[0]
    start = 28 + json_length + view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    for i in range(acc["count"]):  # put back the input's w: the damage a mirror-unaware writer does
        at = start + i * stride + 12
        struct.pack_into("<f", data, at, -struct.unpack_from("<f", data, at)[0])
    out.write_bytes(bytes(data))
    with pytest.raises(CheckFailed, match="tangents") as caught:
        verify_rotation(src, out, np.diag([1.0, -1.0, 1.0, 1.0]))
    assert caught.value.report["failed"] == ["tangents"]
    # the same file is right for node mode's contract: w kept, mirror in the node
    assert verify_rotation(src, src, np.eye(4))["tests"]["tangents"] == "pass"
