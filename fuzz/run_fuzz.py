"""Mutation fuzzing of rotcli's readers and the spec language.

Each target feeds inputs to the library and accepts exactly two outcomes: the
call returns, or it raises :class:`rotcli.errors.RotcliError` (the CLI turns
that into one ``rotcli: error:`` line with the documented exit code). Any other
exception -- including ``MemoryError`` under the address-space limit and
``RecursionError`` -- and any input that takes longer than ``--slow`` seconds
is a failure; failing inputs are saved under ``fuzz/crashes/<target>/``.

Targets
-------
``stl``, ``obj``, ``glb``
    Seed files (the corpus under ``../shared/corpus`` when present, the sample
    meshes, small generated files) mutated by bit flips, interesting-value
    overwrites, truncations, insertions, deletions, duplicated chunks and
    splices of two seeds; GLB also by edits of its JSON chunk with the
    container rebuilt, so the mutation reaches past the size checks. Each input
    goes through the native reader (``world_positions``, ``rotate`` in every
    mode), the checks before trimesh (:func:`rotcli.formats.convert.validate`)
    and the independent reader behind ``info``/``--check`` (``file_info``).
``draco``, ``meshopt``
    The Draco and meshopt GLB fixtures of ``tests/fixtures/optimised/`` mutated
    as ``glb``, decoded by ``world_positions`` (``--pivot``) and the reader
    behind ``info``/``--check`` (:mod:`rotcli.formats.gltf_decode`), baked,
    and each Draco stream parsed for its quantisation
    (:func:`rotcli.formats.draco_bitstream.read_quantization`).
``spec``
    Random strings mixing spec keywords, numbers, units, separators and any
    character, through :func:`rotcli.core.spec.parse_specs`.

Usage::

    python fuzz/run_fuzz.py                       # every target for 600 s
    python fuzz/run_fuzz.py --seconds 60 stl glb  # some targets, shorter

Exit status: 0 when no target found a failure, 1 otherwise.
"""

import argparse
import hashlib
import io
import json
import os
import random
import re
import resource
import struct
import sys
import time
import traceback
import warnings
from functools import partial
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402

from rotcli.errors import RotcliError  # noqa: E402
from rotcli.formats import Source  # noqa: E402

CORPUS = REPO.parent / "shared" / "corpus"
CRASHES = REPO / "fuzz" / "crashes"
#: Seeds larger than this are skipped: mutation throughput matters more than size.
MAX_SEED_BYTES = 256 * 1024
TARGETS = ("stl", "obj", "glb", "draco", "meshopt", "spec")
INTERESTING = [0, 1, 2, 3, 0x7F, 0x80, 0xFF, 0x7FFF, 0x8000, 0xFFFF, 0x7FFFFFFF, 0x80000000, 0xFFFFFFFF]
INTERESTING_TEXT = [
    b"0",
    b"-1",
    b"1e999",
    b"-1e999",
    b"nan",
    b"inf",
    b"4294967295",
    b"1099511627776",
    b"1e308",
    b"",
    b" ",
    b"[",
    b"{",
    b'"',
    b"null",
    b"true",
    b"-0",
    b"1.5",
    b"999999999999",
]
MATRIX = np.array([[0.0, -1.0, 0.0, 1.5], [1.0, 0.0, 0.0, -2.0], [0.0, 0.0, 1.0, 0.25], [0.0, 0.0, 0.0, 1.0]])


# --------------------------------------------------------------------------- seeds


