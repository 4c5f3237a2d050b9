"""``rotcli apply`` end to end: destinations, pipes, batches, atomicity, determinism."""

import json
import shutil

import numpy as np
import pytest

from conftest import SAMPLES, assert_one_error_line, run


def sample(tmp_path, *names):
    """Copy sample files (with their companions) into tmp_path/in and return the first path."""
    folder = tmp_path / "in"
    shutil.copytree(SAMPLES, folder, dirs_exist_ok=True)
    return [folder / name for name in names]


def stl_vertices(path):
    data = path.read_bytes()
    count = int.from_bytes(data[80:84], "little")
    records = np.frombuffer(data, dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")], count=count, offset=84)
    return records["v"].reshape(-1, 3).astype(np.float64), records["n"].astype(np.float64)


def test_binary_stl_is_rotated_exactly(tmp_path):
    (src,) = sample(tmp_path, "bracket.stl")
    out = tmp_path / "out.stl"
    result = run("apply", src, "-r", "x:90", "-o", out)
    assert result.code == 0, result.stderr
    before, normals_before = stl_vertices(src)
    after, normals_after = stl_vertices(out)
    rx = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]])
    assert np.array_equal(after, before @ rx.T)
    assert np.array_equal(normals_after, normals_before @ rx.T)
    assert out.read_bytes()[:84] == src.read_bytes()[:84]


def test_pipe_equals_file_mode_and_runs_are_identical(tmp_path):
    for name, fmt in (
        ("bracket.stl", "stl"),
        ("bracket_ascii.stl", "stl"),
        ("bracket.obj", "obj"),
        ("bracket.glb", "glb"),
    ):
        (src,) = sample(tmp_path, name)
        out1, out2 = tmp_path / f"1_{name}", tmp_path / f"2_{name}"
        assert run("apply", src, "-r", "axis:1,2,3:33", "-o", out1).code == 0
        assert run("apply", src, "-r", "axis:1,2,3:33", "-o", out2).code == 0
        piped = run("apply", "-", "--from", fmt, "-r", "axis:1,2,3:33", "-o", "-", "--to", fmt, input=src.read_bytes())
        assert piped.code == 0, piped.stderr
        assert out1.read_bytes() == out2.read_bytes() == piped.stdout_bytes
        assert out1.read_bytes() != src.read_bytes()


def test_failed_run_leaves_existing_destination_untouched(tmp_path):
    out = tmp_path / "out.stl"
    out.write_bytes(b"precious")
    bad = tmp_path / "bad.stl"
    bad.write_bytes(b"this is not an stl file at all")
    result = run("apply", bad, "-r", "x:90", "-o", out)
    assert_one_error_line(result, 3)
    assert str(bad) in result.stderr
    assert out.read_bytes() == b"precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.stl", "out.stl"]


def test_bad_spec_and_missing_input(tmp_path):
    assert_one_error_line(run("apply", tmp_path / "missing.stl", "-r", "x:90", "-o", tmp_path / "o.stl"), 3)
    (src,) = sample(tmp_path, "bracket.stl")
    assert_one_error_line(run("apply", src, "-r", "x:9O", "-o", tmp_path / "o.stl"), 2)
    assert_one_error_line(run("apply", tmp_path, "-r", "x:90", "-o", tmp_path / "o.stl"), 3)
    assert not (tmp_path / "o.stl").exists()


@pytest.mark.parametrize(
    "args, needle",
    [
        (["-r", "x:90"], "-o OUTPUT"),
        (["-r", "x:90", "-o", "a.stl", "--in-place"], "only one"),
        (["-r", "x:90", "--out-dir", "d", "-o", "a.stl"], "only one"),
        (["-r", "x:90", "-o", "{src}"], "--in-place"),
        (["-r", "x:90", "-o", "out.xyz"], "unsupported format"),
    ],
)
def test_usage_errors(tmp_path, args, needle):
    (src,) = sample(tmp_path, "bracket.stl")
    args = [a.replace("{src}", str(src)) for a in args]
    result = run("apply", src, *args)
    assert result.code in (2, 3), result.stderr
    assert needle in result.stderr
    assert result.stderr.count("\n") == 1


