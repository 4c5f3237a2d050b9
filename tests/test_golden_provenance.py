"""Pictures that say how they were made, and golden checks drawn with the baseline's camera (issue 19, items 1-3).

Everything runs through the installed ``rotcli`` in a subprocess with real
renders; each baseline is made by an earlier process than the check.
"""

import hashlib
import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from conftest import run
from rotcli.ops.render import images, provenance

pytestmark = pytest.mark.render

SIZE = ["--size", "64"]


def _bracket(path):
    """An L bracket with a stub (no symmetry), written as binary STL; returns its world triangles (n, 3, 3)."""
    import trimesh

    parts = []
    for extents, offset in (
        ((2.0, 0.5, 0.5), (0.75, 0, 0)),
        ((0.5, 1.5, 0.5), (0, 0.5, 0)),
        ((0.5, 0.5, 1.0), (0, 0, 0.75)),
    ):
        box = trimesh.creation.box(extents=extents)
        box.apply_translation(offset)
        parts.append(box)
    mesh = trimesh.util.concatenate(parts)
    path.write_bytes(mesh.export(file_type="stl"))
    return path


def _variant(tmp_path, source, name, spec):
    """``source`` transformed by ``rotcli apply -t spec``, at ``tmp_path / name``."""
    out = tmp_path / name
    result = run("apply", source, "-t", spec, "-o", out)
    assert result.code == 0, result.stderr
    return out


def _rewrite_metadata(path, **changes):
    """Rewrite the ``rotcli:*`` text of a PNG with OpenImageIO (``None`` removes a field); pixels unchanged."""
    import OpenImageIO as oiio

    buf = oiio.ImageBuf(str(path))
    buf.read(force=True)
    spec = buf.specmod()
    for field, value in changes.items():
        if value is None:
            spec.erase_attribute(provenance.PREFIX + field)
        else:
            spec.attribute(provenance.PREFIX + field, value)
    scratch = path.with_name("rewritten.png")
    assert buf.write(str(scratch), "png"), buf.geterror()
    scratch.replace(path)


def _describe(path):
    result = run("render", "--describe", "--json", path)
    assert result.code == 0, result.stderr
    (entry,) = json.loads(result.stdout)
    assert entry["file"] == str(path)
    return entry["provenance"]


def test_pictures_carry_their_provenance_and_describe_prints_it(gl, tmp_path):
    import trimesh

    mesh = _bracket(tmp_path / "bracket.stl")
    out, again = tmp_path / "out.png", tmp_path / "again.png"
    args = ["render", mesh, "-r", "y:90", "--size", "64x48", "--view", "iso,top", "--background", "#202830"]
    assert run(*args, "-o", out).code == 0
    assert run(*args, "-o", again).code == 0
    assert out.read_bytes() == again.read_bytes()  # the provenance keeps pictures byte-identical

    fields = _describe(out)
    assert fields["gl_renderer"] == gl and fields["gl_vendor"] and fields["gl_version"]
    assert fields["version"] == run("--version").stdout.split()[1]
    assert fields["input"] == "bracket.stl"
    assert fields["size"] == "64x48" and fields["views"] == "iso,top" and fields["background"] == "#202830"
    assert fields["lighting"].startswith("key-fill")
    assert "thresholds" not in fields  # no golden check, no thresholds
    camera = fields["camera"]
    assert camera["projection"] == "perspective" and camera["yfov_degrees"] == 36.0
    assert set(camera["views"]) == {"iso", "top"}
    for view, direction in (("iso", np.ones(3) / np.sqrt(3)), ("top", np.array([0.0, 1.0, 0.0]))):
        eye, target = np.array(camera["views"][view]["eye"]), np.array(camera["target"])
        assert np.allclose((eye - target) / camera["distance"], direction)
    assert camera["znear"] < camera["distance"] < camera["zfar"]

    # the hash is of the world-space triangles and the transform, computed here independently
    loaded = trimesh.load(mesh, force="mesh", process=False)
    digest = hashlib.sha256()
    triangles = np.asarray(loaded.vertices, dtype="<f8")[loaded.faces]
    digest.update(f"mesh {len(triangles)}\n".encode() + triangles.tobytes())
    plain = run("render", mesh, *SIZE, "-o", tmp_path / "plain.png")
    assert plain.code == 0
    assert _describe(tmp_path / "plain.png")["geometry_sha256"] == digest.hexdigest()
    assert fields["geometry_sha256"] != digest.hexdigest()  # the y:90 transform is part of it

    text = run("render", "--describe", out)
    assert text.code == 0
    assert f"gl_renderer: {gl}" in text.stdout and "input: bracket.stl" in text.stdout
    assert "camera: perspective, vertical field of view 36.0 deg" in text.stdout and "    top: eye (" in text.stdout

    with_golden = run(
        "render", mesh, *SIZE, "-o", tmp_path / "g.png", "--golden", tmp_path / "ref.png", env={"CI": None}
    )
    assert with_golden.code == 1  # a missing baseline: written from the picture
    recorded = _describe(tmp_path / "ref.png")
    assert recorded["thresholds"]["metric"] == "abs" and recorded["thresholds"]["fail_threshold"] > 0


