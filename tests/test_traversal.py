"""Path traversal: no command reads or copies a file outside the asset's folder.

A glTF buffer or image URI with ``../``, an absolute path, a scheme other than
``data:``, or a symlink resolving outside the folder of the ``.gltf`` is
refused with exit 3 by every command (apply in node and bake modes, to another
container, cross-format, ``--check``, ``--dry-run``, ``info``, ``render``), and
nothing is written beside the output. OBJ ``mtllib`` and texture references
outside the input folder are not copied (a warning says so) and never read into
an output.
"""

import base64
import json
import os

import numpy as np
import pytest

from conftest import run

SECRET = b"SECRET-BYTES-" * 8
OLD = b"old destination bytes\n"


def _triangle():
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype="<f4").tobytes()
    return pos


def gltf_doc(buffer_uri, image_uri=None):
    pos = _triangle()
    doc = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]}
        ],
        "bufferViews": [{"buffer": 0, "byteLength": len(pos)}],
        "buffers": [{"byteLength": len(pos), "uri": buffer_uri}],
    }
    if image_uri is not None:
        doc["images"] = [{"uri": image_uri}]
        doc["textures"] = [{"source": 0}]
        doc["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]
        doc["meshes"][0]["primitives"][0]["material"] = 0
    return doc


@pytest.fixture
def layout(tmp_path):
    """tmp/secret.bin (a valid buffer, so only the location is wrong), tmp/asset/, tmp/out/."""
    (tmp_path / "secret.bin").write_bytes(_triangle())
    (tmp_path / "secret.png").write_bytes(SECRET)
    (tmp_path / "outside").mkdir()
    (tmp_path / "outside" / "buf.bin").write_bytes(_triangle())
    asset = tmp_path / "asset"
    asset.mkdir()
    (asset / "good.bin").write_bytes(_triangle())
    out = tmp_path / "out"
    out.mkdir()
    return tmp_path, asset, out


def _buffer_cases(root, asset):
    secret = root / "secret.bin"
    os.symlink(secret, asset / "link.bin")
    os.symlink(root / "outside", asset / "linked-folder")
    return {
        "dotdot": "../secret.bin",
        "dotdot-nested": "sub/../../secret.bin",
        "dotdot-encoded": "..%2Fsecret.bin",
        "absolute": str(secret),
        "file-scheme": secret.as_uri(),
        "http-scheme": "http://example.invalid/secret.bin",
        "backslash": "..\\secret.bin",
        "symlink-file": "link.bin",
        "symlink-folder": "linked-folder/buf.bin",
    }


def _commands(path, out):
    """Every command over a ``.gltf``: (label, argv, destinations)."""
    o = lambda name: out / name  # noqa: E731
    return [
        ("node", ["apply", path, "-r", "y:90", "-o", o("a.gltf")], [o("a.gltf")]),
        ("node-to-glb", ["apply", path, "-r", "y:90", "-o", o("b.glb")], [o("b.glb")]),
        ("bake", ["apply", path, "-r", "y:90", "--mode", "bake", "-o", o("c.gltf")], [o("c.gltf")]),
        ("bake-to-glb", ["apply", path, "-r", "y:90", "--mode", "bake", "-o", o("d.glb")], [o("d.glb")]),
        (
            "bake-pivot",
            ["apply", path, "-r", "y:90", "--pivot", "centroid", "--mode", "bake", "-o", o("e.gltf")],
            [o("e.gltf")],
        ),
        ("cross", ["apply", path, "-r", "y:90", "-o", o("f.obj")], [o("f.obj")]),
        ("check", ["apply", path, "-r", "y:90", "--check", "-o", o("g.gltf")], [o("g.gltf")]),
        ("dry-run", ["apply", path, "-r", "y:90", "--dry-run", "-o", o("h.gltf")], [o("h.gltf")]),
        ("out-dir", ["apply", path, "-r", "y:90", "--out-dir", out / "dir"], []),
        ("info", ["info", path], []),
        ("info-json", ["info", "--json", path], []),
    ]


def assert_refused_everywhere(path, out):
    for label, argv, dests in _commands(path, out):
        for dest in dests:
            dest.write_bytes(OLD)
        before = sorted(p.name for p in out.rglob("*"))
        result = run(*argv)
        lines = result.stderr.strip().splitlines()
        context = f"{path.name} / {label}: exit {result.code}\n{result.stderr}"
        assert result.code == 3, context
        assert lines and lines[-1].startswith("rotcli: error: "), context
        assert all(line.startswith("rotcli: warning: ") for line in lines[:-1]), context
        assert "Traceback" not in result.stderr, context
        assert sorted(p.name for p in out.rglob("*")) == before, f"{context}: files appeared beside the output"
        for dest in dests:
            assert dest.read_bytes() == OLD, context
        assert SECRET not in result.stdout_bytes
    for p in out.rglob("*"):
        if p.is_file():
            assert SECRET not in p.read_bytes()


@pytest.mark.parametrize(
    "case",
    [
        "dotdot",
        "dotdot-nested",
        "dotdot-encoded",
        "absolute",
        "file-scheme",
        "http-scheme",
        "backslash",
        "symlink-file",
        "symlink-folder",
    ],
)
def test_buffer_uri_outside_the_folder_is_refused(layout, case):
    root, asset, out = layout
    uri = _buffer_cases(root, asset)[case]
    path = asset / "scene.gltf"
    path.write_text(json.dumps(gltf_doc(uri)))
    assert_refused_everywhere(path, out)
    result = run("apply", path, "-r", "y:90", "-o", out / "x.gltf")
    assert "outside" in result.stderr or "refusing" in result.stderr or "absolute" in result.stderr


@pytest.mark.parametrize("case", ["dotdot", "absolute", "file-scheme", "symlink-file"])
def test_image_uri_outside_the_folder_is_refused(layout, case):
    root, asset, out = layout
    image = {
        "dotdot": "../secret.png",
        "absolute": str(root / "secret.png"),
        "file-scheme": (root / "secret.png").as_uri(),
        "symlink-file": "link.png",
    }[case]
    os.symlink(root / "secret.png", asset / "link.png")
    data_uri = "data:application/octet-stream;base64," + base64.b64encode(_triangle()).decode()
    path = asset / "scene.gltf"
    path.write_text(json.dumps(gltf_doc(data_uri, image)))
    assert_refused_everywhere(path, out)


@pytest.mark.render
def test_render_refuses_uri_outside_the_folder(layout, gl):
    root, asset, out = layout
    path = asset / "scene.gltf"
    for uri in ("../secret.bin", str(root / "secret.bin")):
        path.write_text(json.dumps(gltf_doc(uri)))
        picture = out / "p.png"
        picture.write_bytes(OLD)
        result = run("render", path, "-o", picture, "--size", "32")
        assert result.code == 3, result.stderr
        assert result.stderr.strip().splitlines()[-1].startswith("rotcli: error: ")
        assert picture.read_bytes() == OLD


def test_inside_the_folder_is_fine(layout):
    """The same document with an in-folder URI works: the refusals above are about the location."""
    _, asset, out = layout
    path = asset / "scene.gltf"
    path.write_text(json.dumps(gltf_doc("good.bin")))
    result = run("apply", path, "-r", "y:90", "-o", out / "a.gltf")
    assert result.code == 0, result.stderr
    assert (out / "good.bin").read_bytes() == _triangle()  # copied beside the output
    assert run("info", path).code == 0


def test_obj_references_outside_the_folder_are_not_copied(tmp_path):
    (tmp_path / "secret.mtl").write_bytes(b"newmtl m\nmap_Kd ../secret.png\n# " + SECRET + b"\n")
    (tmp_path / "secret.png").write_bytes(SECRET)
    asset = tmp_path / "asset"
    asset.mkdir()
    (asset / "inside.mtl").write_bytes(b"newmtl n\nmap_Kd ../secret.png\nmap_Ks /etc/hostname\n")
    obj = asset / "m.obj"
    obj.write_bytes(
        b"mtllib ../secret.mtl\nmtllib inside.mtl\nmtllib /etc/hostname\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl m\nf 1 2 3\n"
    )
    out = tmp_path / "deep" / "out"
    result = run("apply", obj, "-r", "z:90", "-o", out / "m.obj")
    assert result.code == 0, result.stderr
    assert "outside" in result.stderr or "absolute" in result.stderr
    written = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    assert written == ["inside.mtl", "m.obj"], written
    for p in out.rglob("*"):
        assert SECRET not in p.read_bytes()
    assert not (tmp_path / "deep" / "secret.mtl").exists() and not (tmp_path / "deep" / "secret.png").exists()
