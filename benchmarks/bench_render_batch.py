"""Golden checks over many files: one ``rotcli render`` batch against separate processes and f3d (issue 12).

Generates 100 meshes (tori of 9,600 to 20,000 triangles, each turned
differently) as binary STL, writes their baselines once (``--update-golden
all``, not timed), then measures, on one view at 256 px with ``--golden-dir``:

- one batch run (``--jobs 1``) and ``--jobs 2``;
- separate ``rotcli render FILE -o … --golden REF`` processes (the first
  ``--separate`` files, default 10; the table scales the median to 100);
- f3d on the same files: ``xvfb-run -a f3d --output …`` per file (as a user
  runs it) and f3d against one shared Xvfb server (f3d's own cost);
- peak RSS (``/usr/bin/time -f %M``) of a batch of 10 files and of 100;
- a cold single-file render of a 12-triangle cube (median of ``--cold`` runs).

Every timing is a median of ``--repeats`` interleaved runs with min and max.
The machine this ran on was shared: see the notes printed at the end.

Usage: ``python benchmarks/bench_render_batch.py [--files 100] [--repeats 3] [--separate 10] [--cold 7]``.
"""

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
ROTCLI = [sys.executable, "-m", "rotcli"]
SIZE = "256"


def make_meshes(folder, count):
    """``count`` binary STL tori, 9,600-20,000 triangles, in ``folder``; returns their paths."""
    import numpy as np
    import trimesh

    paths = []
    for i in range(count):
        major, minor = 48 + (i % 5) * 13, 100 - (i % 5) * 10  # 48x100=9600 ... 100x100 max below 20k
        torus = trimesh.creation.torus(
            major_radius=1.0, minor_radius=0.25 + 0.01 * (i % 7), major_sections=major, minor_sections=minor
        )
        assert len(torus.faces) <= 20000
        angle = np.radians(7.0 * i)
        torus.apply_transform(trimesh.transformations.rotation_matrix(angle, (1, 0.3, 0.2)))
        path = Path(folder) / f"torus{i:03d}.stl"
        path.write_bytes(torus.export(file_type="stl"))
        paths.append(path)
    return paths


def timed(command, **kwargs):
    start = time.perf_counter()
    subprocess.run(command, check=True, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, **kwargs)
    return time.perf_counter() - start


def peak_rss_mb(command):
    proc = subprocess.run(
        ["/usr/bin/time", "-f", "%M", *command],
        cwd=REPO,
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    return int(proc.stderr.strip().splitlines()[-1]) / 1024.0


def spread(values):
    return statistics.median(values), min(values), max(values)


def row(label, values, unit="s", note=""):
    med, lo, hi = spread(values)
    print(f"{label:48s} {med:9.3f} {unit}  (min {lo:.3f}, max {hi:.3f}, n={len(values)}) {note}")
    return med


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--files", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--separate", type=int, default=10, help="separate processes timed (scaled to --files)")
    parser.add_argument("--cold", type=int, default=7, help="cold single-file runs of the cube")
    parser.add_argument("--cold-only", action="store_true", help="only the cold single-file rows")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory(prefix="rotcli-bench-batch-") as folder:
        tmp = Path(folder)
        if not args.cold_only:
            batch_rows(tmp, args)
        cold_rows(tmp, args)


