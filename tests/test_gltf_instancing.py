"""EXT_mesh_gpu_instancing (issue 20 item 3): every instance counted, drawn, pivoted and checked.

Fixtures (tests/data/instancing, made by make_fixtures.py there and glTF-Transform 4.5.1's
``instance``): boxes7.glb draws Box seven times from seven nodes, boxes7_instanced.glb draws it
seven times from one node with TRANSLATION/ROTATION/SCALE instance accessors.
"""

import json
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO, run
from rotcli import api
from rotcli.errors import CheckFailed
from rotcli.formats import gltf, read_source
from validator import validate_many

DATA = REPO / "tests" / "data" / "instancing"
PLAIN, INSTANCED = DATA / "boxes7.glb", DATA / "boxes7_instanced.glb"
SPEC = ["axis:1,2,3:40", "x:90"]
ROTCLI = str(Path(sys.executable).with_name("rotcli"))


def _info(path):
    result = run("info", path, "--json")
    assert result.code == 0, result.stderr
    return json.loads(result.stdout)


def _glb_json(path):
    data = path.read_bytes()
    length = struct.unpack_from("<I", data, 12)[0]
    return json.loads(data[20 : 20 + length]), data


def _rewrite(path, out, edit):
    """Write ``out``: ``path`` (a GLB) with ``edit(json, bin)`` applied (the BIN chunk is a bytearray)."""
    doc, data = _glb_json(path)
    length = struct.unpack_from("<I", data, 12)[0]
    binary = bytearray(data[28 + length :])
    edit(doc, binary)
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    total = 28 + len(text) + len(binary)
    out.write_bytes(
        struct.pack("<III", 0x46546C67, 2, total)
        + struct.pack("<II", len(text), 0x4E4F534A)
        + text
        + struct.pack("<II", len(binary), 0x004E4942)
        + bytes(binary)
    )
    return out


def test_the_fixture_uses_the_extension():
    doc, _ = _glb_json(INSTANCED)
    assert doc["extensionsUsed"] == ["EXT_mesh_gpu_instancing"]
    assert len(doc["nodes"]) == 1 and "EXT_mesh_gpu_instancing" in doc["nodes"][0]["extensions"]


def test_info_counts_every_instance_and_has_the_plain_bounds():
    plain, instanced = _info(PLAIN), _info(INSTANCED)
    assert instanced["counts"]["instances"] == plain["counts"]["instances"] == 7
    assert len(instanced["meshes"]) == 7
    assert instanced["counts"]["vertices"] == plain["counts"]["vertices"]
    for key in ("min", "max", "center", "centroid"):
        np.testing.assert_allclose(instanced["bounds"][key], plain["bounds"][key], atol=1e-6)
    assert sum(m["area"] for m in instanced["meshes"]) == pytest.approx(
        sum(m["area"] for m in plain["meshes"]), rel=1e-6
    )


def test_world_positions_include_every_instance():
    plain = gltf.world_positions(read_source(PLAIN))
    instanced = gltf.world_positions(read_source(INSTANCED))
    assert instanced.shape == plain.shape == (7 * 24, 3)
    np.testing.assert_allclose(instanced, plain, atol=1e-6)


@pytest.mark.parametrize("pivot", ["origin", "center", "centroid"])
def test_node_mode_is_checked_and_validator_clean(tmp_path, pivot):
    out = tmp_path / "out.glb"
    result = run("apply", INSTANCED, *[a for s in SPEC for a in ("-r", s)], "--pivot", pivot, "-o", out, "--check")
    assert result.code == 0, result.stderr
    (report,) = validate_many([out])
    assert report["issues"]["numErrors"] == 0 and report["issues"]["numWarnings"] == 0
    assert _info(out)["counts"]["instances"] == 7
    plain_out = tmp_path / "plain.glb"
    assert run("apply", PLAIN, *[a for s in SPEC for a in ("-r", s)], "--pivot", pivot, "-o", plain_out).code == 0
    np.testing.assert_allclose(
        gltf.world_positions(read_source(out)), gltf.world_positions(read_source(plain_out)), atol=1e-5
    )