def test_stdin_needs_a_format_and_o_needs_one_input(tmp_path):
    src, other = sample(tmp_path, "bracket.stl", "bracket_ascii.stl")
    assert_one_error_line(run("apply", "-", "-r", "x:90", "-o", "-", input=src.read_bytes()), 2)
    assert_one_error_line(run("apply", src, other, "-r", "x:90", "-o", tmp_path / "o.stl"), 2)


def test_in_place_is_atomic_and_rotates(tmp_path):
    (src,) = sample(tmp_path, "bracket.stl")
    expected = tmp_path / "expected.stl"
    assert run("apply", src, "-r", "y:90", "-o", expected).code == 0
    result = run("apply", src, "-r", "y:90", "--in-place")
    assert result.code == 0, result.stderr
    assert src.read_bytes() == expected.read_bytes()
    assert not [p for p in src.parent.iterdir() if p.name.startswith(".rotcli-")]


def test_out_dir_with_jobs_equals_one_by_one(tmp_path):
    names = ["bracket.stl", "bracket_ascii.stl", "bracket.obj", "bracket.glb", "bracket.gltf"]
    inputs = sample(tmp_path, *names)
    parallel = tmp_path / "parallel"
    result = run("apply", *inputs, "-r", "z:30", "-r", "x:-90", "--out-dir", parallel, "--jobs", "2", "--json")
    assert result.code == 0, result.stderr
    records = [json.loads(line) for line in result.stdout.splitlines()]
    assert [r["input"] for r in records] == [str(p) for p in inputs]
    for src in inputs:
        single = tmp_path / "single" / src.name
        assert run("apply", src, "-r", "z:30", "-r", "x:-90", "-o", single).code == 0
        assert (parallel / src.name).read_bytes() == single.read_bytes(), src.name
    # Companions travel with outputs in another folder.
    assert (parallel / "bracket.mtl").read_bytes() == (tmp_path / "in" / "bracket.mtl").read_bytes()
    assert (parallel / "textures" / "checker.png").exists()
    assert (parallel / "bracket.bin").read_bytes() == (tmp_path / "in" / "bracket.bin").read_bytes()


def test_json_record_fields(tmp_path):
    (src,) = sample(tmp_path, "bracket.glb")
    result = run("apply", src, "-r", "y:90", "--pivot", "center", "-o", tmp_path / "o.glb", "--json")
    assert result.code == 0, result.stderr
    record = json.loads(result.stdout)
    assert record["mode"] == "node" and record["format"] == "glb" and record["path"] == "native"
    m = np.array(record["matrix"])
    # Pivot = world bounding-box centre (1.5, 1, 1): it stays put.
    np.testing.assert_allclose(m @ [1.5, 1.0, 1.0, 1.0], [1.5, 1.0, 1.0, 1.0], atol=1e-15)
    assert record["counts"]["vertices"] == 60
    assert record["seconds"] >= 0


def test_dry_run_writes_nothing(tmp_path):
    (src,) = sample(tmp_path, "bracket.obj")
    out = tmp_path / "never" / "o.obj"
    text = run("apply", src, "-r", "y:90", "-o", out, "--dry-run")
    assert text.code == 0, text.stderr
    assert "0 0 1 0" in text.stdout and str(out) in text.stdout
    data = run("apply", src, "-r", "y:90", "-o", out, "--dry-run", "--json")
    assert json.loads(data.stdout)["matrix"][0] == [0, 0, 1, 0]
    assert not out.parent.exists()


def test_cross_format_reports_losses_and_strict_fails(tmp_path):
    (src,) = sample(tmp_path, "bracket.obj")
    out = tmp_path / "o.stl"
    result = run("apply", src, "-r", "x:90", "-o", out)
    assert result.code == 0, result.stderr
    assert "rotcli: warning:" in result.stderr
    strict_out = tmp_path / "strict.stl"
    strict = run("apply", src, "-r", "x:90", "-o", strict_out, "--strict")
    assert strict.code == 3
    assert "--strict" in strict.stderr
    assert not strict_out.exists()


