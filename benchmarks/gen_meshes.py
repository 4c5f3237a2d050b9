"""Generate (and cache) the benchmark meshes: icospheres as STL, ASCII STL, OBJ and GLB.

The files live outside the repository, in ``$ROTCLI_BENCH_CACHE`` or
``~/.cache/rotcli-bench``, and are reused while they exist with the expected
size. An icosphere of ``subdivisions=s`` has ``20 * 4**s`` triangles and
``10 * 4**s + 2`` vertices (``s=8``: 1,310,720 triangles).

Files for one subdivision level (``ico8-binary.stl`` and so on):

``binary.stl``
    Binary STL, 84 + 50 * n bytes (65.5 MB at s=8), zero attribute words.
``ascii.stl``
    ASCII STL as trimesh writes it (389 MB at s=8).
``normals.obj``
    OBJ with ``v`` and ``vn`` lines and ``f a//a`` faces (109 MB at s=8).
``mesh.glb``
    GLB with POSITION, NORMAL and uint32 indices (31 MB at s=8).

The vertex normals are area-weighted face-normal sums computed here with
numpy (never trimesh's normal code). They differ from the positions in the
last bits, so trimesh's GLB writer cannot fold POSITION and NORMAL into one
buffer view and the GLB carries both (31 MB at s=8, as in issue 7).

``torus_obj(path, faces)`` writes a much bigger OBJ (v, vn and ``f a//a``
lines of a closed genus-1 torus) in pieces, with flat memory: 20,971,520
faces make a 1.9 GB file, the photogrammetry-scale input of issue 14.

Usage: ``python benchmarks/gen_meshes.py [--kinds stl,obj] [--small PATH] [--batch DIR]
[--torus-obj PATH --faces N] [LEVEL ...]``
prints the paths. Importing this module is cheap (numpy and trimesh load
only inside the generating functions), so the harness can compute paths
without growing: it runs the generation in a child process.
"""

import os
import sys
from pathlib import Path

#: File kind -> file name suffix; the kinds the harness asks for.
KINDS = {
    "stl": "binary.stl",
    "stla": "ascii.stl",
    "obj": "normals.obj",
    "glb": "mesh.glb",
}


def cache_dir():
    """The cache folder (created if missing): ``$ROTCLI_BENCH_CACHE`` or ``~/.cache/rotcli-bench``."""
    folder = Path(os.environ.get("ROTCLI_BENCH_CACHE") or Path.home() / ".cache" / "rotcli-bench")
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def triangle_count(subdivisions):
    """Triangles of ``trimesh.creation.icosphere(subdivisions)``."""
    return 20 * 4**subdivisions


def icosphere(subdivisions):
    """The icosphere with its vertex normals set from numpy (no trimesh normals code).

    Returns
    -------
    trimesh.Trimesh
        ``20 * 4**s`` faces on the unit sphere; ``vertex_normals`` are the
        normalised area-weighted sums of the adjacent face normals.
    """
    import numpy as np
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=subdivisions)
    positions = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces)
    corners = positions[faces]
    weighted = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    sums = np.stack(
        [np.bincount(faces.ravel(), np.repeat(weighted[:, axis], 3), minlength=len(positions)) for axis in range(3)],
        axis=1,
    )
    mesh.vertex_normals = sums / np.linalg.norm(sums, axis=1, keepdims=True)
    return mesh


def _write_binary_stl(mesh, path):
    import numpy as np

    record = np.dtype([("normal", "<f4", 3), ("vertices", "<f4", (3, 3)), ("attr", "<u2")])
    faces = np.asarray(mesh.faces)
    data = np.zeros(len(faces), dtype=record)
    data["normal"] = mesh.face_normals
    data["vertices"] = np.asarray(mesh.vertices)[faces]
    header = b"rotcli benchmark icosphere".ljust(80, b" ")
    with open(path, "wb") as handle:
        handle.write(header)
        handle.write(np.uint32(len(faces)).tobytes())
        handle.write(data.tobytes())


def _write(kind, mesh, path):
    import trimesh

    if kind == "stl":
        _write_binary_stl(mesh, path)
    elif kind == "stla":
        path.write_text(trimesh.exchange.stl.export_stl_ascii(mesh))
    elif kind == "obj":
        path.write_text(trimesh.exchange.obj.export_obj(mesh, include_normals=True, include_texture=False))
    elif kind == "glb":
        path.write_bytes(trimesh.Scene(mesh).export(file_type="glb", include_normals=True))
    else:
        raise ValueError(f"unknown mesh kind {kind!r}")


