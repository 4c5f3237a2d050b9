"""``--mode bake`` of ``KHR_draco_mesh_compression`` primitives: decoded, baked, and encoded again.

Each Draco primitive is decoded (:func:`rotcli.formats.gltf_decode.draco_primitive`,
the same checked decoder ``info`` and ``--check`` use), its POSITION and
NORMAL transformed as the bake transforms float accessors, its triangles
reversed under a mirror, and the result encoded with DracoPy (the
``rotcli[draco]`` extra, imported only here and only when such a file is
baked). What the stream says is kept where DracoPy lets it be chosen:

- the method: a sequential stream is written sequentially with every point
  in place; an edgebreaker stream with edgebreaker at compression level
  :data:`EDGEBREAKER_LEVEL`, which may reorder and merge points (the
  accessors' counts follow). A primitive with attributes outside the stream
  is always written sequentially, so those stay aligned with it.
- the quantisation: each attribute is encoded with the bits its input
  stream states (:func:`rotcli.formats.draco_bitstream.read_quantization` parses
  them out of the bitstream; DracoPy does not report them). Where the stream
  states none (an unquantised attribute) or cannot be parsed, positions get
  14 bits, normals 10 and texture coordinates 12 (:data:`DEFAULT_BITS`:
  glTF-Transform's defaults, the writer of most such files). Stated bits
  above :data:`MAX_BITS` are written at that many.

The new stream replaces the old one in its bufferView when it fits (the
view's byteLength shrinks), moves that view to the buffer's end when it does
not, and gets a new bufferView where the old stream is still needed (another
primitive, or an instance left as it was). The extension's ``attributes``
map is rewritten from the new stream's attribute ids (DracoPy numbers them
itself), the accessors' counts and bounds from its decoded values.

Refused: a missing encoder (:class:`rotcli.errors.UsageError`, exit 2: it can
be installed), and, as :class:`rotcli.errors.InputError` (exit 3, the file
cannot be baked), attributes DracoPy cannot encode (TANGENT, a second UV set,
colours, joints and weights, custom ones), morph targets, primitives other
than indexed triangle lists, integer-typed or uncompressed-fallback accessors.
"""

import copy

import numpy as np

from rotcli.confined import native_stderr_silenced
from rotcli.errors import InputError, UsageError
from rotcli.formats.draco_bitstream import read_quantization
from rotcli.formats.draco_stream import read_header
from rotcli.formats.gltf_accessors import FLOAT, check_type
from rotcli.formats.gltf_decode import DRACO, DRACO_HINT, MESHOPT, draco_module, draco_primitive
from rotcli.formats.gltf_write import json_number

#: Quantisation bits per attribute where the input stream states none or cannot be parsed:
#: glTF-Transform's defaults.
POSITION_BITS, NORMAL_BITS, TEXCOORD_BITS = 14, 10, 12
DEFAULT_BITS = {"POSITION": POSITION_BITS, "NORMAL": NORMAL_BITS, "TEXCOORD_0": TEXCOORD_BITS}
#: Most bits an attribute is encoded with: DracoPy's encoder spends time growing as 2^bits whatever the
#: mesh (measured on 24 vertices: 5 ms at 20 bits, 0.5 s at 26, 10 s at 30), and an untrusted stream may
#: state 30. glTF-Transform writes at most 16.
MAX_BITS = 20
#: The Draco transform whose bits each semantic's encoder option sets (normals: octahedral).
_TRANSFORMS = {"POSITION": "quantization", "NORMAL": "octahedron", "TEXCOORD_0": "quantization"}
#: DracoPy's compression level for an edgebreaker input: Draco speed 3, the level whose output
#: was nearest glTF-Transform's default (speed 5 in its encoder) in size on the test fixtures
#: (DracoPy's own level 5 wrote 10-20 % more).
EDGEBREAKER_LEVEL = 7
#: Draco attribute types (GeometryAttribute::Type) of the semantics DracoPy can encode.
_TYPES = {0: "POSITION", 1: "NORMAL", 3: "TEXCOORD_0"}
_SEQUENTIAL = 0