def test_mode_node_is_refused_for_stl(tmp_path):
    (src,) = sample(tmp_path, "bracket.stl")
    result = run("apply", src, "-r", "x:90", "-o", tmp_path / "o.stl", "--mode", "node")
    assert_one_error_line(result, 2)


def test_check_passes_on_good_output(tmp_path):
    for name in ("bracket.stl", "bracket_ascii.stl", "bracket.obj", "bracket.glb", "bracket.gltf"):
        (src,) = sample(tmp_path, name)
        for extra in ([["--mode", "bake"]] if name.endswith(("glb", "gltf")) else []) + [[]]:
            result = run(
                "apply",
                src,
                "-r",
                "euler:zyx:10,20,30",
                "--pivot",
                "centroid",
                "-o",
                tmp_path / "out" / name,
                "--check",
                "--json",
                *extra,
            )
            assert result.code == 0, (name, result.stderr)
            assert json.loads(result.stdout)["check"]["passed"] is True


def test_apply_render_writes_the_same_picture_as_render(tmp_path, gl):
    (src,) = sample(tmp_path, "bracket.glb")
    picture = tmp_path / "apply.png"
    result = run("apply", src, "-r", "y:90", "--pivot", "center", "-o", tmp_path / "o.glb", "--render", picture)
    assert result.code == 0, result.stderr
    direct = tmp_path / "render.png"
    assert run("render", src, "-r", "y:90", "--pivot", "center", "-o", direct).code == 0
    assert picture.read_bytes() == direct.read_bytes()
    assert_one_error_line(run("apply", src, src, "-r", "y:90", "--out-dir", tmp_path / "d", "--render", picture), 2)


def test_apply_render_over_many_inputs_names_each_picture(tmp_path, gl):
    sources = [sample(tmp_path, name)[0] for name in ("bracket.stl", "bracket.obj", "bracket_zup.stl")]
    result = run(
        "apply",
        *sources,
        "-r",
        "y:90",
        "--pivot",
        "center",
        "--out-dir",
        tmp_path / "o",
        "--render",
        tmp_path / "pics" / "{stem}-{ext}.png",
    )
    assert result.code == 0, result.stderr
    for src in sources:
        direct = tmp_path / f"direct-{src.name}.png"
        assert run("render", src, "-r", "y:90", "--pivot", "center", "-o", direct).code == 0
        assert (tmp_path / "pics" / f"{src.stem}-{src.suffix[1:]}.png").read_bytes() == direct.read_bytes()
    # one name for several pictures is refused before anything is written
    clash = run("apply", *sources, "-r", "y:90", "--out-dir", tmp_path / "p", "--render", tmp_path / "one.png")
    assert_one_error_line(clash, 2)
    assert "{stem}" in clash.stderr and not (tmp_path / "p").exists() and not (tmp_path / "one.png").exists()


def test_stdout_output_with_companions_warns(tmp_path):
    (src,) = sample(tmp_path, "bracket.gltf")
    result = run("apply", src, "-r", "x:90", "-o", "-")
    assert result.code == 0, result.stderr
    assert result.stderr.startswith("rotcli: warning:")
    assert "bracket.bin" in result.stderr and "textures/checker.png" in result.stderr
    assert b'"uri": "bracket.bin"' in result.stdout_bytes


def test_progress_bar_on_a_terminal_only(tmp_path):
    import os
    import pty
    import subprocess
    import sys

    inputs = sample(tmp_path, "bracket.stl", "bracket_ascii.stl", "bracket.obj")
    args = [sys.executable, "-m", "rotcli", "apply", *map(str, inputs), "-r", "x:90", "--out-dir", str(tmp_path / "o")]
    leader, follower = pty.openpty()
    done = subprocess.run(args, stderr=follower, stdout=subprocess.DEVNULL, timeout=120)
    os.close(follower)
    shown = os.read(leader, 65536).decode(errors="replace")
    os.close(leader)
    assert done.returncode == 0
    assert "rotating" in shown and "100%" in shown
    piped = subprocess.run(args, capture_output=True, timeout=120)
    assert piped.returncode == 0 and piped.stderr == b""
