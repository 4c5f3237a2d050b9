"""A Dask cluster batch against the local process pool (issue 13 item 5).

400 files of about 1 MB (icosphere level 5, 20,480 triangles: binary STL
1.0 MB, OBJ with normals 1.7 MB, GLB 0.5 MB, in turn) go through

- ``rotcli apply FILES -r axis:1,2,3:33 --out-dir OUT --jobs 2`` (the local pool), and
- the same with ``--scheduler ADDRESS`` on a ``distributed.LocalCluster`` of 2
  worker processes with one thread each, started once before the rounds (as
  a real cluster would be running already),

interleaved after one untimed warm-up round, each a fresh ``rotcli`` process
timed from start to exit.
Throughput is files per second of those wall times; the goal is
cluster ≥ 0.8 × pool. Reported apart:

- the **connect cost**: ``python -c "import distributed"`` minus ``python -c
  pass`` (what a ``--scheduler`` run imports in addition), and reaching the
  scheduler (``Client(address)`` in a process that has imported distributed);
- the **per-task overhead**: 400 no-op tasks through rotcli's Dask executor
  (``client.map`` + ``as_completed``, the same path as a batch), wall time
  per task on the 2 workers.

- the **CPU time of a rotation inside a worker**: ``time.thread_time()``
  around ``rotcli.api.apply_file`` of 45 of the files (15 of each kind), run
  as tasks of a Dask worker and of a ``--jobs`` worker in turn (interleaved
  rounds, the least time of each file over the rounds); the goal is Dask ≤
  1.1 × the pool.

The outputs of both paths are compared byte for byte after the first round.

Usage: ``python benchmarks/bench_cluster.py [--rounds N] [--files N]`` (default 3 rounds, 400 files).
The files live in ``$ROTCLI_BENCH_CACHE`` or ``~/.cache/rotcli-bench`` (hard
links to three templates, so 400 "files" take 3 MB of disk).
"""

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import gen_meshes

LEVEL = 5
KINDS = ("stl", "obj", "glb")


def batch_files(count):
    """``count`` input files cycling STL, OBJ, GLB (hard links to one template each)."""
    templates = gen_meshes.ensure(KINDS, LEVEL, log=lambda line: print(line, file=sys.stderr))
    folder = gen_meshes.cache_dir() / f"cluster-batch-{count}"
    folder.mkdir(exist_ok=True)
    paths = []
    for index in range(count):
        kind = KINDS[index % len(KINDS)]
        target = folder / f"part{index:03d}{Path(gen_meshes.KINDS[kind]).suffix}"
        if not target.exists():
            try:
                os.link(templates[kind], target)
            except OSError:
                shutil.copyfile(templates[kind], target)
        paths.append(str(target))
    return paths


def timed(cmd):
    start = time.perf_counter()
    done = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, check=False)
    elapsed = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd[:3])} ... failed ({done.returncode}): {done.stderr.strip()}")
    return elapsed


def tree(folder):
    return {p.name: p.read_bytes() for p in Path(folder).iterdir() if p.is_file()}


def rotation_cpu(path):
    """Rotate ``path`` into a scratch file; the CPU seconds of this thread that took (run in a worker)."""
    import tempfile

    from rotcli import api

    out = os.path.join(tempfile.gettempdir(), f"rotcli-bench-cpu-{os.getpid()}{Path(path).suffix}")
    start = time.thread_time()
    api.apply_file(path, out, "axis:1,2,3:33")
    spent = time.thread_time() - start
    os.unlink(out)
    return spent


