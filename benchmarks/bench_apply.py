"""Time ``rotcli apply -r x:90`` on big meshes against lower bounds and peer tools.

Every command runs as a child process, interleaved with the others of the
run (round-robin over the repeats), so drift in machine load hits them all
alike. Wall time is measured around ``subprocess.Popen`` … ``os.wait4``; peak
memory is the child's ``ru_maxrss`` from ``os.wait4`` (KiB on Linux). The
table reports the median (and min/max) of the repeats, peak RSS, the size of
what was written, and a goals table with ratios and PASS/MISS against the
targets of issues 7 and 14. Nothing here asserts: it only measures.

Rows (see benchmarks/README.md):

* ``rotcli apply IN -r x:90 -o OUT`` per format (binary STL, ASCII STL, OBJ
  with normals, GLB in ``--mode node`` and ``--mode bake``), the rotcli next to
  ``sys.executable``, and binary STL once more with ``--fsync`` (what the
  flush to disk costs; the other rows, like the bounds and peers, do not flush);
* raw numpy lower bounds (read, one float32 matmul on a contiguous copy,
  write; BLAS on one thread) for binary STL and GLB bake, as small inline
  scripts;
* ``admesh -c`` (STL) and ``assimp export`` (all four; load + write only,
  assimp cannot rotate) when installed, otherwise a note;
* a plain trimesh load (``process=False``) - ``apply_transform`` - export script;
* GLB node mode against the floor of issue 14: ``rotcli matrix x:90`` and a ``cp``
  of the file as one shell command, on the 31 MB GLB and on a 315 MB GLB of ten
  copies of it (group ``glbbig``);
* start-up on a 10 KB STL against ``python -c "import numpy"``;
* 200 small files with ``--jobs 1`` and ``--jobs 2``;
* binary STL peak RSS on a 5.24M-triangle file (``subdivisions=9``);
* OBJ peak RSS and time on 18 copies of the OBJ in one file (about 2 GB at
  the default size; generated for the run and deleted after it), against the
  OBJ row's time scaled by the sizes.

The meshes are cached in ``$ROTCLI_BENCH_CACHE`` or ``~/.cache/rotcli-bench``
(see gen_meshes.py); outputs are written there too and removed after each run.

Usage::

    python benchmarks/bench_apply.py [--quick] [--repeats N] [--only stl,stla,obj,glb,glbbig,big,bigobj,small,batch]
                                     [--json PATH] [--timeout S] [--keep-openblas-env]
"""

import argparse
import json
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import gen_meshes

GROUPS = ("stl", "stla", "obj", "glb", "glbbig", "big", "bigobj", "small", "batch")
#: Copies of the OBJ in the ``bigobj`` file: about 2 GB at the default size (issue 14).
BIG_OBJ_COPIES = 18
#: Variables some hosts set for old OpenBLAS builds; they slow a current numpy.
OPENBLAS_VARS = ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE")

#: x:90 as a 3x3, shared by the inline scripts (exact entries, no 6e-17 noise).
_MATRIX = "[[1, 0, 0], [0, 0, -1], [0, 1, 0]]"

#: Prologue of both bounds: a one-thread BLAS. A (n,3) @ (3,3) product is
#: memory-bound; OpenBLAS's threads only add stalls (2-5x on a busy 2-core host).
_ONE_THREAD = "import os\nos.environ['OPENBLAS_NUM_THREADS'] = '1'\n"

#: Binary STL bound: read, view records, one contiguous (4n,3) @ R.T, write.
NUMPY_STL = (
    _ONE_THREAD
    + f"""
import sys, numpy as np
src, dst = sys.argv[1:3]
r = np.array({_MATRIX}, dtype=np.float32)
data = np.fromfile(src, dtype=np.uint8)
n = int(data[80:84].view('<u4')[0])
records = data[84:84 + 50 * n].reshape(n, 50)
xyz = np.ascontiguousarray(records[:, :48]).view('<f4').reshape(4 * n, 3)
records[:, :48] = (xyz @ r.T).view(np.uint8).reshape(n, 48)
data.tofile(dst)
"""
)

