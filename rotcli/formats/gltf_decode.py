"""Optimised glTF rewritten as plain glTF for the readers that interpret geometry.

``info``, ``--check`` and ``render`` read glTF through trimesh, which decodes neither
``KHR_draco_mesh_compression`` nor ``EXT_meshopt_compression`` and reads
``KHR_mesh_quantization``'s normalised integers raw. :func:`plain_glb` turns such a
file into an equivalent GLB with float32 attributes and uncompressed buffer views,
which trimesh then reads as any other. Draco goes through DracoPy, the optional
``rotcli[draco]`` extra; meshopt through :mod:`rotcli.formats.meshopt`. A primitive
that cannot be decoded is never read as zeros: :class:`Undecoded` names it.
"""

import copy

import numpy as np

from rotcli.errors import InputError
from rotcli.formats import draco_stream, meshopt
from rotcli.formats.gltf_accessors import read_accessor
from rotcli.formats.gltf_document import Document
from rotcli.formats.gltf_write import build_glb, dump_json

DRACO = "KHR_draco_mesh_compression"
MESHOPT = ("EXT_meshopt_compression", "KHR_meshopt_compression")
QUANTIZATION = "KHR_mesh_quantization"
#: Extensions this module removes by decoding them.
DECODED = (DRACO, *MESHOPT, QUANTIZATION)
#: Attribute semantics rewritten as float32 (trimesh reads other types raw).
_FLOAT_SEMANTICS = ("POSITION", "NORMAL", "TANGENT")
_FLOAT = 5126
_UINT32 = 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
DRACO_HINT = "pip install 'rotcli[draco]'"


class Undecoded(InputError):
    """Some primitives' geometry cannot be decoded here.

    Attributes
    ----------
    primitives : list of str
        ``"meshes[m].primitives[p]: why"`` for each one.
    """

    def __init__(self, name, primitives):
        self.primitives = primitives
        more = f" (and {len(primitives) - 1} more)" if len(primitives) > 1 else ""
        super().__init__(f"{name}: {primitives[0]}{more}")


def needs_decoding(document):
    """Whether the glTF JSON ``document`` (a dict) uses an extension :func:`plain_glb` decodes."""
    used = document.get("extensionsUsed")
    return isinstance(used, list) and any(ext in used for ext in DECODED)


def draco_module():
    """The DracoPy module, or ``None`` when the ``rotcli[draco]`` extra is not installed."""
    try:
        import DracoPy
    except ImportError:
        return None
    return DracoPy


def plain_glb(doc):
    """The document as a GLB without compression or normalised integer attributes.

    Parameters
    ----------
    doc : rotcli.formats.gltf_document.Document
        A loaded (checked) document.

    Returns
    -------
    bytes
        A GLB whose one buffer holds every buffer view decoded, followed by the
        decoded Draco accessors; external images keep their URIs (resolve them
        against ``doc.base_dir``).

    Raises
    ------
    Undecoded
        A primitive is Draco-compressed and DracoPy is missing.
    InputError
        A compressed stream that does not decode, or decodes to other counts
        than its accessors declare.
    """
    out = copy.deepcopy(doc.json)
    blob = bytearray()
    undecoded = _undecodable(doc)
    if undecoded:
        raise Undecoded(doc.name, undecoded)

    def append(data):
        blob.extend(b"\0" * (-len(blob) % 4))
        start = len(blob)
        blob.extend(data)
        return start

    for v, view in enumerate(out.get("bufferViews", [])):
        compressed = next((view["extensions"][e] for e in MESHOPT if e in (view.get("extensions") or {})), None)
        if compressed is not None:
            view["byteOffset"] = append(meshopt_view(doc, v, view, compressed))
        else:
            data = doc.buffer(view["buffer"])
            start = view.get("byteOffset", 0)
            view["byteOffset"] = append(memoryview(data)[start : start + view["byteLength"]])
        view["buffer"] = 0
        _drop_extension(view, MESHOPT)
    for m, mesh in enumerate(out.get("meshes", [])):
        for p, prim in enumerate(mesh.get("primitives", [])):
            if DRACO in (prim.get("extensions") or {}):
                _decode_draco(doc, out, prim, f"meshes[{m}].primitives[{p}]", append)
    out["buffers"] = [{"byteLength": len(blob)}]
    flat = Document(out, "glb", doc.name, doc.base_dir)
    flat.bin_chunk = flat._data[0] = bytes(blob)
    flat._sizes[0] = len(blob)
    _dequantize(flat, append)
    out["buffers"] = [{"byteLength": len(blob)}]
    for key in ("extensionsUsed", "extensionsRequired"):
        if key in out:
            out[key] = [ext for ext in out[key] if ext not in DECODED]
            if not out[key]:
                del out[key]
    return b"".join(bytes(piece) for piece in build_glb(dump_json(out, "glb"), bytes(blob)))


