"""``rotcli info`` over 200 small files: one process against 200 processes (issue 22 item 1).

The files are copies of the sample meshes (binary and ASCII STL, OBJ, GLB,
50 of each) in a temporary folder. Rows: one ``rotcli info FILES... --json``
(``--jobs 1`` and ``--jobs 2``), and 200 ``rotcli info FILE --json``
processes run one after the other, as a shell loop runs them. Every run is a
child process timed with ``os.wait4`` (bench_check.measure); the best of
``--repeats`` is shown with the load average before the run. Nothing asserts.

Usage::

    python benchmarks/bench_info.py [--files 200] [--repeats 3]
"""

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_check import measure, rotcli_argv

SAMPLES = Path(__file__).resolve().parents[1] / "sample_meshes"
KINDS = ("bracket.stl", "bracket_ascii.stl", "bracket.obj", "bracket.glb")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--files", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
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


if __name__ == "__main__":
    main()
