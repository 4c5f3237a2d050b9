"""``rotcli info`` of a Draco and a meshopt icosphere against glTF-Transform's ``inspect`` (issue 20, Speed).

The files are the icosphere ``mesh.glb`` of :mod:`gen_meshes` (level 8:
1,310,720 triangles) compressed once by the pinned ``@gltf-transform/cli``
(``gltf-transform draco`` and ``gltf-transform meshopt``, defaults) into the
benchmark cache. Rows: ``rotcli info FILE`` (which decodes every primitive and
analyses it; the uncompressed ``mesh.glb``'s row is the same analysis without
decoding, so the difference is the decoding's cost) and ``gltf-transform inspect FILE`` (the ``node_modules/.bin``
script ``npx`` runs, without npx's own start-up), each a child process timed
with ``os.wait4`` (bench_check.measure); the best of ``--repeats`` with the
load average before and after. The goal: ``info`` at most 2x ``inspect``.
Nothing asserts.

Usage::

    python benchmarks/bench_decode.py [--level 8] [--repeats 3]
"""

import argparse
import os
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import gen_meshes
from bench_check import measure, rotcli_argv

REPO = Path(__file__).resolve().parents[1]
GLTF_TRANSFORM = REPO / "node_modules" / ".bin" / "gltf-transform"
GOAL = 2.0


def compressed(level, codec):
    """The cached ``ico{level}-{codec}.glb``, made once from ``mesh.glb`` by ``gltf-transform {codec}``."""
    plain = gen_meshes.ensure(["glb"], level)["glb"]
    path = Path(plain).with_name(f"ico{level}-{codec}.glb")
    if not path.is_file():
        partial = path.with_name(f"ico{level}-{codec}.{os.getpid()}.part.glb")  # the suffix tells the format
        subprocess.run([str(GLTF_TRANSFORM), codec, str(plain), str(partial)], check=True, capture_output=True)
        os.replace(partial, path)
    return path


def load():
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--level", type=int, default=8, help="icosphere subdivisions (8: 1,310,720 triangles)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--codecs", default="draco,meshopt")
    args = parser.parse_args(argv)
    if not GLTF_TRANSFORM.is_file():
        sys.exit(f"{GLTF_TRANSFORM} is missing: run npm ci")
    rotcli = rotcli_argv()
    files = {"plain": gen_meshes.ensure(["glb"], args.level)["glb"]}
    files.update((codec, compressed(args.level, codec)) for codec in args.codecs.split(","))
    print(f"icosphere level {args.level}: {gen_meshes.triangle_count(args.level):,} triangles")
    print(f"load average before: {load()}  ({os.cpu_count()} CPUs)")
    rows = []
    for codec, path in files.items():
        times = {"rotcli info": [], "gltf-transform inspect": []}
        peaks = dict.fromkeys(times, 0.0)
        for _ in range(args.repeats):
            for name, command in (
                ("rotcli info", [*rotcli, "info", str(path)]),
                ("gltf-transform inspect", [str(GLTF_TRANSFORM), "inspect", str(path)]),
            ):
                seconds, peak, code, last = measure(command, 0, 600)
                if code != 0:
                    sys.exit(f"{name} {path.name}: exit {code}: {last}")
                times[name].append(seconds)
                peaks[name] = max(peaks[name], peak)
        rows.append((codec, path, times, peaks))
    print(f"load average after:  {load()}")
    print(f"{'file':22} {'command':24} {'best s':>7} {'peak MiB':>9}")
    for codec, path, times, peaks in rows:
        label = f"{path.name} ({path.stat().st_size / 1e6:.1f} MB)"
        for name, values in times.items():
            print(f"{label:22} {name:24} {min(values):7.2f} {peaks[name]:9.0f}")
        if codec == "plain":
            plain = min(times["rotcli info"])
            continue
        print(f"{'':22} {'decoding (info - plain)':24} {min(times['rotcli info']) - plain:7.2f}")
        ratio = min(times["rotcli info"]) / min(times["gltf-transform inspect"])
        verdict = "PASS" if ratio <= GOAL else "FAIL"
        print(f"goal {codec}: rotcli info <= {GOAL:g}x gltf-transform inspect: {ratio:.2f}x {verdict}")


if __name__ == "__main__":
    main()
