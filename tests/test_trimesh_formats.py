"""PLY, OFF and 3MF, the formats the README lists "through trimesh", read and written by a plain install.

Each is built here as a closed tetrahedron (volume 1/6) and taken through the
installed ``rotcli``: ``info``, ``apply --check`` into the same format and into
STL, and STL back into it. 3MF needs lxml (a dependency for that reason); its
output is checked with the standard library's zip and XML readers and is the
same bytes on every run (trimesh writes random UUIDs and zip times).
"""

import io
import json
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

ROTCLI = str(Path(sys.executable).with_name("rotcli"))
TETRA = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=np.float64)
TETRA_FACES = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
X90 = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], dtype=np.float64)
CORE = "{http://schemas.microsoft.com/3dmanufacturing/core/2015/02}"


def ply():
    rows = "".join(f"{x:g} {y:g} {z:g}\n" for x, y, z in TETRA) + "".join(f"3 {a} {b} {c}\n" for a, b, c in TETRA_FACES)
    return (
        "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
        "element face 4\nproperty list uchar int vertex_indices\nend_header\n" + rows
    ).encode()


def off():
    return (
        "OFF\n4 4 0\n"
        + "".join(f"{x:g} {y:g} {z:g}\n" for x, y, z in TETRA)
        + "".join(f"3 {a} {b} {c}\n" for a, b, c in TETRA_FACES)
    ).encode()


def three_mf():
    vertices = "".join(f'<vertex x="{x:g}" y="{y:g}" z="{z:g}"/>' for x, y, z in TETRA)
    triangles = "".join(f'<triangle v1="{a}" v2="{b}" v3="{c}"/>' for a, b, c in TETRA_FACES)
    model = (
        f'<?xml version="1.0" encoding="UTF-8"?><model unit="millimeter" xmlns="{CORE[1:-1]}"><resources>'
        f'<object id="1" type="model" name="tetra"><mesh><vertices>{vertices}</vertices><triangles>'
        f'{triangles}</triangles></mesh></object></resources><build><item objectid="1"/></build></model>'
    )
    types = (
        '<?xml version="1.0" encoding="UTF-8"?><Types xmlns="http://schemas.openxmlformats.org/package/2006/'
        'content-types"><Default Extension="rels" ContentType="application/vnd.openxmlformats-package.'
        'relationships+xml"/><Default Extension="model" ContentType="application/vnd.ms-package.'
        '3dmanufacturing-3dmodel+xml"/></Types>'
    )
    rels = (
        '<?xml version="1.0" encoding="UTF-8"?><Relationships xmlns="http://schemas.openxmlformats.org/package/'
        '2006/relationships"><Relationship Target="/3D/3dmodel.model" Id="rel0" Type="http://schemas.microsoft'
        '.com/3dmanufacturing/2013/01/3dmodel"/></Relationships>'
    )
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as archive:
        archive.writestr("[Content_Types].xml", types)
        archive.writestr("_rels/.rels", rels)
        archive.writestr("3D/3dmodel.model", model)
    return out.getvalue()


BUILDERS = {"ply": ply, "off": off, "3mf": three_mf}


def cli(*args):
    done = subprocess.run([ROTCLI, *map(str, args)], capture_output=True, text=True, timeout=120)
    assert "Traceback" not in done.stderr and "internal error" not in done.stderr, done.stderr
    return done.returncode, done.stdout, done.stderr


def assert_tetra(path):
    code, out, err = cli("info", "--json", path)
    assert code == 0, err
    (row,) = json.loads(out)["meshes"]
    assert (row["closed"], row["status"], row["faces"]) == (True, "NoError", 4)
    assert row["volume"] == pytest.approx(1 / 6, rel=1e-9)


