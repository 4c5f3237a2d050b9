"""``--mode bake`` for glTF/GLB: rewrite vertex data so the world-space result equals node mode.

A mesh drawn by a node with world matrix ``N`` gets the mesh-space transform
``L = N^-1 M N``: POSITION takes all of ``L``, NORMAL its inverse transpose
(renormalised only when ``L`` is not orthogonal), TANGENT xyz its 3x3 part
(w kept), morph-target deltas the 3x3 part only, with ``M``'s uniform scale
divided out of NORMAL and TANGENT deltas (their base vectors are
renormalised). When ``M`` mirrors (``det < 0``) the winding is reversed so
front faces stay front faces: each triangle's indices ``(a, b, c)`` become
``(a, c, b)``, a non-indexed triangle list gets an index accessor that says
so (its vertex data stays as it is), and TANGENT w (the bitangent sign) is
negated; triangle strips and fans are refused. A mesh or accessor needed
with several different ``L`` is duplicated; byte ranges shared by several
accessors (writers that deduplicate buffers) are rotated once. A node with
``EXT_mesh_gpu_instancing`` keeps its mesh as it is and gets new instance
accessors holding the TRS of ``L · I_k`` (refused where that is sheared).
``KHR_mesh_quantization`` integers are baked as integers of the same type
(:mod:`rotcli.formats.gltf_requantize`, which also moves the dequantisation
in the nodes), Draco primitives decoded and encoded again
(:mod:`rotcli.formats.gltf_reencode`). Skins, animated transforms at or above
geometry cannot be baked and raise :class:`rotcli.errors.InputError`
suggesting ``--mode node``. ``EXT_meshopt_compression`` views (of a GLB or
a ``.gltf``) are decoded before the bake and encoded again after it
(:mod:`rotcli.formats.gltf_meshopt_bake`).
"""

import copy
import re
import warnings
from typing import Any

import numpy as np

from rotcli.core.bounds import column_bounds
from rotcli.core.matrix import signed_permutation
from rotcli.errors import RotcliWarning
from rotcli.formats import gltf_meshopt_bake as meshopt_bake, gltf_reencode as reencode, gltf_requantize as requantize
from rotcli.formats.byte_spans import Span, shared_ids
from rotcli.formats.gltf_accessors import (
    COMPONENT_DTYPES,
    FLOAT,
    accessor_layout,
    check_type,
    read_accessor,
    sparse_parts,
    strided,
    undecodable,
)
from rotcli.formats.gltf_instancing import instance_attributes, instance_buffer, turned_instances
from rotcli.formats.gltf_write import json_number

_BAKED = ("POSITION", "NORMAL", "TANGENT")
_NODE_HINT = "use --mode node, which keeps the data untouched"


def _check_bakeable(doc, graph, instances):
    """Raise InputError for what baking cannot reproduce; warn about unrotated cameras/lights."""
    nodes = doc.items("nodes")
    for n in instances:
        if "skin" in nodes[n]:
            raise doc.error(
                f"nodes[{n}]",
                f"the mesh is skinned (skins[{nodes[n]['skin']}]): baking cannot rotate skinned geometry; {_NODE_HINT}",
            )
    above = set()
    for n in instances:
        node = n
        while node is not None and node not in above:
            above.add(node)
            node = graph.parent[node]
    for a, anim in enumerate(doc.items("animations")):
        for c, chan in enumerate(anim.get("channels", [])):
            target = chan.get("target") or {}
            node, path = target.get("node"), target.get("path")
            pointer = ((target.get("extensions") or {}).get("KHR_animation_pointer") or {}).get("pointer", "")
            match = re.match(r"/nodes/(\d+)/(translation|rotation|scale|matrix)$", pointer)
            if match:
                node, path = int(match.group(1)), match.group(2)
            if node in above and path in ("translation", "rotation", "scale", "matrix"):
                raise doc.error(
                    f"animations[{a}].channels[{c}]",
                    f"animates the {path} of nodes[{node}], "
                    f"at or above geometry, so baked vertices would not match; {_NODE_HINT}",
                )
    for n in set(graph.descendants([r for roots in graph.wrapped_roots(doc) for r in roots])):
        ext = nodes[n].get("extensions") or {}
        if "camera" in nodes[n] or "KHR_lights_punctual" in ext:
            warnings.warn(
                f"{doc.name}: nodes[{n}] holds a camera or light, which --mode bake does not rotate "
                "(only mesh data is baked)",
                RotcliWarning,
                stacklevel=3,
            )


