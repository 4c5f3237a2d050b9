"""Short fuzzing runs (part of ``make test``; ``make fuzz`` runs the long ones).

- ``render``: every corpus file and a seeded set of small mutants, each in one
  ``render --out-dir --jobs 2`` batch: one record per input, exit 0 or 3,
  every error one ``rotcli: error:`` line, never 70 (issue 19, item 7).
- The spec language: any string given to ``rotcli matrix`` / ``explain`` exits
  0 or 2 with no traceback (hypothesis: arbitrary text and spec-shaped text).
- The STL, OBJ and GLB readers: seeded mutation fuzzing (bit flips,
  interesting values, truncations, insertions, splices of corpus files, JSON
  edits with the GLB rebuilt) through the native readers in every mode and the
  checks that guard trimesh; only :class:`rotcli.errors.RotcliError` may come
  out. A sample of the mutants also goes through the CLI (``apply``, ``info``)
  and must exit 0 or 3 with at most one error line.

``ROTCLI_FUZZ_SECONDS`` sets the time per mesh target (default 8 s, so the
whole file runs in about a minute); ``ROTCLI_FUZZ_SEED`` the seed.
"""

import importlib.util
import json
import os
import random
import subprocess
import sys
import time

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from conftest import CORPUS, REPO, corpus_files, run

SECONDS = float(os.environ.get("ROTCLI_FUZZ_SECONDS", "8"))
SEED = int(os.environ.get("ROTCLI_FUZZ_SEED", "0"))


def _load_runner():
    spec = importlib.util.spec_from_file_location("run_fuzz", REPO / "fuzz" / "run_fuzz.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


fuzz = _load_runner()

# --------------------------------------------------------------------------- spec language

_WORDS = [
    "x",
    "y",
    "z",
    "axis",
    "euler",
    "quat",
    "quat-xyzw",
    "rotvec",
    "matrix",
    "align",
    "zup-to-yup",
    "yup-to-zup",
    "XYZ",
    "zyx",
    "ZXZ",
    "xyw",
    "deg",
    "rad",
    "turn",
    "°",
    "nan",
    "inf",
    "-inf",
    "1e999",
    "1e-400",
    "0",
    "-0",
    "90",
    "1.5",
    ".5",
    "5.",
    "+3",
    "1_0",
    "0x1",
]
_SEPARATORS = [":", ",", " ", "", "::", ",,"]

spec_shaped = st.lists(
    st.one_of(
        st.sampled_from(_WORDS),
        st.sampled_from(_SEPARATORS),
        st.floats(allow_nan=True, allow_infinity=True).map(repr),
        st.integers(-(10**30), 10**30).map(str),
        st.text(max_size=3),
    ),
    max_size=14,
).map("".join)

_SETTINGS = settings(
    max_examples=500, deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.too_slow]
)


def assert_spec_outcome(result, text):
    context = f"{text!r}: exit {result.code}\n{result.stderr}"
    assert result.code in (0, 2), context
    assert "Traceback" not in result.stderr and "internal error" not in result.stderr, context
    if result.code == 2:
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("rotcli: error: "), context


@_SETTINGS
@given(st.one_of(st.text(), spec_shaped))
def test_matrix_accepts_or_refuses_any_spec(text):
    result = run("matrix", "--", text)
    assert_spec_outcome(result, text)
    if result.code == 0:
        rows = result.stdout.strip().splitlines()
        assert len(rows) == 4 and all(len(row.split()) == 4 for row in rows), result.stdout


@_SETTINGS
@given(spec_shaped, spec_shaped)
def test_explain_and_composition_accept_or_refuse_any_spec(first, second):
    assert_spec_outcome(run("explain", "--json", "--", first, second), (first, second))


@settings(_SETTINGS, max_examples=150)
@given(st.one_of(st.text(max_size=40), spec_shaped))
def test_apply_dry_run_accepts_or_refuses_any_spec(text):
    result = run("apply", REPO / "sample_meshes" / "bracket.stl", "-r", text, "--dry-run")
    assert_spec_outcome(result, text)
    assert (result.code == 0) == bool(result.stdout), result.stdout


# --------------------------------------------------------------------------- mesh readers


@pytest.mark.parametrize("target", ["stl", "obj", "glb", "draco", "meshopt"])
def test_mutated_files_raise_only_input_errors(tmp_path, target):
    tried, failures = fuzz.fuzz_target(target, SECONDS, seed=SEED, save=False, folder=tmp_path)
    assert tried > 50, f"only {tried} inputs in {SECONDS} s"
    assert not failures, f"{len(failures)} of {tried} inputs failed, e.g. {failures[:3]}"