def _generated_seeds(fmt):
    """Small valid files built in code, so the fuzzer works without the corpus."""
    tri = np.array([[0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0]] * 3, dtype="<f4")
    if fmt == "stl":
        records = np.zeros(3, dtype=[("f", "<f4", (12,)), ("a", "<u2")])
        records["f"] = tri
        binary = b"solid but binary".ljust(80) + struct.pack("<I", 3) + records.tobytes()
        ascii_ = (
            b"solid s\n" + b" facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 0\n"
            b"   vertex 0 1 0\n  endloop\n endfacet\nendsolid s\n"
        )
        return [binary, ascii_, ascii_.replace(b"\n", b"\r\n")]
    if fmt == "obj":
        text = (
            "# c é\nmtllib m.mtl\no a\nv 0 0 0\nv 1 0 0 1\nv 0 1 0 0.5 0.5 0.5\nvt 0 0\nvn 0 0 1\n"
            "usemtl x\nf 1/1/1 2/1/1 3/1/1\nf -1 -2 -3\n"
        )
        return [
            text.encode(),
            b"\xef\xbb\xbf" + text.replace("\n", "\r\n").encode(),
            b"\xff\xfe" + text.encode("utf-16-le"),
            b"\xfe\xff" + text.encode("utf-16-be"),
        ]
    if fmt == "glb":
        pos = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype="<f4").tobytes()
        idx = np.array([0, 1, 2, 0], dtype="<u2").tobytes()
        doc = {
            "asset": {"version": "2.0"},
            "scene": 0,
            "scenes": [{"nodes": [0]}],
            "nodes": [{"children": [1], "rotation": [0, 0, 0.7071068, 0.7071068]}, {"mesh": 0}],
            "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 0}, "indices": 1}]}],
            "accessors": [
                {
                    "bufferView": 0,
                    "componentType": 5126,
                    "count": 3,
                    "type": "VEC3",
                    "min": [0, 0, 0],
                    "max": [1, 1, 0],
                },
                {"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"},
            ],
            "bufferViews": [{"buffer": 0, "byteLength": 36}, {"buffer": 0, "byteOffset": 36, "byteLength": 6}],
            "buffers": [{"byteLength": 44}],
        }
        return [build_glb(json.dumps(doc).encode(), pos + idx)]
    return []


def seeds(fmt):
    """Seed inputs for a format: generated files, sample meshes and small corpus files."""
    if fmt in COMPRESSED:  # Draco also at other bits, methods and speeds (*_draco_q11.glb, ...)
        pattern = "*_draco*.glb" if fmt == "draco" else f"*_{fmt}.glb"
        return [p.read_bytes() for p in sorted((REPO / "tests" / "fixtures" / "optimised").glob(pattern))]
    found = list(_generated_seeds(fmt))
    patterns = {"stl": ("*.stl", "*.STL"), "obj": ("*.obj",), "glb": ("*.glb",)}[fmt]
    for folder in (REPO / "sample_meshes", CORPUS):
        if not folder.is_dir():
            continue
        for pattern in patterns:
            for path in sorted(folder.rglob(pattern)):
                if path.is_file() and path.stat().st_size <= MAX_SEED_BYTES:
                    found.append(path.read_bytes())
    return found


# --------------------------------------------------------------------------- GLB helpers


def build_glb(json_bytes, bin_chunk=b""):
    json_bytes = json_bytes + b" " * (-len(json_bytes) % 4)
    body = struct.pack("<II", len(json_bytes), 0x4E4F534A) + json_bytes
    if bin_chunk:
        bin_chunk = bin_chunk + b"\0" * (-len(bin_chunk) % 4)
        body += struct.pack("<II", len(bin_chunk), 0x004E4942) + bin_chunk
    return struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body


def split_glb(data):
    """(json bytes, bin bytes) of a well-formed GLB, or ``None``."""
    if len(data) < 20 or data[:4] != b"glTF":
        return None
    length = struct.unpack_from("<I", data, 12)[0]
    if 20 + length > len(data):
        return None
    json_bytes = data[20 : 20 + length]
    rest = data[20 + length :]
    bin_chunk = b""
    if len(rest) >= 8:
        size = struct.unpack_from("<I", rest, 0)[0]
        bin_chunk = rest[8 : 8 + size]
    return json_bytes, bin_chunk


# --------------------------------------------------------------------------- mutations

_NUMBER = re.compile(rb"-?\d+(?:\.\d+)?(?:[eE][+-]?\d+)?")


def mutate(rng, data, pool, fmt):
    """One mutated input from ``data`` (1-4 stacked byte/text mutations, sometimes structural)."""
    if fmt == "glb" and rng.random() < 0.5:
        parts = split_glb(data)
        if parts is not None:
            json_bytes, bin_chunk = parts
            json_bytes = _mutate_text(rng, json_bytes)
            if rng.random() < 0.3:
                bin_chunk = _mutate_bytes(rng, bin_chunk, pool)
            return build_glb(json_bytes, bin_chunk)
    if fmt in ("stl", "obj") and rng.random() < 0.3 and data[:1].isascii():
        return _mutate_text(rng, data)
    out = data
    for _ in range(rng.randint(1, 4)):
        out = _mutate_bytes(rng, out, pool)
    return out


