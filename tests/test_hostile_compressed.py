"""Hostile Draco and meshopt data (issue 20 item 6) through the installed ``rotcli`` in subprocesses.

Each case is built in code from a fixture of ``tests/fixtures/optimised/``: a
lying count (2³¹ vertices in a Draco header, a glTF accessor or a meshopt
bufferView), a truncated or bit-flipped compressed buffer. ``info`` and
``apply --check`` must exit 3 with one ``rotcli: error:`` line naming the
primitive or bufferView, within a memory bound (the peak RSS of the process
tree, from ``getrusage``) and a time bound, without a native crash.
"""

import json
import os
import struct
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO

OPTIMISED = REPO / "tests" / "fixtures" / "optimised"
DRACO_EXT = "KHR_draco_mesh_compression"
MESHOPT_EXT = "EXT_meshopt_compression"
#: Peak resident memory of one rotcli process tree on these small files (an `info` of them takes about 150 MB).
PEAK_MIB = 600
SECONDS = 60

pytestmark = pytest.mark.skipif(
    subprocess.run([sys.executable, "-c", "import DracoPy"], capture_output=True, check=False).returncode,
    reason="the rotcli[draco] extra is not installed",
)


# --------------------------------------------------------------------------- GLB surgery


def split_glb(data):
    """(JSON dict, BIN bytes) of a GLB."""
    length = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + length])
    rest = data[20 + length :]
    return doc, bytes(rest[8 : 8 + struct.unpack_from("<I", rest, 0)[0]])


def join_glb(doc, bin_chunk):
    doc["buffers"][0]["byteLength"] = len(bin_chunk)
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    bin_chunk += b"\0" * (-len(bin_chunk) % 4)
    body = struct.pack("<II", len(js), 0x4E4F534A) + js + struct.pack("<II", len(bin_chunk), 0x004E4942) + bin_chunk
    return struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body


def varint(value):
    out = bytearray()
    while True:
        low, value = value & 0x7F, value >> 7
        out.append(low | (0x80 if value else 0))
        if not value:
            return bytes(out)


def read_varint(data, pos):
    value = shift = 0
    while True:
        value |= (data[pos] & 0x7F) << shift
        pos += 1
        if not data[pos - 1] & 0x80:
            return value, pos
        shift += 7


def draco_file(fixture="box_draco.glb", *, stream=None, doc_edit=None):
    """A Draco fixture with its first primitive's stream replaced by ``stream(old)`` and its JSON edited."""
    doc, blob = split_glb((OPTIMISED / fixture).read_bytes())
    view = doc["bufferViews"][doc["meshes"][0]["primitives"][0]["extensions"][DRACO_EXT]["bufferView"]]
    if stream is not None:
        start = view.get("byteOffset", 0)
        new = stream(blob[start : start + view["byteLength"]])
        blob += b"\0" * (-len(blob) % 4)
        view.update(byteOffset=len(blob), byteLength=len(new))
        blob += new
    if doc_edit is not None:
        doc_edit(doc)
    return join_glb(doc, blob)


def edgebreaker_counts(vertices=None, faces=None):
    """A stream edit setting the edgebreaker header's encoded vertices and faces (Draco 2.2)."""

    def edit(old):
        assert old[:5] == b"DRACO" and (old[5], old[6], old[8]) == (2, 2, 1), old[:12].hex()
        v, pos = read_varint(old, 12)
        f, end = read_varint(old, pos)
        return (
            old[:12] + varint(v if vertices is None else vertices) + varint(f if faces is None else faces) + old[end:]
        )

    return edit


def meshopt_file(fixture="box_meshopt.glb", *, view=2, edit):
    """A meshopt fixture whose bufferView ``view`` (its extension object, the view, the doc) is edited."""
    doc, blob = split_glb((OPTIMISED / fixture).read_bytes())
    target = doc["bufferViews"][view]
    blob = bytearray(blob)
    edit(target["extensions"][MESHOPT_EXT], target, doc, blob)
    return join_glb(doc, bytes(blob))


