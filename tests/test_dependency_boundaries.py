"""Hostile geometry through every boundary: the same verdict whichever dependency versions are installed.

Each case is a small STL (rotcli's reader) or OBJ (trimesh's reader, through an
``o`` line) built here, taken through the installed ``rotcli info --json`` and
``rotcli apply --check`` in a subprocess and through the Python API
(:func:`rotcli.info`, :func:`rotcli.apply_file`). The expectations are exact
and name no version: CI runs this file on the locked set, the newest set
(Python 3.13) and the lowest set (Python 3.10), where manifold3d reports a
refused mesh by returning a status (2.x, 3.x) or raising (4.x) and trimesh
reads differently (4.x, 5.x). The flat and far cases are where manifold3d's own
judgement changes with its version (float32 positions; an empty solid).
"""

import base64
import json
import os
import re
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import rotcli
from rotcli.errors import InputError

ROTCLI = str(Path(sys.executable).with_name("rotcli"))

BOX_VERTICES = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=np.float64)
#: Counter-clockwise seen from outside: volume +1, area 6.
BOX_FACES = np.array(
    [
        [0, 1, 3],
        [0, 3, 2],
        [4, 6, 7],
        [4, 7, 5],
        [0, 4, 5],
        [0, 5, 1],
        [2, 3, 7],
        [2, 7, 6],
        [0, 2, 6],
        [0, 6, 4],
        [1, 5, 7],
        [1, 7, 3],
    ]
)


def box(size=1.0, offset=(0.0, 0.0, 0.0)):
    return BOX_VERTICES * size + np.asarray(offset, dtype=np.float64), BOX_FACES.copy()


def two_bodies(second_faces=slice(None)):
    (v1, f1), (v2, f2) = box(), box(2.0, offset=(5.0, 0.0, 0.0))
    return np.concatenate([v1, v2]), np.concatenate([f1, f2[second_faces] + len(v1)])


def one_flipped_face():
    vertices, faces = box()
    faces[4] = faces[4][::-1]
    return vertices, faces


def far_vertex(z):
    vertices, faces = box()
    vertices[7, 2] = z
    return vertices, faces


def stl_bytes(vertices, faces):
    """A binary STL of the triangles (float32 corners, zero normals)."""
    corners = np.asarray(vertices, dtype="<f4")[faces].reshape(-1, 9) if len(faces) else np.zeros((0, 9), "<f4")
    records = np.zeros(len(corners), dtype=[("normal", "<f4", 3), ("corners", "<f4", 9), ("attribute", "<u2")])
    records["corners"] = corners
    return b"\0" * 80 + struct.pack("<I", len(records)) + records.tobytes()


def obj_bytes(vertices, faces, *, vertex_lines=None, face_lines=None):
    """An OBJ with one object (``o part``: read by trimesh, not by rotcli's plain-OBJ reader)."""
    v = vertex_lines if vertex_lines is not None else [f"v {x!r} {y!r} {z!r}" for x, y, z in vertices.tolist()]
    f = face_lines if face_lines is not None else [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces.tolist()]
    return ("o part\n" + "\n".join(v + f) + "\n").encode()


#: case -> (geometry builder, formats, expected row: closed, status, volume, signed volume, area, genus, components).
GEOMETRY = {
    "closed box": (box, "stl obj", (True, "NoError", 1.0, 1.0, 6.0, 0, 1)),
    "open": (lambda: (BOX_VERTICES, BOX_FACES[:-2]), "stl obj", (False, "NotManifold", None, 5 / 6, 5.0, None, 1)),
    "inside out": (lambda: (BOX_VERTICES, BOX_FACES[:, ::-1]), "stl obj", (True, "NoError", -1.0, -1.0, 6.0, 0, 1)),
    "one flipped face": (one_flipped_face, "stl obj", (False, "NotManifold", None, 5 / 6, 6.0, None, 1)),
    "two bodies": (two_bodies, "stl obj", (True, "NoError", 9.0, 9.0, 30.0, 0, 2)),
    "one open body of two": (
        lambda: two_bodies(slice(0, -1)),
        "stl obj",
        (False, "NotManifold", None, None, 28.0, None, 2),
    ),
    # manifold3d 2.x and 3.x build an empty solid of this closed box; 4.x does not
    "far vertex": (lambda: far_vertex(2.0**126), "stl obj", (True, "NoError", 2**126 / 3, 2**126 / 3, 2**127, 0, 1)),
    # finite in float64, infinite in manifold3d's float32 (OBJ only: STL holds float32)
    "vertex past float32": (lambda: far_vertex(1e39), "obj", (True, "NoError", 1e39 / 3, 1e39 / 3, 2e39, 0, 1)),
}
FORMATS = {"stl": stl_bytes, "obj": obj_bytes}

