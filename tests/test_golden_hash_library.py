"""``render --hash-library FILE.json``: hashes instead of baselines, as pytest-mpl (issue 19, item 10).

Every check runs in a later ``rotcli`` process than the one that wrote the
library (``run`` through :func:`rotcli.cli.main`; the library is a file).
"""

import hashlib
import json
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from conftest import SAMPLES, assert_one_error_line, run
from rotcli.ops.golden import hash_library
from rotcli.ops.render import images
from test_golden_provenance import _bracket, _describe, _variant

pytestmark = pytest.mark.render

SIZE = ["--size", "48"]


def _entries(path):
    document = json.loads(path.read_text())
    assert document["schema"] == "rotcli-hash-library/1"
    return document["hashes"]


def _records(report):
    return json.loads((report / "report.json").read_text())["records"]


def _moved(tmp_path, source, folder, spec):
    """``source`` transformed by ``spec``, under ``folder/`` with the same file name (so the same entry)."""
    out = _variant(tmp_path, source, f"{folder}-{source.name}", spec)
    (tmp_path / folder).mkdir()
    return out.rename(tmp_path / folder / source.name)


def test_an_unchanged_asset_passes_in_a_later_process_and_the_library_holds_pixels_and_camera(gl, tmp_path):
    mesh = _bracket(tmp_path / "bracket.stl")
    library, out = tmp_path / "hashes.json", tmp_path / "out"
    common = [*SIZE, "--out-dir", out, "--hash-library", library]
    absent = run("render", mesh, *common)
    assert absent.code == 1 and "the hash library" in absent.stderr and "has no entry bracket.png" in absent.stderr
    assert not library.exists()  # an absent hash is not written without --update-golden

    made = run("render", mesh, *common, "--update-golden=missing")
    assert made.code == 0 and f"created hash library entry bracket.png in {library}" in made.stderr, made.stderr
    entry = _entries(library)["bracket.png"]
    pixels = np.round(images.read_rgb(out / "bracket.png") * 255).astype(np.uint8)
    digest = hashlib.sha256(f"rgb8 {pixels.shape[1]}x{pixels.shape[0]}\n".encode() + pixels.tobytes())
    assert entry["sha256"] == digest.hexdigest()  # the decoded pixels: the PNG's text does not enter it
    assert entry["camera"] == _describe(out / "bracket.png")["camera"]
    assert entry["gl_renderer"] == _describe(out / "bracket.png")["gl_renderer"]
    written = library.read_bytes()
    assert written == hash_library.dumps(_entries(library))  # sorted keys, fixed layout: committable

    report, junit = tmp_path / "report", tmp_path / "junit.xml"
    again = run("render", mesh, *common, "--report", report, "--junit", junit)
    assert again.code == 0 and again.stderr.count("\n") == 1, again.stderr  # only the summary line
    assert library.read_bytes() == written  # an unchanged library is not rewritten
    (record,) = _records(report)
    assert record["status"] == "pass" and "entry" not in record["hash"]
    assert record["hash"] == {
        "library": str(library),
        "key": "bracket.png",
        "sha256": entry["sha256"],
        "expected": entry["sha256"],
        "state": "match",
        "stored": False,
        "baseline_read": False,
    }
    html = (report / "index.html").read_text()
    assert f"hash match: {entry['sha256'][:16]}" in html
    properties = {p.get("name"): p.get("value") for p in ET.parse(junit).iter("property")}
    assert properties["hash_state"] == "match" and properties["hash_sha256"] == entry["sha256"]


def test_a_single_output_is_keyed_by_its_file_name(gl, tmp_path):
    mesh = _bracket(tmp_path / "bracket.stl")
    library = tmp_path / "hashes.json"
    picture = ["-o", tmp_path / "pics" / "one.png", "--hash-library", library]
    assert run("render", mesh, *SIZE, *picture, "--update-golden=missing").code == 0
    assert list(_entries(library)) == ["one.png"]
    assert run("render", mesh, *SIZE, *picture).code == 0


@pytest.mark.parametrize("spec", ["scale:0.5", "x:90", "translate:0.3,0,0"])
def test_a_scaled_rotated_or_moved_asset_fails(gl, tmp_path, spec):
    mesh = _bracket(tmp_path / "bracket.stl")
    library, out = tmp_path / "hashes.json", tmp_path / "out"
    common = [*SIZE, "--out-dir", out, "--hash-library", library]
    assert run("render", mesh, *common, "--update-golden=missing").code == 0
    before = library.read_bytes()
    changed = _moved(tmp_path, mesh, "changed", spec)
    failed = run("render", changed, *common)
    assert failed.code == 1, failed.stderr  # drawn with the library's camera, so the change shows
    assert "rotcli: error: picture hash " in failed.stderr and "differs from the hash library's" in failed.stderr
    assert library.read_bytes() == before