@pytest.mark.parametrize("fmt", sorted(BUILDERS))
def test_read_check_and_write_through_a_plain_install(tmp_path, fmt):
    source = tmp_path / f"tetra.{fmt}"
    source.write_bytes(BUILDERS[fmt]())
    assert_tetra(source)
    same = tmp_path / f"turned.{fmt}"
    code, out, err = cli("apply", source, "-r", "x:90", "-o", same, "--check", "--json")
    assert code == 0, err
    record = json.loads(out)
    assert record["check"]["passed"] and record["check"]["tests"]["closed"] == "pass"
    assert_tetra(same)
    stl, back = tmp_path / "turned.stl", tmp_path / f"back.{fmt}"
    assert cli("apply", source, "-r", "x:90", "-o", stl, "--check")[0] == 0
    code, _, err = cli("apply", stl, "-r", "x:-90", "-o", back, "--check")
    assert code == 0, err
    assert_tetra(back)


def test_3mf_output_is_a_3mf_with_the_rotated_positions_and_the_same_bytes_every_run(tmp_path):
    source = tmp_path / "tetra.3mf"
    source.write_bytes(three_mf())
    outputs = [tmp_path / "one.3mf", tmp_path / "two.3mf"]
    for output in outputs:
        assert cli("apply", source, "-r", "x:90", "-o", output)[0] == 0
    assert outputs[0].read_bytes() == outputs[1].read_bytes()
    with zipfile.ZipFile(outputs[0]) as archive:
        assert {"[Content_Types].xml", "_rels/.rels", "3D/3dmodel.model"} <= set(archive.namelist())
        assert {info.date_time for info in archive.infolist()} == {(1980, 1, 1, 0, 0, 0)}
        model = ET.fromstring(archive.read("3D/3dmodel.model"))
    vertices = np.array([[float(v.get(k)) for k in "xyz"] for v in model.iter(f"{CORE}vertex")])
    (item,) = model.iter(f"{CORE}item")
    # 3MF: a build item's transform holds 12 numbers; a point is the row vector [x y z 1] times it
    transform = np.array([float(t) for t in item.get("transform", "1 0 0 0 1 0 0 0 1 0 0 0").split()]).reshape(4, 3)
    world = vertices @ transform[:3] + transform[3]
    assert sorted(map(tuple, world.round(12))) == sorted(map(tuple, (TETRA @ X90.T).round(12)))
    assert len(list(model.iter(f"{CORE}triangle"))) == 4
    uuids = [value for element in model.iter() for key, value in element.attrib.items() if key.endswith("UUID")]
    assert len(set(uuids)) == len(uuids)  # still unique within the file


def test_3mf_says_what_it_cannot_carry(tmp_path):
    source = tmp_path / "tetra.obj"
    source.write_text(
        "o tetra\n"
        + "".join(f"v {x:g} {y:g} {z:g}\n" for x, y, z in TETRA)
        + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in TETRA_FACES)
    )
    code, _, err = cli("apply", source, "-r", "x:90", "-o", tmp_path / "t.3mf", "--strict")
    assert code == 3 and "--strict" in err and "OBJ object/group names" in err, err


@pytest.mark.parametrize("direction", ["read", "write"])
def test_3mf_without_lxml_is_one_line_naming_it_not_a_traceback(tmp_path, direction):
    # an install whose lxml cannot be imported (removed, or a broken wheel): trimesh's 3MF code then
    # fails with NameError 'etree', which reached users as exit 70
    blocker = tmp_path / "blocker" / "lxml"
    blocker.mkdir(parents=True)
    (blocker / "__init__.py").write_text("raise ImportError('lxml is broken here')\n")
    if direction == "read":
        source, target, code = tmp_path / "tetra.3mf", tmp_path / "t.stl", 3
        source.write_bytes(three_mf())
    else:
        source, target, code = tmp_path / "tetra.ply", tmp_path / "t.3mf", 4
        source.write_bytes(ply())
    done = subprocess.run(
        [ROTCLI, "apply", str(source), "-r", "x:90", "-o", str(target)],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(tmp_path / "blocker")},
    )
    assert done.returncode == code, done.stderr
    assert done.stderr.count("\n") == 1 and done.stderr.startswith("rotcli: error: ")
    assert "lxml" in done.stderr and "Traceback" not in done.stderr
    assert not target.exists()