def test_describe_a_picture_without_provenance(gl, tmp_path):
    bare = tmp_path / "bare.png"
    images.write_rgb(bare, np.zeros((8, 8, 3), dtype=np.uint8))
    result = run("render", "--describe", bare)
    assert result.code == 0 and "no rotcli provenance" in result.stdout
    assert _describe(bare) is None
    missing = run("render", "--describe", tmp_path / "nope.png")
    assert missing.code == 3 and "no such file" in missing.stderr


@pytest.mark.parametrize("spec", ["scale:0.5", "translate:0.3,0,0", "mirror:x"])
def test_scale_translate_and_mirror_of_a_checked_asset_fail(gl, tmp_path, spec):
    mesh = _bracket(tmp_path / "bracket.stl")
    ref = tmp_path / "golden" / "bracket.png"
    made = run("render", mesh, *SIZE, "-o", tmp_path / "first.png", "--golden", ref, "--update-golden=missing")
    assert made.code == 0 and ref.is_file()

    unchanged = run("render", mesh, *SIZE, "-o", tmp_path / "out.png", "--golden", ref)
    assert unchanged.code == 0, unchanged.stderr
    assert unchanged.stderr == ""
    assert (tmp_path / "out.png").read_bytes() == ref.read_bytes()  # drawn with the recorded camera: same bytes

    moved = _variant(tmp_path, mesh, "moved.stl", spec)
    result = run("render", moved, *SIZE, "-o", tmp_path / "moved.png", "--golden", ref)
    assert result.code == 1, result.stderr
    assert "golden check failed" in result.stderr and (tmp_path / "moved.diff.png").is_file()
    assert _describe(tmp_path / "moved.png")["camera"] == _describe(ref)["camera"]


def test_old_baseline_without_camera_warns_and_still_checks(gl, tmp_path):
    mesh = _bracket(tmp_path / "bracket.stl")
    ref = tmp_path / "bracket.png"
    assert run("render", mesh, *SIZE, "-o", tmp_path / "first.png", "--golden", ref, "--update-golden=all").code == 0
    _rewrite_metadata(ref, camera=None)
    assert "camera" not in _describe(ref)

    half = _variant(tmp_path, mesh, "half.stl", "scale:0.5")
    fitted = run("render", half, *SIZE, "-o", tmp_path / "half.png", "--golden", ref)
    assert fitted.code == 0, fitted.stderr  # re-framed, as before cameras were recorded: hence the warning
    assert "has no recorded camera" in fitted.stderr and "--update-golden=all" in fitted.stderr

    turned = run("render", mesh, "-r", "z:30", *SIZE, "-o", tmp_path / "turned.png", "--golden", ref)
    assert turned.code == 1 and "golden check failed" in turned.stderr  # still compared
    assert "has no recorded camera" in turned.stderr

    refreshed = run("render", mesh, *SIZE, "-o", tmp_path / "out.png", "--golden", ref, "--update-golden=all")
    assert refreshed.code == 0
    assert "camera" in _describe(ref)
    after = run("render", half, *SIZE, "-o", tmp_path / "half.png", "--golden", ref)
    assert after.code == 1 and "has no recorded camera" not in after.stderr


def test_update_golden_records_the_camera_fitted_to_the_new_geometry(gl, tmp_path):
    mesh = _bracket(tmp_path / "bracket.stl")
    ref = tmp_path / "bracket.png"
    assert run("render", mesh, *SIZE, "-o", tmp_path / "a.png", "--golden", ref, "--update-golden=missing").code == 0
    distance = _describe(ref)["camera"]["distance"]
    half = _variant(tmp_path, mesh, "half.stl", "scale:0.5")
    updated = run("render", half, *SIZE, "-o", tmp_path / "b.png", "--golden", ref, "--update-golden=failed")
    assert updated.code == 0 and "updated golden" in updated.stderr
    assert _describe(ref)["camera"]["distance"] == pytest.approx(distance / 2)
    assert ref.read_bytes() == (tmp_path / "b.png").read_bytes()
    assert run("render", half, *SIZE, "-o", tmp_path / "c.png", "--golden", ref).code == 0