def test_update_failed_records_the_fitted_camera(gl, tmp_path):
    mesh = _bracket(tmp_path / "bracket.stl")
    library, out = tmp_path / "hashes.json", tmp_path / "out"
    common = [*SIZE, "--out-dir", out, "--hash-library", library]
    assert run("render", mesh, *common, "--update-golden=missing").code == 0
    old = _entries(library)["bracket.png"]
    half = _moved(tmp_path, mesh, "half", "scale:0.5")
    updated = run("render", half, *common, "--update-golden=failed")
    assert updated.code == 0 and "updated hash library entry bracket.png" in updated.stderr, updated.stderr
    new = _entries(library)["bracket.png"]
    assert new["camera"]["distance"] == pytest.approx(old["camera"]["distance"] / 2)
    assert new["sha256"] == old["sha256"]  # refitted, the half-size part is the same picture: the camera tells
    assert run("render", half, *common).code == 0 and run("render", mesh, *common).code == 1


def test_update_scopes(gl, tmp_path):
    """missing adds absent entries only; failed also replaces different ones; all rewrites every one."""
    names = ("a", "b", "c")
    meshes = [shutil.copy(SAMPLES / "bracket.stl", tmp_path / f"{n}.stl") for n in names]
    library, report = tmp_path / "hashes.json", tmp_path / "report"
    common = [*SIZE, "--out-dir", tmp_path / "out", "--hash-library", library, "--report", report]
    assert run("render", *meshes, *common, "--update-golden=missing").code == 0
    good = _entries(library)
    planted = dict(good)
    planted["b.png"] = {**good["b.png"], "sha256": "0" * 64}  # a library entry the picture differs from
    del planted["c.png"]
    library.write_bytes(hash_library.dumps(planted))

    def states(*extra):
        result = run("render", *meshes, *common, *extra)
        return result.code, [(r["status"], r["hash"]["state"], r["hash"]["stored"]) for r in _records(report)]

    assert states() == (1, [("pass", "match", False), ("fail", "differs", False), ("missing", "absent", False)])
    assert states("--update-golden=missing") == (
        1,
        [("pass", "match", False), ("fail", "differs", False), ("created", "absent", True)],
    )
    assert _entries(library)["b.png"]["sha256"] == "0" * 64 and _entries(library)["c.png"] == good["c.png"]
    assert states("--update-golden=failed") == (
        0,
        [("pass", "match", False), ("updated", "differs", True), ("pass", "match", False)],
    )
    assert _entries(library) == good
    assert states("--update-golden=all") == (
        0,
        [("updated", "match", True), ("updated", "match", True), ("updated", "match", True)],
    )
    assert library.read_bytes() == hash_library.dumps(good)  # the same pictures give the same bytes
    bare = run("render", *meshes, *common, "--update-golden", env={"ROTCLI_UPDATE_GOLDEN": None})
    assert bare.code == 0  # a bare --update-golden is scope failed: nothing differs, nothing written


def test_a_baseline_is_read_only_on_a_mismatch_to_make_the_diff(gl, tmp_path):
    mesh = _bracket(tmp_path / "bracket.stl")
    library, out, golden_dir = tmp_path / "hashes.json", tmp_path / "out", tmp_path / "golden"
    assert run("render", mesh, *SIZE, "--out-dir", out, "--golden-dir", golden_dir, "--update-golden=all").code == 0
    assert run("render", mesh, *SIZE, "--out-dir", out, "--hash-library", library, "--update-golden=all").code == 0
    baseline = golden_dir / "bracket.png"
    kept = baseline.read_bytes()
    report = tmp_path / "report"
    hybrid = [*SIZE, "--out-dir", out, "--hash-library", library, "--golden-dir", golden_dir, "--report", report]

    baseline.write_bytes(b"not an image: a match must not read it")
    passed = run("render", mesh, *hybrid)
    assert passed.code == 0, passed.stderr
    assert _records(report)[0]["hash"]["baseline_read"] is False

    baseline.write_bytes(kept)
    half = _moved(tmp_path, mesh, "half", "scale:0.5")
    failed = run("render", half, *hybrid)
    assert failed.code == 1
    assert "differs from the hash library's" in failed.stderr and f"; baseline {baseline}: " in failed.stderr
    (record,) = _records(report)
    assert record["status"] == "fail" and record["hash"]["baseline_read"] is True
    assert record["diff"] == str(out / "bracket.diff.png") and (out / "bracket.diff.png").is_file()
    assert (out / "bracket.triptych.png").is_file() and record["compare"]["pixels_over_fail"] > 0
    assert baseline.read_bytes() == kept  # baselines are only read in this mode

    baseline.unlink()
    none = run("render", half, *hybrid)
    assert none.code == 1 and f"no baseline {baseline} to make a diff from" in none.stderr, none.stderr
    assert not baseline.exists()
    assert not (out / "bracket.diff.png").exists()  # no stale diff from the run before

    again = run("render", mesh, *hybrid)  # passes again: the earlier run's diff is not left behind
    assert again.code == 0 and not (out / "bracket.diff.png").exists()