#: GLB bake bound: rotate every POSITION/NORMAL byte range once, update POSITION min/max, write.
NUMPY_GLB = (
    _ONE_THREAD
    + f"""
import sys, json, struct, numpy as np
src, dst = sys.argv[1:3]
r = np.array({_MATRIX}, dtype=np.float32)
data = np.fromfile(src, dtype=np.uint8)
json_len = struct.unpack_from('<I', data, 12)[0]
doc = json.loads(data[20:20 + json_len].tobytes())
bin_start = 20 + json_len + 8
done = set()
for mesh in doc['meshes']:
    for prim in mesh['primitives']:
        for name in ('POSITION', 'NORMAL'):
            if name not in prim['attributes']:
                continue
            acc = doc['accessors'][prim['attributes'][name]]
            view = doc['bufferViews'][acc['bufferView']]
            start = bin_start + view.get('byteOffset', 0) + acc.get('byteOffset', 0)
            stride = view.get('byteStride', 12)
            count = acc['count']
            key = (start, stride, count)
            if key not in done:
                done.add(key)
                rows = data[start:start + stride * count].reshape(count, stride) if stride != 12 else None
                if rows is None:
                    xyz = data[start:start + 12 * count].view('<f4').reshape(count, 3)
                    xyz[...] = xyz @ r.T
                else:
                    xyz = np.ascontiguousarray(rows[:, :12]).view('<f4').reshape(count, 3)
                    xyz = xyz @ r.T
                    rows[:, :12] = xyz.view(np.uint8).reshape(count, 12)
            if name == 'POSITION':
                xyz = np.ndarray((count, 3), '<f4', data, start, (stride, 4))
                acc['min'] = xyz.min(axis=0).tolist()
                acc['max'] = xyz.max(axis=0).tolist()
text = json.dumps(doc, separators=(',', ':')).encode()
text += b' ' * (-len(text) % 4)
rest = data[20 + json_len:]
with open(dst, 'wb') as out:
    out.write(struct.pack('<III', 0x46546C67, 2, 12 + 8 + len(text) + len(rest)))
    out.write(struct.pack('<II', len(text), 0x4E4F534A))
    out.write(text)
    rest.tofile(out)
"""
)

#: The least any Python CLI built on click can do for ``--mode node``: start,
#: import click, read the GLB, add a root node to its JSON, write the file (no
#: numpy, no checks, no atomic rename). What the node-mode goal is held against.
CLICK_NODE_FLOOR = """
import sys, json, struct, click
src, dst = sys.argv[1:3]
with open(src, 'rb') as f:
    data = f.read()
size = struct.unpack_from('<I', data, 12)[0]
doc = json.loads(data[20:20 + size])
x90 = [1, 0, 0, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 0, 0, 1]
doc['nodes'].append({'matrix': x90, 'children': doc['scenes'][0]['nodes']})
doc['scenes'][0]['nodes'] = [len(doc['nodes']) - 1]
text = json.dumps(doc, separators=(',', ':')).encode()
text += b' ' * (-len(text) % 4)
rest = memoryview(data)[20 + size:]
with open(dst, 'wb') as out:
    out.write(struct.pack('<III', 0x46546C67, 2, 20 + len(text) + len(rest)))
    out.write(struct.pack('<II', len(text), 0x4E4F534A))
    out.write(text)
    out.write(rest)
"""

#: Plain trimesh script: load without processing, bake the rotation into every geometry, export.
TRIMESH = f"""
import sys, numpy as np, trimesh
src, dst, kind = sys.argv[1:4]
m = np.eye(4)
m[:3, :3] = {_MATRIX}
loaded = trimesh.load(src, process=False)
geometries = loaded.geometry.values() if isinstance(loaded, trimesh.Scene) else [loaded]
for geometry in geometries:
    geometry.apply_transform(m)
if kind == 'stla':
    loaded.export(dst, file_type='stl_ascii')
elif kind == 'obj':
    loaded.export(dst, include_normals=True)
else:
    loaded.export(dst)
"""