def mesh_path(kind, subdivisions, folder=None):
    """Path of one cached file (not generated)."""
    return Path(folder or cache_dir()) / f"ico{subdivisions}-{KINDS[kind]}"


def ensure(kinds, subdivisions, folder=None, log=None):
    """Generate the missing files of ``kinds`` for ``subdivisions`` and return their paths.

    Parameters
    ----------
    kinds : iterable of str
        Keys of :data:`KINDS`.
    subdivisions : int
        Icosphere subdivision level.
    folder : path-like, optional
        Cache folder (default :func:`cache_dir`).
    log : callable, optional
        Called with a one-line message for each file generated.

    Returns
    -------
    dict of str to pathlib.Path
    """
    paths = {kind: mesh_path(kind, subdivisions, folder) for kind in kinds}
    missing = {kind: path for kind, path in paths.items() if not _valid(kind, path, subdivisions)}
    if missing:
        mesh = icosphere(subdivisions)
        for kind, path in missing.items():
            if log:
                log(f"generating {path} ({triangle_count(subdivisions):,} triangles)")
            partial = path.with_name(path.name + ".part")
            _write(kind, mesh, partial)
            os.replace(partial, path)
    return paths


def _valid(kind, path, subdivisions):
    if not path.is_file():
        return False
    if kind == "stl":
        return path.stat().st_size == 84 + 50 * triangle_count(subdivisions)
    return path.stat().st_size > 0


def small_stl(path, faces=200):
    """Write a binary STL of the first ``faces`` triangles of icosphere(2) (10,084 bytes for 200)."""
    path = Path(path)
    if path.is_file() and path.stat().st_size == 84 + 50 * faces:
        return path
    mesh = icosphere(2)
    part = mesh.submesh([list(range(faces))], append=True)
    _write_binary_stl(part, path)
    return path


#: The big GLB of the node-mode row: this many copies of the level's mesh.glb (315 MB at s=8).
GLB_COPIES = 10


def glb_copies_path(subdivisions, copies=GLB_COPIES, folder=None):
    """Path of the cached GLB holding ``copies`` copies of ``mesh.glb`` (not generated)."""
    return Path(folder or cache_dir()) / f"ico{subdivisions}-mesh-x{copies}.glb"


