"""Start-up time of ``rotcli matrix x:90`` against ``python -c "import numpy"``.

Both commands run interleaved on the same interpreter; the median of the runs
is reported with the ratio (goal: at most 1.5).

Usage: ``python benchmarks/bench_startup.py [RUNS]`` (default 15).
"""

import os
import shutil
import statistics
import subprocess
import sys
import time


def wall_time(cmd):
    start = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def main(runs=15):
    rotcli = shutil.which("rotcli", path=os.path.dirname(sys.executable)) or "rotcli"
    commands = {
        "python -c 'import numpy'": [sys.executable, "-c", "import numpy"],
        "rotcli matrix x:90": [rotcli, "matrix", "x:90"],
        "rotcli explain x:90": [rotcli, "explain", "x:90"],
        "rotcli --help": [rotcli, "--help"],
    }
    times = {name: [] for name in commands}
    # bytecode as an installed rotcli has it (PYTHONDONTWRITEBYTECODE may be set; see bench_apply.compile_rotcli)
    package = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "rotcli")
    subprocess.run([sys.executable, "-m", "compileall", "-q", package], check=True, stdout=subprocess.DEVNULL)
    for cmd in commands.values():
        wall_time(cmd)  # warm the file cache
    for _ in range(runs):
        for name, cmd in commands.items():
            times[name].append(wall_time(cmd))
    base = statistics.median(times["python -c 'import numpy'"])
    print(f"{'command':<28} {'median s':>9} {'ratio':>6}   ({runs} interleaved runs, {sys.version.split()[0]})")
    for name, values in times.items():
        median = statistics.median(values)
        print(f"{name:<28} {median:>9.4f} {median / base:>6.2f}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 15)
