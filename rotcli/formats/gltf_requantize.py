"""``--mode bake`` of ``KHR_mesh_quantization`` geometry: rotated values written back as the same integers.

A quantised POSITION holds integers ``q`` whose mesh-space value is ``f(q)``
(``q / max`` when ``normalized``, else ``q``), and the writer (glTF-Transform's
``quantize``, gltfpack) puts the *dequantisation* ``D = T(c) S(h)`` (uniform
scale ``h``, offset ``c``) into the node that draws the mesh. Baking the
mesh-space transform ``L`` gives ``L f(q)``, which no longer fills the integer
range (and may leave it), so :func:`refit` chooses a new ``D`` for the rotated
bounds, bakes ``D^-1 L`` into the mesh and multiplies ``D`` into each of its
nodes' local transforms: the world positions ``W D f(q')`` are ``M W f(q)``
within half an integer step. The integers keep their component type,
``normalized`` flag and range (the range the input's integers span, which
keeps 14-bit gltfpack data 14-bit). ``D`` is uniform, so normals and tangents
need no correction for it: they are rotated, renormalised and rounded to the
same normalised type (:func:`store`).

Quantised morph-target deltas take the linear part of ``D^-1 L`` and are
rounded to their type, neither renormalised nor refitted. What cannot be
done right is refused (:class:`rotcli.errors.InputError`): quantised data in
a file that does not declare the extension, a delta that no longer fits its
type once rotated, and a quantised mesh drawn by a node with children (``D``
would move them).
"""

import numpy as np

from rotcli.core.quaternion import matrix_from_quaternion
from rotcli.formats.gltf_accessors import COMPONENT_DTYPES, FLOAT, read_accessor
from rotcli.formats.gltf_write import json_number

EXTENSION = "KHR_mesh_quantization"
#: Component types KHR_mesh_quantization allows per baked semantic (normalized required where noted).
_ALLOWED = {
    "POSITION": {5120: False, 5121: False, 5122: False, 5123: False},
    "NORMAL": {5120: True, 5122: True},
    "TANGENT": {5120: True, 5122: True},
    "target/POSITION": {5120: False, 5122: False},
    "target/NORMAL": {5120: True, 5122: True},
    "target/TANGENT": {5120: True, 5122: True},
}


class Overflow(ValueError):
    """A baked morph-target delta no longer fits its integer type (its first element at fault: ``row``)."""

    def __init__(self, row):
        super().__init__(row)
        self.row = row


def quantized(entry):
    """Whether an accessor (its JSON dict) holds integers rather than floats."""
    return entry.get("componentType") != FLOAT


def check(doc, acc, semantic, where, hint):
    """Raise the document's InputError unless quantised ``accessors[acc]`` (a ``semantic``) can be baked.

    ``hint`` ends each message (what the user can do instead).
    """
    entry = doc.items("accessors")[acc]
    ctype = entry["componentType"]
    if EXTENSION not in (doc.json.get("extensionsUsed") or []):
        raise doc.error(
            where,
            f"accessors[{acc}] is quantised (componentType {ctype}) but the file does not declare {EXTENSION}; {hint}",
        )
    needs_normalized = _ALLOWED[semantic].get(ctype)
    if needs_normalized is None or (needs_normalized and not entry.get("normalized")):
        raise doc.error(
            where,
            f"accessors[{acc}] has componentType {ctype}, which {EXTENSION} does not allow for {semantic}; {hint}",
        )


def dequantized(values, entry):
    """Mesh-space float64 values of an accessor's elements, shape (count, ncomp).

    ``values`` are either the stored integers (a strided view of the buffer) or
    already the float64 values :func:`rotcli.formats.gltf_accessors.read_accessor` gives.
    """
    if values.dtype.kind == "f":
        return np.asarray(values, dtype=np.float64)
    out = values.astype(np.float64)
    if entry.get("normalized"):
        out = np.maximum(out / np.iinfo(values.dtype).max, -1.0)
    return out