def glb_copies(subdivisions, copies=GLB_COPIES, folder=None, log=None):
    """Write (once) a GLB of ``copies`` meshes side by side, each with its own copy of ``mesh.glb``'s BIN chunk.

    Made from the JSON and BIN chunk of ``mesh.glb`` with ``json``/``struct``
    alone: mesh ``k`` has its own accessors and bufferViews into copy ``k`` of
    the bytes, under its own node translated ``3k`` along x. The BIN chunk is
    written copy by copy, so this holds one copy in memory.
    """
    import json
    import struct

    path = glb_copies_path(subdivisions, copies, folder)
    source = ensure(["glb"], subdivisions, folder=folder, log=log)["glb"]
    data = source.read_bytes()
    json_len = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + json_len])
    bin_len = struct.unpack_from("<I", data, 20 + json_len)[0]
    chunk = memoryview(data)[28 + json_len : 28 + json_len + bin_len]
    expected = 12 + 8 + 8 + copies * bin_len  # plus the JSON chunk, checked below
    if path.is_file() and path.stat().st_size > expected:
        return path
    if log:
        log(f"generating {path} ({copies} copies of {source.name})")
    accessors, views, meshes, nodes = [], [], [], []
    for k in range(copies):
        for view in doc["bufferViews"]:
            views.append({**view, "byteOffset": view.get("byteOffset", 0) + k * bin_len})
        for acc in doc["accessors"]:
            accessors.append({**acc, "bufferView": acc["bufferView"] + k * len(doc["bufferViews"])})
        for mesh in doc["meshes"]:
            prims = [
                {
                    **prim,
                    "attributes": {a: i + k * len(doc["accessors"]) for a, i in prim["attributes"].items()},
                    **({"indices": prim["indices"] + k * len(doc["accessors"])} if "indices" in prim else {}),
                }
                for prim in mesh["primitives"]
            ]
            meshes.append({**mesh, "primitives": prims})
            nodes.append({"mesh": len(meshes) - 1, "translation": [3.0 * k, 0.0, 0.0]})
    big = {
        **doc,
        "scene": 0,
        "scenes": [{"nodes": list(range(len(nodes)))}],
        "nodes": nodes,
        "meshes": meshes,
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": copies * bin_len}],
    }
    text = json.dumps(big, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    partial = path.with_name(path.name + ".part")
    with open(partial, "wb") as out:
        out.write(struct.pack("<4sII", b"glTF", 2, 12 + 8 + len(text) + 8 + copies * bin_len))
        out.write(struct.pack("<II", len(text), 0x4E4F534A) + text)
        out.write(struct.pack("<II", copies * bin_len, 0x004E4942))
        for _ in range(copies):
            out.write(chunk)
    os.replace(partial, path)
    return path


#: The batch: this many files, cycling these kinds, of this icosphere level (5,120 triangles).
BATCH_COUNT, BATCH_KINDS, BATCH_LEVEL = 200, ("stl", "obj", "glb"), 4


def batch_paths(folder):
    """The paths of the batch files in ``folder`` (not generated): ``part000.stl``, ``part001.obj``, …"""
    folder = Path(folder)
    return [folder / f"part{i:03d}{Path(KINDS[BATCH_KINDS[i % len(BATCH_KINDS)]]).suffix}" for i in range(BATCH_COUNT)]


def small_batch(folder):
    """Write the batch files (copies of icosphere(4) as STL, OBJ, GLB in turn) into ``folder``.

    Returns
    -------
    list of pathlib.Path
        The files, in order.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    templates = ensure(BATCH_KINDS, BATCH_LEVEL, folder=folder.parent)
    paths = batch_paths(folder)
    for index, target in enumerate(paths):
        template = templates[BATCH_KINDS[index % len(BATCH_KINDS)]]
        if not target.is_file() or target.stat().st_size != template.stat().st_size:
            target.write_bytes(template.read_bytes())
    return paths


def repeated_obj(src, dst, copies):
    """Write ``copies`` copies of a trimesh-exported OBJ (v, vn, then ``f a//a b//b c//c``) into one file.

    Copy ``k`` repeats the ``v``/``vn`` lines byte for byte (the spheres
    coincide) and its faces point at its own vertices, so the file keeps the
    source's mix of lines and is a valid OBJ of ``copies`` closed meshes. It is
    written piece by piece; a 2 GB file takes about a minute.

    Returns
    -------
    pathlib.Path
        ``dst``.
    """
    import numpy as np

    from rotcli.formats.textnum import format_grid

    data = Path(src).read_bytes()
    first_face = data.index(b"\nf ") + 1
    head, faces_text = data[:first_face], data[first_face:]
    vertex_lines = head[head.index(b"\nv ") + 1 :] if not head.startswith(b"v ") else head
    vertices = vertex_lines.count(b"\nv ") + vertex_lines.startswith(b"v ")
    ints = np.array(faces_text.replace(b"f", b" ").replace(b"/", b" ").split(), dtype=np.int64).reshape(-1, 6)
    del data, faces_text
    after = [b"\x01", b" ", b"\x01", b" ", b"\x01", b"\n"]
    tmp = Path(str(dst) + ".part")
    with open(tmp, "wb") as out:
        for k in range(copies):
            out.write(head if k == 0 else vertex_lines)
            for rows in np.array_split(ints, 16):
                text = format_grid((rows + k * vertices).astype(np.float64), after)
                out.write(b"f " + text.replace(b"\x01", b"//").replace(b"\n", b"\nf ") + b"\n")
    tmp.replace(dst)
    return Path(dst)


def torus_obj(path, faces, rows_per_piece=256):
    """Write a closed torus (genus 1) as an OBJ with ``v``, ``vn`` and ``f a//a`` lines, in pieces.

    The torus is a ``u × w`` grid of quads on radii 2 and 1 (``u = w =
    round(sqrt(faces / 2))``), each quad two triangles wound counter-clockwise
    seen from outside; memory stays flat whatever ``faces`` is.

    Parameters
    ----------
    path : path-like
        Written through a ``.part`` file renamed at the end; kept while it exists.
    faces : int
        Wanted triangle count (the file has ``2 u w`` of them).

    Returns
    -------
    pathlib.Path
    """
    import numpy as np

    path = Path(path)
    if path.is_file() and path.stat().st_size > 0:
        return path
    side = max(3, round((faces / 2) ** 0.5))
    theta = np.arange(side) * (2 * np.pi / side)
    partial = path.with_name(path.name + ".part")
    with open(partial, "w", encoding="ascii", newline="\n") as out:
        out.write(f"# rotcli benchmark torus: {side * side} vertices, {2 * side * side} faces\n")
        for kind in ("v", "vn"):
            for start in range(0, side, rows_per_piece):
                u = theta[start : start + rows_per_piece, None]
                ring = np.broadcast_to(theta[None, :], (len(u), side))
                cu, su, cv, sv = np.cos(u), np.sin(u), np.cos(ring), np.sin(ring)
                if kind == "v":
                    xyz = np.stack([(2 + cv) * cu, (2 + cv) * su, sv], axis=-1)
                else:
                    xyz = np.stack([cv * cu, cv * su, sv], axis=-1)
                rows = xyz.reshape(-1, 3)
                out.write((f"{kind} %.9g %.9g %.9g\n" * len(rows)) % tuple(rows.ravel()))
        column = np.arange(side)
        for start in range(0, side, rows_per_piece):
            i = np.arange(start, min(side, start + rows_per_piece))[:, None]
            a = i * side + column
            b = ((i + 1) % side) * side + column
            c = ((i + 1) % side) * side + (column + 1) % side
            d = i * side + (column + 1) % side
            tris = np.stack([np.stack([a, b, c], -1), np.stack([a, c, d], -1)], axis=2).reshape(-1, 3) + 1
            corners = np.repeat(tris.ravel(), 2)
            out.write(("f %d//%d %d//%d %d//%d\n" * len(tris)) % tuple(corners))
    os.replace(partial, path)
    return path


def main(argv):
    import argparse

    parser = argparse.ArgumentParser(description="Generate the cached benchmark meshes and print their paths.")
    parser.add_argument("levels", nargs="*", type=int, help="icosphere subdivision levels (default 8)")
    parser.add_argument("--folder", help="cache folder (default $ROTCLI_BENCH_CACHE or ~/.cache/rotcli-bench)")
    parser.add_argument("--kinds", default=",".join(KINDS), help="comma-separated: " + ",".join(KINDS))
    parser.add_argument("--small", metavar="PATH", help="also write the 10 KB STL here")
    parser.add_argument("--batch", metavar="DIR", help="also write the 200 small files here")
    parser.add_argument("--torus-obj", metavar="PATH", help="also write the big torus OBJ here")
    parser.add_argument("--faces", type=int, default=20_971_520, help="faces of --torus-obj (default 20,971,520)")
    parser.add_argument(
        "--glb-copies", type=int, metavar="N", help="also write the GLB of N copies of each level's mesh.glb"
    )
    parser.add_argument(
        "--repeat-obj",
        nargs=3,
        metavar=("SRC", "DST", "COPIES"),
        help="also write COPIES copies of the OBJ SRC into DST (see repeated_obj)",
    )
    args = parser.parse_args(argv)
    folder = args.folder or cache_dir()
    kinds = [k for k in args.kinds.split(",") if k]
    log = lambda msg: print(f"[gen] {msg}", file=sys.stderr, flush=True)  # noqa: E731
    for level in args.levels or ([] if args.small or args.batch or args.torus_obj else [8]):
        for kind, path in ensure(kinds, level, folder=folder, log=log).items():
            print(f"{kind:5} {path} {path.stat().st_size:,} bytes")
    if args.glb_copies:
        for level in args.levels or [8]:
            path = glb_copies(level, args.glb_copies, folder=folder, log=log)
            print(f"glbx  {path} {path.stat().st_size:,} bytes")
    if args.torus_obj:
        print(f"torus {torus_obj(args.torus_obj, args.faces)}")
    if args.small:
        print(f"small {small_stl(args.small)}")
    if args.batch:
        print(f"batch {len(small_batch(args.batch))} files in {args.batch}")
    if args.repeat_obj:
        src, dst, copies = args.repeat_obj
        print(f"obj   {repeated_obj(src, dst, int(copies))}")


if __name__ == "__main__":
    main(sys.argv[1:])