def test_a_baseline_from_another_renderer_is_named_in_every_report(gl, tmp_path):
    mesh = _bracket(tmp_path / "bracket.stl")
    golden_dir, out = tmp_path / "golden", tmp_path / "out"
    assert run("render", mesh, *SIZE, "--out-dir", out, "--golden-dir", golden_dir, "--update-golden=missing").code == 0
    _rewrite_metadata(golden_dir / "bracket.png", gl_renderer="NVIDIA GeForce RTX 4090/PCIe/SSE2")

    report, junit = tmp_path / "report", tmp_path / "junit.xml"
    result = run(
        "render", mesh, *SIZE, "--out-dir", out, "--golden-dir", golden_dir, "--report", report, "--junit", junit
    )
    assert result.code == 0, result.stderr
    warning = [line for line in result.stderr.splitlines() if "renderer changed" in line]
    assert len(warning) == 1 and warning[0].startswith("rotcli: warning: ")
    assert "NVIDIA GeForce RTX 4090" in warning[0] and gl in warning[0]
    (record,) = json.loads((report / "report.json").read_text())["records"]
    assert record["status"] == "pass"
    assert record["renderer_change"]["baseline"] == "NVIDIA GeForce RTX 4090/PCIe/SSE2"
    assert record["renderer_change"]["current"] == gl
    assert "renderer changed" in (report / "index.html").read_text()
    case = ET.parse(junit).getroot().find(".//testcase")
    (prop,) = [p for p in case.iter("property") if p.get("name") == "renderer_change"]
    assert "NVIDIA GeForce RTX 4090" in prop.get("value")

    failed = run("render", mesh, "-r", "z:40", *SIZE, "--out-dir", out, "--golden-dir", golden_dir, "--junit", junit)
    assert failed.code == 1
    assert "golden check failed" in failed.stderr and "renderer changed" in failed.stderr
    failure = ET.parse(junit).getroot().find(".//testcase/failure")
    assert "renderer changed" in failure.get("message")

    same = _describe(golden_dir / "bracket.png")
    _rewrite_metadata(golden_dir / "bracket.png", gl_renderer=gl)
    assert _describe(golden_dir / "bracket.png")["camera"] == same["camera"]
    quiet = run("render", mesh, *SIZE, "--out-dir", out, "--golden-dir", golden_dir)
    assert quiet.code == 0 and "renderer changed" not in quiet.stderr


def test_renderer_slug_is_a_safe_file_name_part():
    assert provenance.renderer_slug("llvmpipe (LLVM 15.0.6, 256 bits)") == "llvmpipe-llvm-15-0-6-256-bits"
    assert provenance.renderer_slug("NVIDIA GeForce RTX 4090/PCIe/SSE2") == "nvidia-geforce-rtx-4090-pcie-sse2"
    assert provenance.renderer_slug("") == provenance.renderer_slug("///") == "unknown"
    long = provenance.renderer_slug("Mesa Intel(R) Iris(R) Xe Graphics (TGL GT2) and a very long tail of words")
    assert len(long) <= 48 and not long.endswith("-") and long.startswith("mesa-intel-r-iris-r-xe-graphics")


def test_per_renderer_baseline_is_preferred_when_it_exists(gl, tmp_path):
    mesh = _bracket(tmp_path / "bracket.stl")
    golden_dir, out = tmp_path / "golden", tmp_path / "out"
    common = [mesh, *SIZE, "--out-dir", out, "--golden-dir", golden_dir]
    other = run("render", *common[:1], "-r", "z:40", *common[1:], "--update-golden=missing")
    assert other.code == 0  # bracket.png: another picture
    own = golden_dir / f"bracket.{provenance.renderer_slug(gl)}.png"
    report = tmp_path / "report"
    made = run("render", *common, "--golden-per-renderer", "--update-golden=missing", "--report", report)
    assert made.code == 0 and own.is_file(), made.stderr
    assert json.loads((report / "report.json").read_text())["records"][0]["golden"] == str(own)

    result = run("render", *common, "--report", report)
    assert result.code == 0, result.stderr  # this renderer's own baseline, not bracket.png
    assert json.loads((report / "report.json").read_text())["records"][0]["golden"] == str(own)
    own.unlink()
    assert run("render", *common).code == 1  # falls back to bracket.png, the other picture
    usage = run("render", mesh, *SIZE, "-o", tmp_path / "x.png", "--golden-per-renderer")
    assert usage.code == 2 and "--golden-per-renderer needs" in usage.stderr


def test_a_tiff_baseline_cannot_hold_a_camera_and_says_so(gl, tmp_path):
    mesh = _bracket(tmp_path / "bracket.stl")
    ref = tmp_path / "bracket.tif"
    assert run("render", mesh, *SIZE, "-o", tmp_path / "a.png", "--golden", ref, "--update-golden=missing").code == 0
    result = run("render", mesh, *SIZE, "-o", tmp_path / "a.png", "--golden", ref)
    assert result.code == 0 and "a TIFF or JPEG baseline cannot hold one" in result.stderr
    exr = tmp_path / "bracket.exr"
    assert run("render", mesh, *SIZE, "-o", tmp_path / "b.png", "--golden", exr, "--update-golden=missing").code == 0
    assert "camera" in _describe(exr)  # EXR keeps the provenance