@dataclass
class Case:
    """One timed command.

    Attributes
    ----------
    group : str
        A value of :data:`GROUPS`.
    key : str
        Unique short name, used by the goals.
    label : str
        What the table shows.
    argv : list of str or None
        The command, or ``None`` when it cannot run here (``note`` says why).
    output : pathlib.Path or None
        A file or folder the command writes, removed after each run.
    """

    group: str
    key: str
    label: str
    argv: list | None
    output: Path | None = None
    note: str = ""
    times: list = field(default_factory=list)
    rss_kib: list = field(default_factory=list)
    out_bytes: int = 0
    error: str = ""

    @property
    def ok(self):
        return self.argv is not None and not self.error and bool(self.times)

    @property
    def median(self):
        return statistics.median(self.times)


def rotcli_path():
    """The console script of the interpreter running this file."""
    found = shutil.which("rotcli", path=os.path.dirname(sys.executable))
    if not found:
        raise SystemExit(f"no rotcli next to {sys.executable}: install rotcli into this environment first")
    return found


def _peer(name):
    return shutil.which(name)


def build_cases(groups, level, big_level, work):
    """The cases of the selected groups (generating the meshes they need)."""
    rotcli = rotcli_path()
    py = sys.executable
    out = work / "out"
    out.mkdir(parents=True, exist_ok=True)
    kinds = [g for g in ("stl", "stla", "obj", "glb") if g in groups]
    generate(work, kinds, [level] if kinds else [], small="small" in groups, batch="batch" in groups)
    if "big" in groups:
        generate(work, ["stl"], [big_level])
    if "glbbig" in groups:
        generate(work, ["glb"], [level], glb_copies=gen_meshes.GLB_COPIES)
    if "bigobj" in groups:
        generate(work, ["obj"], [level], big_obj=big_obj_path(work, level))
    meshes = {kind: gen_meshes.mesh_path(kind, level, work) for kind in kinds}
    admesh, assimp = _peer("admesh"), _peer("assimp")
    cases = []

    def add(group, key, label, argv, output=None, note=""):
        cases.append(Case(group, key, label, argv, output, note))

    def missing(tool):
        return f"{tool} not installed (apt-get install {'admesh' if tool == 'admesh' else 'assimp-utils'})"

    for kind in kinds:
        src = meshes[kind]
        dst = out / f"{kind}-out{src.suffix}"
        modes = ("node", "bake") if kind == "glb" else (None,)
        for mode in modes:
            argv = [rotcli, "apply", str(src), "-r", "x:90", "-o", str(dst)] + (["--mode", mode] if mode else [])
            suffix = f" --mode {mode}" if mode else ""
            add(kind, f"{kind}:rotcli{'-' + mode if mode else ''}", f"rotcli apply{suffix}", argv, dst)
        if kind == "stl":
            argv = [rotcli, "apply", str(src), "-r", "x:90", "-o", str(dst), "--fsync"]
            add(kind, "stl:rotcli-fsync", "rotcli apply --fsync", argv, dst)
            add(kind, "stl:numpy", "raw numpy bound", [py, "-c", NUMPY_STL, str(src), str(dst)], dst)
        if kind == "glb":
            add(kind, "glb:numpy", "raw numpy bake bound", [py, "-c", NUMPY_GLB, str(src), str(dst)], dst)
            add(
                kind,
                "glb:floor",
                "floor: python + click + JSON edit + copy",
                [py, "-c", CLICK_NODE_FLOOR, str(src), str(dst)],
                dst,
            )
            add(kind, "glb:cp-floor", "rotcli matrix x:90 + cp (one shell)", _matrix_and_cp(rotcli, src, dst), dst)
        if kind in ("stl", "stla"):
            flag = "-b" if kind == "stl" else "-a"
            argv = [admesh, "-c", "--x-rotate=90", flag, str(dst), str(src)] if admesh else None
            add(
                kind,
                f"{kind}:admesh",
                f"admesh -c --x-rotate=90 {flag}",
                argv,
                dst,
                "" if admesh else missing("admesh"),
            )
        fmt = {"stl": "stlb", "stla": "stl", "obj": "obj", "glb": "glb2"}[kind]
        argv = [assimp, "export", str(src), str(dst), f"-f{fmt}"] if assimp else None
        add(
            kind,
            f"{kind}:assimp",
            f"assimp export -f{fmt} (no rotation)",
            argv,
            dst,
            "" if assimp else missing("assimp"),
        )
        add(kind, f"{kind}:trimesh", "trimesh load-rotate-export", [py, "-c", TRIMESH, str(src), str(dst), kind], dst)

    if "glbbig" in groups:
        src = gen_meshes.glb_copies_path(level, folder=work)
        dst = out / "glbbig-out.glb"
        argv = [rotcli, "apply", str(src), "-r", "x:90", "-o", str(dst), "--mode", "node"]
        add("glbbig", "glbbig:rotcli-node", "rotcli apply --mode node", argv, dst)
        add("glbbig", "glbbig:cp-floor", "rotcli matrix x:90 + cp (one shell)", _matrix_and_cp(rotcli, src, dst), dst)

    if "big" in groups:
        src = gen_meshes.mesh_path("stl", big_level, work)
        dst = out / "big-out.stl"
        add("big", "big:rotcli", "rotcli apply", [rotcli, "apply", str(src), "-r", "x:90", "-o", str(dst)], dst)
        add("big", "big:numpy", "raw numpy bound", [py, "-c", NUMPY_STL, str(src), str(dst)], dst)
        argv = [admesh, "-c", "--x-rotate=90", "-b", str(dst), str(src)] if admesh else None
        add("big", "big:admesh", "admesh -c --x-rotate=90 -b", argv, dst, "" if admesh else missing("admesh"))

    if "bigobj" in groups:
        src = big_obj_path(work, level)
        dst = out / "bigobj-out.obj"
        add("bigobj", "bigobj:rotcli", "rotcli apply", [rotcli, "apply", str(src), "-r", "x:90", "-o", str(dst)], dst)

    if "small" in groups:
        src = work / "small-10k.stl"
        dst = out / "small-out.stl"
        add(
            "small",
            "small:rotcli",
            "rotcli apply (10 KB STL)",
            [rotcli, "apply", str(src), "-r", "x:90", "-o", str(dst)],
            dst,
        )
        add("small", "small:numpy", "python -c 'import numpy'", [py, "-c", "import numpy"])

    if "batch" in groups:
        files = [str(p) for p in gen_meshes.batch_paths(work / "batch")]
        for jobs in (1, 2):
            dst = out / f"batch-j{jobs}"
            argv = [rotcli, "apply", *files, "-r", "x:90", "--out-dir", str(dst), "--jobs", str(jobs)]
            add("batch", f"batch:j{jobs}", f"rotcli apply 200 files --jobs {jobs}", argv, dst)
    return cases