def check(doc, prim, where, hint):
    """Raise unless a Draco primitive can be re-encoded after baking.

    Raises
    ------
    InputError
        The primitive holds what the encoder cannot write (``hint`` ends the message).
    UsageError
        DracoPy is not installed.
    """
    ext = prim["extensions"][DRACO]
    ids = ext.get("attributes") if isinstance(ext, dict) else None
    if not isinstance(ids, dict) or not isinstance(ext.get("bufferView"), int):
        raise doc.error(f"{where}.extensions.{DRACO}", "needs a bufferView and attributes mapping semantics to ids")
    if "POSITION" not in ids or "POSITION" not in (prim.get("attributes") or {}):
        raise doc.error(
            where, f"is a Draco primitive without a compressed POSITION, which bake cannot re-encode; {hint}"
        )
    unsupported = sorted(set(ids) - set(_TYPES.values()))
    if unsupported:
        raise doc.error(
            where,
            f"its Draco stream holds {', '.join(unsupported)}, which the Draco encoder rotcli uses "
            f"(DracoPy) cannot write back; {hint}",
        )
    if prim.get("mode", 4) != 4 or "indices" not in prim:
        raise doc.error(where, f"is a Draco primitive but not an indexed triangle list; {hint}")
    if prim.get("targets"):
        raise doc.error(where, f"is a Draco primitive with morph targets, which DracoPy cannot encode; {hint}")
    attributes = prim.get("attributes") or {}
    for semantic in ids:
        if semantic not in attributes:
            continue
        check_type(doc, attributes[semantic], "VEC2" if semantic == "TEXCOORD_0" else "VEC3", f"{where}.{semantic}")
        entry = doc.items("accessors")[attributes[semantic]]
        if entry.get("componentType") != FLOAT or "bufferView" in entry:
            raise doc.error(
                f"{where}.attributes.{semantic}",
                f"accessors[{attributes[semantic]}] of a Draco primitive is "
                f"{'not FLOAT' if entry.get('componentType') != FLOAT else 'an uncompressed fallback'}, "
                f"which re-encoding does not keep; {hint}",
            )
    if draco_module() is None:
        raise UsageError(f"{doc.name}: {where}: baking a Draco-compressed file needs the Draco encoder: {DRACO_HINT}")


def rebake(baker, prim, requirement, mirrored, where, new):
    """Bake one Draco primitive: decode, transform, encode, and point it at the new stream.

    Parameters
    ----------
    baker : rotcli.formats.gltf_bake._Baker
        Its document, its ``rotated`` transform of float rows, its edited
        buffers, and ``streams`` (decoded streams by bufferView, filled here).
    prim : dict
        The primitive's JSON, rewritten here.
    requirement : tuple
        ``(key, L)``: the mesh-space transform ``L`` (shape (4, 4)) and its key.
    mirrored : bool
        The transform mirrors: the triangles are reversed.
    where : str
        ``"meshes[m].primitives[p]"``.
    new : bool
        ``prim`` belongs to a duplicated mesh: its accessors and stream are new ones.
    """
    doc = baker.doc
    ext = prim["extensions"][DRACO]
    index = ext["bufferView"]
    if index not in baker.streams:
        decoded = draco_primitive(doc, prim, where)  # checks the extension, the view and the header
        view = doc.items("bufferViews")[index]
        start = view.get("byteOffset", 0)
        stream = bytes(memoryview(doc.buffer(view["buffer"]))[start : start + view["byteLength"]])
        baker.streams[index] = (decoded, read_header(stream).method, stream_bits(stream, ext["attributes"]))
    (_, faces, values), method, bits = baker.streams[index]
    if len(faces) % 3 or any(v.shape[1] != (2 if s == "TEXCOORD_0" else 3) for s, v in values.items()):
        raise doc.error(where, "its Draco stream decodes to other shapes than triangles of its accessors' types")
    attributes = prim["attributes"]
    sequential = method == _SEQUENTIAL or bool(set(attributes) - set(ext["attributes"]))
    key, local = requirement
    baked = {}
    for semantic, stored in values.items():
        rows = np.asarray(stored, dtype=np.float64)
        if semantic in ("POSITION", "NORMAL"):
            rows = baker.rotated(attributes[semantic], rows, (semantic, key, local), out=np.empty(rows.shape))
        baked[semantic] = rows
    triangles = faces.reshape(-1, 3)
    if mirrored:
        triangles = triangles[:, [0, 2, 1]]
    stream, decoded = _encode(doc, baked, np.ascontiguousarray(triangles), sequential, bits, where)
    _place(baker, prim, ext, stream, new)
    # ids of semantics the primitive lacks name nothing: they are not kept
    ext["attributes"] = {semantic: decoded[semantic][0] for semantic in ext["attributes"] if semantic in decoded}
    accessors = doc.json["accessors"]
    for semantic in values:
        entry = accessors[attributes[semantic]]
        if new:
            entry = copy.deepcopy(entry)
            accessors.append(entry)
            attributes[semantic] = len(accessors) - 1
        rows = decoded[semantic][1]
        entry["count"] = len(rows)
        if semantic == "POSITION" or "min" in entry or "max" in entry:
            entry["min"] = [json_number(v) for v in rows.min(axis=0)]
            entry["max"] = [json_number(v) for v in rows.max(axis=0)]