def store(values, kind, entry, dtype, out=None):
    """Mesh-space float64 values rounded to the accessor's integers.

    Parameters
    ----------
    values : ndarray, shape (count, ncomp), float64
        Baked values; NORMAL and TANGENT xyz are renormalised here (TANGENT w kept).
    kind : str
        ``"POSITION"``, ``"NORMAL"`` or ``"TANGENT"``, or a morph-target delta of one
        (``"d:POSITION"``, …): deltas are neither renormalised nor fitted, so
        they may leave the type's range.
    entry : dict
        The accessor's JSON (``normalized``).
    dtype : numpy.dtype
        Its component type.
    out : ndarray, shape (count, ncomp), optional
        Receives the integers (any strides) and is returned.

    Returns
    -------
    ndarray, shape (count, ncomp), of ``dtype``

    Raises
    ------
    Overflow
        A rounded value lies outside the type's range.
    """
    values = np.array(values, dtype=np.float64)
    if kind in ("NORMAL", "TANGENT"):
        length = np.linalg.norm(values[:, :3], axis=1, keepdims=True)
        np.divide(values[:, :3], length, out=values[:, :3], where=length > 0)
    info = np.iinfo(dtype)
    if entry.get("normalized"):
        values *= info.max
    low = -info.max if (entry.get("normalized") and info.min < 0) else info.min
    rounded = np.rint(values)
    outside = ~((rounded >= low) & (rounded <= info.max)).all(axis=1)
    if outside.any():
        raise Overflow(int(np.argmax(outside)))
    rounded = rounded.astype(dtype)
    if out is None:
        return rounded
    out[...] = rounded
    return out


def padded(values):
    """Bytes of (count, ncomp) integers with each element padded to 4 bytes, and the byteStride (None: tight).

    glTF wants vertex attribute elements 4-byte aligned: a VEC3 of shorts takes 8.
    """
    elem = values.dtype.itemsize * values.shape[1]
    if elem % 4 == 0:
        return np.ascontiguousarray(values).tobytes(), None
    stride = elem + (-elem % 4)
    rows = np.zeros((len(values), stride), dtype=np.uint8)
    rows[:, :elem] = np.ascontiguousarray(values).view(np.uint8).reshape(len(values), elem)
    return rows.tobytes(), stride


def _range(doc, acc):
    """The mesh-space interval (low, high) that accessor ``acc``'s stored integers span."""
    values = read_accessor(doc, acc)
    low, high = (float(values.min()), float(values.max())) if values.size else (0.0, 0.0)
    if not high > low:  # one value: the type's whole interval
        entry = doc.items("accessors")[acc]
        info = np.iinfo(COMPONENT_DTYPES[entry["componentType"]])
        if entry.get("normalized"):
            return max(info.min / info.max, -1.0), 1.0
        return float(info.min), float(info.max)
    return low, high