def batch_rows(tmp, args):
    """Batch, separate processes, f3d, --jobs and RSS rows."""
    (tmp / "in").mkdir()
    paths = make_meshes(tmp / "in", args.files)
    files = [str(p) for p in paths]
    golden = tmp / "golden"
    batch = [*ROTCLI, "render", *files, "--size", SIZE, "--golden-dir", str(golden), "--out-dir"]
    subprocess.run(
        [*batch, str(tmp / "warm"), "--update-golden", "all"], check=True, cwd=REPO, stderr=subprocess.DEVNULL
    )
    print(
        f"{args.files} binary STL tori (9,600-20,000 triangles), one view, {SIZE} px, --golden-dir; "
        f"python {sys.version.split()[0]}, {os.cpu_count()} CPUs"
    )

    times = {"jobs1": [], "jobs2": [], "halves": [], "separate": [], "xvfb-run f3d": [], "f3d shared Xvfb": []}
    half = len(files) // 2
    f3d = shutil.which("f3d")
    xvfb_run = shutil.which("xvfb-run")
    xvfb = shutil.which("Xvfb")
    server = None
    if f3d and xvfb:
        server = subprocess.Popen(
            [xvfb, ":97", "-screen", "0", "1024x768x24", "-nolisten", "tcp"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        time.sleep(1.0)
    try:
        for _ in range(args.repeats):
            times["jobs1"].append(timed([*batch, str(tmp / "b1"), "--jobs", "1"]))
            times["jobs2"].append(timed([*batch, str(tmp / "b2"), "--jobs", "2"]))
            # the floor of any 2-way split on this machine now: two independent batches of half the files at once
            start = time.perf_counter()
            halves = [
                subprocess.Popen(
                    [
                        *ROTCLI,
                        "render",
                        *part,
                        "--size",
                        SIZE,
                        "--golden-dir",
                        str(golden),
                        "--out-dir",
                        str(tmp / "h"),
                    ],
                    cwd=REPO,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
                for part in (files[:half], files[half:])
            ]
            assert all(proc.wait() == 0 for proc in halves)
            times["halves"].append(time.perf_counter() - start)
            for path in files[: args.separate]:
                name = Path(path).stem + ".png"
                times["separate"].append(
                    timed(
                        [
                            *ROTCLI,
                            "render",
                            path,
                            "--size",
                            SIZE,
                            "-o",
                            str(tmp / "s" / name),
                            "--golden",
                            str(golden / name),
                        ]
                    )
                )
                if f3d and xvfb_run:
                    times["xvfb-run f3d"].append(
                        timed(
                            [
                                xvfb_run,
                                "-a",
                                f3d,
                                "--output",
                                str(tmp / "f.png"),
                                "--resolution",
                                f"{SIZE},{SIZE}",
                                path,
                            ]
                        )
                    )
                if server is not None:
                    times["f3d shared Xvfb"].append(
                        timed(
                            [f3d, "--output", str(tmp / "g.png"), "--resolution", f"{SIZE},{SIZE}", path],
                            env=dict(os.environ, DISPLAY=":97"),
                        )
                    )
    finally:
        if server is not None:
            server.terminate()
            server.wait()

    n = args.files
    one = row(f"batch --jobs 1 ({n} files)", times["jobs1"])
    two = row(f"batch --jobs 2 ({n} files)", times["jobs2"])
    per_process = row("separate process, per file", times["separate"])
    print(f"{'  -> ' + str(n) + ' separate processes (scaled)':48s} {per_process * n:9.3f} s")
    print(f"{'batch per file (--jobs 1)':48s} {one / n:9.3f} s")
    print(f"{'batch / separate processes':48s} {one / (per_process * n):9.3f}x  (goal <= 0.1x)")
    print(f"{'--jobs 2 speed-up over --jobs 1':48s} {one / two:9.3f}x  (goal >= 1.6x)")
    halves = row("floor: two half batches at once", times["halves"])
    print(f"{'  best 2-way speed-up available now':48s} {one / halves:9.3f}x")
    for label in ("xvfb-run f3d", "f3d shared Xvfb"):
        if times[label]:
            f = row(f"{label}, per file", times[label])
            print(f"{'  batch per file / ' + label:48s} {one / n / f:9.3f}x  (goal <= 0.5x)")
        else:
            print(f"{label:48s} not run: f3d / Xvfb not installed (apt-get install f3d xvfb)")

    small = [*ROTCLI, "render", *files[:10], "--size", SIZE, "--golden-dir", str(golden), "--out-dir", str(tmp / "r")]
    rss10 = [peak_rss_mb(small) for _ in range(args.repeats)]
    rss100 = [peak_rss_mb([*batch, str(tmp / "r")]) for _ in range(args.repeats)]
    a = row("peak RSS, batch of 10", rss10, "MB")
    b = row(f"peak RSS, batch of {n}", rss100, "MB")
    print(f"{'  ratio':48s} {b / a:9.3f}x  (goal <= 1.3x)")


def cold_rows(tmp, args):
    """Cold single-file render of a 12-triangle cube against its floors."""
    cube = tmp / "cube.stl"
    import trimesh

    cube.write_bytes(trimesh.creation.box().export(file_type="stl"))
    floor_code = (
        "from rotcli.ops.render.offscreen import gl_renderer_name, import_pyrender; import_pyrender(); "
        "import trimesh, OpenImageIO; gl_renderer_name()"
    )
    python_only, floor, cold = [], [], []
    for _ in range(args.cold):  # interleaved, so load changes hit all three alike
        python_only.append(timed([sys.executable, "-c", "import numpy"]))
        floor.append(timed([sys.executable, "-c", floor_code]))
        cold.append(timed([*ROTCLI, "render", str(cube), "-o", str(tmp / "cube.png")]))
    row("python -c 'import numpy'", python_only)
    row("floor: imports rendering needs + EGL context", floor)
    row("cold rotcli render, 12-triangle cube", cold, note="(goal <= 1.0 s)")
    print(f"load average at the end: {os.getloadavg()[0]:.2f} (the machine is shared; compare within one run)")


if __name__ == "__main__":
    main()