def stream_bits(stream, ids):
    """The quantisation bits to encode each semantic with: the input stream's own (at most :data:`MAX_BITS`),
    else :data:`DEFAULT_BITS`.

    Parameters
    ----------
    stream : bytes
        The input Draco stream.
    ids : dict
        The extension's ``attributes``: semantic to the stream's attribute id.

    Returns
    -------
    dict
        ``{"POSITION": bits, "NORMAL": bits, "TEXCOORD_0": bits}``.
    """
    bits = dict(DEFAULT_BITS)
    try:
        attributes = read_quantization(stream)
    except InputError:  # decoded fine but not parsed here (another version, a count it does not state)
        return bits
    stated = {a.unique_id: a.quantization for a in attributes}
    for semantic, unique_id in ids.items():
        quantization = stated.get(unique_id) if isinstance(unique_id, int) else None
        if semantic in bits and quantization is not None and quantization.transform == _TRANSFORMS[semantic]:
            bits[semantic] = min(quantization.bits, MAX_BITS)
    return bits


def _encode(doc, baked, triangles, sequential, bits, where):
    """The new Draco stream and ``{semantic: (unique id, decoded float32 rows)}`` read back from it."""
    dracopy = draco_module()
    if dracopy is None:  # checked before anything was baked; only an uninstall meanwhile gets here
        raise UsageError(f"{doc.name}: {where}: baking a Draco-compressed file needs the Draco encoder: {DRACO_HINT}")
    if len(triangles) and _all_degenerate(baked["POSITION"], triangles, bits["POSITION"]):
        # refused here: DracoPy would print its own complaint on stderr before failing
        raise doc.error(
            where,
            f"every triangle is degenerate at {bits['POSITION']}-bit quantisation, which the Draco encoder refuses",
        )
    for semantic, rows in baked.items():
        if not np.isfinite(rows).all():  # a stream whose decoded values are NaN: the encoder cannot write them
            raise doc.error(
                where,
                f"its decoded {semantic} holds NaN or infinite values, which the Draco encoder cannot write; "
                "use --mode node, which keeps the data untouched",
            )
    try:
        with native_stderr_silenced():  # DracoPy prints its own complaint before raising
            stream = dracopy.encode(
                baked["POSITION"],
                triangles,
                quantization_bits=bits["POSITION"],
                compression_level=0 if sequential else EDGEBREAKER_LEVEL,
                preserve_order=sequential,
                normals=baked.get("NORMAL"),
                normal_quantization_bits=bits["NORMAL"] if "NORMAL" in baked else None,
                tex_coord=baked.get("TEXCOORD_0"),
                tex_coord_quantization_bits=bits["TEXCOORD_0"] if "TEXCOORD_0" in baked else None,
            )
        mesh = dracopy.decode(stream)
    except Exception as exc:  # DracoPy raises its own types and ValueError
        raise doc.error(where, f"the Draco encoder failed on the baked data ({type(exc).__name__}: {exc})") from None
    kept = len(np.asarray(mesh.faces).reshape(-1, 3)) if getattr(mesh, "faces", None) is not None else 0
    if kept != len(triangles):
        raise doc.error(
            where,
            f"the Draco encoder kept {kept} of its {len(triangles)} triangles (it drops those its quantisation "
            "makes degenerate); use --mode node, which keeps the data untouched",
        )
    decoded = {}
    for attribute in mesh.attributes:
        semantic = _TYPES.get(int(attribute["attribute_type"]))
        if semantic in baked:
            rows = np.asarray(attribute["data"], dtype=np.float32).reshape(-1, int(attribute["num_components"]))
            decoded[semantic] = (int(attribute["unique_id"]), rows)
    missing = sorted(set(baked) - set(decoded))
    if missing:
        raise doc.error(where, f"the re-encoded Draco stream lacks {', '.join(missing)}")
    return bytes(stream), decoded