def _undecodable(doc):
    have_draco = None
    found = []
    for m, mesh in enumerate(doc.items("meshes")):
        for p, prim in enumerate(mesh.get("primitives", [])):
            where = f"meshes[{m}].primitives[{p}]"
            if DRACO in (prim.get("extensions") or {}):
                if have_draco is None:
                    have_draco = draco_module() is not None
                if not have_draco:
                    found.append(
                        f"{where} is Draco-compressed ({DRACO}) and the Draco decoder is not installed: {DRACO_HINT}"
                    )
    return found


def meshopt_view(doc, index, view, ext):
    """The decoded bytes (``count · byteStride``) of meshopt-compressed ``bufferViews[index]`` (its ``ext``)."""
    where = f"bufferViews[{index}].extensions.EXT_meshopt_compression"
    try:
        count, stride, length = int(ext["count"]), int(ext["byteStride"]), int(ext["byteLength"])
        buffer, start = int(ext["buffer"]), int(ext.get("byteOffset", 0))
        mode, filter_ = str(ext["mode"]), str(ext.get("filter", "NONE"))
    except (KeyError, TypeError, ValueError):
        raise doc.error(where, "needs integer buffer, byteLength, byteStride, count and a mode") from None
    if count < 0 or stride <= 0 or length < 0 or start < 0:
        raise doc.error(where, "has a negative count, byteOffset or byteLength, or a byteStride below 1")
    if count * stride != view["byteLength"]:
        raise doc.error(
            where, f"count {count} × byteStride {stride} is not the bufferView's byteLength {view['byteLength']}"
        )
    # Each mode needs at least this many compressed bytes: a lying count is refused before any allocation.
    least = meshopt.least_size(count, stride, mode)
    if least > length:
        raise doc.error(
            where, f"declares {count} elements, more than {length} compressed bytes can hold (at least {least})"
        )
    if not 0 <= buffer < len(doc.items("buffers")):
        raise doc.error(where, f"buffer {buffer} does not exist")
    data = doc.buffer(buffer)
    if start + length > len(data):
        raise doc.error(
            where, f"byteOffset {start} + byteLength {length} runs past buffers[{buffer}] ({len(data)} bytes)"
        )
    try:
        return meshopt.decode(memoryview(data)[start : start + length], count, stride, mode, filter_)
    except InputError as exc:
        raise doc.error(where, str(exc)) from None


def _drop_extension(item, names):
    ext = item.get("extensions")
    if ext:
        for name in names:
            ext.pop(name, None)
        if not ext:
            del item["extensions"]


def draco_primitive(doc, prim, where):
    """Decode one Draco-compressed primitive's stream, checked against its accessors.

    Parameters
    ----------
    doc : rotcli.formats.gltf_document.Document
    prim : dict
        The primitive's JSON (with its ``KHR_draco_mesh_compression`` extension).
    where : str
        ``"meshes[m].primitives[p]"``, for messages.

    Returns
    -------
    tuple
        ``(points, faces, values)``: the number of points; the indices as a flat
        uint32 array (``None`` for a primitive without ``indices``); and
        ``{semantic: ndarray, shape (points, components)}`` as the stream holds
        them, for each semantic of the extension's ``attributes`` that the
        primitive has.

    Raises
    ------
    InputError
        A malformed extension, a stream that does not decode, or counts
        that disagree with the accessors.
    """
    ext = prim["extensions"][DRACO]
    views = doc.items("bufferViews")
    here = f"{where}.extensions.{DRACO}"
    if not isinstance(ext, dict) or not _index(ext.get("bufferView"), len(views)):
        raise doc.error(here, "needs a bufferView index of this file")
    ids = ext.get("attributes", {})
    if not isinstance(ids, dict) or not all(_index(i, 1 << 31) for i in ids.values()):
        raise doc.error(here, "attributes must map semantics to Draco attribute ids")
    view = views[ext["bufferView"]]
    start = view.get("byteOffset", 0)
    stream = bytes(memoryview(doc.buffer(view["buffer"]))[start : start + view["byteLength"]])
    accessors = doc.items("accessors")
    decoded = [s for s in ids if s in prim.get("attributes", {})]
    declared = []
    for semantic in decoded:
        index = prim["attributes"][semantic]
        declared.append((semantic, index, accessors[index]["count"], _components(accessors[index])))
    indices = (prim["indices"], accessors[prim["indices"]]["count"]) if "indices" in prim else None
    try:
        header = draco_stream.read_header(stream)
        budget = draco_stream.check_counts(header, len(stream), declared, indices)
        unique_ids = [ids[s] for s in decoded]
        isolate = header.faces is None  # counts unread: only the child's limits bound the decoder
        points, mesh_faces, attributes = draco_stream.decode(stream, unique_ids, budget, isolate=isolate)
    except InputError as exc:
        raise doc.error(f"{where} (bufferViews[{ext['bufferView']}])", str(exc)) from None
    values = {}
    for semantic in decoded:
        unique_id = ids[semantic]
        attribute = attributes[unique_id]
        if attribute is None:
            raise doc.error(where, f"the Draco stream has no attribute {unique_id} ({semantic})")
        index = prim["attributes"][semantic]
        values[semantic] = np.asarray(attribute[1]).reshape(points, attribute[0])
        if len(values[semantic]) != accessors[index]["count"]:
            raise doc.error(
                f"{where}.attributes.{semantic}",
                f"the Draco stream decodes {len(values[semantic])} values, accessors[{index}] declares "
                f"{accessors[index]['count']}",
            )
    faces = None
    if "indices" in prim:
        if mesh_faces is None:
            raise doc.error(f"{where}.indices", "the Draco stream decodes a point cloud, not triangles")
        faces = np.ascontiguousarray(mesh_faces, dtype=np.uint32).reshape(-1)
        index = prim["indices"]
        if len(faces) != accessors[index]["count"] or (len(faces) and faces.max() >= points):
            raise doc.error(
                f"{where}.indices",
                f"the Draco stream decodes {len(faces)} indices below "
                f"{points}, accessors[{index}] declares {accessors[index]['count']}",
            )
    return points, faces, values