def _transform(kind, local):
    """(3x3 linear part, translation, renormalise, negate w) for one attribute kind under ``local``."""
    lin = local[:3, :3]
    orthogonal = np.allclose(lin @ lin.T, np.eye(3), rtol=0, atol=1e-12)
    if kind in ("NORMAL", "d:NORMAL") and not orthogonal:
        lin = np.linalg.inv(lin).T
    if kind in ("d:NORMAL", "d:TANGENT") and not orthogonal:
        # L = s K with det K = ±1: the base vectors are renormalised, which removes s;
        # their deltas, which are not, must lose it too
        scale = abs(np.linalg.det(local[:3, :3])) ** (1.0 / 3.0)
        lin = lin * scale if kind == "d:NORMAL" else lin / scale
    shift = local[:3, 3] if kind == "POSITION" else np.zeros(3)
    negate_w = kind == "TANGENT" and np.linalg.det(local[:3, :3]) < 0
    return lin, shift, kind in ("NORMAL", "TANGENT") and not orthogonal, negate_w


#: Rows per matrix product: m·3·3 stays under OpenBLAS's threading threshold
#: (262,144), so it runs on one thread; its threads stall for k = 3 when other
#: processes hold the cores (0.25 s instead of 0.006 s for 655k rows). Each
#: element is the same kernel's dot product either way, so the bits are the same.
_PRODUCT_ROWS = 16384


def product(xyz, lin):
    """``xyz @ lin.T`` computed in row blocks (float64).

    Parameters
    ----------
    xyz : ndarray, shape (n, 3), float64
    lin : ndarray, shape (3, 3), float64

    Returns
    -------
    ndarray, shape (n, 3), float64
    """
    out = np.empty((len(xyz), 3))
    for first in range(0, len(xyz), _PRODUCT_ROWS):
        rows = slice(first, first + _PRODUCT_ROWS)
        np.matmul(xyz[rows], lin.T, out=out[rows])
    return out


class NonFiniteValues(ValueError):
    """A baked accessor holds NaN or infinity, or a rotated value overflows float32.

    Attributes
    ----------
    row : int
        The first element (vertex) at fault.
    overflow : bool
        The input was finite and the rotated float32 value is not.
    """

    def __init__(self, row, overflow):
        super().__init__(row, overflow)
        self.row = row
        self.overflow = overflow


def _apply(values, kind, local, out=None):
    """Transformed float32 values (count, ncomp) of one baked accessor (computed in float64).

    Row blocks of :data:`_PRODUCT_ROWS`: the float64 temporaries stay in the
    CPU caches instead of costing fresh pages (a third of a 31 MB GLB's time).
    ``out`` (any strides) receives the result when given, and is returned.
    Raises :class:`NonFiniteValues` for a non-finite component it would rewrite
    (xyz; TANGENT w is kept as it is), before or after the rotation: writing
    NaN rotated would only spread it (the validator counts each one).
    """
    lin, shift, renorm, negate_w = _transform(kind, local)
    if out is None:
        out = np.empty(values.shape, dtype=np.float32)
    turn = None if shift.any() or renorm else signed_permutation(lin)
    for first in range(0, len(values), _PRODUCT_ROWS):
        rows = slice(first, first + _PRODUCT_ROWS)
        if turn is not None and _turned(values[rows], turn, out[rows], negate_w):
            continue
        block = values[rows].astype(np.float64)
        _require_finite(block[:, :3], first, overflow=False)
        xyz = np.matmul(block[:, :3], lin.T)
        xyz += shift
        if renorm:
            length = np.linalg.norm(xyz, axis=1, keepdims=True)
            xyz = np.divide(xyz, length, out=xyz, where=length > 0)
        with np.errstate(over="ignore"):  # an overflow to float32 infinity is reported just below
            if block.shape[1] == 3:
                out[rows] = xyz
            else:
                block[:, :3] = xyz  # TANGENT keeps its w, negated under a mirror
                if negate_w:
                    block[:, 3] = -block[:, 3]
                out[rows] = block
        _require_finite(out[rows, :3], first, overflow=True)
    return out