def test_check_fails_when_one_instance_is_moved(tmp_path):
    from rotcli.ops.transform.check import verify_rotation

    out = tmp_path / "out.glb"
    assert run("apply", INSTANCED, "-r", "y:90", "-o", out).code == 0
    m = api.matrix("y:90")
    assert verify_rotation(INSTANCED, out, m)["passed"]

    def move_instance_3(doc, binary):
        acc = doc["accessors"][doc["nodes"][0]["extensions"]["EXT_mesh_gpu_instancing"]["attributes"]["TRANSLATION"]]
        view = doc["bufferViews"][acc["bufferView"]]
        offset = view.get("byteOffset", 0) + acc.get("byteOffset", 0) + 3 * view.get("byteStride", 12)
        x = struct.unpack_from("<f", binary, offset)[0]
        struct.pack_into("<f", binary, offset, x + 0.5)

    bad = _rewrite(out, tmp_path / "bad.glb", move_instance_3)
    with pytest.raises(CheckFailed, match="positions: mesh 3"):
        verify_rotation(INSTANCED, bad, m)


@pytest.mark.render
def test_render_draws_every_instance(gl, tmp_path):
    common = ["-r", "y:30", "--size", "128", "--no-labels"]
    assert run("render", PLAIN, *common, "-o", tmp_path / "plain.png").code == 0
    assert run("render", INSTANCED, *common, "-o", tmp_path / "instanced.png").code == 0
    result = run("compare", tmp_path / "plain.png", tmp_path / "instanced.png")
    assert result.code == 0, result.stderr
    # One box alone is a different picture: the comparison can fail.
    one = _rewrite(INSTANCED, tmp_path / "one.glb", lambda doc, _: doc["nodes"][0].pop("extensions"))
    assert run("render", one, *common, "-o", tmp_path / "one.png").code == 0
    assert run("compare", tmp_path / "plain.png", tmp_path / "one.png").code == 1


@pytest.mark.parametrize("spec", [SPEC, ["mirror:1,-2,0.5", "scale:2.5", *SPEC]], ids=["rotation", "similarity"])
@pytest.mark.parametrize("pivot", ["origin", "centroid"])
def test_bake_turns_the_instances_where_node_mode_puts_them(tmp_path, spec, pivot):
    args = [a for s in spec for a in ("-r", s)] + ["--pivot", pivot]
    baked, node = tmp_path / "baked.glb", tmp_path / "node.glb"
    result = run("apply", INSTANCED, *args, "--mode", "bake", "-o", baked, "--check")
    assert result.code == 0, result.stderr
    assert run("apply", INSTANCED, *args, "-o", node).code == 0
    want = gltf.world_positions(read_source(node))
    np.testing.assert_allclose(gltf.world_positions(read_source(baked)), want, atol=2e-6 * np.abs(want).max())
    doc_in, _ = _glb_json(INSTANCED)
    doc_out, _ = _glb_json(baked)
    assert doc_out["nodes"] == [{**doc_in["nodes"][0], "extensions": doc_out["nodes"][0]["extensions"]}]
    assert doc_out["meshes"] == doc_in["meshes"]  # the instances turn, the mesh is kept
    (report,) = validate_many([baked])
    assert report["issues"]["numErrors"] == 0 and report["issues"]["numWarnings"] == 0
    assert _info(baked)["counts"]["instances"] == 7


def test_bake_refuses_instances_it_would_shear(tmp_path):
    """Under a parent scaled unevenly, L = N^-1 M N shears: no instance TRS holds it, so exit 3."""

    def stretched_parent(doc, _):
        doc["nodes"].append({"scale": [1.0, 3.0, 0.5], "children": [0]})
        doc["scenes"][0]["nodes"] = [1]

    src = _rewrite(INSTANCED, tmp_path / "stretched.glb", stretched_parent)
    out = tmp_path / "out.glb"
    proc = subprocess.run(
        [ROTCLI, "apply", str(src), "-r", "axis:1,2,3:40", "--mode", "bake", "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 3
    (line,) = proc.stderr.splitlines()
    assert line.startswith("rotcli: error: ") and "EXT_mesh_gpu_instancing" in line and "sheared" in line
    assert not out.exists()
    # A half turn about y commutes with the stretch (L = M, no shear): baked and checked.
    result = run("apply", src, "-r", "y:180", "--mode", "bake", "-o", out, "--check")
    assert result.code == 0, result.stderr