def _meshopt_count(count):
    """Every count consistent with ``count`` elements: extension, bufferView, fallback buffer, accessors."""

    def edit(ext, view, doc, blob):
        ext["count"] = count
        view["byteLength"] = count * ext["byteStride"]
        doc["buffers"][1]["byteLength"] = view["byteOffset"] + view["byteLength"]
        for acc in doc["accessors"]:
            if acc["bufferView"] == doc["bufferViews"].index(view):
                acc["count"] = count

    return edit


def _meshopt_truncated(ext, view, doc, blob):
    ext["byteLength"] //= 2


def _meshopt_flipped(ext, view, doc, blob):
    # the first group-header byte: the group sizes it declares no longer add up (a flipped value byte decodes)
    blob[ext["byteOffset"] + 1] ^= 0xFF


def _flip_draco(old):
    new = bytearray(old)
    for k in range(20, len(new), 5):
        new[k] ^= 0xA5
    return bytes(new)


def _set_count(semantic, count):
    def edit(doc):
        prim = doc["meshes"][0]["primitives"][0]
        index = prim["indices"] if semantic == "indices" else prim["attributes"][semantic]
        doc["accessors"][index]["count"] = count

    return edit


def _consistent_lie(doc):
    prim = doc["meshes"][0]["primitives"][0]
    for index in prim["attributes"].values():
        doc["accessors"][index]["count"] = 1 << 24
    doc["accessors"][prim["indices"]]["count"] = 3 << 24