def test_fuzz_runner_reports_and_saves_failures(tmp_path, monkeypatch):
    """The long runner counts inputs, flags non-RotcliError exceptions and saves the input."""
    monkeypatch.setattr(fuzz, "CRASHES", tmp_path / "crashes")

    def broken(text):
        raise KeyError("planted bug")

    monkeypatch.setattr(fuzz, "exercise_spec", broken)
    tried, failures = fuzz.fuzz_target("spec", 5, seed=1, max_inputs=3, folder=tmp_path)
    assert tried == 3 and len(failures) == 3
    assert all("KeyError" in problem for _, problem in failures)
    saved = sorted(p.name for p in (tmp_path / "crashes" / "spec").iterdir())
    assert len(saved) == 2 * len({d for d, _ in failures})


@pytest.mark.parametrize("target, ext", [("stl", ".stl"), ("obj", ".obj"), ("glb", ".glb")])
def test_mutated_files_through_the_cli(tmp_path, target, ext):
    """A sample of mutants: exit 0 or 3, at most one error line, never an internal error."""
    rng = random.Random(SEED + 17)
    pool = fuzz.seeds(target)
    for k in range(12):
        path = tmp_path / f"m{k}{ext}"
        path.write_bytes(fuzz.mutate(rng, rng.choice(pool), pool, target))
        for argv in (["apply", path, "-r", "x:90", "--mode", "bake", "-o", tmp_path / f"o{k}{ext}"], ["info", path]):
            result = run(*argv)
            context = f"{argv[0]} of mutant {k}: exit {result.code}\n{result.stderr}"
            assert result.code in (0, 3), context
            assert "Traceback" not in result.stderr and "internal error" not in result.stderr, context
            errors = [line for line in result.stderr.splitlines() if not line.startswith("rotcli: warning: ")]
            assert len(errors) == (result.code != 0), context
    assert not list(tmp_path.glob(".rotcli-*"))


@pytest.mark.parametrize("target", ["draco", "meshopt"])
def test_mutated_compressed_files_through_the_installed_cli(tmp_path, target):
    """Truncated, bit-flipped and lying Draco/meshopt streams through ``rotcli info`` and ``apply --check``.

    Each mutant runs in its own process of the installed rotcli: exit 0, 1 or 3
    (never 70, never a signal), at most one error line, the process tree's peak
    RSS under :data:`test_hostile_compressed.PEAK_MIB` and each run within its
    time bound. Mutants are made for ``ROTCLI_FUZZ_SECONDS`` (at least 6).
    """
    from test_hostile_compressed import PEAK_MIB, rotcli_measured

    rng = random.Random(SEED + 29)
    pool = fuzz.seeds(target)
    deadline = time.monotonic() + SECONDS
    lied = 0
    for k in range(40):
        if k >= 6 and time.monotonic() > deadline:
            break
        data = fuzz.mutate_compressed(rng, rng.choice(pool), target)
        assert data is not None
        path = tmp_path / f"m{k}.glb"
        path.write_bytes(data)
        out = tmp_path / f"o{k}.glb"
        for argv in (["info", path], ["apply", path, "-r", "x:90", "--check", "-o", out]):
            code, stderr, peak, seconds = rotcli_measured(*argv, timeout=30)
            context = f"{argv[0]} of {target} mutant {k}: exit {code}, {peak:.0f} MiB, {seconds:.1f} s\n{stderr}"
            assert code in (0, 1, 3), context
            assert "Traceback" not in stderr and "internal error" not in stderr, context
            errors = [line for line in stderr.splitlines() if not line.startswith("rotcli: warning: ")]
            assert len(errors) == (code != 0) and all(e.startswith("rotcli: error: ") for e in errors), context
            assert peak < PEAK_MIB, context
            lied += code == 3
    assert lied, "no mutant was refused: the mutations do not reach the decoders"
    assert not list(tmp_path.glob(".rotcli-*"))


# --------------------------------------------------------------------------- render

#: Mutants per format (stl, obj, glb) for the render target, from seeds of at most RENDER_SEED_BYTES.
RENDER_MUTANTS = 10
RENDER_SEED_BYTES = 16 * 1024
#: What render can draw (ply and gltf+bin as well as the fuzzed formats).
RENDER_PATTERNS = ("*.stl", "*.STL", "*.obj", "*.glb", "*.gltf", "*.ply")


