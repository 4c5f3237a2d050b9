"""Peak memory and time of ``rotcli apply -o -`` against the same apply to a file (issue 22 item 3).

For each icosphere file of gen_meshes.py at ``--level`` (binary STL, ASCII
STL, OBJ with normals, GLB, and GLB ``--mode bake``): ``rotcli apply IN -r
x:90 -o OUT`` and ``rotcli apply IN -r x:90 -o -`` (standard output to
/dev/null), interleaved over the repeats; peak RSS is the child's
``ru_maxrss`` (bench_check.measure). Prints the best time, the largest peak
and the stdout/file ratio of peaks against the goal (<= 1.25). Nothing asserts.

Usage::

    python benchmarks/bench_stdout.py [--level 8] [--only stl,stla,obj,glb,glbbake] [--repeats 2]
"""

import argparse
import os
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import gen_meshes
from bench_check import SUFFIX, measure, rotcli_argv


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--level", type=int, default=8)
    parser.add_argument("--only", default="stl,stla,obj,glb,glbbake")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--timeout", type=float, default=1200)
    args = parser.parse_args(argv)
    folder = gen_meshes.cache_dir()
    cases = [k for k in args.only.split(",") if k]
    kinds = sorted({"glb" if k == "glbbake" else k for k in cases})
    subprocess.run(
        [sys.executable, gen_meshes.__file__, "--folder", str(folder), "--kinds", ",".join(kinds), str(args.level)],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    rotcli = rotcli_argv()
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}  ({os.cpu_count()} CPUs)")
    results = {}
    for _ in range(args.repeats):
        for case in cases:
            kind = "glb" if case == "glbbake" else case
            source = gen_meshes.mesh_path(kind, args.level, folder)
            extra = ["--mode", "bake"] if case == "glbbake" else []
            out = folder / f"stdout-bench-{case}{SUFFIX[kind]}"
            for where, dest in (("file", str(out)), ("stdout", "-")):
                seconds, rss, code, last = measure(
                    rotcli + ["apply", str(source), "-r", "x:90", *extra, "-o", dest], 0, args.timeout
                )
                if out.exists():
                    out.unlink()
                if code != 0:
                    raise SystemExit(f"{case} {where}: exit {code}: {last}")
                row = results.setdefault((case, where), {"seconds": [], "rss": []})
                row["seconds"].append(seconds)
                row["rss"].append(rss)
    print(f"load average after:  {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"level {args.level} ({gen_meshes.triangle_count(args.level):,} triangles)")
    print(f"{'input':10} {'file s':>8} {'file MiB':>9} {'stdout s':>9} {'stdout MiB':>11} {'ratio':>6} goal <= 1.25")
    for case in cases:
        f, s = results[(case, "file")], results[(case, "stdout")]
        ratio = max(s["rss"]) / max(f["rss"])
        print(
            f"{case:10} {min(f['seconds']):8.2f} {max(f['rss']):9.0f} {min(s['seconds']):9.2f} "
            f"{max(s['rss']):11.0f} {ratio:6.2f} {'PASS' if ratio <= 1.25 else 'FAIL'}"
        )


if __name__ == "__main__":
    main()