#: case -> (file name, bytes, words the one error line holds): refused by every reader, exit 3.
REFUSED = {
    "nan vertex stl": (
        "nan.stl",
        lambda: stl_bytes(np.where(BOX_VERTICES == 1, np.nan, BOX_VERTICES), BOX_FACES),
        "not all finite",
    ),
    "nan vertex obj": (
        "nan.obj",
        lambda: obj_bytes(None, None, vertex_lines=["v nan 0 0", "v 1 0 0", "v 0 1 0"], face_lines=["f 1 2 3"]),
        "expected 3 numbers after 'v'",
    ),
    "face index out of range": (
        "range.obj",
        lambda: obj_bytes(*box(), face_lines=["f 1 2 3", "f 1 3 99"]),
        "refers to vertex 99",
    ),
    "face index zero": ("zero.obj", lambda: obj_bytes(*box(), face_lines=["f 0 1 2"]), "refers to vertex 0"),
}


def cli(*args):
    """The installed ``rotcli`` in a subprocess: (exit code, stdout, stderr)."""
    done = subprocess.run(
        [ROTCLI, *map(str, args)], capture_output=True, text=True, timeout=120, env=dict(os.environ, ROTCLI_DEBUG="")
    )
    return done.returncode, done.stdout, done.stderr


def assert_no_internal_error(code, stderr):
    assert code != 70 and "Traceback" not in stderr and "internal error" not in stderr, stderr