#: id -> (GLB bytes builder, a word the error line must contain). Every one is refused: exit 3.
CASES = {
    "draco-header-2^31-vertices": (lambda: draco_file(stream=edgebreaker_counts(vertices=1 << 31)), "2147483648"),
    "draco-header-2^31-faces": (lambda: draco_file(stream=edgebreaker_counts(faces=1 << 31)), "2147483648"),
    "draco-header-and-accessors-2^24-faces": (
        lambda: draco_file(stream=edgebreaker_counts(vertices=1 << 24, faces=1 << 24), doc_edit=_consistent_lie),
        "compressed bytes can hold",
    ),
    "draco-accessor-2^31-vertices": (lambda: draco_file(doc_edit=_set_count("POSITION", 1 << 31)), "accessors["),
    "draco-accessor-2^26-vertices": (lambda: draco_file(doc_edit=_set_count("POSITION", 1 << 26)), "67108864"),
    "draco-accessor-indices-2^26": (lambda: draco_file(doc_edit=_set_count("indices", 1 << 26)), "67108864"),
    "draco-truncated": (lambda: draco_file(stream=lambda old: old[: len(old) // 2]), "Draco"),
    "draco-truncated-in-header": (lambda: draco_file(stream=lambda old: old[:13]), "Draco header"),
    "draco-not-draco": (lambda: draco_file(stream=lambda old: b"DRACX" + old[5:]), "not Draco"),
    # header counts unreadable here (metadata flag, bitstream 2.1): decoded in the memory-bounded child
    "draco-metadata-flag-child": (lambda: draco_file(stream=lambda old: old[:9] + b"\x00\x80" + old[11:]), "Draco"),
    "draco-version-2.1-child": (lambda: draco_file(stream=lambda old: old[:6] + b"\x01" + old[7:]), "Draco"),
    "draco-bit-flipped": (lambda: draco_file("bracket_draco.glb", stream=_flip_draco), "Draco"),
    "meshopt-2^31-vertices": (lambda: meshopt_file(edit=_meshopt_count(1 << 31)), "2147483648"),
    "meshopt-2^31-indices": (lambda: meshopt_file(view=0, edit=_meshopt_count(3 << 30)), "3221225472"),
    "meshopt-truncated": (lambda: meshopt_file(edit=_meshopt_truncated), "bufferViews[2]"),
    "meshopt-bit-flipped": (lambda: meshopt_file(edit=_meshopt_flipped), "bufferViews[2]"),
}

_MEASURE = r"""
import json, resource, subprocess, sys, time
start = time.monotonic()
proc = subprocess.run(sys.argv[1:], capture_output=True, text=True, timeout=float({timeout}))
peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
print(json.dumps([proc.returncode, proc.stderr, peak, time.monotonic() - start]))
"""


def rotcli_measured(*args, timeout=SECONDS):
    """``(exit code, stderr, peak RSS of the rotcli process tree in MiB, seconds)`` of the installed rotcli."""
    env = dict(os.environ, PYTHONPATH=str(REPO))
    argv = [sys.executable, "-m", "rotcli", *map(str, args)]
    proc = subprocess.run(
        [sys.executable, "-c", _MEASURE.format(timeout=timeout), *argv],
        capture_output=True,
        text=True,
        env=env,
        cwd=REPO,
        timeout=timeout + 30,
        check=True,
    )
    code, stderr, peak_kib, seconds = json.loads(proc.stdout)
    return code, stderr, peak_kib / 1024, seconds


def commands(path, out):
    return [["info", path], ["info", "--json", path], ["apply", path, "-r", "z:90", "--check", "-o", out]]


def assert_bounded_refusal(argv, result, needle):
    code, stderr, peak, seconds = result
    context = f"{' '.join(map(str, argv[:2]))}: exit {code} in {seconds:.1f} s, peak {peak:.0f} MiB\n{stderr}"
    assert code == 3, context
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rotcli: error: "), context
    assert needle in lines[0], context
    assert "Traceback" not in stderr and "internal error" not in stderr, context
    assert peak < PEAK_MIB and seconds < SECONDS, context


@pytest.mark.parametrize("case", sorted(CASES))
def test_hostile_compressed_file_is_refused(tmp_path, case):
    build, needle = CASES[case]
    path = tmp_path / f"{case.replace('^', '')}.glb"
    path.write_bytes(build())
    out = tmp_path / "out.glb"
    where = "accessors[" if "accessor-2^31" in case else "bufferViews[" if "meshopt" in case else "primitives[0]"
    for argv in commands(path, out):
        result = rotcli_measured(*argv)
        assert_bounded_refusal(argv, result, needle)
        assert where in result[1], result[1]
    assert not out.exists()


def test_hostile_builders_change_only_what_they_claim():
    """The untouched builders give the fixture's geometry back: the refusals come from the edits."""
    from rotcli.formats import Source, gltf

    plain = gltf.world_positions(Source((OPTIMISED / "box_draco.glb").read_bytes(), Path("a.glb"), "glb"))
    same = gltf.world_positions(Source(draco_file(stream=edgebreaker_counts()), Path("b.glb"), "glb"))
    assert plain.shape == same.shape and (plain == same).all()
    kept = meshopt_file(edit=_meshopt_count(24))
    assert gltf.world_positions(Source(kept, Path("c.glb"), "glb")).shape == (24, 3)


@pytest.mark.skipif(sys.platform != "linux", reason="Draco decodes in a child process on Linux only")
def test_draco_child_crash_is_an_input_error(monkeypatch):
    """A native crash (abort) or an allocation past the limit inside the decoding child is one InputError.

    The child decodes the streams whose header counts cannot be read (another bitstream version,
    metadata, a point cloud); the CLI case below is one of them.
    """
    import DracoPy

    from rotcli.errors import InputError
    from rotcli.formats import draco_stream

    stream = b"DRACO" + bytes(40)
    monkeypatch.setattr(DracoPy, "decode", lambda data: os.abort())
    with pytest.raises(InputError, match=r"crashed \(signal 6\)"):
        draco_stream.decode(stream, [0], 1000, isolate=True)
    monkeypatch.setattr(DracoPy, "decode", lambda data: bytearray(8 << 30))
    with pytest.raises(InputError, match="needs more memory than"):
        draco_stream.decode(stream, [0], 1000, isolate=True)