def _matrix_and_cp(rotcli, src, dst):
    """The node-mode floor of issue 14: one rotcli start-up and a copy of the file, as one shell command."""
    return ["sh", "-c", 'exec >/dev/null; "$0" matrix x:90 && cp "$1" "$2"', rotcli, str(src), str(dst)]


def big_obj_path(work, level):
    """The ``bigobj`` file: :data:`BIG_OBJ_COPIES` copies of the OBJ of ``level`` (deleted after the run)."""
    return Path(work) / f"ico{level}-normals-x{BIG_OBJ_COPIES}.obj"


def generate(work, kinds, levels, small=False, batch=False, glb_copies=None, big_obj=None):
    """Make the missing meshes in a child process, so this process stays small.

    A child's ``ru_maxrss`` starts at its parent's peak RSS (fork, then exec
    keeps the high-water mark), so the harness never imports numpy or trimesh.
    """
    argv = [sys.executable, str(Path(gen_meshes.__file__)), "--folder", str(work), "--kinds", ",".join(kinds) or "stl"]
    argv += [str(level) for level in levels]
    if small:
        argv += ["--small", str(work / "small-10k.stl")]
    if batch:
        argv += ["--batch", str(work / "batch")]
    if glb_copies:
        argv += ["--glb-copies", str(glb_copies)]
    if big_obj is not None and not big_obj.is_file():
        source = gen_meshes.mesh_path("obj", levels[0], work)
        argv += ["--repeat-obj", str(source), str(big_obj), str(BIG_OBJ_COPIES)]
    if levels or small or batch or glb_copies or big_obj is not None:
        subprocess.run(argv, check=True, stdout=subprocess.DEVNULL)


