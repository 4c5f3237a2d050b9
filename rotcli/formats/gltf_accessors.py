"""glTF accessors: where their elements lie in the buffers, reading them, and the checks on their sizes and data.

:func:`check_sizes` (run by :func:`rotcli.formats.gltf_document.load`) makes
sure every bufferView fits its buffer and every accessor its bufferView, so
:func:`accessor_layout` and :func:`strided` can give numpy views into the
buffers without running past their ends; :func:`read_accessor` gives the
elements as float64 with sparse substitution and normalisation applied.
"""

from typing import Any

import numpy as np

from rotcli.formats.gltf_checks import checked_index, checked_int

#: componentType -> numpy little-endian dtype.
COMPONENT_DTYPES: dict[int, np.dtype[Any]] = {
    5120: np.dtype("i1"),
    5121: np.dtype("u1"),
    5122: np.dtype("<i2"),
    5123: np.dtype("<u2"),
    5125: np.dtype("<u4"),
    5126: np.dtype("<f4"),
}


FLOAT = 5126


#: Most components an accessor without a bufferView (implicit zeros) may expand to.
MAX_ZERO_ELEMENTS = 2**28


#: accessor type -> number of components.
TYPE_SIZES = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}


def check_sizes(doc):
    """bufferViews fit their buffers and accessors fit their bufferViews."""
    for b, buf in enumerate(doc.items("buffers")):
        length = checked_int(doc, buf.get("byteLength"), f"buffers[{b}].byteLength", 1)
        have = doc.buffer_size(b)
        if have is not None and have < length:
            raise doc.error(f"buffers[{b}]", f"byteLength is {length} but only {have} bytes are present")
    for v, view in enumerate(doc.items("bufferViews")):
        where = f"bufferViews[{v}]"
        b = checked_index(doc, view.get("buffer"), "buffers", f"{where}.buffer")
        offset = checked_int(doc, view.get("byteOffset", 0), f"{where}.byteOffset")
        length = checked_int(doc, view.get("byteLength"), f"{where}.byteLength", 1)
        if "byteStride" in view:
            checked_int(doc, view["byteStride"], f"{where}.byteStride", 4)
        if offset + length > doc.items("buffers")[b]["byteLength"]:
            size = doc.items("buffers")[b]["byteLength"]
            raise doc.error(where, f"bytes {offset}..{offset + length} run past buffers[{b}] ({size} bytes)")
    for a, acc in enumerate(doc.items("accessors")):
        accessor_layout(doc, a)
        sparse = acc.get("sparse")
        if sparse is not None:
            where = f"accessors[{a}].sparse"
            count = checked_int(doc, sparse.get("count"), f"{where}.count", 1)
            if count > acc["count"]:
                raise doc.error(where, f"count {count} exceeds the accessor's count {acc['count']}")
            ind, val = sparse.get("indices") or {}, sparse.get("values") or {}
            itype = ind.get("componentType")
            if itype not in (5121, 5123, 5125):
                raise doc.error(f"{where}.indices.componentType", f"invalid value {itype!r}")
            _view_span(doc, ind, count * COMPONENT_DTYPES[itype].itemsize, f"{where}.indices")
            elem = COMPONENT_DTYPES[acc["componentType"]].itemsize * TYPE_SIZES[acc["type"]]
            _view_span(doc, val, count * elem, f"{where}.values")


def _view_span(doc, ref, nbytes, where):
    v = checked_index(doc, ref.get("bufferView"), "bufferViews", f"{where}.bufferView")
    offset = checked_int(doc, ref.get("byteOffset", 0), f"{where}.byteOffset")
    length = doc.items("bufferViews")[v]["byteLength"]
    if offset + nbytes > length:
        raise doc.error(where, f"{nbytes} bytes at offset {offset} run past bufferViews[{v}] ({length} bytes)")
    return v, offset