def test_hash_writes_on_ci_are_announced_counted_and_fail_unless_allowed(gl, tmp_path):
    meshes = [shutil.copy(SAMPLES / "bracket.stl", tmp_path / f"{n}.stl") for n in ("a", "b")]
    library, report, junit = tmp_path / "hashes.json", tmp_path / "report", tmp_path / "junit.xml"
    common = [*SIZE, "--out-dir", tmp_path / "out", "--hash-library", library, "--report", report, "--junit", junit]
    missing = run("render", *meshes, *common, env={"CI": "true"})
    assert missing.code == 1 and not library.exists()

    written = run("render", *meshes, *common, env={"CI": "true", "ROTCLI_UPDATE_GOLDEN": "missing"})
    assert written.code == 1, written.stderr
    assert written.stderr.count("created hash library entry") == 2 and "on CI (CI=true)" in written.stderr
    assert "2 written on CI" in written.stderr
    document = json.loads((report / "report.json").read_text())
    assert document["totals"]["ci_writes"] == 2 and document["totals"]["passed"] == 0
    assert {r["golden_write"] for r in document["records"]} == {"created"}
    assert len(ET.parse(junit).findall(".//failure[@type='ci-write']")) == 2
    assert sorted(_entries(library)) == ["a.png", "b.png"]  # written, and said to be

    allowed = run("render", *meshes, *common, "--update-golden=all", "--allow-update-in-ci", env={"CI": "true"})
    assert allowed.code == 0, allowed.stderr
    assert {r["status"] for r in _records(report)} == {"ci-write"}
    assert run("render", *meshes, *common, env={"CI": "true"}).code == 0  # a check on CI passes as before


@pytest.mark.parametrize(
    "content",
    [
        b"{not json",
        b'{"hashes": {}}',
        b'{"schema": "rotcli-hash-library/1", "hashes": {"a.png": {"sha256": "xyz"}}}',
        b'{"schema": "rotcli-hash-library/1", "hashes": []}',
        b"\xff\xfe\x00garbage",
        None,  # a folder where the file should be
    ],
)
def test_an_unreadable_library_is_one_line_exit_3_and_nothing_is_touched(gl, tmp_path, content):
    mesh = _bracket(tmp_path / "bracket.stl")
    library, out = tmp_path / "hashes.json", tmp_path / "out"
    if content is None:
        library.mkdir()
    else:
        library.write_bytes(content)
    for scope in ([], ["--update-golden=all"]):
        result = run("render", mesh, *SIZE, "--out-dir", out, "--hash-library", library, *scope)
        assert_one_error_line(result, 3)
        assert f"cannot read hash library {library}: " in result.stderr
        assert not out.exists()  # refused before anything was drawn
        assert library.is_dir() if content is None else library.read_bytes() == content


def test_an_unwritable_library_is_one_line_exit_4(gl, tmp_path):
    mesh = _bracket(tmp_path / "bracket.stl")
    blocker = tmp_path / "file"
    blocker.write_text("a file, not a folder")
    library = blocker / "h.json"
    result = run("render", mesh, *SIZE, "-o", tmp_path / "b.png", "--hash-library", library, "--update-golden")
    assert result.code == 4 and "Traceback" not in result.stderr
    errors = [line for line in result.stderr.splitlines() if line.startswith("rotcli: error: ")]
    assert errors == [result.stderr.splitlines()[-1]] and f"cannot write {library}" in errors[0], result.stderr
    assert blocker.read_text() == "a file, not a folder"


def _rotcli(*args):
    """The installed rotcli in a fresh interpreter (worker processes are forked: not from a process holding GL)."""
    command = [sys.executable, "-m", "rotcli", *map(str, args)]
    return subprocess.run(command, capture_output=True, text=True, timeout=300)


def test_hashes_are_the_same_for_any_jobs_and_process(tmp_path):
    inputs = sorted(p for p in SAMPLES.glob("bracket*") if p.suffix in (".stl", ".obj", ".glb", ".gltf"))
    common = [*SIZE, "--name", "{name}.png"]
    for jobs in ("1", "2"):
        library = tmp_path / f"hashes-{jobs}.json"
        made = _rotcli("render", *inputs, *common, "--out-dir", tmp_path / jobs, "--hash-library", library,
                       "--jobs", jobs, "--update-golden=all")  # fmt: skip
        assert made.returncode == 0, made.stderr
    assert (tmp_path / "hashes-1.json").read_bytes() == (tmp_path / "hashes-2.json").read_bytes()
    assert len(_entries(tmp_path / "hashes-1.json")) == len(inputs)
    checked = _rotcli("render", *inputs, *common, "--out-dir", tmp_path / "3", "--hash-library",
                      tmp_path / "hashes-1.json", "--jobs", "2")  # fmt: skip
    assert checked.returncode == 0, checked.stderr
    assert f"{len(inputs)} pictures: {len(inputs)} passed" in checked.stderr