def run_once(case, env, timeout):
    """Run one case once; record time, peak RSS and output size (or the error)."""
    stderr_path = case.output.parent / ".stderr" if case.output else Path(os.devnull)
    with open(stderr_path, "wb") as stderr:
        start = time.perf_counter()
        proc = subprocess.Popen(case.argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=stderr, env=env)
        timer = threading.Timer(timeout, proc.kill)
        timer.start()
        _, status, usage = os.wait4(proc.pid, 0)
        elapsed = time.perf_counter() - start
        timer.cancel()
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        text = Path(stderr_path).read_text(errors="replace").strip().splitlines() if case.output else []
        reason = f"timed out after {timeout:g} s" if proc.returncode == -9 else f"exit {proc.returncode}"
        case.error = f"{reason}: {text[-1] if text else 'no message'}"[:160]
    else:
        case.times.append(elapsed)
        case.rss_kib.append(usage.ru_maxrss)
        case.out_bytes = _size(case.output)
    _remove(case.output)
    if case.output is not None:
        for stray in case.output.parent.glob(".rotcli-*"):  # temporaries of a killed run
            _remove(stray)


def _size(path):
    if path is None or not path.exists():
        return 0
    if path.is_dir():
        return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())
    return path.stat().st_size


def _remove(path):
    if path is None or not path.exists():
        return
    if path.is_dir():
        shutil.rmtree(path)
    else:
        path.unlink()


def child_env(keep_openblas):
    """The environment for every child: OpenBLAS overrides dropped together unless kept."""
    env = dict(os.environ)
    if not keep_openblas:
        for name in OPENBLAS_VARS:
            env.pop(name, None)
    return env


def measure(cases, repeats, small_repeats, env, timeout):
    """Interleave the runs: each round runs every still-working case once."""
    rounds = max(repeats, small_repeats if any(c.group == "small" for c in cases) else repeats)
    for index in range(rounds):
        for case in cases:
            if case.argv is None or case.error:
                continue
            wanted = small_repeats if case.group == "small" else repeats
            if index < wanted:
                run_once(case, env, timeout)
        print(f"[bench] round {index + 1}/{rounds} done", file=sys.stderr, flush=True)


def compile_rotcli():
    """Write rotcli's bytecode, as ``pip install`` does for an installed package.

    An editable checkout has none when ``PYTHONDONTWRITEBYTECODE`` is set (it
    is on this project's machines), and every child would then compile the
    modules it imports again (20-30 ms per start).
    """
    package = Path(__file__).resolve().parents[1] / "rotcli"
    subprocess.run([sys.executable, "-m", "compileall", "-q", str(package)], check=True, stdout=subprocess.DEVNULL)


def warm_inputs(paths):
    """Read each input once so the first timed run does not pay for the disk."""
    buffer = bytearray(1 << 20)  # small and reused: this process's peak RSS is every child's floor
    for path in paths:
        with open(path, "rb", buffering=0) as handle:
            while handle.readinto(buffer):
                pass