def assert_row(row, expected, faces):
    closed, status, volume, signed_volume, area, genus, components = expected
    assert (row["closed"], row["status"], row["genus"], row["components"]) == (closed, status, genus, components)
    assert row["faces"] == faces and row["topology"] == "manifold3d"
    for key, value in (("volume", volume), ("area", area)):
        assert row[key] == (None if value is None else pytest.approx(value, rel=1e-9, abs=1e-12)), key
    if signed_volume is not None:  # an open surface's signed volume depends on where it is measured from
        assert row["signed_volume"] == pytest.approx(signed_volume, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize(
    "case, fmt", [(case, fmt) for case, (_, formats, _) in GEOMETRY.items() for fmt in formats.split()]
)
def test_geometry_verdicts_through_cli_and_api(tmp_path, case, fmt):
    build, _, expected = GEOMETRY[case]
    vertices, faces = build()
    source = tmp_path / f"mesh.{fmt}"
    source.write_bytes(FORMATS[fmt](np.asarray(vertices, dtype=np.float64), np.asarray(faces)))

    code, out, err = cli("info", "--json", source)
    assert_no_internal_error(code, err)
    assert code == 0 and err == "", err
    report = json.loads(out)
    (row,) = report["meshes"]
    assert_row(row, expected, len(faces))
    assert report["counts"]["faces"] == len(faces)
    api_rows = rotcli.info(source)["meshes"]
    assert json.loads(json.dumps(api_rows)) == report["meshes"]

    code, out, err = cli("apply", source, "-r", "x:90", "-o", tmp_path / f"cli.{fmt}", "--check", "--json")
    assert_no_internal_error(code, err)
    assert code == 0, err
    check = json.loads(out)["check"]
    closed = expected[0]
    assert check["passed"] and check["failed"] == []
    assert check["tests"]["closed"] == ("pass" if closed else "skipped")
    assert check["tests"]["volume"] == ("pass" if closed else "skipped")
    (mesh,) = check["meshes"]
    assert (mesh["closed_before"], mesh["closed_after"]) == (closed, closed)
    record = rotcli.apply_file(source, tmp_path / f"api.{fmt}", "x:90", check=True)
    assert record["check"]["passed"] and record["check"]["tests"] == check["tests"]
    assert (tmp_path / f"api.{fmt}").read_bytes() == (tmp_path / f"cli.{fmt}").read_bytes()


@pytest.mark.parametrize("case", list(REFUSED))
def test_refused_input_is_one_line_exit_3_through_cli_and_api(tmp_path, case):
    name, build, words = REFUSED[case]
    source = tmp_path / name
    source.write_bytes(build())
    target = tmp_path / f"out{source.suffix}"
    for argv in (["info", "--json", source], ["apply", source, "-r", "x:90", "-o", target, "--check"]):
        code, out, err = cli(*argv)
        assert_no_internal_error(code, err)
        lines = err.strip().splitlines()
        assert code == 3 and out == "", (argv[0], code, err)
        assert lines[-1].startswith("rotcli: error: ") and words in lines[-1], err
        assert all(line.startswith("rotcli: warning: ") for line in lines[:-1]), err
    assert not target.exists()
    with pytest.raises(InputError, match=re.escape(words)):
        rotcli.info(source)
    with pytest.raises(InputError, match=re.escape(words)):
        rotcli.apply_file(source, target, "x:90", check=True)
    assert not target.exists()


@pytest.mark.parametrize("fmt", sorted(FORMATS))
def test_empty_mesh_has_no_rows_and_checks(tmp_path, fmt):
    source = tmp_path / f"empty.{fmt}"
    source.write_bytes(
        stl_bytes(np.zeros((0, 3)), np.zeros((0, 3), dtype=int))
        if fmt == "stl"
        else obj_bytes(None, None, vertex_lines=["v 0 0 0", "v 1 0 0", "v 0 1 0"], face_lines=[])
    )
    code, out, err = cli("info", "--json", source)
    assert_no_internal_error(code, err)
    assert code == 0, err
    report = json.loads(out)
    assert report["meshes"] == [] and report["counts"]["faces"] == 0
    assert rotcli.info(source)["meshes"] == []
    code, out, err = cli("apply", source, "-r", "x:90", "-o", tmp_path / f"out.{fmt}", "--check", "--json")
    assert_no_internal_error(code, err)
    assert code == 0, err
    check = json.loads(out)["check"]
    assert check["passed"] and check["meshes"] == [] and check["tests"]["positions"] == "skipped"
    assert rotcli.apply_file(source, tmp_path / f"api.{fmt}", "x:90", check=True)["check"]["tests"] == check["tests"]


def ascii_box_solid(name, offset):
    vertices, faces = box(offset=offset)
    facets = "".join(
        "  facet normal 0 0 0\n    outer loop\n"
        + "".join(f"      vertex {x!r} {y!r} {z!r}\n" for x, y, z in vertices[face].tolist())
        + "    endloop\n  endfacet\n"
        for face in faces
    )
    return f"solid {name}\n{facets}endsolid {name}\n"


@pytest.mark.parametrize("names", [["Part_1"], ["BodyB", "bodyA"]])
def test_ascii_stl_solids_keep_their_spelling(tmp_path, names):
    # trimesh 4.0 lower-cases solid names and gives a lone solid no name; later versions keep them
    source = tmp_path / "solids.stl"
    source.write_bytes(
        "".join(ascii_box_solid(n, (3.0 * k, 0.0, 0.0)) for k, n in enumerate(names)).replace("\n", "\r\n").encode()
    )
    code, out, err = cli("info", "--json", source)
    assert code == 0, err
    rows = json.loads(out)["meshes"]
    assert [(row["name"], row["closed"], row["faces"]) for row in rows] == [(n, True, 12) for n in names]
    assert [row["name"] for row in rotcli.info(source)["meshes"]] == names


def test_ascii_stl_without_endsolid_is_refused_as_apply_refuses_it(tmp_path):
    # trimesh 4.0 reads it, later versions do not: rotcli's grammar decides, with apply's message
    source = tmp_path / "open-ended.stl"
    source.write_text(ascii_box_solid("x", (0.0, 0.0, 0.0)).replace("endsolid x\n", ""))
    for argv in (["info", "--json", source], ["apply", source, "-r", "x:90", "-o", tmp_path / "o.stl", "--check"]):
        code, _, err = cli(*argv)
        assert code == 3 and err.count("\n") == 1 and "no 'endsolid'" in err, err
    with pytest.raises(InputError, match="no 'endsolid'"):
        rotcli.info(source)


# --------------------------------------------------------------------------- render: trimesh -> pyrender


def gltf_triangle(material, *, uv=False, image=None):
    """A one-triangle .gltf (data: URIs) with ``material``; optionally TEXCOORD_0 and an embedded PNG."""
    blob = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype="<f4").tobytes()
    attributes = {"POSITION": 0}
    views = [{"buffer": 0, "byteOffset": 0, "byteLength": 36}]
    accessors = [
        {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]}
    ]
    if uv:
        views.append({"buffer": 0, "byteOffset": 36, "byteLength": 24})
        accessors.append({"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC2"})
        attributes["TEXCOORD_0"] = 1
        blob += np.array([[0, 0], [1, 0], [0, 1]], dtype="<f4").tobytes()
    doc = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": attributes, "material": 0}]}],
        "materials": [material],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [
            {"byteLength": len(blob), "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}
        ],
    }
    if image is not None:
        doc["images"] = [{"uri": "data:image/png;base64," + base64.b64encode(image).decode()}]
        doc["textures"] = [{"source": 0}]
    return json.dumps(doc).encode()