def _require_finite(xyz, first, *, overflow):
    """Raise :class:`NonFiniteValues` naming the first non-finite row of a block that starts at row ``first``."""
    with np.errstate(over="ignore", invalid="ignore"):
        good = np.isfinite(xyz).all(axis=1)
    if not good.all():
        raise NonFiniteValues(first + int(np.argmin(good)), overflow)


def _turned(values, turn, out, negate_w=False):
    """Write an exact right-angle turn of float32 rows into ``out``; False (nothing written) for non-finite rows.

    The float64 product of a signed permutation is exact, so permuting and
    negating float32 components gives its bits, with zero results as ``+0``
    (as the product gives them: adding ``+0.0`` turns ``-0`` into ``+0`` and
    changes nothing else). Non-finite components differ (``inf · 0`` is NaN):
    such a block takes the float64 path.
    """
    columns, signs = turn
    xyz = values[:, columns]
    xyz *= signs
    xyz += np.float32(0.0)
    if not np.isfinite(xyz).all():
        return False
    out[:, :3] = xyz
    if values.shape[1] > 3:
        out[:, 3:] = -values[:, 3:] if negate_w else values[:, 3:]  # TANGENT's w: the bitangent sign
    return True


def _reversed_triangles(values, dtype, out=None):
    """Triangle indices ``(a, b, c)`` as ``(a, c, b)``: shape (count, 1) of ``dtype`` (``out`` filled when given)."""
    flat = np.asarray(values).reshape(-1)
    turned = flat.reshape(-1, 3)[:, [0, 2, 1]].reshape(-1, 1).astype(dtype)
    if out is None:
        return turned
    out[...] = turned
    return out


class _EditedBuffer:
    """A buffer's new content as edits of its original bytes: rewritten regions and appended bytes.

    A writable original (a GLB read with ``writable=True``) is rewritten in
    place. Otherwise only the regions that are rewritten are copied (a bake
    rewrites positions and normals, not indices or texture coordinates), so a
    large buffer is never copied whole. :meth:`pieces` gives the content as
    views and copies in order.
    """

    def __init__(self, original):
        self.original = memoryview(original).cast("B")
        self.in_place = not self.original.readonly
        self.regions = []  # sorted, disjoint [start, bytearray]
        self.tail = bytearray()

    def __len__(self):
        return len(self.original) + len(self.tail)

    def extend(self, data):
        self.tail.extend(data)

    def region(self, start, stop):
        """A writable bytearray holding original bytes ``start:stop``, and where ``start`` is in it.

        Regions asked for earlier and overlapping this one are merged into it
        (their edits kept), so interleaved attributes share one copy. In place,
        the "region" is the original itself.
        """
        if self.in_place:
            return self.original, start
        keep: list[list[Any]] = []  # [start, bytearray] regions
        merged: list[list[Any]] = []
        for region in self.regions:
            (merged if region[0] < stop and start < region[0] + len(region[1]) else keep).append(region)
        first = min([start] + [r[0] for r in merged])
        last = max([stop] + [r[0] + len(r[1]) for r in merged])
        data = bytearray(self.original[first:last])
        for at, old in merged:
            data[at - first : at - first + len(old)] = old
        self.regions = sorted(keep + [[first, data]], key=lambda r: r[0])
        return data, start - first

    def pieces(self):
        """The new content, in order (list of bytes-like)."""
        if self.in_place:
            return [self.original, self.tail]
        out, position = [], 0
        for start, data in self.regions:
            out += [self.original[position:start], data]
            position = start + len(data)
        out.append(self.original[position:])
        return out + [self.tail]