def refit(doc, groups, identity_key, hint):
    """Give each baked group of a mesh with quantised positions its new dequantisation.

    Parameters
    ----------
    doc : rotcli.formats.gltf_document.Document
        Its nodes' local transforms are multiplied by ``D``.
    groups : dict
        ``{mesh: {key: (L, [node, ...])}}``: the mesh-space transform ``L``
        (shape (4, 4)) and the nodes drawing the mesh with it, keyed by
        ``L``'s rounded bytes.
    identity_key : bytes
        The key of ``L = I`` (kept as it is).
    hint : str
        Ends each error message.

    Returns
    -------
    dict
        ``groups`` with ``L`` replaced by ``D^-1 L`` (and its key) where ``D`` was added.

    Raises
    ------
    InputError
        A node to change has children.
    """
    meshes, nodes = doc.items("meshes"), doc.items("nodes")
    out = {}
    for m, by_key in groups.items():
        prims = [p for p in meshes[m]["primitives"] if "POSITION" in (p.get("attributes") or {})]
        ranges = [
            _range(doc, p["attributes"]["POSITION"])
            for p in prims
            if quantized(doc.items("accessors")[p["attributes"]["POSITION"]])
        ]
        if not ranges:
            out[m] = by_key
            continue
        low, high = max(r[0] for r in ranges), min(r[1] for r in ranges)
        if not high > low:
            raise doc.error(f"meshes[{m}]", f"its quantised positions span no common interval; {hint}")
        out[m] = {}
        for key, (local, users) in by_key.items():
            if key == identity_key:
                out[m].setdefault(key, (local, []))[1].extend(users)
                continue
            for n in users:
                if nodes[n].get("children"):
                    raise doc.error(
                        f"nodes[{n}]",
                        f"draws quantised meshes[{m}] and has children: the new dequantisation transform "
                        f"baking must put in this node would move them; {hint}",
                    )
            with np.errstate(all="ignore"):  # non-finite data is the bake's error to report, later
                xyz, floor = _shapes(doc, prims, local)
            lo = np.min([x.min(axis=0) for x in xyz if len(x)] or [np.zeros(3)], axis=0)
            hi = np.max([x.max(axis=0) for x in xyz if len(x)] or [np.zeros(3)], axis=0)
            h = max(float((hi - lo).max()) / (high - low), floor)
            if not h > 0 or not np.isfinite(h):
                h = 1.0
            c = (lo + hi) / 2 - h * (low + high) / 2
            if not (1e-30 < h < 1e30 and np.isfinite(c).all()):
                raise doc.error(f"meshes[{m}]", f"its quantised positions span no usable range once baked; {hint}")
            dequantize = np.diag([h, h, h, 1.0])
            dequantize[:3, 3] = c
            for n in users:
                _multiply(nodes[n], dequantize)
            turned = np.linalg.solve(dequantize, local)
            new_key = (np.round(turned, 12) + 0.0).tobytes()
            out[m].setdefault(new_key, (turned, []))[1].extend(users)
    return out


def _shapes(doc, prims, local):
    """Mesh-space points the new dequantisation must hold, and the least scale the deltas allow.

    Returns
    -------
    tuple
        A list of (n, 3) arrays: each primitive's positions under ``local`` and
        each of its morph targets' shapes (positions plus deltas, as
        glTF-Transform's volume holds them); and the smallest ``h`` for which
        every quantised POSITION delta, divided by ``h``, fits its type.
    """
    accessors = doc.items("accessors")
    shapes, floor = [], 0.0
    for prim in prims:
        base = read_accessor(doc, prim["attributes"]["POSITION"]) @ local[:3, :3].T + local[:3, 3]
        shapes.append(base)
        for target in prim.get("targets", []):
            if "POSITION" not in target:
                continue
            delta = read_accessor(doc, target["POSITION"]) @ local[:3, :3].T
            if delta.shape == base.shape:
                shapes.append(base + delta)
            entry = accessors[target["POSITION"]]
            if quantized(entry) and delta.size:
                top = 1.0 if entry.get("normalized") else float(np.iinfo(COMPONENT_DTYPES[entry["componentType"]]).max)
                floor = max(floor, float(np.abs(delta).max()) / top)
    return shapes, floor


def _multiply(node, dequantize):
    """``node``'s local transform ``N`` becomes ``N · D`` (``D``: uniform scale then offset), in its own form."""
    if "matrix" in node:
        local = np.array(node["matrix"], dtype=np.float64).reshape(4, 4).T @ dequantize
        node["matrix"] = [json_number(v) for v in local.T.reshape(16)]
        return
    x, y, z, w = node.get("rotation", (0.0, 0.0, 0.0, 1.0))
    scale = np.asarray(node.get("scale", (1.0, 1.0, 1.0)), dtype=np.float64)
    linear = matrix_from_quaternion((w, x, y, z))[:3, :3] * scale
    translation = np.asarray(node.get("translation", (0.0, 0.0, 0.0)), dtype=np.float64)
    # T(t) R S · T(c) S(h) = T(t + R S c) R (S h)
    node["translation"] = [json_number(v) for v in translation + linear @ dequantize[:3, 3]]
    node["scale"] = [json_number(v) for v in scale * dequantize[0, 0]]