def _decode_draco(doc, out, prim, where, append):
    _, faces, decoded = draco_primitive(doc, prim, where)
    accessors = out["accessors"]
    for semantic, stored in decoded.items():
        index = prim["attributes"][semantic]
        acc = accessors[index]
        if acc.get("normalized") and acc["componentType"] != _FLOAT:
            values = np.maximum(stored / np.iinfo(_component_dtype(acc["componentType"])).max, -1.0)
        else:
            values = stored
        values = np.ascontiguousarray(values, dtype=np.float32)
        out["bufferViews"].append(
            {"buffer": 0, "byteOffset": append(values.tobytes()), "byteLength": values.nbytes, "target": _ARRAY_BUFFER}
        )
        acc.update(bufferView=len(out["bufferViews"]) - 1, byteOffset=0, componentType=_FLOAT)
        acc.pop("normalized", None)
        acc.pop("sparse", None)
    if faces is not None:
        index = prim["indices"]
        out["bufferViews"].append(
            {
                "buffer": 0,
                "byteOffset": append(faces.tobytes()),
                "byteLength": faces.nbytes,
                "target": _ELEMENT_ARRAY_BUFFER,
            }
        )
        accessors[index].update(bufferView=len(out["bufferViews"]) - 1, byteOffset=0, componentType=_UINT32)
        accessors[index].pop("sparse", None)
    _drop_extension(prim, (DRACO,))


def _components(accessor):
    from rotcli.formats.gltf_accessors import TYPE_SIZES

    return TYPE_SIZES[accessor["type"]]


def _index(value, size):
    return isinstance(value, int) and not isinstance(value, bool) and 0 <= value < size


def _component_dtype(component_type):
    from rotcli.formats.gltf_accessors import COMPONENT_DTYPES

    return COMPONENT_DTYPES[component_type]


def _dequantize(flat, append):
    # KHR_mesh_quantization: integer attributes become float32 with glTF's normalised rule applied.
    out = flat.json
    done = {}
    for mesh in out.get("meshes", []):
        for prim in mesh.get("primitives", []):
            for semantic, index in (prim.get("attributes") or {}).items():
                acc = out["accessors"][index]
                if acc["componentType"] == _FLOAT:
                    continue
                if not (semantic in _FLOAT_SEMANTICS or semantic.startswith("TEXCOORD_")):
                    continue
                if index not in done:
                    values = np.ascontiguousarray(read_accessor(flat, index), dtype=np.float32)
                    done[index] = values
                    out["bufferViews"].append(
                        {
                            "buffer": 0,
                            "byteOffset": append(values.tobytes()),
                            "byteLength": values.nbytes,
                            "target": _ARRAY_BUFFER,
                        }
                    )
                    acc.update(bufferView=len(out["bufferViews"]) - 1, byteOffset=0, componentType=_FLOAT)
                    for key in ("normalized", "sparse"):
                        acc.pop(key, None)
                    if "min" in acc and "max" in acc and len(values):
                        acc["min"] = [float(v) for v in values.min(axis=0)]
                        acc["max"] = [float(v) for v in values.max(axis=0)]