def assert_render_batch(tmp_path, inputs):
    """Render ``inputs`` in one ``--out-dir --jobs 2`` batch: never 70 or a traceback, one record per input."""
    out, report = tmp_path / "out", tmp_path / "report"
    command = [sys.executable, "-m", "rotcli", "render", *map(str, inputs), "--size", "32", "--name",
               "{index}-{stem}.png", "--out-dir", str(out), "--jobs", "2", "--report", str(report)]  # fmt: skip
    result = subprocess.run(command, capture_output=True, text=True, timeout=300)
    context = f"exit {result.returncode}\n{result.stderr[-4000:]}"
    assert result.returncode in (0, 3), context
    assert "Traceback" not in result.stderr and "internal error" not in result.stderr, context
    records = json.loads((report / "report.json").read_text())["records"]
    assert [r["input"] for r in records] == [str(p) for p in inputs], context
    for record in records:
        assert record["exit_code"] in (0, 3), record
        if record["status"] == "rendered":
            assert os.path.isfile(record["image"]), record
        else:
            assert record["status"] == "error" and record["error"] == "InputError", record
            assert record["image"] is None and "\n" not in record["message"], record
    lines = [line for line in result.stderr.splitlines() if not line.startswith("rotcli: warning: ")]
    errors = [f"rotcli: error: {r['message']}" for r in records if r["status"] == "error"]
    assert lines[:-1] == errors, context  # every error is one line, in input order
    assert lines[-1].startswith(f"rotcli: {len(inputs)} pictures: "), context
    return records


def test_every_corpus_file_renders_or_is_one_input_error(tmp_path):
    found = [CORPUS / f for pattern in RENDER_PATTERNS for f in corpus_files(f"**/{pattern}")]
    if not found:
        pytest.skip(f"corpus folder {CORPUS} is absent or holds no mesh files")
    records = assert_render_batch(tmp_path, sorted(set(found)))
    assert sum(r["status"] == "rendered" for r in records) > len(records) / 2  # not a batch of refusals


def test_mutated_small_files_render_or_are_one_input_error(tmp_path):
    rng = random.Random(SEED + 29)
    inputs = []
    for fmt in ("stl", "obj", "glb"):
        pool = [data for data in fuzz.seeds(fmt) if len(data) <= RENDER_SEED_BYTES]
        for k in range(RENDER_MUTANTS):
            path = tmp_path / "mutants" / f"{fmt}{k}.{fmt}"
            path.parent.mkdir(exist_ok=True)
            path.write_bytes(fuzz.mutate(rng, rng.choice(pool), pool, fmt))
            inputs.append(path)
    assert_render_batch(tmp_path, inputs)


# regressions the render target found: pyrender refused the camera (exit 70) or drew an empty picture


def _triangle(path, size):
    path.write_text(f"v 0 0 0\nv {size!r} 0 0\nv 0 {size!r} 0\nf 1 2 3\n")
    return path


@pytest.mark.parametrize("size", [1e-300, 1e-38, 1e300, 1e38])
def test_render_refuses_geometry_outside_gl_float_range(gl, tmp_path, size):
    """A triangle 1e-300 across fitted zfar == 0 (pyrender ValueError, exit 70); 1e300 drew only the background."""
    from conftest import assert_one_error_line

    result = run("render", _triangle(tmp_path / "t.obj", size), "--size", "32", "-o", tmp_path / "t.png")
    assert_one_error_line(result, 3)
    assert "outside what OpenGL's 32-bit floats can draw" in result.stderr
    assert not (tmp_path / "t.png").exists()


@pytest.mark.parametrize("size", [3e-38, 1e-3, 1e37])
def test_render_draws_geometry_inside_gl_float_range(gl, tmp_path, size):
    from rotcli.ops.render import images

    out = tmp_path / "t.png"
    result = run("render", _triangle(tmp_path / "t.obj", size), "--size", "32", "--no-labels", "-o", out)
    assert result.code == 0, result.stderr
    assert (abs(images.read_rgb(out) - 1.0).sum(axis=-1) > 0.01).sum() > 50  # the triangle, not only background


def test_render_refuses_a_recorded_camera_gl_cannot_use(gl, tmp_path):
    """A hash library (or baseline) camera with zfar 0 made pyrender raise ValueError (exit 70)."""
    from conftest import assert_one_error_line
    from rotcli.ops.golden import hash_library

    mesh, library = REPO / "sample_meshes" / "bracket.stl", tmp_path / "hashes.json"
    picture = ["--size", "32", "-o", tmp_path / "b.png", "--hash-library", library]
    assert run("render", mesh, *picture, "--update-golden=missing").code == 0
    entries = hash_library.load(library)
    entries["b.png"]["camera"]["zfar"] = 0.0
    library.write_bytes(hash_library.dumps(entries))
    result = run("render", mesh, *picture)
    assert_one_error_line(result, 3)
    assert "with the recorded camera" in result.stderr and "OpenGL cannot use it" in result.stderr