def goals(big_triangles):
    """(goal text, numerator key, denominator key or ``"rss"``, target, ``"le"``/``"ge"``) for issue 7."""
    return [
        ("binary STL: rotcli <= 1.2x raw numpy", "stl:rotcli", "stl:numpy", 1.2, "le"),
        ("binary STL: rotcli <= 0.7x admesh -c", "stl:rotcli", "stl:admesh", 0.7, "le"),
        ("binary STL: rotcli peak RSS <= 120 MiB", "stl:rotcli", "rss", 120, "le"),
        (f"binary STL {big_triangles / 1e6:.2f}M tri: rotcli peak RSS <= 120 MiB", "big:rotcli", "rss", 120, "le"),
        ("ASCII STL: rotcli <= 0.8x admesh -c", "stla:rotcli", "stla:admesh", 0.8, "le"),
        ("OBJ: rotcli <= 0.35x assimp export", "obj:rotcli", "obj:assimp", 0.35, "le"),
        ("OBJ: rotcli peak RSS <= 100 MiB", "obj:rotcli", "rss", 100, "le"),
        ("OBJ x18 (2 GB): rotcli peak RSS <= 150 MiB", "bigobj:rotcli", "rss", 150, "le"),
        ("OBJ x18 (2 GB): <= 1.1x the OBJ time scaled by size", "bigobj:rotcli", "obj:rotcli", 1.1, "linear"),
        ("GLB node: rotcli <= 0.6x raw numpy bake", "glb:rotcli-node", "glb:numpy", 0.6, "le"),
        ("GLB node: rotcli <= 1.3x rotcli matrix + cp (issue 14)", "glb:rotcli-node", "glb:cp-floor", 1.3, "le"),
        ("GLB node: rotcli peak RSS <= 40 MiB (issue 14)", "glb:rotcli-node", "rss", 40, "le"),
        (
            "GLB 315 MB node: rotcli <= 1.3x rotcli matrix + cp (issue 14)",
            "glbbig:rotcli-node",
            "glbbig:cp-floor",
            1.3,
            "le",
        ),
        ("GLB 315 MB node: rotcli peak RSS <= 40 MiB", "glbbig:rotcli-node", "rss", 40, "le"),
        ("GLB bake: rotcli <= 1.2x raw numpy bake", "glb:rotcli-bake", "glb:numpy", 1.2, "le"),
        ("10 KB STL: rotcli <= 2x python -c 'import numpy'", "small:rotcli", "small:numpy", 2.0, "le"),
        ("200 files: --jobs 2 >= 1.7x faster than --jobs 1", "batch:j1", "batch:j2", 1.7, "ge"),
    ]


def goal_rows(by_key, big_triangles):
    """The goals table's rows: text, rotcli value, reference value, ratio of medians, ratio of minima, verdict."""
    rows = []
    for text, num, den, target, how in goals(big_triangles):
        a = by_key.get(num)
        b = by_key.get(den) if den != "rss" else a
        if a is None or b is None:
            continue
        if not a.ok or not b.ok:
            why = next((c.note or c.error for c in (a, b) if not c.ok), "not measured")
            rows.append((text, "-", "-", "-", "-", f"SKIP ({why})"))
            continue
        if den == "rss":
            value = max(a.rss_kib) / 1024
            rows.append((text, f"{value:.0f} MiB", "-", "-", "-", _verdict(value, target, how)))
        elif how == "linear":  # against the reference's time scaled by the input sizes
            scale = _input_bytes(a) / _input_bytes(b)
            ratio, best = a.median / (b.median * scale), min(a.times) / (min(b.times) * scale)
            rows.append(
                (
                    text,
                    f"{a.median:.3f} s",
                    f"{b.median * scale:.3f} s",
                    f"{ratio:.2f}",
                    f"{best:.2f}",
                    _verdict(ratio, target, "le"),
                )
            )
        else:
            ratio, best = a.median / b.median, min(a.times) / min(b.times)
            rows.append(
                (
                    text,
                    f"{a.median:.3f} s",
                    f"{b.median:.3f} s",
                    f"{ratio:.2f}",
                    f"{best:.2f}",
                    _verdict(ratio, target, how),
                )
            )
    return rows


def _input_bytes(case):
    """Size of the input file of a ``rotcli apply IN …`` case."""
    return Path(case.argv[2]).stat().st_size


def _verdict(value, target, how):
    good = value <= target if how == "le" else value >= target
    return "PASS" if good else "MISS"