def render(tmp_path, source):
    """``rotcli render`` of ``source`` (installed, subprocess): (exit code, stderr, RGB pixels or None)."""
    from rotcli.ops.render.images import read_rgb

    picture = tmp_path / "picture.png"
    code, _, err = cli("render", source, "-r", "z:90", "-o", picture, "--size", "48")
    assert_no_internal_error(code, err)
    return code, err, read_rgb(picture) if code == 0 else None


@pytest.mark.render
def test_base_colour_without_normals_is_drawn_in_its_colour(tmp_path, gl):
    # trimesh turns such a material into one colour that pyrender's flat shading indexes (IndexError)
    source = tmp_path / "red.gltf"
    source.write_bytes(gltf_triangle({"pbrMetallicRoughness": {"baseColorFactor": [1.0, 0.0, 0.0, 1.0]}}))
    code, err, pixels = render(tmp_path, source)
    assert code == 0 and err == "", err
    red = (pixels[..., 0] > 0.3) & (pixels[..., 1] < 0.1) & (pixels[..., 2] < 0.1)
    assert red.sum() > 50
    record = rotcli.render_file(source, tmp_path / "api.png", "z:90", size=48)
    assert record["status"] == "rendered" and record["warnings"] == []


@pytest.mark.render
def test_texture_coordinates_pyrender_refuses_are_drawn_plain_with_a_warning(tmp_path, gl):
    # "vt u" (v omitted, as the OBJ format allows) beside "vt u v": pyrender raises ValueError
    source = tmp_path / "uv.obj"
    vertices, faces = box()
    source.write_bytes(
        obj_bytes(
            None,
            None,
            vertex_lines=[f"v {x} {y} {z}" for x, y, z in vertices.tolist()]
            + ["vt 0.5"]
            + [f"vt 0.{k} 0.5" for k in range(1, 8)],
            face_lines=[f"f {a + 1}/{a + 1} {b + 1}/{b + 1} {c + 1}/{c + 1}" for a, b, c in faces.tolist()],
        )
    )
    code, err, pixels = render(tmp_path, source)
    assert code == 0, err
    (line,) = err.splitlines()
    assert line.startswith(f"rotcli: warning: {source}: mesh 0: pyrender cannot draw its colours or texture")
    assert "drawn in the default colour" in line
    assert (np.ptp(pixels.reshape(-1, 3), axis=0) > 0.2).any()  # something was drawn on the background