class _Baker:
    """Rewrites the geometry of one document; see :func:`rotate`.

    Each use of an accessor *claims* it with a requirement: ``("keep", None)`` or
    ``(kind, key, L)`` (attribute kind, rounded matrix bytes, mesh-space matrix).
    The first claim keeps the accessor index; a different later requirement gets
    a duplicate in a new bufferView. Kept-but-rewritten accessors are rewritten in
    place by :meth:`write_in_place` where their bytes are theirs alone.
    """

    def __init__(self, doc):
        self.doc = doc
        self.writable = {}
        self.claims = {}
        self.dups = {}
        self.requests = {}
        self.n_accessors = len(doc.items("accessors"))
        self.n_views = len(doc.items("bufferViews"))
        self.streams = {}  # Draco bufferView -> its decoded primitive, method and bits (gltf_reencode)
        self.rewritten = set()  # Draco bufferViews already holding a new stream
        self.moved = set()  # buffers whose Draco view moved to their end, leaving its old bytes unused
        self.scratch = None  # the temporary buffer of unpacked meshopt views (gltf_meshopt_bake)

    # -- buffers
    def _edited(self, b):
        if b not in self.writable:
            self.writable[b] = _EditedBuffer(self.doc.buffer(b))
        return self.writable[b]

    def _append(self, hint, data):
        """Append ``data`` as a new bufferView (4-byte aligned); return its index."""
        doc = self.doc
        buffers = doc.json.setdefault("buffers", [])
        if doc.container == "glb" and doc.bin_chunk is not None and buffers and "uri" not in buffers[0]:
            b = 0
        elif hint is not None and hint == self.scratch:
            b = meshopt_bake.home_buffer(doc)  # the temporary buffer of unpacked meshopt views goes away
        elif hint is not None:
            b = hint
        else:
            b = len(buffers)
            buffers.append({"byteLength": 0})
            doc._data[b] = b""
            if doc.container == "glb" and b == 0:
                doc.bin_chunk = b""
        buf = self._edited(b)
        buf.extend(b"\0" * (-len(buf) % 4))
        offset = len(buf)
        buf.extend(data)
        buffers[b]["byteLength"] = len(buf)
        views = doc.json.setdefault("bufferViews", [])
        views.append({"buffer": b, "byteOffset": offset, "byteLength": len(data)})
        return len(views) - 1

    def rotated(self, acc, values, req, out=None):
        """:func:`_apply` for requirement ``req`` of accessor ``acc``; non-finite data is an InputError naming it.

        The requirement ``INDICES`` reverses the winding of triangle indices instead.
        """
        if req[0] == "INDICES":
            if len(values) % 3:
                raise self.doc.error(f"accessors[{acc}]", f"{len(values)} triangle indices are not a multiple of 3")
            return _reversed_triangles(values, accessor_layout(self.doc, acc)["dtype"], out=out)
        entry = self.doc.items("accessors")[acc]
        try:
            if requantize.quantized(entry):
                flat = requantize.dequantized(values, entry)
                flat = _apply(flat, req[0], req[2], out=np.empty(flat.shape))
                return requantize.store(flat, req[0], entry, accessor_layout(self.doc, acc)["dtype"], out=out)
            return _apply(values, req[0], req[2], out=out)
        except requantize.Overflow as exc:
            what = f"accessors[{acc}] ({req[0].removeprefix('d:')} morph-target delta)"
            problem = f"element {exc.row} no longer fits its quantised type once transformed"
            raise self.doc.error(what, f"{problem}; {_NODE_HINT}") from None
        except NonFiniteValues as exc:
            kind = req[0].removeprefix("d:")
            what = f"accessors[{acc}] ({kind}{' morph-target delta' if req[0].startswith('d:') else ''})"
            if exc.overflow:
                problem = f"element {exc.row} overflows float32 once transformed"
            else:
                problem = f"holds NaN or infinite values (first at element {exc.row}), which baking cannot transform"
            raise self.doc.error(what, f"{problem}; fix the file, or {_NODE_HINT}") from None

    # -- claims
    def claim(self, acc, req):
        """The accessor index that serves requirement ``req`` for this use of accessor ``acc``."""
        first = self.claims.setdefault(acc, req)
        if first[:2] == req[:2]:
            if req[0] != "keep":
                self.requests[acc] = req
            return acc
        if req[0] == "keep":
            return acc
        if (acc, req[:2]) not in self.dups:
            self.dups[(acc, req[:2])] = self._materialize(acc, req, new=True)
        return self.dups[(acc, req[:2])]

    def _materialize(self, acc, req, new):
        """Write the transformed dense values of ``acc`` into a new bufferView."""
        doc = self.doc
        values = self.rotated(acc, read_accessor(doc, acc), req)
        layout = accessor_layout(doc, acc)
        hint = layout["buffer"]
        if hint is None and "sparse" in doc.items("accessors")[acc]:
            hint = doc.items("bufferViews")[doc.items("accessors")[acc]["sparse"]["values"]["bufferView"]]["buffer"]
        data, stride = requantize.padded(values) if req[0] != "INDICES" else (values.tobytes(), None)
        view = self._append(hint, data)
        if stride is not None:
            doc.items("bufferViews")[view]["byteStride"] = stride
        old = doc.items("accessors")[acc]
        # ELEMENT_ARRAY_BUFFER for indices, ARRAY_BUFFER for vertex attribute data
        doc.items("bufferViews")[view]["target"] = 34963 if req[0] == "INDICES" else 34962
        entry = {k: v for k, v in old.items() if k not in ("sparse", "byteOffset")} if new else old
        entry.pop("sparse", None)
        entry.pop("byteOffset", None)
        entry["bufferView"] = view
        self._minmax(entry, req[0], values)
        if new:
            doc.json["accessors"].append(entry)
            return len(doc.json["accessors"]) - 1
        return acc

    def _minmax(self, entry, kind, values):
        """Refresh ``min``/``max`` (required for POSITION, optional elsewhere) from the new values."""
        if ("min" not in entry and "max" not in entry) or kind == "INDICES":  # reordered indices: same bounds
            return
        lo, hi = column_bounds(values.reshape(len(values), -1))
        # a NaN makes both bounds NaN and an infinity is one of them: finite bounds mean finite values
        if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
            raise self.doc.error("", f"a {kind.removeprefix('d:')} accessor holds non-finite values (NaN/inf)")
        for key, bound in (("min", lo), ("max", hi)):
            if key in entry:
                entry[key] = [json_number(v) for v in bound]

    # -- in-place rewriting
    def _footprints(self, acc):
        """Layouts of the byte regions an accessor's values occupy: (base, sparse values, sparse indices)."""
        doc = self.doc
        layout = accessor_layout(doc, acc)
        values = [layout] if layout["buffer"] is not None else []
        parts = sparse_parts(doc, acc)
        others = []
        if parts is not None:
            values.append(parts[1])
            ind = doc.items("accessors")[acc]["sparse"]["indices"]
            iv = doc.items("bufferViews")[ind["bufferView"]]
            n = parts[0].size * COMPONENT_DTYPES[ind["componentType"]].itemsize
            start = iv.get("byteOffset", 0) + ind.get("byteOffset", 0)
            others.append({"buffer": iv["buffer"], "start": start, "stride": n, "elem": n, "count": 1})
        return values, others

    def write_in_place(self):
        """Rewrite claimed accessors in their own bytes unless other data shares any of them.

        Every byte range of every buffer holding a claimed accessor is labelled
        with the class of the data stored there (one class = one byte layout +
        one requirement, so aliased copies of identical bytes are rotated once);
        a class whose bytes another class also uses is moved to a new bufferView.
        The ranges are compared as strided intervals (:func:`rotcli.formats.byte_spans.shared_ids`), not
        byte by byte, so the bookkeeping costs nothing per byte.
        """
        doc = self.doc
        classes: dict[tuple[Any, ...], int] = {}
        members: dict[int, list[int]] = {}
        for acc, req in self.requests.items():
            values, _ = self._footprints(acc)
            key = tuple((f["buffer"], f["start"], f["stride"], f["elem"], f["count"]) for f in values)
            cid = classes.setdefault((key, req[:2]), len(classes))
            members.setdefault(cid, []).append(acc)
        held = {f["buffer"] for acc in self.requests for f in self._footprints(acc)[0]}
        marks = []
        fresh = iter(range(len(classes), 2**31 - 1))

        def mark(cid, f):
            if f["buffer"] in held:
                marks.append(Span(f, cid))

        for cid, accs in members.items():
            values, others = self._footprints(accs[0])
            for f in values:
                mark(cid, f)
            for f in others:
                mark(next(fresh), f)
        referenced = set()
        for a in range(self.n_accessors):
            acc = doc.items("accessors")[a]
            referenced.add(acc.get("bufferView"))
            sparse = acc.get("sparse") or {}
            referenced.update(sparse.get(k, {}).get("bufferView") for k in ("indices", "values"))
            if a in self.requests:
                continue
            values, others = self._footprints(a)
            for f in values + others:
                mark(next(fresh), f)
        for v in range(self.n_views):
            view = doc.items("bufferViews")[v]
            if v not in referenced:
                n = view["byteLength"]
                mark(
                    next(fresh),
                    {"buffer": view["buffer"], "start": view.get("byteOffset", 0), "stride": n, "elem": n, "count": 1},
                )
        conflicted = shared_ids(marks, len(classes))
        for (_, _), cid in classes.items():
            accs = members[cid]
            req = self.requests[accs[0]]
            shifted = req[0] == "POSITION" and np.any(req[2][:3, 3])
            if cid in conflicted or ("bufferView" not in doc.items("accessors")[accs[0]] and shifted):
                for a in accs:
                    self._materialize(a, req, new=False)
                continue
            # a class's bytes are its own (or it was materialized above), so rewriting them
            # in place changes nothing that is read later, except this accessor's own
            # sparse view, which is therefore read first
            footprints = self._footprints(accs[0])[0]
            values = None
            if not footprints or "sparse" in doc.items("accessors")[accs[0]]:
                values = self.rotated(accs[0], read_accessor(doc, accs[0]), req)
            for f in footprints:
                span = f["stride"] * (f["count"] - 1) + f["elem"] if f["count"] else 0
                region, offset = self._edited(f["buffer"]).region(f["start"], f["start"] + span)
                written = self.rotated(
                    accs[0], strided(doc.buffer(f["buffer"]), f), req, out=strided(region, {**f, "start": offset})
                )
                values = written if values is None else values
            for a in accs:
                self._minmax(doc.items("accessors")[a], req[0], values)