def stats(values):
    return f"median {statistics.median(values):.3f}  min {min(values):.3f}  max {max(values):.3f}"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--files", type=int, default=400)
    args = parser.parse_args(argv)

    import dask
    import distributed

    from rotcli.ops.run.batch import ProcessExecutor
    from rotcli.ops.run.cluster import DaskExecutor, connect

    rotcli = shutil.which("rotcli", path=os.path.dirname(sys.executable)) or "rotcli"
    files = batch_files(args.files)
    megabytes = sum(os.path.getsize(p) for p in files) / 1e6
    work = gen_meshes.cache_dir() / "cluster-out"
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        address = cluster.scheduler_address
        commands = {
            "--jobs 2": [rotcli, "apply", *files, "-r", "axis:1,2,3:33", "--jobs", "2"],
            "--scheduler (LocalCluster 2x1)": [rotcli, "apply", *files, "-r", "axis:1,2,3:33", "--scheduler", address],
        }
        times = {name: [] for name in commands}
        # one untimed round: the pool's workers fork from a parent that has imported rotcli, and a
        # running cluster's workers keep their imports between batches; neither is the first ever
        for cmd in commands.values():
            timed([*cmd, "--out-dir", str(work / "warm-up")])
        for round_index in range(args.rounds):
            for name, cmd in commands.items():
                out = work / name.split()[0].strip("-")
                shutil.rmtree(out, ignore_errors=True)
                times[name].append(timed([*cmd, "--out-dir", str(out)]))
            if round_index == 0:
                same = tree(work / "jobs") == tree(work / "scheduler")
                print(f"outputs byte-identical between the two paths: {same}")

        imports = {"pass": [], "distributed": []}
        for _ in range(7):
            for name, code in (("pass", "pass"), ("distributed", "import distributed")):
                imports[name].append(timed([sys.executable, "-c", code]))
        reach = []
        for _ in range(7):
            start = time.perf_counter()
            client = connect(address, 5)
            reach.append(time.perf_counter() - start)
            client.close()
        sample = files[:45]
        # per file, the least CPU time over the rounds: what the rotation needs, without the noise of a
        # busy machine (the sums of whole rounds varied by a quarter here)
        cpu = {"--jobs worker": [float("inf")] * len(sample), "Dask worker": [float("inf")] * len(sample)}
        for round_index in range(args.rounds + 3):  # the first round warms both up
            for name, executor in (("--jobs worker", ProcessExecutor(jobs=2)), ("Dask worker", DaskExecutor(address))):
                for index, seconds in executor.run(rotation_cpu, sample):
                    if round_index:
                        cpu[name][index] = min(cpu[name][index], seconds)
        noop = []
        for _ in range(3):
            start = time.perf_counter()
            results = list(DaskExecutor(address).run(len, [()] * args.files))
            noop.append((time.perf_counter() - start) / args.files * 1000)
            assert len(results) == args.files

    shutil.rmtree(work, ignore_errors=True)
    print(
        f"{args.files} files, {megabytes:.0f} MB (STL 1.0 MB, OBJ 1.7 MB, GLB 0.5 MB in turn), "
        f"{args.rounds} interleaved rounds, {os.cpu_count()} CPUs, Python {sys.version.split()[0]}, "
        f"distributed {distributed.__version__}, worker environment "
        f"{dict(dask.config.get('distributed.nanny.pre-spawn-environ', {}))}"
    )
    pool = statistics.median(times["--jobs 2"])
    for name, values in times.items():
        print(f"  {name:<32} wall s {stats(values)}   {args.files / statistics.median(values):6.1f} files/s")
    ratio = pool / statistics.median(times["--scheduler (LocalCluster 2x1)"])
    print(f"cluster throughput / pool throughput: {ratio:.2f} (goal >= 0.8: {'met' if ratio >= 0.8 else 'NOT met'})")
    extra_import = statistics.median(imports["distributed"]) - statistics.median(imports["pass"])
    print(
        f"connect cost: import distributed +{extra_import:.3f} s (python -c pass "
        f"{statistics.median(imports['pass']):.3f} s); reaching the scheduler {stats(reach)} s"
    )
    print(f"per-task overhead (no-op tasks through the Dask executor, 2 workers): {stats(noop)} ms")
    for name, values in cpu.items():
        print(f"  rotation CPU per file in a {name:<14} {sum(values) / len(values) * 1000:.2f} ms", end=" ")
        print(f"(thread_time, least of {args.rounds + 2} rounds per file, {len(sample)} files)")
    cpu_ratio = sum(cpu["Dask worker"]) / sum(cpu["--jobs worker"])
    verdict = "met" if cpu_ratio <= 1.1 else "NOT met"
    print(f"rotation CPU, Dask worker / --jobs worker: {cpu_ratio:.2f} (goal <= 1.1: {verdict})")
    # with every core busy, the cluster's own work (scheduler, worker event loops: the no-op batch)
    # cannot overlap the rotations, and a --scheduler run must import distributed before it can
    # submit anything, so the pool's time plus both bounds the cluster's time from below
    overhead = statistics.median(noop) * args.files / 1000
    print(
        f"ceiling on this machine: --jobs 2 time / (that + {args.files} no-op tasks' {overhead:.2f} s) = "
        f"{pool / (pool + overhead):.2f}; with the import of distributed (+{extra_import:.2f} s) as well: "
        f"{pool / (pool + overhead + extra_import):.2f} of the pool's throughput"
    )


if __name__ == "__main__":
    main()
