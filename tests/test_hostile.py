"""Hostile input files through every command: one error line, exit 3, nothing written.

DESIGN §3-§4: a malformed file ends in exactly one ``rotcli: error: …`` line
(``rotcli: warning:`` lines may precede it) with exit code 3, no traceback, the
destination keeps its old bytes and no ``.rotcli-*.tmp`` file is left. An
``internal error`` (exit 70) is always a bug. Sizes and counts are checked
against the bytes present before anything is allocated, so each case also runs
fast; the resource test repeats them in subprocesses under an 8 GiB
address-space limit and a 60 s timeout.

Every hostile file is built in code inside ``tmp_path``.
"""

import base64
import json
import os
import resource
import struct
import subprocess
import sys

import numpy as np
import pytest

from conftest import REPO, run

OLD = b"old destination bytes\n"


# --------------------------------------------------------------------------- builders


def stl_binary(facets, count=None, tail=b""):
    """A binary STL of ``facets`` (n, 4, 3) float32 records; ``count`` overrides the stored count."""
    facets = np.asarray(facets, dtype="<f4").reshape(-1, 12)
    records = np.zeros(len(facets), dtype=[("f", "<f4", (12,)), ("a", "<u2")])
    records["f"] = facets
    n = len(facets) if count is None else count
    return b"hostile binary stl".ljust(80, b" ") + struct.pack("<I", n) + records.tobytes() + tail


def tetra_facets():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=np.float32)
    faces = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    return np.array([[[0, 0, 0], v[a], v[b], v[c]] for a, b, c in faces], dtype=np.float32)


def ascii_stl(body):
    return ("solid hostile\n" + body + "endsolid hostile\n").encode()


GOOD_FACET = (
    " facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 0\n   vertex 0 1 0\n  endloop\n endfacet\n"
)


def gltf_json(positions=None, *, indices=None, extra=None, **overrides):
    """A one-triangle glTF JSON dict with its buffer as a data: URI, then ``overrides`` applied."""
    pos = np.array(positions if positions is not None else [[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype="<f4")
    blob = pos.tobytes()
    prim = {"attributes": {"POSITION": 0}}
    views = [{"buffer": 0, "byteOffset": 0, "byteLength": len(blob)}]
    accessors = [
        {"bufferView": 0, "componentType": 5126, "count": len(pos), "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]}
    ]
    if indices is not None:
        idx = np.asarray(indices, dtype="<u2").tobytes()
        idx += b"\0" * (-len(idx) % 4)
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(idx)})
        accessors.append({"bufferView": 1, "componentType": 5123, "count": len(indices), "type": "SCALAR"})
        prim["indices"] = 1
        blob += idx
    doc = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [prim]}],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [
            {"byteLength": len(blob), "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}
        ],
    }
    doc.update(overrides)
    if extra:
        extra(doc)
    return doc


def gltf_bytes(doc):
    return json.dumps(doc).encode()


def glb_from_json(json_bytes, bin_chunk=b""):
    json_bytes += b" " * (-len(json_bytes) % 4)
    chunks = struct.pack("<II", len(json_bytes), 0x4E4F534A) + json_bytes
    if bin_chunk:
        bin_chunk += b"\0" * (-len(bin_chunk) % 4)
        chunks += struct.pack("<II", len(bin_chunk), 0x004E4942) + bin_chunk
    return struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks


def glb_triangle():
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype="<f4").tobytes()
    doc = gltf_json()
    doc["buffers"] = [{"byteLength": len(pos)}]
    return glb_from_json(json.dumps(doc).encode(), pos)


def _set(path, value):
    """An ``extra`` callback setting ``doc[path...] = value``."""

    def apply(doc):
        target = doc
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value

    return apply


def _nodes(nodes, roots=(0,)):
    def apply(doc):
        doc["nodes"] = nodes
        doc["scenes"] = [{"nodes": list(roots)}]

    return apply


def _glb_chunk_past_end():
    data = bytearray(glb_triangle())
    struct.pack_into("<I", data, 12, 10_000)  # JSON chunk length
    return bytes(data)