@pytest.mark.render
def test_a_texture_image_that_cannot_be_decoded_is_left_out_with_a_warning(tmp_path, gl):
    from rotcli.ops.render.images import write_rgb

    png = tmp_path / "texture.png"
    write_rgb(png, np.full((64, 64, 3), 0.5))
    broken = png.read_bytes()
    broken = broken[: broken.index(b"IDAT") + 12] + b"\0" * 40 + broken[-12:]  # header intact, pixels not
    source = tmp_path / "textured.gltf"
    source.write_bytes(
        gltf_triangle({"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}, uv=True, image=broken)
    )
    code, err, _ = render(tmp_path, source)
    assert code == 0, err
    (line,) = err.splitlines()
    assert line.startswith(f"rotcli: warning: {source}: image ")  # named by rotcli.ops.render.textures
    assert "(images[0]) does not decode: " in line and line.endswith("drawn without it")


@pytest.mark.render
@pytest.mark.parametrize("relative", ["obj/cube_usemtl/cube_usemtl.obj", "obj/box/box.obj"])
def test_obj_materials_without_texture_coordinates_render(tmp_path, gl, relative):
    from conftest import corpus_path

    source = corpus_path(relative)
    code, err, pixels = render(tmp_path, source)
    # cube_usemtl.obj's last faces use a material its MTL does not define (rotcli.ops.render.textures says so)
    undefined = f"rotcli: warning: {source}: material 'mtl3' (usemtl) not defined in 'cube_usemtl.mtl'; "
    assert code == 0 and err == (undefined + "drawn in the default colour\n" if "usemtl" in relative else ""), err
    assert (np.ptp(pixels.reshape(-1, 3), axis=0) > 0.2).any()


def strict_json(text):
    """``json.loads`` that refuses NaN and Infinity (which are not JSON)."""

    def refuse(constant):
        raise ValueError(f"not JSON: {constant}")

    return json.loads(text, parse_constant=refuse)


def test_measures_that_overflow_float64_are_null_and_not_compared(tmp_path):
    # finite coordinates whose cross products overflow: volume and area cannot be measured in float64
    source = tmp_path / "huge.obj"
    source.write_bytes(obj_bytes(*far_vertex(1e308)))
    code, out, err = cli("info", "--json", source)
    assert code == 0, err
    (row,) = strict_json(out)["meshes"]
    assert (row["closed"], row["status"], row["volume"], row["area"]) == (True, "NoError", None, None)
    code, out, err = cli("apply", source, "-r", "x:90", "-o", tmp_path / "turned.obj", "--check", "--json")
    assert code == 0, err
    check = strict_json(out)["check"]
    (mesh,) = check["meshes"]
    assert check["passed"] and check["tests"]["positions"] == "pass" and check["tests"]["closed"] == "pass"
    assert mesh["area_before"] is None and mesh["signed_volume_before"] is None


def test_multi_primitive_gltf_nodes_are_named_after_the_node():
    # trimesh 4.x names a primitive's frame "<node>_<6 hex digits>", 5.x "<node>_<n>"
    from conftest import corpus_path

    rows = rotcli.info(corpus_path("gltf/TestScene-gltf/TestScene.gltf"))["meshes"]
    assert [row["node"] for row in rows] == [
        "d8",
        "d8",
        "Cube_1",
        "d8 (1)",
        "d8 (1)",
        "Cylinder",
        "Plane",
        "Sphere",
        "Cube",
    ]
