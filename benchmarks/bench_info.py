"""``rotcli info`` over 200 small files (issue 22 item 1), and on big meshes against a plain apply (item 2).

The files are copies of the sample meshes (binary and ASCII STL, OBJ, GLB,
50 of each) in a temporary folder. Rows: one ``rotcli info FILES... --json``
(``--jobs 1`` and ``--jobs 2``), and 200 ``rotcli info FILE --json``
processes run one after the other, as a shell loop runs them. Every run is a
child process timed with ``os.wait4`` (bench_check.measure); the best of
``--repeats`` is shown with the load average before the run. Nothing asserts.

``--big KINDS`` measures instead, on the icosphere of gen_meshes.py at
``--level`` (kinds ``stla,glb,obj,stl``, and ``obj18``: 18 coincident copies
of the OBJ in one object, about 2 GB at level 8, written for the run and
deleted after it; files in ``$ROTCLI_BENCH_CACHE``),
``rotcli info IN --json``, ``rotcli apply IN -r x:90 -o OUT --check`` and the
plain ``rotcli apply IN -r x:90 -o OUT``, interleaved over the repeats: the
wall time and peak RSS (the child's ``ru_maxrss``) of each, the ratio of
``info`` (and ``--check``) to the plain apply, and the issue's goals (peak
MiB per kind, ``info`` at most 1.5x its apply). ``--manifold-max-faces N``
runs the children with ``ROTCLI_MANIFOLD_MAX_FACES=N`` (0: every mesh on
the edge-list path, without manifold3d's ~300 bytes per face). The
``(analysis)`` row is the floor under ``info``'s time: what it computes that
an apply does not (topology, volume and area of each mesh, the centroid of
the distinct points), timed in a child on the mesh already read; where that
alone passes 1.5x the apply, the 1.5x goal sits below the floor.

Usage::

    python benchmarks/bench_info.py [--files 200] [--repeats 3]
    python benchmarks/bench_info.py --big stla,glb,obj,stl,obj18 [--level 8] [--repeats 1] [--manifold-max-faces N]
"""

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import gen_meshes
from bench_check import SUFFIX, measure, rotcli_argv