def _all_degenerate(positions, triangles, bits):
    """Whether every triangle has two corners on one point of Draco's grid (``bits`` over the longest side).

    Draco holds positions as float32, so corners equal in float32 are one point too.
    """
    positions = positions.astype(np.float32).astype(np.float64)
    lo, hi = positions.min(axis=0), positions.max(axis=0)
    side = float((hi - lo).max())
    cells = np.floor((positions - lo) * ((2**bits - 1) / side) + 0.5) if side > 0 else np.zeros_like(positions)
    corners, exact = cells[triangles], positions[triangles]  # (n, 3 corners, 3)
    same = [
        (corners[:, i] == corners[:, j]).all(axis=1) | (exact[:, i] == exact[:, j]).all(axis=1)
        for i, j in ((0, 1), (1, 2), (0, 2))
    ]
    return bool((same[0] | same[1] | same[2]).all())


def _place(baker, prim, ext, stream, new):
    """Write ``stream`` where the primitive's old one was, or into a new bufferView where that must stay."""
    doc = baker.doc
    index = ext["bufferView"]
    view = doc.items("bufferViews")[index]
    users = sum(
        1
        for mesh in doc.items("meshes")
        for p in mesh.get("primitives", [])
        if ((p.get("extensions") or {}).get(DRACO) or {}).get("bufferView") == index
    )
    if new or users > 1 or index in baker.rewritten:
        ext["bufferView"] = baker._append(view["buffer"], stream)
        return
    baker.rewritten.add(index)
    buffer = baker._edited(view["buffer"])
    start = view.get("byteOffset", 0)
    if len(stream) <= view["byteLength"]:
        region, offset = buffer.region(start, start + view["byteLength"])
        region[offset : offset + view["byteLength"]] = stream + b"\0" * (view["byteLength"] - len(stream))
    else:  # the view moves to the buffer's end, and :func:`compacted` drops its old bytes
        buffer.extend(b"\0" * (-len(buffer) % 4))
        start = len(buffer)
        buffer.extend(stream)
        doc.items("buffers")[view["buffer"]]["byteLength"] = len(buffer)
        baker.moved.add(view["buffer"])
    view.update(byteOffset=start, byteLength=len(stream))


def compacted(doc, b, data):
    """Buffer ``b``'s content (``data``) with only the bytes its users reference, in order, each 4-byte aligned.

    The users are its bufferViews and the ``EXT_meshopt_compression`` streams
    it holds; their offsets (and the buffer's byteLength) are updated: the
    bytes a moved stream left behind, and padding between ranges, are
    dropped. Overlapping ranges keep sharing their bytes.

    Returns
    -------
    bytes
    """
    ranges = []
    for view in doc.items("bufferViews"):
        if view["buffer"] == b:
            ranges.append((view.get("byteOffset", 0), view["byteLength"], view))
        for name in MESHOPT:
            ext = (view.get("extensions") or {}).get(name)
            if isinstance(ext, dict) and ext.get("buffer") == b:
                # meshopt_view decoded every such stream, so these read as integers
                ranges.append((int(ext.get("byteOffset", 0)), int(ext["byteLength"]), ext))
    ranges.sort(key=lambda r: r[0])
    out = bytearray()
    run_start = run_end = run_new = 0
    for i, (start, length, user) in enumerate(ranges):
        end = start + length
        if i == 0 or start >= run_end:  # a new run of (possibly overlapping) ranges
            out.extend(b"\0" * (-len(out) % 4))
            run_start, run_end, run_new = start, end, len(out)
            out.extend(data[start:end])
        elif end > run_end:
            out.extend(data[run_end:end])
            run_end = end
        user["byteOffset"] = run_new + start - run_start
    doc.items("buffers")[b]["byteLength"] = len(out)
    return bytes(out)