def print_report(cases, header, big_triangles):
    print("\n".join(header))
    print()
    groups_title = {
        "stl": "binary STL",
        "stla": "ASCII STL",
        "obj": "OBJ v+vn",
        "glb": "GLB",
        "glbbig": "GLB x10",
        "big": "binary STL (RSS check)",
        "bigobj": "OBJ x18",
        "small": "start-up",
        "batch": "batch",
    }
    width = max(len(c.label) for c in cases) + 2
    print(
        f"{'file':<38}{'command':<{width}}{'median s':>9}{'min s':>8}{'max s':>8}"
        f"{'peak MiB':>10}{'out MB':>9}{'x ref':>7}"
    )
    for group in GROUPS:
        members = [c for c in cases if c.group == group]
        if not members:
            continue
        ref = next((c for c in members if c.ok and ("numpy" in c.key)), None) or next(
            (c for c in members if c.ok), None
        )
        src = _source_of(members)
        title = f"{groups_title[group]} {src}"
        for index, case in enumerate(members):
            first = title if index == 0 else ""
            if not case.ok:
                print(f"{first:<38}{case.label:<{width}}  -- {case.note or case.error or 'not run'}")
                continue
            rel = case.median / ref.median if ref else float("nan")
            print(
                f"{first:<38}{case.label:<{width}}{case.median:>9.3f}{min(case.times):>8.3f}{max(case.times):>8.3f}"
                f"{max(case.rss_kib) / 1024:>10.0f}{case.out_bytes / 1e6:>9.1f}{rel:>7.2f}"
            )
    print("\n'x ref' = median / the group's raw numpy row (or its first row); 'out MB' = bytes written.\n")
    rows = goal_rows({c.key: c for c in cases}, big_triangles)
    if rows:
        wide = max(len(r[0]) for r in rows) + 2
        print(
            f"{'goal (issues 7, 14)':<{wide}}{'rotcli':>11}{'reference':>11}{'ratio':>7}{'of min':>8}"
            "  verdict (of medians)"
        )
        for text, a, b, ratio, best, verdict in rows:
            print(f"{text:<{wide}}{a:>11}{b:>11}{ratio:>7}{best:>8}  {verdict}")
        print(
            "\n'ratio' = rotcli median / reference median; 'of min' = the same with the fastest runs"
            " (steadier on a busy machine)."
        )
    for line in limit_lines({c.key: c for c in cases}):
        print(line)


def limit_lines(by_key):
    """What bounds the two goals that the start-up of Python itself decides (node mode, --jobs scaling)."""
    lines = []
    floor, bound = by_key.get("glb:floor"), by_key.get("glb:numpy")
    if floor and bound and floor.ok and bound.ok:
        lines.append(
            f"GLB node floor (python + import click + JSON edit + copy, no numpy): {floor.median:.3f} s"
            f" = {floor.median / bound.median:.2f}x the raw numpy bake bound (goal for rotcli: 0.6x)"
        )
    start, one, two = by_key.get("small:rotcli"), by_key.get("batch:j1"), by_key.get("batch:j2")
    if start and one and two and start.ok and one.ok and two.ok:
        serial = start.median  # one process start, imports and a tiny file: what no worker can share
        best = one.median / (serial + (one.median - serial) / 2)
        lines.append(
            f"--jobs 2 ceiling (Amdahl, with the serial start-up of one rotcli process, {serial:.3f} s):"
            f" {best:.2f}x; measured {one.median / two.median:.2f}x (goal 1.7x)"
        )
    return ["", *lines] if lines else []


def _source_of(members):
    """The size of the group's input(s), e.g. ``65.5 MB`` or ``200 files, 46.1 MB``."""
    for case in members:
        if case.argv and case.output is not None:
            files = [
                Path(a)
                for a in case.argv
                if a.startswith("/")
                and Path(a).suffix in (".stl", ".obj", ".glb")
                and Path(a).is_file()
                and Path(a) != case.output
            ]
            if not files:
                continue
            total = sum(p.stat().st_size for p in files)
            text = f"{total / 1e6:.1f} MB" if total >= 1e6 else f"{total / 1e3:.1f} KB"
            return f"{len(files)} files, {text}" if len(files) > 1 else text
    return ""