def bake(doc, graph, matrix):
    """Bake ``matrix`` into the mesh data of ``doc``.

    Returns
    -------
    dict of int to list of bytes-like
        The new content of each changed buffer, by buffer index, as pieces in
        order (views of the unchanged bytes and copies of the rewritten ones).
    """
    unpacked = meshopt_bake.unpack(doc)
    nodes, meshes = doc.items("nodes"), doc.items("meshes")
    reachable = set(graph.descendants([r for roots in graph.wrapped_roots(doc) for r in roots]))
    instances = [n for n in range(len(nodes)) if "mesh" in nodes[n] and n in reachable]
    _check_bakeable(doc, graph, instances)
    determinant = float(np.linalg.det(np.asarray(matrix, dtype=np.float64)[:3, :3]))
    mirrored = determinant < 0
    groups: dict[int, dict[Any, tuple[Any, list[int]]]] = {}  # mesh -> local transform key -> (local, nodes)
    instanced = {}
    for n, node in enumerate(nodes):
        if "mesh" not in node:
            continue
        if n in reachable:
            world = graph.world[n]
            try:
                singular = not abs(np.linalg.det(world[:3, :3])) >= 1e-300  # NaN counts as singular
                local = None if singular else np.linalg.solve(world, matrix @ world)
            except np.linalg.LinAlgError:
                local = None
            # det(W^-1 M W) = det M unless W is too close to singular to invert
            if (
                local is None
                or not np.isfinite(local).all()
                or abs(np.linalg.det(local[:3, :3]) - determinant) > 1e-6 * abs(determinant)
            ):
                raise doc.error(f"nodes[{n}]", f"world transform is singular (zero scale); cannot bake; {_NODE_HINT}")
        else:
            local = np.eye(4)
        if n in reachable and instance_attributes(node) is not None:
            # Instances are drawn by world · I_k: L · I_k puts each where node mode does, the mesh untouched.
            instanced[n] = local
            local = np.eye(4)
        key = (np.round(local, 12) + 0.0).tobytes()
        groups.setdefault(node["mesh"], {}).setdefault(key, (local, []))[1].append(n)
    baker = _Baker(doc)
    baker.scratch = None if unpacked is None else len(doc.json["buffers"]) - 1
    turned_trs = {n: turned_instances(doc, n, local, _NODE_HINT) for n, local in instanced.items()}
    identity_key = np.eye(4).tobytes()
    for m in sorted(groups):
        for key in groups[m]:
            if key != identity_key:
                for p, prim in enumerate(meshes[m]["primitives"]):
                    if reencode.DRACO in (prim.get("extensions") or {}):
                        reencode.check(doc, prim, f"meshes[{m}].primitives[{p}]", _NODE_HINT)
                        continue
                    if mirrored and prim.get("mode", 4) in (5, 6):
                        raise doc.error(
                            f"meshes[{m}].primitives[{p}]",
                            "is a triangle strip or fan, whose winding "
                            f"baking a mirror cannot reverse without re-triangulating; {_NODE_HINT}",
                        )
                    for sem in _BAKED:
                        if sem in (prim.get("attributes") or {}):
                            _check_attribute(doc, prim, sem, f"meshes[{m}].primitives[{p}]")
                    for t, target in enumerate(prim.get("targets", [])):
                        for sem in _BAKED:
                            if sem in target:
                                _check_target(doc, target[sem], f"meshes[{m}].primitives[{p}].targets[{t}].{sem}")
    groups = requantize.refit(doc, groups, identity_key, _NODE_HINT)
    _keep_claims(doc, baker, groups, identity_key, mirrored)
    for m in sorted(groups):
        ordered = sorted(groups[m].items(), key=lambda kv: kv[0] != identity_key)
        original = copy.deepcopy(meshes[m])
        for g, (key, (local, users)) in enumerate(ordered):
            if key == identity_key:
                continue
            mesh = meshes[m] if g == 0 else copy.deepcopy(original)
            for p, prim in enumerate(mesh["primitives"]):
                if reencode.DRACO in (prim.get("extensions") or {}):
                    reencode.rebake(baker, prim, (key, local), mirrored, f"meshes[{m}].primitives[{p}]", new=g > 0)
                    continue
                if mirrored and prim.get("mode", 4) == 4:
                    if "indices" in prim:
                        prim["indices"] = baker.claim(prim["indices"], ("INDICES", key, local))
                    else:
                        prim["indices"] = generated_indices(baker, prim, f"meshes[{m}].primitives[{p}]")
                attrs = prim.get("attributes") or {}
                for sem in _BAKED:
                    if sem in attrs:
                        attrs[sem] = baker.claim(attrs[sem], (sem, key, local))
                for target in prim.get("targets", []):
                    for sem in _BAKED:
                        if sem in target:
                            target[sem] = baker.claim(target[sem], ("d:" + sem, key, local))
            if g > 0:
                meshes.append(mesh)
                for n in users:
                    nodes[n]["mesh"] = len(meshes) - 1
    for n, trs in turned_trs.items():
        attributes = instance_attributes(nodes[n])
        hint = instance_buffer(doc, attributes)
        for name, values in zip(("TRANSLATION", "ROTATION", "SCALE"), trs, strict=True):
            view = baker._append(hint, values.astype("<f4").tobytes())
            doc.json["accessors"].append(
                {
                    "bufferView": view,
                    "componentType": FLOAT,
                    "count": len(values),
                    "type": "VEC3" if values.shape[1] == 3 else "VEC4",
                }
            )
            attributes[name] = len(doc.json["accessors"]) - 1
    baker.write_in_place()
    out = {b: buf.pieces() for b, buf in baker.writable.items()}
    for b in baker.moved:
        out[b] = [reencode.compacted(doc, b, b"".join(bytes(piece) for piece in out[b]))]
    return out if unpacked is None else meshopt_bake.pack(doc, unpacked, out)