def _mutate_text(rng, text):
    """Replace numbers and tokens of a text (JSON, OBJ, ASCII STL) by interesting ones."""
    out = bytearray(text)
    for _ in range(rng.randint(1, 3)):
        numbers = list(_NUMBER.finditer(out))
        choice = rng.random()
        if numbers and choice < 0.7:
            m = rng.choice(numbers)
            out[m.start() : m.end()] = rng.choice(INTERESTING_TEXT)
        elif out and choice < 0.85:
            k = rng.randrange(len(out))
            out[k:k] = rng.choice(INTERESTING_TEXT)
        elif out:
            k = rng.randrange(len(out))
            del out[k : k + rng.randint(1, 16)]
    return bytes(out)


def _mutate_bytes(rng, data, pool):
    out = bytearray(data)
    kind = rng.randrange(8)
    if not out:
        return bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 100)))
    k = rng.randrange(len(out))
    if kind == 0:  # bit flips
        for _ in range(rng.randint(1, 8)):
            j = rng.randrange(len(out))
            out[j] ^= 1 << rng.randrange(8)
    elif kind == 1:  # interesting little-endian integer
        width = rng.choice((1, 2, 4))
        value = rng.choice(INTERESTING) & ((1 << (8 * width)) - 1)
        out[k : k + width] = value.to_bytes(width, "little")
    elif kind == 2:  # truncation
        del out[k:]
    elif kind == 3:  # delete a chunk
        del out[k : k + rng.randint(1, 64)]
    elif kind == 4:  # insert random bytes
        out[k:k] = bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 32)))
    elif kind == 5:  # duplicate a chunk
        n = rng.randint(1, 256)
        out[k:k] = out[k : k + n]
    elif kind == 6:  # splice with another seed
        other = rng.choice(pool)
        j = rng.randrange(len(other) + 1)
        out = out[:k] + other[j:]
    else:  # the count / length fields at fixed offsets (STL count, GLB lengths)
        offset = rng.choice((8, 12, 16, 80))
        if offset + 4 <= len(out):
            out[offset : offset + 4] = rng.choice(INTERESTING).to_bytes(4, "little")
    return bytes(out)


# --------------------------------------------------------------------------- executors


#: Targets that are GLB files of tests/fixtures/optimised/ in one compression, mutated like ``glb``:
#: each input is decoded (rotcli.formats.gltf_decode) by world_positions and by the trimesh reader.
COMPRESSED = ("draco", "meshopt")


_DRACO_EXT, _MESHOPT_EXT = "KHR_draco_mesh_compression", "EXT_meshopt_compression"
#: Counts a lying header or bufferView declares (2^31 vertices among them).
HUGE_COUNTS = [0, 1, 3, 0xFFFF, 1 << 24, (1 << 31) - 1, 1 << 31, 3 << 30, 0xFFFFFFFF, 1 << 40]


def mutate_compressed(rng, data, target):
    """Mutate one compressed stream of a Draco or meshopt GLB: truncate, flip bits or make it lie.

    The GLB is taken apart and rebuilt around the edited stream, so the mutation
    reaches the decoder past the container and JSON checks: for Draco, the
    stream's bytes or its header counts (a varint replaced by a huge count); for
    meshopt, the stream's bytes or the extension's ``count``, ``byteLength`` and
    ``byteStride``. ``None`` when ``data`` is not such a GLB.
    """
    parts = split_glb(data)
    if parts is None:
        return None
    try:
        doc = json.loads(parts[0])
    except ValueError:
        return None
    blob = bytearray(parts[1])
    if target == "draco":
        refs = [
            prim["extensions"][_DRACO_EXT]
            for mesh in doc.get("meshes", [])
            for prim in mesh.get("primitives", [])
            if _DRACO_EXT in (prim.get("extensions") or {})
        ]
        views = [doc["bufferViews"][ref["bufferView"]] for ref in refs]
    else:
        views = [
            v["extensions"][_MESHOPT_EXT] for v in doc.get("bufferViews", []) if _MESHOPT_EXT in v.get("extensions", {})
        ]
    if not views:
        return None
    view = rng.choice(views)
    start, length = view.get("byteOffset", 0), view["byteLength"]
    stream = bytearray(blob[start : start + length])
    kind = rng.randrange(4)
    if kind == 0 and stream:  # truncation
        stream = stream[: rng.randrange(len(stream))]
    elif kind == 1 and stream:  # bit flips
        for _ in range(rng.randint(1, 8)):
            j = rng.randrange(len(stream))
            stream[j] ^= 1 << rng.randrange(8)
    elif kind == 2 and target == "draco" and len(stream) > 13:  # a header count lies
        j = rng.randrange(11, min(len(stream), 20))
        stream[j : j + 1] = _varint(rng.choice(HUGE_COUNTS))
    elif kind == 2:
        key = rng.choice(("count", "byteLength", "byteStride"))
        view[key] = rng.choice(HUGE_COUNTS)
        if key == "count":
            owner = next(v for v in doc["bufferViews"] if v.get("extensions", {}).get(_MESHOPT_EXT) is view)
            owner["byteLength"] = view["count"] * view["byteStride"]
    else:  # interesting values over the stream's bytes
        stream = bytearray(_mutate_bytes(rng, bytes(stream), [bytes(stream)]))
    blob += b"\0" * (-len(blob) % 4)
    view.update(byteOffset=len(blob), byteLength=len(stream))
    blob += stream
    if doc.get("buffers"):
        doc["buffers"][0]["byteLength"] = len(blob)
    return build_glb(json.dumps(doc).encode(), bytes(blob))