def header_lines(args, level, big_level, env):
    load = os.getloadavg()
    dropped = [name for name in OPENBLAS_VARS if name in os.environ and name not in env]
    kept = [name for name in OPENBLAS_VARS if name in env]
    blas = (
        f"dropped {', '.join(dropped)} for all children"
        if dropped
        else f"kept {', '.join(kept)}"
        if kept
        else "no OPENBLAS_CORETYPE/L2_SIZE set"
    )
    versions = []
    for tool, cmd in (("admesh", ["admesh", "--version"]), ("assimp", ["assimp", "version"])):
        if shutil.which(tool):
            text = subprocess.run(cmd, capture_output=True, text=True, check=False).stdout
            line = next((row for row in text.splitlines() if any(ch.isdigit() for ch in row)), "").strip()
            versions.append(f"{tool}: {line[:60]}")
        else:
            versions.append(f"{tool}: not installed")
    return [
        (
            f"rotcli apply benchmark: icosphere(subdivisions={level}) = {gen_meshes.triangle_count(level):,} triangles"
            f" (RSS check: subdivisions={big_level}, {gen_meshes.triangle_count(big_level):,})"
        ),
        (
            f"repeats: {args.repeats} (start-up rows: {max(args.repeats, 7)}), interleaved; medians of wall time;"
            " peak RSS from os.wait4 ru_maxrss"
        ),
        (
            f"machine: {platform.machine()}, {os.cpu_count()} CPUs, load average at start {load[0]:.2f};"
            f" Python {platform.python_version()}; OpenBLAS env: {blas}"
        ),
        "; ".join(versions),
    ]


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--quick", action="store_true", help="subdivisions=6 (81,920 triangles), RSS check at 7, 1 repeat"
    )
    parser.add_argument("--repeats", type=int, help="timed runs per command (default 3; 1 with --quick)")
    parser.add_argument("--only", help="comma-separated groups: " + ",".join(GROUPS))
    parser.add_argument(
        "--subdivisions", type=int, help="icosphere level of the main files (default 8; 6 with --quick)"
    )
    parser.add_argument("--json", dest="json_path", help="also write the raw results as JSON here")
    parser.add_argument("--timeout", type=float, default=600.0, help="kill a run after this many seconds (default 600)")
    parser.add_argument(
        "--keep-openblas-env",
        action="store_true",
        help="leave OPENBLAS_CORETYPE/OPENBLAS_L2_SIZE set in the children (default: drop both)",
    )
    args = parser.parse_args(argv)
    args.repeats = args.repeats or (1 if args.quick else 3)
    groups = args.only.split(",") if args.only else list(GROUPS)
    unknown = sorted(set(groups) - set(GROUPS))
    if unknown:
        parser.error(f"unknown group(s) {', '.join(unknown)}; known: {', '.join(GROUPS)}")
    args.groups = groups
    return args


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    level = args.subdivisions or (6 if args.quick else 8)
    big_level = level + 1
    small_repeats = max(args.repeats, 7)
    work = gen_meshes.cache_dir()
    env = child_env(args.keep_openblas_env)
    header = header_lines(args, level, big_level, env)
    cases = build_cases(args.groups, level, big_level, work)
    inputs = {
        Path(a)
        for c in cases
        if c.argv
        for a in c.argv
        if a.startswith(str(work)) and Path(a).is_file() and Path(a) != c.output
    }
    warm_inputs(sorted(inputs))
    compile_rotcli()
    measure(cases, args.repeats, small_repeats, env, args.timeout)
    floor = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    header.append(
        f"load average at end {os.getloadavg()[0]:.2f}; harness peak RSS {floor:.0f} MiB"
        " (the floor of every child's peak RSS: fork keeps the parent's high-water mark)"
    )
    print_report(cases, header, gen_meshes.triangle_count(big_level))
    if "bigobj" in args.groups:
        big_obj_path(work, level).unlink(missing_ok=True)  # 2 GB: not kept in the cache
    if args.json_path:
        record = [
            {
                "group": c.group,
                "key": c.key,
                "label": c.label,
                "times_s": c.times,
                "peak_rss_mib": [k / 1024 for k in c.rss_kib],
                "out_bytes": c.out_bytes,
                "note": c.note,
                "error": c.error,
            }
            for c in cases
        ]
        Path(args.json_path).write_text(json.dumps({"header": header, "cases": record}, indent=1))


if __name__ == "__main__":
    main()