SAMPLES = Path(__file__).resolve().parents[1] / "sample_meshes"
KINDS = ("bracket.stl", "bracket_ascii.stl", "bracket.obj", "bracket.glb")
#: The issue's peak-memory goals (MiB) for ``info`` and ``apply --check`` of the level-8 icosphere.
GOAL_MIB = {"stla": 300, "obj": 300, "glb": 200, "stl": 300, "obj18": 600}
#: Where ``apply --check``'s goal differs from ``info``'s.
CHECK_GOAL_MIB = {**GOAL_MIB, "obj18": 1024}
#: Copies of the OBJ in the ``obj18`` file.
COPIES = 18
#: ``info`` at most this many times the wall time of the plain apply of the same file.
GOAL_RATIO = 1.5


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--files", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--big", metavar="KINDS", help="measure big icosphere files instead (stla,glb,obj,stl)")
    parser.add_argument("--level", type=int, default=8, help="icosphere subdivision level of --big (default 8)")
    parser.add_argument("--manifold-max-faces", type=int, help="ROTCLI_MANIFOLD_MAX_FACES for the children")
    args = parser.parse_args(argv)
    if args.big:
        return big_files(args)
    rotcli = rotcli_argv()
    with tempfile.TemporaryDirectory(prefix="bench-info-") as folder:
        files = []
        for index in range(args.files):
            name = KINDS[index % len(KINDS)]
            target = Path(folder) / f"{index:04d}-{name}"
            shutil.copyfile(SAMPLES / name, target)
            files.append(str(target))
        print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}  ({os.cpu_count()} CPUs)")
        rows = {"one process, --jobs 1": [], "one process, --jobs 2": [], f"{args.files} processes": []}
        for _ in range(args.repeats):
            for jobs in (1, 2):
                seconds, _rss, code, last = measure(rotcli + ["info", *files, "--json", "--jobs", str(jobs)], 0, 600)
                assert code == 0, last
                rows[f"one process, --jobs {jobs}"].append(seconds)
            start = time.perf_counter()
            for path in files:
                _, _, code, last = measure(rotcli + ["info", path, "--json"], 0, 600)
                assert code == 0, last
            rows[f"{args.files} processes"].append(time.perf_counter() - start)
        print(f"load average after:  {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
        loop = min(rows[f"{args.files} processes"])
        print(f"{'run':28} {'best s':>8} {'ms/file':>8} {'speed-up':>9}")
        for name, times in rows.items():
            best = min(times)
            print(f"{name:28} {best:8.2f} {1000 * best / args.files:8.1f} {loop / best:8.1f}x")
        goal = loop / min(rows["one process, --jobs 1"])
        print(
            f"goal: one process >= 10x faster than {args.files} processes: {goal:.1f}x "
            f"{'PASS' if goal >= 10 else 'FAIL'}"
        )


def big_files(args):
    """The ``--big`` rows: info, apply --check and plain apply of each icosphere file."""
    import subprocess

    if args.manifold_max_faces is not None:
        os.environ["ROTCLI_MANIFOLD_MAX_FACES"] = str(args.manifold_max_faces)  # inherited by the children
    kinds = [k for k in args.big.split(",") if k]
    folder = gen_meshes.cache_dir()
    made = sorted({"obj" if k == "obj18" else k for k in kinds})
    subprocess.run(
        [sys.executable, gen_meshes.__file__, "--folder", str(folder), "--kinds", ",".join(made), str(args.level)],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    paths = {k: gen_meshes.mesh_path(k, args.level, folder) for k in kinds if k != "obj18"}
    if "obj18" in kinds:
        # Written in a child (numpy there, not here: a child's ru_maxrss starts at its parent's peak).
        paths["obj18"] = folder / f"ico{args.level}-normals-x{COPIES}.obj"
        source = gen_meshes.mesh_path("obj", args.level, folder)
        code = f"import gen_meshes; gen_meshes.repeated_obj({str(source)!r}, {str(paths['obj18'])!r}, {COPIES})"
        subprocess.run([sys.executable, "-c", code], check=True, cwd=Path(__file__).parent)
    try:
        _measure_big(args, kinds, folder, paths)
    finally:
        if "obj18" in paths:
            paths["obj18"].unlink(missing_ok=True)  # 2 GB: not kept in the cache


def _measure_big(args, kinds, folder, paths):
    """Run, time and print the ``--big`` rows of ``paths`` (kind -> file)."""
    rotcli = rotcli_argv()
    rows: dict[tuple[str, str], list[tuple[float, float]]] = {}
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}  ({os.cpu_count()} CPUs)")
    for _ in range(args.repeats):
        for kind in kinds:
            path = paths[kind]
            out = folder / f"info-bench-out-{kind}{SUFFIX.get(kind, '.obj')}"
            commands = {
                "apply": ["apply", str(path), "-r", "x:90", "-o", str(out)],
                "info": ["info", str(path), "--json"],
                "apply --check": ["apply", str(path), "-r", "x:90", "-o", str(out), "--check"],
            }
            for name, command in commands.items():
                seconds, rss, code, last = measure(rotcli + command, 0, 1800)
                out.unlink(missing_ok=True)
                assert code == 0, f"{name} {kind}: exit {code}: {last}"
                rows.setdefault((kind, name), []).append((seconds, rss))
            rows.setdefault((kind, "(analysis)"), []).append((_analysis_seconds(path), 0.0))
    print(f"load average after:  {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if args.manifold_max_faces is not None:
        print(f"ROTCLI_MANIFOLD_MAX_FACES={args.manifold_max_faces}")
    print(f"{'input':6} {'command':14} {'best s':>8} {'peak MiB':>9} {'x apply':>8}  goal")
    for kind in kinds:
        apply_s = min(s for s, _ in rows[(kind, "apply")])
        for name in ("apply", "info", "apply --check", "(analysis)"):
            best = min(s for s, _ in rows[(kind, name)])
            peak = max(r for _, r in rows[(kind, name)])
            goal = ""
            if name == "(analysis)":
                goal = "floor of info: " + ("below 1.5x" if best <= GOAL_RATIO * apply_s else "above 1.5x on its own")
                print(f"{kind:6} {name:14} {best:8.2f} {'':>9} {best / apply_s:7.2f}x  {goal}")
                continue
            if name != "apply":
                limit = GOAL_MIB[kind] if name == "info" else CHECK_GOAL_MIB[kind]
                within = peak <= limit and (name != "info" or best <= GOAL_RATIO * apply_s)
                goal = f"<= {limit} MiB" + (f", <= {GOAL_RATIO}x" if name == "info" else "")
                goal += " PASS" if within else " FAIL"
            print(f"{kind:6} {name:14} {best:8.2f} {peak:9.0f} {best / apply_s:7.2f}x  {goal}")


#: Times, in a child, what info must compute beyond reading the mesh: the topology and measures of each
#: mesh (rotcli.ops.inspect.manifold.analyse) and the centroid of the distinct points.
_ANALYSIS = """
import sys, time
from rotcli.ops.inspect.manifold import analyse
from rotcli.ops.scene import meshes
from rotcli.ops.scene.pivot import pivot_point
loaded = meshes.load(sys.argv[1])
start = time.perf_counter()
for mesh in loaded.meshes:
    analyse(mesh.vertices, mesh.faces, welded=mesh.welded)
pivot_point("centroid", meshes.all_positions(loaded.meshes))
print(time.perf_counter() - start)
"""


def _analysis_seconds(path):
    """Seconds ``info`` spends on topology, measures and the centroid of ``path`` (the mesh already read)."""
    import subprocess

    done = subprocess.run([sys.executable, "-c", _ANALYSIS, str(path)], check=True, capture_output=True, text=True)
    return float(done.stdout.split()[-1])


if __name__ == "__main__":
    main()