def accessor_layout(doc, index):
    """Where accessor ``index``'s base (non-sparse) elements live.

    Returns
    -------
    dict
        ``dtype``, ``ncomp``, ``count``, ``elem`` (bytes per element) and, when the
        accessor has a bufferView, ``buffer``, ``start`` (absolute byte offset in
        the buffer) and ``stride``; ``buffer`` is ``None`` for an all-zero base.
    """
    acc = doc.items("accessors")[index]
    where = f"accessors[{index}]"
    ctype = acc.get("componentType")
    if ctype not in COMPONENT_DTYPES:
        raise doc.error(f"{where}.componentType", f"invalid value {ctype!r}")
    if acc.get("type") not in TYPE_SIZES:
        raise doc.error(f"{where}.type", f"invalid value {acc.get('type')!r}")
    count = checked_int(doc, acc.get("count"), f"{where}.count", 1)
    dtype, ncomp = COMPONENT_DTYPES[ctype], TYPE_SIZES[acc["type"]]
    elem = dtype.itemsize * ncomp
    layout = {"dtype": dtype, "ncomp": ncomp, "count": count, "elem": elem, "buffer": None}
    if "bufferView" not in acc:
        if count * ncomp > MAX_ZERO_ELEMENTS:
            raise doc.error(where, f"count {count} is implausibly large for an accessor without a bufferView")
        return layout
    v = checked_index(doc, acc["bufferView"], "bufferViews", f"{where}.bufferView")
    view = doc.items("bufferViews")[v]
    offset = checked_int(doc, acc.get("byteOffset", 0), f"{where}.byteOffset")
    stride = view.get("byteStride", elem)
    if stride < elem:
        raise doc.error(where, f"bufferViews[{v}].byteStride {stride} is smaller than one element ({elem} bytes)")
    end = offset + stride * (count - 1) + elem
    if end > view["byteLength"]:
        raise doc.error(
            where,
            f"{count} elements of {elem} bytes (stride {stride}) need {end} bytes, "
            f"bufferViews[{v}] has {view['byteLength']}",
        )
    layout.update(buffer=view["buffer"], view=v, start=view.get("byteOffset", 0) + offset, stride=stride)
    return layout


def strided(buf, layout):
    """A (count, ncomp) view of a layout's elements inside ``buf`` (bytes or bytearray)."""
    dtype, ncomp = layout["dtype"], layout["ncomp"]
    return np.ndarray(
        (layout["count"], ncomp),
        dtype=dtype,
        buffer=buf,
        offset=layout["start"],
        strides=(layout["stride"], dtype.itemsize),
    )


def sparse_parts(doc, index):
    """(indices, values-layout) of a sparse accessor, or ``None`` when it is dense.

    ``values-layout`` is a layout dict like :func:`accessor_layout`'s for the
    ``sparse.values`` elements (tightly packed).
    """
    acc = doc.items("accessors")[index]
    sparse = acc.get("sparse")
    if sparse is None:
        return None
    count = sparse["count"]
    ind = sparse["indices"]
    iv = doc.items("bufferViews")[ind["bufferView"]]
    idx_dtype = COMPONENT_DTYPES[ind["componentType"]]
    start = iv.get("byteOffset", 0) + ind.get("byteOffset", 0)
    idx = np.frombuffer(doc.buffer(iv["buffer"]), idx_dtype, count, start).astype(np.int64)
    if idx.size and (idx.max() >= acc["count"]):
        raise doc.error(f"accessors[{index}].sparse.indices", f"index {int(idx.max())} is out of range")
    val = sparse["values"]
    vv = doc.items("bufferViews")[val["bufferView"]]
    dtype, ncomp = COMPONENT_DTYPES[acc["componentType"]], TYPE_SIZES[acc["type"]]
    layout = {
        "dtype": dtype,
        "ncomp": ncomp,
        "count": count,
        "elem": dtype.itemsize * ncomp,
        "buffer": vv["buffer"],
        "view": val["bufferView"],
        "start": vv.get("byteOffset", 0) + val.get("byteOffset", 0),
        "stride": dtype.itemsize * ncomp,
    }
    return idx, layout


