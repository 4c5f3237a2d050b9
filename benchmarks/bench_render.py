"""Rendering speed, and the measurements behind ``rotcli compare``'s default thresholds.

Prints:

- import time of pyrender (on EGL), trimesh and OpenImageIO, each in a fresh interpreter;
- OpenGL context creation time (the first OffscreenRenderer);
- per-frame time of a 20k-triangle sphere at 256² and 512² (median of a few frames);
- a cold ``rotcli render`` subprocess of a 100k-triangle mesh at 512² before/after.

With ``--thresholds`` it also prints the table used to choose the compare
defaults: before|after pictures of four meshes at 128/256/512 px compared
with themselves, with ±2/255 noise on 0.5 % of pixels, with another
anti-aliasing (4x MSAA vs 2x2 supersampling), with the whole picture shifted
half a pixel, and with the rotation 1° and 2° off; columns are the percentage
of pixels whose error exceeds each per-pixel threshold (abs and FLIP).

Usage: ``python benchmarks/bench_render.py [--runs N] [--thresholds]``. Uses
both CPU cores lightly for about 20 s (plus about 20 s for --thresholds).
"""

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from functools import partial
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")


def fresh_import(module_code, runs):
    """Median seconds of ``python -c CODE`` minus an empty interpreter's start."""

    def once(code):
        start = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True, cwd=REPO)
        return time.perf_counter() - start

    base = statistics.median(once("pass") for _ in range(runs))
    return statistics.median(once(module_code) for _ in range(runs)) - base


def timed(function, runs):
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def speed(runs):
    import trimesh

    print(f"python {sys.version.split()[0]}, PYOPENGL_PLATFORM={os.environ['PYOPENGL_PLATFORM']}")
    for label, code in (
        ("import pyrender (EGL)", "import os; os.environ.setdefault('PYOPENGL_PLATFORM','egl'); import pyrender"),
        ("import trimesh", "import trimesh"),
        ("import OpenImageIO", "import OpenImageIO"),
        ("import rotcli.cli.render", "import rotcli.cli.render"),
    ):
        print(f"{label:32s} {fresh_import(code, runs) * 1000:8.0f} ms")

    from rotcli.ops.render import camera, offscreen, render

    start = time.perf_counter()
    name = render.gl_renderer_name()
    print(f"{'context creation':32s} {(time.perf_counter() - start) * 1000:8.0f} ms   ({name})")

    sphere = [trimesh.creation.icosphere(subdivisions=5)]  # 20480 triangles
    turn = np.eye(4)
    turn[:3, :3] = [[0, 0, 1], [0, 1, 0], [-1, 0, 0]]
    pyrender = render.import_pyrender()
    scene = pyrender.Scene(bg_color=[1.0, 1.0, 1.0, 1.0], ambient_light=[0.3] * 3)
    scene.add(render._pyrender_mesh(pyrender, sphere))
    scene.add(pyrender.PerspectiveCamera(yfov=0.6), pose=camera.camera_pose("iso", (0, 0, 0), 4.0))
    scene.add(pyrender.DirectionalLight(intensity=3.0), pose=camera.camera_pose("iso", (0, 0, 0), 4.0))
    for size in (256, 512):
        renderer = offscreen.shared_renderer(size, size)
        flags = pyrender.RenderFlags.NONE  # as rotcli draws a closed mesh (back faces culled)
        renderer.render(scene, flags=flags)  # upload and framebuffer allocation at this size
        frame = timed(partial(renderer.render, scene, flags=flags), runs)
        pair = timed(partial(render.render_picture, sphere, turn, size=(size, size)), runs)
        print(
            f"{'frame 20k tris ' + str(size) + '²':32s} {frame * 1000:8.0f} ms   (whole before/after picture "
            f"{pair * 1000:.0f} ms: scene build, upload, 2 frames, layout)"
        )

    with tempfile.TemporaryDirectory(prefix="rotcli-bench-") as tmp:
        mesh_path = Path(tmp) / "torus100k.stl"
        torus = trimesh.creation.torus(major_radius=1.0, minor_radius=0.3, major_sections=250, minor_sections=200)
        mesh_path.write_bytes(torus.export(file_type="stl"))
        out = Path(tmp) / "out.png"
        command = [
            sys.executable,
            "-m",
            "rotcli",
            "render",
            str(mesh_path),
            "-r",
            "x:90",
            "--size",
            "512",
            "-o",
            str(out),
        ]
        cold = timed(lambda: subprocess.run(command, check=True, cwd=REPO), max(1, min(runs, 3)))
        print(
            f"{'cold rotcli render 100k tris':32s} {cold * 1000:8.0f} ms   "
            f"({len(torus.faces)} triangles, 512² before/after, binary STL)"
        )


