"""Skinned meshes in node mode (issue 20 item 5): the skinned mesh node stays a scene root.

glTF ignores a skinned mesh node's own and its parents' transforms (the joints
pose it) and the Khronos validator warns NODE_SKINNED_MESH_NON_ROOT when one
has a parent. Node mode wraps the other roots (the joint hierarchy) and leaves
the skinned mesh node at the root; every reader poses skinned meshes by their
joints, so the rotation is seen (and checked) where viewers draw it.
"""

import json

import numpy as np
import pytest

from conftest import CORPUS, corpus_files, corpus_path, run
from rotcli import api
from rotcli.errors import CheckFailed
from rotcli.formats import gltf, read_source
from rotcli.formats.gltf_document import load
from validator import validate_many

SPEC = ["-r", "axis:1,2,3:40", "-r", "x:90", "--pivot", "0.5,-2,3"]


def _skinned_corpus():
    found = []
    for rel in corpus_files("gltf/**/*"):
        if rel.endswith((".gltf", ".glb")):
            doc = load(read_source(CORPUS / rel))
            if any("skin" in node and "mesh" in node for node in doc.items("nodes")):
                found.append(rel)
    return found


SKINNED = _skinned_corpus() if CORPUS.is_dir() else []


def _codes(report):
    return {m["code"] for m in report["issues"]["messages"]}


@pytest.mark.skipif(not CORPUS.is_dir(), reason=f"corpus folder {CORPUS} is absent")
def test_the_corpus_has_the_skinned_files():
    assert {"gltf/SimpleSkin-gltf/SimpleSkin.gltf", "gltf/Fox-glb/Fox.glb"} <= set(SKINNED)


@pytest.mark.parametrize("rel", SKINNED)
def test_node_mode_keeps_skinned_mesh_nodes_at_the_root(tmp_path, rel):
    src = corpus_path(rel)
    out = tmp_path / ("out" + src.suffix)
    result = run("apply", src, *SPEC, "-o", out, "--check")
    assert result.code == 0, result.stderr
    before, after = validate_many([src, out])
    assert "NODE_SKINNED_MESH_NON_ROOT" not in _codes(after)
    assert _codes(after) <= _codes(before)
    assert after["issues"]["numErrors"] == 0 and after["issues"]["numWarnings"] <= before["issues"]["numWarnings"]
    doc_in, doc_out = load(read_source(src)), load(read_source(out))
    roots = doc_out.items("scenes")[0]["nodes"]
    for n, node in enumerate(doc_in.items("nodes")):
        if "skin" in node and n in doc_in.items("scenes")[0]["nodes"]:
            assert n in roots
    # The joints are what carries the rotation: their world matrices are M times the input's.
    m = api.matrix("axis:1,2,3:40", "x:90", pivot=(0.5, -2, 3))
    world_in, world_out = gltf._Graph(doc_in).world, gltf._Graph(doc_out).world
    for skin in doc_in.items("skins"):
        for j in skin["joints"]:
            np.testing.assert_allclose(world_out[j], m @ world_in[j], atol=1e-9 * max(1.0, np.abs(world_in[j]).max()))
    # And so the skinned positions are M times the input's.
    pos_in, pos_out = gltf.world_positions(read_source(src)), gltf.world_positions(read_source(out))
    want = pos_in @ m[:3, :3].T + m[:3, 3]
    np.testing.assert_allclose(pos_out, want, atol=1e-9 * max(1.0, np.abs(want).max()))


def test_skinned_positions_ignore_the_mesh_node_transform(tmp_path):
    """SimpleSkin: vertices are posed by the joints; moving the skinned mesh node itself changes nothing."""
    src = corpus_path("gltf/SimpleSkin-gltf/SimpleSkin.gltf")
    before = gltf.world_positions(read_source(src))
    # The rest pose of SimpleSkin: a 1 x 2 strip in the z = 0 plane, the joints at the inverse bind pose.
    np.testing.assert_allclose(before.min(axis=0), [-0.5, 0, 0], atol=1e-6)
    np.testing.assert_allclose(before.max(axis=0), [0.5, 2, 0], atol=1e-6)
    doc = json.loads(src.read_text())
    doc["nodes"][0]["translation"] = [5.0, 0.0, 0.0]
    moved = tmp_path / "SimpleSkin.gltf"
    moved.write_text(json.dumps(doc))
    for name in ("skinGeometry.bin", "skinningData.bin", "inverseBindMatrices.bin", "skinAnimation.bin"):
        (tmp_path / name).write_bytes((src.parent / name).read_bytes())
    np.testing.assert_array_equal(gltf.world_positions(read_source(moved)), before)
    # info reads the skinned bounds too (its reader is trimesh, posed here by the joints).
    result = run("info", moved, "--json")
    assert result.code == 0, result.stderr
    bounds = json.loads(result.stdout)["bounds"]
    np.testing.assert_allclose(bounds["min"], [-0.5, 0, 0], atol=1e-6)
    np.testing.assert_allclose(bounds["max"], [0.5, 2, 0], atol=1e-6)


def test_check_fails_when_the_joints_are_not_rotated(tmp_path):
    """--check poses the output by its joints: the rotation moved onto the (ignored) skinned node is caught."""
    from rotcli.ops.transform.check import verify_rotation

    src = corpus_path("gltf/SimpleSkin-gltf/SimpleSkin.gltf")
    out = tmp_path / "out.gltf"
    assert run("apply", src, "-r", "x:90", "-o", out).code == 0
    m = api.matrix("x:90")
    assert verify_rotation(src, out, m)["passed"]
    doc = json.loads(out.read_text())
    root = next(n for n in doc["nodes"] if n.get("name") == "rotcli")
    doc["nodes"][0]["matrix"] = root["matrix"]  # a reader using node transforms would see this
    root["matrix"] = [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]
    out.write_text(json.dumps(doc))
    with pytest.raises(CheckFailed, match="positions"):
        verify_rotation(src, out, m)


@pytest.mark.render
def test_render_of_the_rotated_skin_is_the_rotation_rendered(gl, tmp_path):
    """Fox: rendering the node-mode output turned back equals rendering the input turned (panels swap)."""
    src = corpus_path("gltf/Fox-glb/Fox.glb")
    out = tmp_path / "fox.glb"
    assert run("apply", src, "-r", "y:30", "-r", "x:90", "-o", out).code == 0
    common = ["--size", "128", "--no-labels"]
    a = run(
        "render",
        src,
        "-r",
        "y:30",
        "-r",
        "x:90",
        "-o",
        tmp_path / "a.png",
        "--before",
        tmp_path / "a0.png",
        "--after",
        tmp_path / "a1.png",
        *common,
    )
    assert a.code == 0, a.stderr
    b = run(
        "render",
        out,
        "-r",
        "x:-90",
        "-r",
        "y:-30",
        "-o",
        tmp_path / "b.png",
        "--before",
        tmp_path / "b0.png",
        "--after",
        tmp_path / "b1.png",
        *common,
    )
    assert b.code == 0, b.stderr
    for ref, actual in (("a1.png", "b0.png"), ("a0.png", "b1.png")):
        result = run("compare", tmp_path / ref, tmp_path / actual)
        assert result.code == 0, result.stderr