def generated_indices(baker, prim, where):
    """A new index accessor listing a non-indexed triangle list's vertices as ``(0, 2, 1), (3, 5, 4), …``."""
    doc = baker.doc
    if "POSITION" not in (prim.get("attributes") or {}):
        raise doc.error(where, "a triangle list without POSITION has no vertices to index")
    position = accessor_layout(doc, prim["attributes"]["POSITION"])
    count = position["count"]
    if count % 3:
        raise doc.error(where, f"a triangle list of {count} vertices is not a multiple of 3")
    ctype = 5123 if count <= 65535 else 5125  # UNSIGNED_SHORT, UNSIGNED_INT
    order = _reversed_triangles(np.arange(count), COMPONENT_DTYPES[ctype])
    view = baker._append(position["buffer"], order.tobytes())
    doc.items("bufferViews")[view]["target"] = 34963
    doc.json["accessors"].append({"bufferView": view, "componentType": ctype, "count": count, "type": "SCALAR"})
    return len(doc.json["accessors"]) - 1


def _keep_claims(doc, baker, groups, identity_key, mirrored):
    """Claim, unchanged, every accessor that is used other than as a baked attribute
    (or, under a mirror, as the indices of a baked triangle list)."""
    for m, mesh in enumerate(doc.items("meshes")):
        keep_baked = m not in groups or identity_key in groups[m]
        for prim in mesh["primitives"]:
            for sem, a in (prim.get("attributes") or {}).items():
                if sem not in _BAKED or keep_baked:
                    baker.claim(a, ("keep", None))
            if "indices" in prim and (keep_baked or not mirrored or prim.get("mode", 4) != 4):
                baker.claim(prim["indices"], ("keep", None))
            for target in prim.get("targets", []):
                for sem, a in target.items():
                    if sem not in _BAKED or keep_baked:
                        baker.claim(a, ("keep", None))
    for anim in doc.items("animations"):
        for sampler in anim.get("samplers", []):
            for key in ("input", "output"):
                if isinstance(sampler.get(key), int):
                    baker.claim(sampler[key], ("keep", None))
    for skin in doc.items("skins"):
        if isinstance(skin.get("inverseBindMatrices"), int):
            baker.claim(skin["inverseBindMatrices"], ("keep", None))