def thresholds_table():
    import OpenImageIO as oiio
    import trimesh
    from scipy.spatial.transform import Rotation

    from rotcli.ops.golden import compare
    from rotcli.ops.render import render

    abs_levels, flip_levels = (0.05, 0.1, 0.2, 0.25, 0.3), (0.1, 0.2, 0.3)

    def bracket():
        parts = []
        for extents, offset in (
            ((2.0, 0.5, 0.5), (0.75, 0, 0)),
            ((0.5, 1.5, 0.5), (0, 0.5, 0)),
            ((0.5, 0.5, 1.0), (0, 0, 0.75)),
        ):
            box = trimesh.creation.box(extents=extents)
            box.apply_translation(offset)
            parts.append(box)
        return parts

    corpus = REPO.parent / "shared" / "corpus"
    meshes = {"bracket": bracket()}
    for name, rel in (
        ("cylinder.stl", "stl/cylinder.stl"),
        ("BoxTextured", "gltf/BoxTextured-gltf/BoxTextured.gltf"),
        ("Suzanne", "gltf/Suzanne-gltf/Suzanne.gltf"),
    ):
        if (corpus / rel).exists():
            meshes[name] = render.load_meshes(corpus / rel)

    def about(rotvec, centre):
        m = np.eye(4)
        m[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
        m[:3, 3] = centre - m[:3, :3] @ centre
        return m

    def picture(parts, matrix, size, post=lambda x: x):
        p = render.render_picture(parts, matrix, size=(size, size), labels=False)
        cols = [post(p.columns[k].astype(np.float32) / 255) for k in ("before", "after")]
        gutter = np.ones((cols[0].shape[0], render.GUTTER, 3), dtype=np.float32)
        return np.concatenate([cols[0], gutter, cols[1]], axis=1)

    def down(img, shift=0):
        img = np.roll(img, (shift, shift), axis=(0, 1))
        return img.reshape(img.shape[0] // 2, 2, img.shape[1] // 2, 2, 3).mean(axis=(1, 3))

    head = " | ".join([f"abs>{t}" for t in abs_levels] + [f"FLIP>{t}" for t in flip_levels])
    print(f"\n| mesh | px | case | max abs | {head} |")
    print("|" + "---|" * (4 + len(abs_levels) + len(flip_levels)))
    rng = np.random.default_rng(0)
    for name, parts in meshes.items():
        points = render.world_positions(parts)
        centre = (points.min(axis=0) + points.max(axis=0)) / 2
        base = Rotation.from_rotvec(np.radians([20, 35, 10]))
        for size in (128, 256, 512):
            ref = picture(parts, about(base.as_rotvec(), centre), size)
            noisy = ref.copy()
            mask = rng.random(ref.shape[:2]) < 0.005
            noisy[mask] = np.clip(noisy[mask] + rng.choice([-2, -1, 1, 2], size=(mask.sum(), 3)) / 255, 0, 1)
            cases = {
                "identical": picture(parts, about(base.as_rotvec(), centre), size),
                "noise ±2/255 on 0.5%": noisy,
                "AA: MSAA 4x vs SSAA 2x2": picture(parts, about(base.as_rotvec(), centre), 2 * size, down),
                "shift ½ px": picture(parts, about(base.as_rotvec(), centre), 2 * size, lambda x: down(x, 1)),
            }
            for degrees in (1, 2):
                for axis in ("x", "y"):
                    off = Rotation.from_euler(axis, degrees, degrees=True) * base
                    cases[f"{degrees}° off about {axis}"] = picture(parts, about(off.as_rotvec(), centre), size)
            for label, actual in cases.items():
                err = np.abs(ref - actual).max(axis=2)
                flip = compare.flip_map(
                    oiio.ImageBuf(np.ascontiguousarray(ref)), oiio.ImageBuf(np.ascontiguousarray(actual))
                )
                cells = [100 * (err > t).mean() for t in abs_levels] + [100 * (flip > t).mean() for t in flip_levels]
                print(
                    f"| {name} | {size} | {label} | {err.max():.3f} | " + " | ".join(f"{c:.3f}" for c in cells) + " |"
                )
    defaults = compare.DEFAULTS
    print(
        f"\ndefaults: abs fail {defaults['abs'].fail} on > {defaults['abs'].failpercent}% of pixels; "
        f"flip fail {defaults['flip'].fail} on > {defaults['flip'].failpercent}%"
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--thresholds", action="store_true", help="also print the compare-threshold table")
    args = parser.parse_args()
    speed(args.runs)
    if args.thresholds:
        thresholds_table()


if __name__ == "__main__":
    main()
