"""Peak memory and time of ``rotcli info`` and ``rotcli apply --check`` on big meshes.

Each command runs as a child process, interleaved with the others (round-robin
over the repeats); wall time is measured around ``subprocess.Popen`` …
``os.wait4`` and peak memory is the child's ``ru_maxrss`` from ``os.wait4``, as
in bench_apply.py. Nothing here asserts: it only measures.

Rows, for each input: ``rotcli info IN --json`` and
``rotcli apply IN -r x:90 -o OUT --check`` (same format out). Inputs: the
icosphere files of gen_meshes.py at ``--level`` (binary STL, ASCII STL, OBJ
with normals, GLB), and with ``--big`` the 20,971,520-face torus OBJ
(1.9 GB, :func:`gen_meshes.torus_obj`), written into the work folder and
deleted at the end unless ``--keep-big``.

``--limit-gib G`` runs every child under ``RLIMIT_AS`` of G GiB, so that a
command that would need more fails (reported as an error row) instead of
crowding a shared machine.

Usage::

    python benchmarks/bench_check.py [--level 8] [--only stl,stla,obj,glb] [--big] [--repeats N]
                                     [--limit-gib G] [--keep-big] [--json PATH]
"""

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import gen_meshes

SUFFIX = {"stl": ".stl", "stla": ".stl", "obj": ".obj", "glb": ".glb", "big": ".obj"}


def rotcli_argv():
    """``rotcli`` beside this Python, else ``python -m rotcli``."""
    script = Path(sys.executable).with_name("rotcli")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "rotcli"]


def measure(argv, limit_bytes, timeout):
    """Run one command with ``os.wait4``: (seconds, peak RSS MiB, exit code, last stderr line)."""

    def limit():
        if limit_bytes:
            resource.setrlimit(resource.RLIMIT_AS, (limit_bytes, limit_bytes))

    with open(os.devnull, "wb") as devnull, open(_stderr_path(), "w+b") as stderr:
        start = time.perf_counter()
        proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=devnull, stderr=stderr, preexec_fn=limit)  # noqa: PLW1509 - no threads here; the limit must precede exec
        deadline = start + timeout
        while True:
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            if time.perf_counter() > deadline:
                proc.kill()
            time.sleep(0.02)
        elapsed = time.perf_counter() - start
        proc.returncode = os.waitstatus_to_exitcode(status)
        stderr.seek(0)
        lines = stderr.read().decode(errors="replace").strip().splitlines()
    return elapsed, usage.ru_maxrss / 1024, proc.returncode, lines[-1] if lines else ""


def _stderr_path():
    return Path(os.environ.get("TMPDIR", "/tmp")) / f"bench_check.{os.getpid()}.stderr"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--level", type=int, default=8, help="icosphere subdivision level (default 8)")
    parser.add_argument("--only", default="stl,stla,obj,glb", help="icosphere kinds (comma-separated; '' for none)")
    parser.add_argument("--big", action="store_true", help="also the 20,971,520-face torus OBJ (1.9 GB)")
    parser.add_argument("--big-faces", type=int, default=20_971_520)
    parser.add_argument("--keep-big", action="store_true", help="keep the torus OBJ after the run")
    parser.add_argument("--folder", help="work folder (default: the gen_meshes cache)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--limit-gib", type=float, default=0, help="RLIMIT_AS of every child, GiB (0: none)")
    parser.add_argument("--timeout", type=float, default=1800)
    parser.add_argument("--json", metavar="PATH", help="also write the rows as JSON")
    args = parser.parse_args(argv)

    folder = Path(args.folder) if args.folder else gen_meshes.cache_dir()
    kinds = [k for k in args.only.split(",") if k]
    inputs = {}
    if kinds:
        subprocess.run(
            [sys.executable, gen_meshes.__file__, "--folder", str(folder), "--kinds", ",".join(kinds), str(args.level)],
            check=True,
            stdout=subprocess.DEVNULL,
        )
        inputs = {k: gen_meshes.mesh_path(k, args.level, folder) for k in kinds}
    big = folder / f"torus-{args.big_faces}.obj"
    if args.big:
        print(f"[bench] writing {big}", file=sys.stderr, flush=True)
        subprocess.run(
            [sys.executable, gen_meshes.__file__, "--torus-obj", str(big), "--faces", str(args.big_faces)],
            check=True,
            stdout=subprocess.DEVNULL,
        )
        inputs["big"] = big
    rotcli = rotcli_argv()
    cases = []
    for kind, path in inputs.items():
        out = folder / f"check-out-{kind}{SUFFIX[kind]}"
        cases.append((f"info {kind}", rotcli + ["info", str(path), "--json"], None))
        cases.append(
            (f"apply --check {kind}", rotcli + ["apply", str(path), "-r", "x:90", "-o", str(out), "--check"], out)
        )
    limit_bytes = int(args.limit_gib * 2**30)
    results = {name: {"seconds": [], "rss_mib": [], "error": None} for name, _, _ in cases}
    try:
        for round_index in range(args.repeats):
            for name, command, out in cases:
                row = results[name]
                if row["error"]:
                    continue
                seconds, rss, code, last = measure(command, limit_bytes, args.timeout)
                if out is not None and out.exists():
                    out.unlink()
                if code != 0:
                    row["error"] = f"exit {code}: {last}"[:160]
                    row["rss_mib"].append(rss)
                    continue
                row["seconds"].append(seconds)
                row["rss_mib"].append(rss)
            print(f"[bench] round {round_index + 1}/{args.repeats} done", file=sys.stderr, flush=True)
    finally:
        if args.big and not args.keep_big and big.exists():
            big.unlink()
        _stderr_path().unlink(missing_ok=True)
    sizes = {kind: path.stat().st_size if path.exists() else None for kind, path in inputs.items()}
    print("| command | input | seconds median (min-max) | peak RSS MiB (max) |")
    print("| --- | --- | --- | --- |")
    for (name, _, _), kind in zip(cases, [k for k in inputs for _ in (0, 1)], strict=True):
        row = results[name]
        size = f"{sizes[kind] / 1e6:,.0f} MB" if sizes[kind] else "-"
        if row["seconds"]:
            s = row["seconds"]
            timing = f"{statistics.median(s):.2f} ({min(s):.2f}-{max(s):.2f})"
        else:
            timing = "-"
        rss = f"{max(row['rss_mib']):,.0f}" if row["rss_mib"] else "-"
        note = f" ({row['error']})" if row["error"] else ""
        print(f"| {name}{note} | {size} | {timing} | {rss} |")
    if args.json:
        Path(args.json).write_text(
            json.dumps({"inputs": {k: str(v) for k, v in inputs.items()}, "sizes": sizes, "results": results}, indent=1)
        )


if __name__ == "__main__":
    main()