def _check_attribute(doc, prim, sem, where):
    # Draco is gltf_reencode's and meshopt views were unpacked (gltf_meshopt_bake): what is still
    # compressed here is a view unpack did not decode, which the bake cannot rewrite.
    reason = undecodable(doc, prim, sem, where)
    if reason:
        raise doc.error("", f"{reason}: the bake cannot rewrite it; {_NODE_HINT}")
    _check_target(doc, prim["attributes"][sem], f"{where}.attributes.{sem}")


def _check_target(doc, acc, where):
    entry = doc.items("accessors")[acc]
    check_type(doc, acc, "VEC4" if where.endswith("attributes.TANGENT") else "VEC3", where)
    if requantize.quantized(entry):
        semantic = where.rsplit(".", 1)[1]
        requantize.check(doc, acc, semantic if ".attributes." in where else f"target/{semantic}", where, _NODE_HINT)
    for ref in (entry.get("bufferView"), (entry.get("sparse") or {}).get("values", {}).get("bufferView")):
        if ref is not None and "EXT_meshopt_compression" in (doc.items("bufferViews")[ref].get("extensions") or {}):
            raise doc.error(
                where,
                f"accessors[{acc}] is meshopt-compressed (EXT_meshopt_compression) and was not decoded: "
                f"the bake cannot rewrite it; {_NODE_HINT}",
            )