def _glb_bin_chunk_huge():
    data = bytearray(glb_triangle())
    json_len = struct.unpack_from("<I", data, 12)[0]
    struct.pack_into("<I", data, 20 + json_len, 0xFFFFFFF0)
    return bytes(data)


def _glb_header_length_wrong():
    data = bytearray(glb_triangle())
    struct.pack_into("<I", data, 8, 0xFFFFFFFF)
    return bytes(data)


def _gltf_nonfinite():
    doc = gltf_json([[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    pos = np.array([[np.nan, 0, 0], [np.inf, 0, 0], [0, 1, 0]], dtype="<f4").tobytes()
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(pos).decode()
    return gltf_bytes(doc)


def _signalling_nan_stl():
    data = bytearray(stl_binary(tetra_facets()))
    words = np.frombuffer(data, dtype="<u4", count=(len(data) - 84) // 4, offset=84).copy()
    words[words == 0x3F800000] = 0x7F800001  # every 1.0 becomes a signalling NaN (numpy warns on casts)
    data[84 : 84 + 4 * len(words)] = words.tobytes()
    return bytes(data)


#: id -> (file name, bytes builder). Every one is malformed input: exit 3 everywhere.
HOSTILE = {
    # --- STL
    "stl-empty": ("e.stl", lambda: b""),
    "stl-count-4-billion": ("h.stl", lambda: stl_binary(tetra_facets(), count=0xFFFFFFFF)),
    "stl-count-mismatch": ("m.stl", lambda: stl_binary(tetra_facets(), count=7)),
    "stl-truncated": ("t.stl", lambda: stl_binary(tetra_facets())[:-73]),
    "stl-header-only": ("h.stl", lambda: b"x" * 83),
    "stl-nan-binary": ("n.stl", lambda: stl_binary(np.where(tetra_facets() == 1, np.nan, tetra_facets()))),
    "stl-inf-binary": ("i.stl", lambda: stl_binary(np.where(tetra_facets() == 1, np.inf, tetra_facets()))),
    "stl-signalling-nan-binary": ("s.stl", _signalling_nan_stl),
    "stl-ascii-not-numbers": ("a.stl", lambda: ascii_stl(GOOD_FACET.replace("vertex 1 0 0", "vertex one 0 0"))),
    "stl-ascii-nan": ("a.stl", lambda: ascii_stl(GOOD_FACET.replace("vertex 1 0 0", "vertex nan 0 inf"))),
    "stl-ascii-overflow": ("a.stl", lambda: ascii_stl(GOOD_FACET.replace("vertex 1 0 0", "vertex 1e999 0 0"))),
    "stl-ascii-unterminated-facet": ("a.stl", ("solid x\n" + GOOD_FACET[:-10]).encode),
    "stl-ascii-no-endsolid": ("a.stl", ("solid x\n" + GOOD_FACET).encode),
    "stl-ascii-two-vertices": ("a.stl", lambda: ascii_stl(GOOD_FACET.replace("   vertex 0 1 0\n", ""))),
    "stl-ascii-binary-junk": ("a.stl", lambda: b"solid " + bytes(range(256)) * 40),
    # --- OBJ
    "obj-empty": ("e.obj", lambda: b""),
    "obj-v-junk": ("j.obj", lambda: b"v 0 0 0\nv 1 zero 0\nv 0 1 0\nf 1 2 3\n"),
    "obj-v-too-few": ("j.obj", lambda: b"v 0 0 0\nv 1 0\nv 0 1 0\nf 1 2 3\n"),
    "obj-v-nan": ("n.obj", lambda: b"v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n"),
    "obj-v-overflow": ("n.obj", lambda: b"v 0 0 0\nv 1e999 0 0\nv 0 1 0\nf 1 2 3\n"),
    "obj-binary-junk": ("b.obj", lambda: np.random.default_rng(6).integers(0, 256, 20000, dtype=np.uint8).tobytes()),
    "obj-face-out-of-range": ("f.obj", lambda: b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99\n"),
    "obj-face-zero-index": ("f.obj", lambda: b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n"),
    # --- GLB
    "glb-empty": ("e.glb", lambda: b""),
    "glb-wrong-magic": ("w.glb", lambda: b"glTX" + glb_triangle()[4:]),
    "glb-json-chunk-past-end": ("c.glb", _glb_chunk_past_end),
    "glb-bin-chunk-4-gib": ("c.glb", _glb_bin_chunk_huge),
    "glb-header-length-wrong": ("c.glb", _glb_header_length_wrong),
    "glb-truncated": ("t.glb", lambda: glb_triangle()[:-5]),
    "glb-nested-brackets": ("n.glb", lambda: glb_from_json(b"[" * 400_000)),
    "glb-json-not-utf8": ("u.glb", lambda: glb_from_json(b"\xff\xfe{}")),
    # --- glTF
    "gltf-empty": ("e.gltf", lambda: b""),
    "gltf-not-json": ("n.gltf", lambda: b"this is not json {"),
    "gltf-nested-brackets": ("n.gltf", lambda: b"[" * 400_000),
    "gltf-nested-objects": ("n.gltf", lambda: b'{"a":' * 200_000),
    "gltf-huge-integer": (
        "n.gltf",
        lambda: gltf_bytes(gltf_json()).replace(b'"scene": 0', b'"scene": ' + b"9" * 50_000),
    ),
    "gltf-json-array": ("a.gltf", lambda: b"[1, 2, 3]"),
    "gltf-version-1": ("v.gltf", lambda: gltf_bytes(gltf_json(asset={"version": "1.0"}))),
    "gltf-no-asset": ("v.gltf", lambda: gltf_bytes({"scenes": []})),
    "gltf-accessor-count-1e12": (
        "a.gltf",
        lambda: gltf_bytes(gltf_json(extra=_set(["accessors", 0, "count"], 10**12))),
    ),
    "gltf-accessor-offset-2e40": (
        "a.gltf",
        lambda: gltf_bytes(gltf_json(extra=_set(["accessors", 0, "byteOffset"], 2**40))),
    ),
    "gltf-view-offset-2e40": (
        "a.gltf",
        lambda: gltf_bytes(gltf_json(extra=_set(["bufferViews", 0, "byteOffset"], 2**40))),
    ),
    "gltf-view-length-2e40": (
        "a.gltf",
        lambda: gltf_bytes(gltf_json(extra=_set(["bufferViews", 0, "byteLength"], 2**40))),
    ),
    "gltf-buffer-length-2e40": (
        "a.gltf",
        lambda: gltf_bytes(gltf_json(extra=_set(["buffers", 0, "byteLength"], 2**40))),
    ),
    "gltf-stride-huge": ("a.gltf", lambda: gltf_bytes(gltf_json(extra=_set(["bufferViews", 0, "byteStride"], 2**40)))),
    "gltf-accessor-no-view-1e12": (
        "a.gltf",
        lambda: gltf_bytes(
            gltf_json(extra=lambda d: d["accessors"][0].update(count=10**12) or d["accessors"][0].pop("bufferView"))
        ),
    ),
    "gltf-indices-out-of-range": ("i.gltf", lambda: gltf_bytes(gltf_json(indices=[0, 1, 999]))),
    "gltf-accessor-index-out-of-range": (
        "i.gltf",
        lambda: gltf_bytes(gltf_json(extra=_set(["meshes", 0, "primitives", 0, "attributes", "POSITION"], 5))),
    ),
    "gltf-skin-inverse-bind-matrices-out-of-range": (
        "k.gltf",
        lambda: gltf_bytes(
            gltf_json(
                extra=lambda d: (
                    d.update(skins=[{"joints": [0], "inverseBindMatrices": 99}]) or d["nodes"][0].update(skin=0)
                )
            )
        ),
    ),
    "gltf-image-buffer-view-out-of-range": (
        "v.gltf",
        lambda: gltf_bytes(gltf_json(images=[{"bufferView": 4294967295, "mimeType": "image/png"}])),
    ),
    "gltf-node-cycle": (
        "c.gltf",
        lambda: gltf_bytes(gltf_json(extra=_nodes([{"children": [1]}, {"children": [0], "mesh": 0}]))),
    ),
    "gltf-node-self-child": ("c.gltf", lambda: gltf_bytes(gltf_json(extra=_nodes([{"children": [0], "mesh": 0}])))),
    "gltf-node-two-parents": (
        "c.gltf",
        lambda: gltf_bytes(gltf_json(extra=_nodes([{"children": [i + 1, i + 1]} for i in range(40)] + [{"mesh": 0}]))),
    ),
    "gltf-bad-base64": (
        "b.gltf",
        lambda: gltf_bytes(
            gltf_json(extra=_set(["buffers", 0, "uri"], "data:application/octet-stream;base64,AAA$$$!!"))
        ),
    ),
    "gltf-image-bad-base64": ("b.gltf", lambda: gltf_bytes(gltf_json(images=[{"uri": "data:image/png;base64,@@@"}]))),
    "gltf-nonfinite-positions": ("f.gltf", _gltf_nonfinite),
    "gltf-nonfinite-matrix": (
        "f.gltf",
        lambda: gltf_bytes(gltf_json()).replace(b'{"mesh": 0}', b'{"mesh": 0, "translation": [1e999, 0, 0]}'),
    ),
    "gltf-nan-literal": (
        "f.gltf",
        lambda: gltf_bytes(gltf_json()).replace(b'{"mesh": 0}', b'{"mesh": 0, "translation": [NaN, 0, 0]}'),
    ),
    "gltf-missing-bin": ("m.gltf", lambda: gltf_bytes(gltf_json(extra=_set(["buffers", 0, "uri"], "absent.bin")))),
    "gltf-wrong-types": ("t.gltf", lambda: gltf_bytes(gltf_json(nodes={"mesh": 0}))),
    "gltf-sparse-index-out-of-range": (
        "s.gltf",
        lambda: gltf_bytes(
            gltf_json(
                indices=[999, 1, 2],
                extra=lambda d: d["accessors"][0].update(
                    sparse={
                        "count": 1,
                        "indices": {"bufferView": 1, "componentType": 5123},
                        "values": {"bufferView": 0},
                    }
                ),
            )
        ),
    ),
}

BAD_INPUT = 3

# Data-level faults (an index past the vertices, a NaN position) sit in bytes the
# lossless same-format paths never interpret: node mode copies every buffer,
# STL/OBJ/glTF bake rewrites positions and normals but never reads faces. Those
# paths carry such a file through unchanged (exit 0, nothing lost, nothing
# invented); every command that interprets the data (info, --check, render,
# cross-format, bake of the faulty attribute) refuses it with exit 3.
_NODE = {"apply-node", "apply-other-container", "apply-dry-run"}
_BAKE = {"apply-bake", "apply-bake-pivot"}
PASS_THROUGH = {
    "gltf-indices-out-of-range": _NODE | _BAKE,
    "gltf-nonfinite-positions": _NODE,
    "gltf-sparse-index-out-of-range": _NODE,
    "obj-face-out-of-range": _BAKE | {"apply-dry-run"},
    "obj-face-zero-index": _BAKE | {"apply-dry-run"},
}
#: --check of a carried-through file: the output is written, then its check refuses it.
_CHECKS = {"apply-check", "apply-node-check"}


def _commands(name):
    """(label, argv-builder) of every command a hostile file ``name`` goes through."""
    ext = os.path.splitext(name)[1]
    other = ".obj" if ext != ".obj" else ".stl"
    cmds = [
        ("apply-bake", lambda i, o: ["apply", i, "-r", "z:90", "--mode", "bake", "-o", o / f"out{ext}"]),
        (
            "apply-bake-pivot",
            lambda i, o: ["apply", i, "-r", "x:90", "--pivot", "center", "--mode", "bake", "-o", o / f"out{ext}"],
        ),
        ("apply-check", lambda i, o: ["apply", i, "-r", "z:90", "--check", "--mode", "bake", "-o", o / f"out{ext}"]),
        ("apply-cross", lambda i, o: ["apply", i, "-r", "y:90", "-o", o / f"out{other}"]),
        ("apply-dry-run", lambda i, o: ["apply", i, "-r", "y:90", "--dry-run", "-o", o / f"out{ext}"]),
        ("info", lambda i, o: ["info", i]),
        ("info-json", lambda i, o: ["info", "--json", i]),
    ]
    if ext in (".gltf", ".glb"):
        cmds += [
            ("apply-node", lambda i, o: ["apply", i, "-r", "z:90", "--mode", "node", "-o", o / f"out{ext}"]),
            ("apply-node-check", lambda i, o: ["apply", i, "-r", "z:90", "--check", "-o", o / f"out{ext}"]),
            (
                "apply-other-container",
                lambda i, o: ["apply", i, "-r", "z:90", "-o", o / ("out.glb" if ext == ".gltf" else "out.gltf")],
            ),
        ]
    return cmds


def outputs_of(argv):
    """The destination paths an argv would write (to pre-create with :data:`OLD`)."""
    return [a for k, a in enumerate(argv) if k and argv[k - 1] in ("-o", "--render")]


def assert_refused(result, destinations, folder, code=BAD_INPUT):
    """Exit ``code``, warnings then exactly one error line, no traceback, destinations untouched."""
    lines = result.stderr.strip().splitlines()
    context = f"exit {result.code}, stderr:\n{result.stderr}"
    assert result.code == code, context
    assert "Traceback" not in result.stderr and "internal error" not in result.stderr, context
    assert lines and lines[-1].startswith("rotcli: error: "), context
    assert all(line.startswith("rotcli: warning: ") for line in lines[:-1]), context
    for dest in destinations:
        assert dest.read_bytes() == OLD, f"{dest} was changed; {context}"
    assert not [p.name for p in folder.rglob(".rotcli-*")], context


def write_case(tmp_path, case):
    name, build = HOSTILE[case]
    src = tmp_path / "in"
    src.mkdir()
    path = src / name
    path.write_bytes(build())
    out = tmp_path / "out"
    out.mkdir()
    return path, out


@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_hostile_file_is_refused_by_every_command(tmp_path, case):
    path, out = write_case(tmp_path, case)
    original = path.read_bytes()
    for label, build in _commands(path.name):
        argv = build(path, out)
        dests = list(map(type(out), outputs_of(argv)))
        for dest in dests:
            dest.write_bytes(OLD)
        result = run(*argv)
        try:
            if label in PASS_THROUGH.get(case, ()):
                assert_carried_through(result, dests, tmp_path)
            elif case in PASS_THROUGH and label in _CHECKS:
                assert_refused(result, [], tmp_path, code=result.code if result.code in (1, 3) else 3)
            else:
                assert_refused(result, dests, tmp_path)
        except AssertionError as exc:
            raise AssertionError(f"{case} / {label}: {exc}") from None
    assert path.read_bytes() == original


def assert_carried_through(result, destinations, folder):
    """A lossless path that does not interpret the faulty bytes: success, or a clean refusal."""
    if result.code == BAD_INPUT:
        assert_refused(result, destinations, folder)
        return
    assert result.code == 0, result.stderr
    assert "error" not in result.stderr and "Traceback" not in result.stderr, result.stderr
    assert not [p.name for p in folder.rglob(".rotcli-*")]


@pytest.mark.render
@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_hostile_file_is_refused_by_render(tmp_path, case, gl):
    path, out = write_case(tmp_path, case)
    for argv in (
        ["render", path, "-o", out / "picture.png", "--size", "64"],
        ["render", path, "-r", "y:90", "-o", out / "picture.png", "--size", "64"],
        [
            "apply",
            path,
            "-r",
            "y:90",
            "--mode",
            "bake",
            "-o",
            out / ("o" + path.suffix),
            "--render",
            out / "picture.png",
        ],
    ):
        # apply --render of a carried-through file writes the mesh, then the picture is refused
        mesh = [out / ("o" + path.suffix)] if argv[0] == "apply" and case not in PASS_THROUGH else []
        dests = [out / "picture.png"] + mesh
        for dest in dests:
            dest.write_bytes(OLD)
        result = run(*argv)
        try:
            assert_refused(result, dests, tmp_path)
        except AssertionError as exc:
            raise AssertionError(f"{case} / {' '.join(map(str, argv[:4]))}: {exc}") from None


# --------------------------------------------------------------------------- bounded resources

#: The cases most likely to allocate or recurse without bound.
RESOURCE_CASES = [
    "stl-count-4-billion",
    "glb-nested-brackets",
    "glb-bin-chunk-4-gib",
    "gltf-accessor-count-1e12",
    "gltf-accessor-no-view-1e12",
    "gltf-view-offset-2e40",
    "gltf-node-two-parents",
    "gltf-node-cycle",
    "obj-binary-junk",
]
ADDRESS_SPACE = 8 << 30


def _limit_address_space():
    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE, ADDRESS_SPACE))


def rotcli_subprocess(*args, timeout=60):
    """Run ``python -m rotcli ARGS`` under the 8 GiB address-space limit (raises on timeout)."""
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.run(
        [sys.executable, "-m", "rotcli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        preexec_fn=_limit_address_space,
        env=env,
        cwd=REPO,
    )


_DRIVER = r"""
import contextlib, io, json, sys, time
from rotcli.cli import main
results = []
for argv in json.load(sys.stdin):
    start = time.monotonic()
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(argv)
    results.append([argv, code, time.monotonic() - start, err.getvalue()])
print(json.dumps(results))
"""


def test_every_hostile_file_within_8_gib(tmp_path):
    """All hostile files through apply (bake, node), info and render in one process under RLIMIT_AS = 8 GiB."""
    jobs = []
    for case, (name, build) in sorted(HOSTILE.items()):
        path = tmp_path / f"{case}{os.path.splitext(name)[1]}"
        path.write_bytes(build())
        out = tmp_path / "out" / f"{case}{path.suffix}"
        modes = ["bake", "node"] if path.suffix in (".gltf", ".glb") else ["bake"]
        jobs += [["apply", str(path), "-r", "z:90", "--mode", m, "--pivot", "center", "-o", str(out)] for m in modes]
        jobs += [["info", str(path)], ["render", str(path), "-r", "y:90", "-o", str(out) + ".png", "--size", "32"]]
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.run(
        [sys.executable, "-c", _DRIVER],
        input=json.dumps(jobs),
        capture_output=True,
        text=True,
        timeout=600,
        preexec_fn=_limit_address_space,
        env=env,
        cwd=REPO,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    results = json.loads(proc.stdout)
    assert len(results) == len(jobs) and sum(code == 3 for _, code, _, _ in results) > len(jobs) // 2
    for argv, code, seconds, stderr in results:
        context = f"{' '.join(argv[:2])}: exit {code} in {seconds:.1f} s\n{stderr}"
        assert seconds < 60, context
        assert code in (0, 3, 4) and "internal error" not in stderr and "Traceback" not in stderr, context


def test_resource_limits_under_8_gib_and_60_s(tmp_path):
    """apply, info and render of the worst cases finish in 60 s under an 8 GiB address-space limit."""
    for case in RESOURCE_CASES:
        folder = tmp_path / case
        folder.mkdir()
        name, build = HOSTILE[case]
        path = folder / name
        path.write_bytes(build())
        out = folder / ("out" + path.suffix)
        out.write_bytes(OLD)
        picture = folder / "p.png"
        picture.write_bytes(OLD)
        # one process per command: apply (with --check) and info; render needs the picture path
        for argv in (
            ["apply", path, "-r", "z:90", "--mode", "bake", "--check", "-o", out],
            ["info", path],
            ["render", path, "-r", "y:90", "-o", picture, "--size", "32"],
        ):
            proc = rotcli_subprocess(*argv)
            lines = proc.stderr.strip().splitlines()
            context = f"{case} / {argv[0]}: exit {proc.returncode}\n{proc.stderr}"
            # render may be refused for the environment (exit 4) on machines without EGL
            expected = (3, 4) if argv[0] == "render" else (3,)
            assert proc.returncode in expected, context
            assert lines and lines[-1].startswith("rotcli: error: "), context
            assert "Traceback" not in proc.stderr, context
        assert out.read_bytes() == OLD and picture.read_bytes() == OLD