def _draco_streams(data):
    """The bytes of each Draco bufferView a GLB names (what its JSON and BIN chunk let be found)."""
    parts = split_glb(data)
    try:
        doc = json.loads(parts[0]) if parts else {}
        views = {
            prim["extensions"][_DRACO_EXT]["bufferView"]
            for mesh in doc.get("meshes", [])
            for prim in mesh.get("primitives", [])
            if _DRACO_EXT in (prim.get("extensions") or {})
        }
        found = [doc["bufferViews"][v] for v in sorted(views)]
        return [parts[1][v.get("byteOffset", 0) : v.get("byteOffset", 0) + v["byteLength"]] for v in found]
    except (ValueError, TypeError, KeyError, IndexError, AttributeError):  # a JSON the mutation broke
        return []


def _parse_quantization(stream):
    from rotcli.formats.draco_bitstream import read_quantization

    read_quantization(bytes(stream))


def _varint(value):
    out = bytearray()
    while True:
        low, value = value & 0x7F, value >> 7
        out.append(low | (0x80 if value else 0))
        if not value:
            return bytes(out)


def exercise_compressed(data, folder):
    """Decode one mutated compressed GLB the ways info, --pivot and --check do, bake it (decoded,
    rotated and encoded again) and parse its Draco streams' quantisation (also those DracoPy refuses,
    which the bake never parses); RotcliError is fine."""
    from rotcli.formats import gltf
    from rotcli.ops.scene import meshes

    path = Path(folder) / "fuzz.glb"
    path.write_bytes(data)
    steps = (
        lambda: gltf.world_positions(Source(data, path, "glb")),
        lambda: meshes.load(path),
        lambda: gltf.rotate(Source(data, path, "glb"), MATRIX, mode="bake", output_name="o.glb"),
        *(partial(_parse_quantization, stream) for stream in _draco_streams(data)),
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for step in steps:
            try:
                step()
            except RotcliError:
                pass


def exercise_mesh(fmt, data, folder):
    """Feed one mesh input through every reader; RotcliError is fine, anything else raises."""
    from rotcli.formats import convert, native_module

    name = {"stl": "fuzz.stl", "obj": "fuzz.obj", "glb": "fuzz.glb"}[fmt]
    source = Source(data, Path(folder) / name, fmt)
    module = native_module(fmt)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for step in _steps(fmt, module, source, convert):
            try:
                step()
            except RotcliError:
                pass


def _steps(fmt, module, source, convert):
    yield lambda: module.world_positions(source)
    if fmt == "glb":
        yield lambda: module.rotate(source, MATRIX, mode="node", output_name="o.glb", output_format="glb")
        yield lambda: module.rotate(source, MATRIX, mode="bake", output_name="o.gltf", output_format="gltf")
        yield lambda: _same_outcome(  # a GLB file is baked in place; standard input in copies
            lambda: module.rotate(source, MATRIX, mode="bake", output_name="o.glb").data,
            lambda: (
                module.rotate(
                    Source(bytearray(source.data), source.path, "glb"), MATRIX, mode="bake", output_name="o.glb"
                ).data
            ),
        )
    else:
        yield lambda: module.rotate(source, MATRIX, mode="bake", output_name="o." + fmt)
    if fmt in ("stl", "obj"):
        yield lambda: _same_outcome(
            lambda: module.rotate(source, MATRIX, mode="bake", output_name="o." + fmt).data,
            lambda: _streamed(module, source),
        )
    if fmt == "obj":
        yield lambda: _same_outcome(
            lambda: _bounds(module.world_positions(source)),
            lambda: _bounds(_stream(module, source).extreme_positions()),
        )
    if fmt == "obj":
        yield lambda: _same_outcome(lambda: _welded(source, as_read=True), lambda: _welded(source, as_read=False))
    yield lambda: convert.validate(source)
    yield lambda: _info(source)


def _welded(source, as_read):
    """The meshes info and --check hold, welded as the file is read or after (the same bytes either way)."""
    from rotcli.ops.scene import meshes
    from rotcli.ops.scene.weld import weld

    source.path.write_bytes(source.data)
    try:
        loaded = meshes.load(source.path, welded=as_read)
    finally:
        source.path.unlink()
    parts = []
    for mesh in loaded.meshes:
        count = mesh.vertex_count
        if as_read and mesh.vertex_map is not None:  # a plain OBJ; others are read as without welded
            mesh.weld_faces()
            points, faces = mesh.vertices, mesh.faces
        else:
            points, faces = weld(mesh.vertices, mesh.faces)
        parts += [points.tobytes(), np.asarray(faces, dtype=np.int64).tobytes(), str(count).encode()]
    return b"|".join(parts)


def _info(source):
    # What info and --check read: rotcli's own glTF and STL readers, welding, topology (a file: they read paths).
    from rotcli.ops.inspect.info import file_info

    source.path.write_bytes(source.data)
    try:
        file_info(source.path)
    finally:
        source.path.unlink()


#: Pieces of the OBJ stream per input while fuzzing: a mutant spans several, at random places.
OBJ_PIECES = 8


def _stream(module, source):
    """``open_stream`` of the input written to its file (an OBJ in about :data:`OBJ_PIECES` pieces)."""
    source.path.write_bytes(source.data)
    stream = module.open_stream(source.path)
    if source.format == "obj":
        stream.PIECE = max(16, len(source.data) // OBJ_PIECES)
    return stream


def _streamed(module, source):
    """The STL or OBJ rotated through ``open_stream`` from a file (the in-memory result when it does not stream)."""
    stream = _stream(module, source)
    if stream is None:
        return module.rotate(source, MATRIX, mode="bake", output_name="o." + source.format).data
    out = io.BytesIO()
    stream.write_rotated(out, MATRIX)
    return out.getvalue()


def _bounds(points):
    """The bounding box of points (or of per-piece extremes) as bytes; empty when there are none."""
    from rotcli.core.bounds import column_bounds

    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if not len(points):
        return b""
    bounds = np.array(column_bounds(points))
    return np.where(np.isnan(bounds), np.nan, bounds).tobytes()  # one NaN, whichever point gave it


def _same_outcome(first, second):
    """Both give the same bytes, or the same RotcliError message; else AssertionError (a finding)."""
    results = []
    for run in (first, second):
        try:
            results.append(("ok", bytes(run())))
        except RotcliError as exc:
            results.append(("error", str(exc)))
    if results[0] != results[1]:
        raise AssertionError(f"paths disagree: {results[0][0]} / {results[1][0]}")
    if results[0][0] == "error":
        raise RotcliError(results[0][1])


_SPEC_WORDS = [
    "x",
    "y",
    "z",
    "axis",
    "euler",
    "quat",
    "quat-xyzw",
    "rotvec",
    "matrix",
    "align",
    "zup-to-yup",
    "yup-to-zup",
    "XYZ",
    "zxz",
    "ZXZ",
    "xyw",
    "deg",
    "rad",
    "turn",
    "°",
    ":",
    ",",
    "-",
    "+",
    "e",
    "1e999",
    "nan",
    "inf",
    "0",
    "90",
    "-45.5",
    "1e-320",
    ".",
    "0x10",
    " ",
    "\n",
    "\0",
    "1_000",
]


def random_spec(rng):
    """A string mixing spec vocabulary and arbitrary characters."""
    parts = []
    for _ in range(rng.randint(0, 12)):
        r = rng.random()
        if r < 0.6:
            parts.append(rng.choice(_SPEC_WORDS))
        elif r < 0.85:
            parts.append(repr(rng.uniform(-1e3, 1e3)) if rng.random() < 0.5 else str(rng.randint(-400, 400)))
        else:
            parts.append(chr(rng.randint(0, 0x2FFF)))
    return "".join(parts)


def exercise_spec(text):
    """Parse one spec (alone and composed); SpecError/UsageError are fine."""
    from rotcli.core.spec import parse_specs

    for specs in ([text], [text, "x:90"]):
        try:
            matrix = parse_specs(specs)
        except RotcliError:
            continue
        if matrix.shape != (4, 4) or not np.isfinite(matrix).all():
            raise AssertionError(f"parse_specs({specs!r}) returned a bad matrix {matrix!r}")


# --------------------------------------------------------------------------- driver


def fuzz_target(target, seconds, *, seed=0, slow=10.0, save=True, folder=None, max_inputs=None):
    """Run one target for ``seconds`` (or ``max_inputs``); return (inputs tried, list of failures).

    Each failure is ``(digest, summary)``; with ``save`` the input is written to
    ``fuzz/crashes/<target>/<digest>`` and the traceback beside it.
    """
    rng = random.Random(seed)
    folder = folder or (REPO / "build" / "fuzz-scratch")
    Path(folder).mkdir(parents=True, exist_ok=True)
    pool = seeds(target) if target != "spec" else []
    tried, failures = 0, []
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and (max_inputs is None or tried < max_inputs):
        if target == "spec":
            payload = random_spec(rng)
            data = payload.encode("utf-8", "surrogatepass")
            call = partial(exercise_spec, payload)
        else:
            seed_data = rng.choice(pool)
            data = None
            if target in COMPRESSED and rng.random() < 0.5:
                data = mutate_compressed(rng, seed_data, target)
            if data is None:
                data = mutate(rng, seed_data, pool, "glb" if target in COMPRESSED else target)
            if target in COMPRESSED:
                call = partial(exercise_compressed, data, folder)
            else:
                call = partial(exercise_mesh, target, data, folder)
        tried += 1
        start = time.monotonic()
        try:
            call()
            problem = None
        except Exception as exc:  # anything but RotcliError is a bug
            problem = f"{type(exc).__name__}: {exc}".splitlines()[0][:300]
            detail = traceback.format_exc()
        elapsed = time.monotonic() - start
        if problem is None and elapsed > slow:
            problem, detail = f"slow: {elapsed:.1f} s", ""
        if problem is not None:
            digest = hashlib.sha1(data).hexdigest()[:16]
            failures.append((digest, problem))
            if save:
                out = CRASHES / target
                out.mkdir(parents=True, exist_ok=True)
                (out / digest).write_bytes(data)
                (out / f"{digest}.txt").write_text(f"{problem}\n\n{detail}")
    return tried, failures


def limit_address_space(gib):
    limit = int(gib * (1 << 30))
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("targets", nargs="*", metavar="TARGET", help=f"some of {', '.join(TARGETS)} (default: all)")
    parser.add_argument("--seconds", type=float, default=600.0, help="time per target (default 600)")
    parser.add_argument("--seed", type=int, default=int(os.environ.get("ROTCLI_FUZZ_SEED", "0")))
    parser.add_argument("--slow", type=float, default=10.0, help="seconds after which one input counts as a hang")
    parser.add_argument("--memory-gib", type=float, default=8.0, help="address-space limit (0: none)")
    args = parser.parse_args(argv)
    unknown = [t for t in args.targets if t not in TARGETS]
    if unknown:
        parser.error(f"unknown target(s) {', '.join(unknown)}; choose from {', '.join(TARGETS)}")
    if args.memory_gib:
        limit_address_space(args.memory_gib)
    total_failures = 0
    for target in args.targets or TARGETS:
        start = time.monotonic()
        tried, failures = fuzz_target(target, args.seconds, seed=args.seed, slow=args.slow)
        total_failures += len(failures)
        print(f"{target}: {tried} inputs in {time.monotonic() - start:.0f} s, {len(failures)} failures", flush=True)
        for digest, problem in failures[:20]:
            print(f"  fuzz/crashes/{target}/{digest}: {problem}", flush=True)
    return 1 if total_failures else 0


if __name__ == "__main__":
    sys.exit(main())