def read_accessor(doc, index):
    """The elements of accessor ``index`` as float64, shape (count, ncomp), sparse applied.

    Normalised integer data is mapped to [0, 1] / [-1, 1] as glTF specifies.
    """
    layout = accessor_layout(doc, index)
    acc = doc.items("accessors")[index]
    if layout["buffer"] is None:
        if layout["count"] * layout["ncomp"] > MAX_ZERO_ELEMENTS:
            raise doc.error(
                f"accessors[{index}]",
                f"count {layout['count']} is implausibly large for an accessor without a bufferView",
            )
        out = np.zeros((layout["count"], layout["ncomp"]))
    else:
        out = strided(doc.buffer(layout["buffer"]), layout).astype(np.float64)
    parts = sparse_parts(doc, index)
    if parts is not None:
        idx, vlayout = parts
        out[idx] = strided(doc.buffer(vlayout["buffer"]), vlayout)
    if acc.get("normalized") and layout["dtype"].kind in "iu":
        info = np.iinfo(layout["dtype"])
        out = np.maximum(out / info.max, -1.0)
    return out


def check_data(doc):
    """The data-level checks the lossless paths skip, for readers that interpret the geometry.

    Node mode copies buffers and bake mode never reads faces, so :func:`rotcli.formats.gltf_document.load`
    does not look inside the buffers; trimesh, which ``info``, ``--check``,
    ``render`` and cross-format runs use, indexes with whatever it finds.

    Raises
    ------
    InputError
        A sparse index past its accessor, a NaN/infinite POSITION, a
        primitive index past its POSITION count, or a primitive accessor
        without data (no bufferView, not sparse).
    """
    for a, acc in enumerate(doc.items("accessors")):
        if acc.get("sparse") is not None:
            sparse_parts(doc, a)
    for m, mesh in enumerate(doc.items("meshes")):
        for p, prim in enumerate(mesh.get("primitives", [])):
            where = f"meshes[{m}].primitives[{p}]"
            attributes = prim.get("attributes") or {}
            used = [(f"attributes.{sem}", a) for sem, a in attributes.items()]
            for here, a in used + ([("indices", prim["indices"])] if "indices" in prim else []):
                acc = doc.items("accessors")[a]
                if "bufferView" not in acc and "sparse" not in acc:
                    # valid glTF (all zeros), but trimesh fails on it with an internal error
                    raise doc.error(
                        f"{where}.{here}",
                        f"accessors[{a}] has no bufferView (its values are implicit "
                        "zeros), which the trimesh reader behind info, --check, render and "
                        "cross-format runs cannot load",
                    )
            if "POSITION" not in attributes:
                continue
            positions = read_accessor(doc, attributes["POSITION"])
            if not np.isfinite(positions).all():
                raise doc.error(f"{where}.attributes.POSITION", "has NaN or infinite values")
            if "indices" in prim:
                indices = read_accessor(doc, prim["indices"])
                if indices.size and indices.max() >= len(positions):
                    raise doc.error(
                        f"{where}.indices", f"index {int(indices.max())} is out of range ({len(positions)} vertices)"
                    )


def undecodable(doc, prim, semantic, where):
    """Why a primitive's ``semantic`` accessor cannot be read or rewritten, else ``None``."""
    if "KHR_draco_mesh_compression" in (prim.get("extensions") or {}):
        return f"{where} is Draco-compressed (KHR_draco_mesh_compression)"
    acc = doc.items("accessors")[prim["attributes"][semantic]]
    views = [acc.get("bufferView")] + [
        (acc.get("sparse") or {}).get(k, {}).get("bufferView") for k in ("indices", "values")
    ]
    for v in views:
        if v is not None and "EXT_meshopt_compression" in (doc.items("bufferViews")[v].get("extensions") or {}):
            return f"{where} is meshopt-compressed (EXT_meshopt_compression)"
    return None


def check_type(doc, acc, expected, where):
    """Raise the document's InputError unless ``accessors[acc]`` has glTF type ``expected`` (``"VEC3"``…)."""
    found = doc.items("accessors")[acc]["type"]
    if found != expected:
        raise doc.error(where, f"accessors[{acc}] has type {found}, expected {expected}")
