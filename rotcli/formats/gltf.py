"""Native lossless rotation of glTF 2.0 (``.gltf``) and GLB files (DESIGN §4).

Two modes:

``node`` (default)
    Each scene gets one new root node (named ``rotcli``) whose ``matrix`` is the
    rotation and whose children are the scene's former roots. Nodes are only
    appended, so no existing index changes; no buffer is decoded, so skins,
    animations, extensions and Draco/meshopt data survive byte for byte (the GLB
    BIN chunk is copied as is; external ``.bin``/images are listed in
    ``RotatedFile.copies``).
``bake``
    POSITION / NORMAL / TANGENT and morph-target deltas are rewritten in mesh
    space so that the world-space result equals node mode while node transforms
    stay unchanged: a mesh drawn by a node with world matrix ``N`` gets
    ``L = N^-1 M N``. A mesh (or accessor) needed with several different ``L``
    is duplicated. Skins, animated transforms at or above geometry, GPU
    instancing and compressed or quantised geometry cannot be baked: they raise
    :class:`rotcli.errors.InputError` suggesting ``--mode node``.

Conventions: column vectors, ``p' = M @ p``, 4x4 float64; glTF ``node.matrix``
is column-major and ``node.rotation`` is ``[x, y, z, w]``.
"""

import copy
import re
import warnings
from pathlib import Path

import numpy as np

from rotcli.core.quaternion import matrix_from_quaternion
from rotcli.errors import RotcliWarning
from rotcli.formats import RotatedFile
from rotcli.formats import gltf_document as gd
from rotcli.formats.byte_spans import Span, shared_ids

NAMES = ("gltf", "glb")
NODE_NAME = "rotcli"
_BAKED = ("POSITION", "NORMAL", "TANGENT")
_NODE_HINT = "use --mode node, which keeps the data untouched"


# ---------------------------------------------------------------- scene graph

def _local_matrix(node):
    """A node's local 4x4 transform from ``matrix`` or ``translation``/``rotation``/``scale``."""
    if "matrix" in node:
        return np.array(node["matrix"], dtype=np.float64).reshape(4, 4).T
    x, y, z, w = node.get("rotation", (0.0, 0.0, 0.0, 1.0))
    # A zero quaternion is no rotation at all: keep it singular so baking refuses it.
    out = matrix_from_quaternion((w, x, y, z)) if any((x, y, z, w)) else np.diag([0.0, 0.0, 0.0, 1.0])
    out[:3, :3] *= np.asarray(node.get("scale", (1.0, 1.0, 1.0)), dtype=np.float64)
    out[:3, 3] = node.get("translation", (0.0, 0.0, 0.0))
    return out


class _Graph:
    """Parents, world matrices and root sets of a document's node hierarchy."""

    def __init__(self, doc):
        nodes = doc.items("nodes")
        self.parent = [None] * len(nodes)
        for n, node in enumerate(nodes):
            for c in node.get("children", []):
                if self.parent[c] is not None or c == n:
                    raise doc.error(f"nodes[{n}].children", f"nodes[{c}] has more than one parent or is its own child")
                self.parent[c] = n
        self.world = [None] * len(nodes)
        stack = [(n, np.eye(4)) for n in range(len(nodes)) if self.parent[n] is None]
        while stack:
            n, parent_world = stack.pop()
            self.world[n] = parent_world @ _local_matrix(nodes[n])
            stack.extend((c, self.world[n]) for c in nodes[n].get("children", []))
        for n, w in enumerate(self.world):
            if w is None:
                raise doc.error(f"nodes[{n}]", "the node hierarchy has a cycle through this node")
        for s, scene in enumerate(doc.items("scenes")):
            for n in scene.get("nodes", []):
                if self.parent[n] is not None:
                    raise doc.error(f"scenes[{s}].nodes", f"nodes[{n}] is not a root node (it has a parent)")
        self.nodes = nodes

    def descendants(self, roots):
        """All nodes under (and including) ``roots``, in depth-first order."""
        out, stack, seen = [], list(reversed(list(roots))), set()
        while stack:
            n = stack.pop()
            if n in seen:
                continue
            seen.add(n)
            out.append(n)
            stack.extend(reversed(self.nodes[n].get("children", [])))
        return out

    def wrapped_roots(self, doc):
        """The root lists node mode wraps: each scene's ``nodes``, or the parentless nodes."""
        if doc.items("scenes"):
            return [list(s.get("nodes", [])) for s in doc.items("scenes")]
        roots = [n for n, p in enumerate(self.parent) if p is None]
        return [roots] if roots else []

    def shown_roots(self, doc):
        """Roots of what is displayed: the default scene, else all scenes, else parentless nodes."""
        if "scene" in doc.json:
            return list(doc.items("scenes")[doc.json["scene"]].get("nodes", []))
        return [n for roots in self.wrapped_roots(doc) for n in roots]


# ---------------------------------------------------------------- counts, world positions

def _counts(doc):
    meshes = doc.items("meshes")
    accessors = doc.items("accessors")
    vertices = faces = primitives = 0
    for mesh in meshes:
        for prim in mesh["primitives"]:
            primitives += 1
            pos = (prim.get("attributes") or {}).get("POSITION")
            nverts = accessors[pos]["count"] if pos is not None else 0
            vertices += nverts
            n = accessors[prim["indices"]]["count"] if "indices" in prim else nverts
            mode = prim.get("mode", 4)
            faces += n // 3 if mode == 4 else max(n - 2, 0) if mode in (5, 6) else 0
    counts = {"vertices": vertices, "faces": faces, "meshes": len(meshes), "nodes": len(doc.items("nodes")),
              "primitives": primitives}
    for key in ("scenes", "materials", "textures", "images", "animations", "skins"):
        counts[key] = len(doc.items(key))
    return counts


def _undecodable(doc, prim, semantic, where):
    """Why a primitive's ``semantic`` accessor cannot be read or rewritten, else ``None``."""
    if "KHR_draco_mesh_compression" in (prim.get("extensions") or {}):
        return f"{where} is Draco-compressed (KHR_draco_mesh_compression)"
    acc = doc.items("accessors")[prim["attributes"][semantic]]
    views = [acc.get("bufferView")] + [(acc.get("sparse") or {}).get(k, {}).get("bufferView") for k in ("indices", "values")]
    for v in views:
        if v is not None and "EXT_meshopt_compression" in (doc.items("bufferViews")[v].get("extensions") or {}):
            return f"{where} is meshopt-compressed (EXT_meshopt_compression)"
    return None


def world_positions(source):
    """World-space vertex positions of every displayed mesh instance.

    Parameters
    ----------
    source : rotcli.formats.Source

    Returns
    -------
    ndarray, shape (n, 3), float64
        POSITION of each primitive of each mesh node reachable from the default
        scene (else all scenes, else the parentless nodes), transformed by the
        node's world matrix. Morph targets and skinning are not applied.

    Raises
    ------
    InputError
        Malformed input, or Draco/meshopt-compressed positions (not decoded here).
    """
    doc = gd.load(source)
    graph = _Graph(doc)
    out = []
    for n in graph.descendants(graph.shown_roots(doc)):
        node = doc.items("nodes")[n]
        if "mesh" not in node:
            continue
        for p, prim in enumerate(doc.items("meshes")[node["mesh"]]["primitives"]):
            if "POSITION" not in (prim.get("attributes") or {}):
                continue
            where = f"meshes[{node['mesh']}].primitives[{p}]"
            reason = _undecodable(doc, prim, "POSITION", where)
            if reason:
                raise doc.error("", f"{reason}; rotcli cannot decode it")
            _check_type(doc, prim["attributes"]["POSITION"], "VEC3", f"{where}.attributes.POSITION")
            pos = gd.read_accessor(doc, prim["attributes"]["POSITION"])
            world = graph.world[n]
            out.append(_product(pos, world[:3, :3]) + world[:3, 3])
    return np.concatenate(out) if out else np.zeros((0, 3))


# ---------------------------------------------------------------- node mode

def _matrix_json(matrix):
    """The 16 column-major numbers of a glTF ``node.matrix`` (integral values as ints)."""
    return [gd.json_number(v) for v in np.asarray(matrix, dtype=np.float64).T.reshape(16)]


def _wrap(doc, graph, matrix):
    """Append the rotation root node(s) to ``doc.json``; return how many were added."""
    nodes = doc.items("nodes")
    roots_by_scene = graph.wrapped_roots(doc)
    made, owner = {}, {}
    for roots in roots_by_scene:
        key = tuple(roots)
        if key in made:
            continue
        for n in key:
            if owner.get(n, key) != key:
                raise doc.error("scenes", f"nodes[{n}] is a root of scenes with different root lists; "
                                "one rotation node cannot wrap both")
            owner[n] = key
        node = {"name": NODE_NAME, "matrix": _matrix_json(matrix)}
        if key:
            node["children"] = list(key)
        made[key] = len(nodes)
        nodes.append(node)
    if made:
        doc.json["nodes"] = nodes
    for scene, roots in zip(doc.items("scenes"), roots_by_scene):
        scene["nodes"] = [made[tuple(roots)]]
    return len(made)


# ---------------------------------------------------------------- bake mode

def _check_bakeable(doc, graph, instances):
    """Raise InputError for what baking cannot reproduce; warn about unrotated cameras/lights."""
    nodes = doc.items("nodes")
    for n in instances:
        if "skin" in nodes[n]:
            raise doc.error(f"nodes[{n}]", f"the mesh is skinned (skins[{nodes[n]['skin']}]): "
                            f"baking cannot rotate skinned geometry; {_NODE_HINT}")
        if "EXT_mesh_gpu_instancing" in (nodes[n].get("extensions") or {}):
            raise doc.error(f"nodes[{n}]", f"uses EXT_mesh_gpu_instancing, which baking cannot rotate; {_NODE_HINT}")
    above = set()
    for n in instances:
        while n is not None and n not in above:
            above.add(n)
            n = graph.parent[n]
    for a, anim in enumerate(doc.items("animations")):
        for c, chan in enumerate(anim.get("channels", [])):
            target = chan.get("target") or {}
            node, path = target.get("node"), target.get("path")
            pointer = ((target.get("extensions") or {}).get("KHR_animation_pointer") or {}).get("pointer", "")
            match = re.match(r"/nodes/(\d+)/(translation|rotation|scale|matrix)$", pointer)
            if match:
                node, path = int(match.group(1)), match.group(2)
            if node in above and path in ("translation", "rotation", "scale", "matrix"):
                raise doc.error(f"animations[{a}].channels[{c}]", f"animates the {path} of nodes[{node}], "
                                f"at or above geometry, so baked vertices would not match; {_NODE_HINT}")
    for n in set(graph.descendants([r for roots in graph.wrapped_roots(doc) for r in roots])):
        ext = nodes[n].get("extensions") or {}
        if "camera" in nodes[n] or "KHR_lights_punctual" in ext:
            warnings.warn(f"{doc.name}: nodes[{n}] holds a camera or light, which --mode bake does not rotate "
                          "(only mesh data is baked)", RotcliWarning, stacklevel=3)


def _transform(kind, local):
    """(3x3 linear part, translation, renormalise) for one attribute kind under ``local``."""
    lin = local[:3, :3]
    orthogonal = np.allclose(lin @ lin.T, np.eye(3), rtol=0, atol=1e-12)
    if kind in ("NORMAL", "d:NORMAL") and not orthogonal:
        lin = np.linalg.inv(lin).T
    shift = local[:3, 3] if kind == "POSITION" else np.zeros(3)
    return lin, shift, kind in ("NORMAL", "TANGENT") and not orthogonal


#: Rows per matrix product: m·3·3 stays under OpenBLAS's threading threshold
#: (262,144), so it runs on one thread; its threads stall for k = 3 when other
#: processes hold the cores (0.25 s instead of 0.006 s for 655k rows). Each
#: element is the same kernel's dot product either way, so the bits are the same.
_PRODUCT_ROWS = 16384


def _product(xyz, lin):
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


def _apply(values, kind, local):
    """Transformed float32 values (count, ncomp) of one baked accessor (computed in float64)."""
    lin, shift, renorm = _transform(kind, local)
    out = values.astype(np.float64)
    xyz = _product(out[:, :3], lin) + shift
    if renorm:
        length = np.linalg.norm(xyz, axis=1, keepdims=True)
        xyz = np.divide(xyz, length, out=xyz, where=length > 0)
    out[:, :3] = xyz
    return out.astype(np.float32)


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

    # -- buffers
    def _bytes(self, b):
        if b not in self.writable:
            self.writable[b] = bytearray(self.doc.buffer(b))
        return self.writable[b]

    def _append(self, hint, data):
        """Append ``data`` as a new bufferView (4-byte aligned); return its index."""
        doc = self.doc
        buffers = doc.json.setdefault("buffers", [])
        if doc.container == "glb" and doc.bin_chunk is not None and buffers and "uri" not in buffers[0]:
            b = 0
        elif hint is not None:
            b = hint
        else:
            b = len(buffers)
            buffers.append({"byteLength": 0})
            doc._data[b] = b""
            if doc.container == "glb" and b == 0:
                doc.bin_chunk = b""
        buf = self._bytes(b)
        buf.extend(b"\0" * (-len(buf) % 4))
        offset = len(buf)
        buf.extend(data)
        buffers[b]["byteLength"] = len(buf)
        views = doc.json.setdefault("bufferViews", [])
        views.append({"buffer": b, "byteOffset": offset, "byteLength": len(data)})
        return len(views) - 1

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
        values = _apply(gd.read_accessor(doc, acc), req[0], req[2])
        layout = gd.accessor_layout(doc, acc)
        hint = layout["buffer"]
        if hint is None and "sparse" in doc.items("accessors")[acc]:
            hint = doc.items("bufferViews")[doc.items("accessors")[acc]["sparse"]["values"]["bufferView"]]["buffer"]
        view = self._append(hint, values.tobytes())
        old = doc.items("accessors")[acc]
        doc.items("bufferViews")[view]["target"] = 34962  # ARRAY_BUFFER: vertex attribute data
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
        if ("min" in entry or "max" in entry) and not np.isfinite(values).all():
            raise self.doc.error("", f"a {kind.removeprefix('d:')} accessor holds non-finite values (NaN/inf)")
        for key, fn in (("min", np.min), ("max", np.max)):
            if key in entry:
                entry[key] = [gd.json_number(v) for v in fn(values, axis=0)]

    # -- in-place rewriting
    def _footprints(self, acc):
        """Layouts of the byte regions an accessor's values occupy: (base, sparse values, sparse indices)."""
        doc = self.doc
        layout = gd.accessor_layout(doc, acc)
        values = [layout] if layout["buffer"] is not None else []
        parts = gd.sparse_parts(doc, acc)
        others = []
        if parts is not None:
            values.append(parts[1])
            ind = doc.items("accessors")[acc]["sparse"]["indices"]
            iv = doc.items("bufferViews")[ind["bufferView"]]
            n = parts[0].size * gd.COMPONENT_DTYPES[ind["componentType"]].itemsize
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
        classes, members = {}, {}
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
                mark(next(fresh), {"buffer": view["buffer"], "start": view.get("byteOffset", 0),
                                   "stride": n, "elem": n, "count": 1})
        conflicted = shared_ids(marks, len(classes))
        for (_, _), cid in classes.items():
            accs = members[cid]
            req = self.requests[accs[0]]
            shifted = req[0] == "POSITION" and np.any(req[2][:3, 3])
            if cid in conflicted or ("bufferView" not in doc.items("accessors")[accs[0]] and shifted):
                for a in accs:
                    self._materialize(a, req, new=False)
                continue
            values = None
            for f in self._footprints(accs[0])[0]:
                values = _apply(gd.strided(doc.buffer(f["buffer"]), f), req[0], req[2])
                gd.strided(self._bytes(f["buffer"]), f)[...] = values
            if values is None or "sparse" in doc.items("accessors")[accs[0]]:
                values = _apply(gd.read_accessor(doc, accs[0]), req[0], req[2])
            for a in accs:
                self._minmax(doc.items("accessors")[a], req[0], values)


def _bake(doc, graph, matrix):
    """Bake ``matrix`` into the mesh data of ``doc``.

    Returns
    -------
    dict of int to bytearray
        The new content of each changed buffer, by buffer index.
    """
    nodes, meshes = doc.items("nodes"), doc.items("meshes")
    reachable = set(graph.descendants([r for roots in graph.wrapped_roots(doc) for r in roots]))
    instances = [n for n in range(len(nodes)) if "mesh" in nodes[n] and n in reachable]
    _check_bakeable(doc, graph, instances)
    groups = {}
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
            # local = W^-1 M W is a rotation (det 1) unless W is too close to singular to invert
            if local is None or not np.isfinite(local).all() or abs(np.linalg.det(local[:3, :3]) - 1) > 1e-6:
                raise doc.error(f"nodes[{n}]", f"world transform is singular (zero scale); cannot bake; {_NODE_HINT}")
        else:
            local = np.eye(4)
        key = (np.round(local, 12) + 0.0).tobytes()
        groups.setdefault(node["mesh"], {}).setdefault(key, (local, []))[1].append(n)
    baker = _Baker(doc)
    identity_key = np.eye(4).tobytes()
    for m in sorted(groups):
        for key, (local, _) in groups[m].items():
            if key != identity_key:
                for p, prim in enumerate(meshes[m]["primitives"]):
                    for sem in _BAKED:
                        if sem in (prim.get("attributes") or {}):
                            _check_attribute(doc, prim, sem, f"meshes[{m}].primitives[{p}]")
                    for t, target in enumerate(prim.get("targets", [])):
                        for sem in _BAKED:
                            if sem in target:
                                _check_target(doc, target[sem], f"meshes[{m}].primitives[{p}].targets[{t}].{sem}")
    _keep_claims(doc, baker, groups, identity_key)
    for m in sorted(groups):
        ordered = sorted(groups[m].items(), key=lambda kv: kv[0] != identity_key)
        original = copy.deepcopy(meshes[m])
        for g, (key, (local, users)) in enumerate(ordered):
            if key == identity_key:
                continue
            mesh = meshes[m] if g == 0 else copy.deepcopy(original)
            for prim in mesh["primitives"]:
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
    baker.write_in_place()
    return baker.writable


def _keep_claims(doc, baker, groups, identity_key):
    """Claim, unchanged, every accessor that is used other than as a baked attribute."""
    for m, mesh in enumerate(doc.items("meshes")):
        keep_baked = m not in groups or identity_key in groups[m]
        for prim in mesh["primitives"]:
            for sem, a in (prim.get("attributes") or {}).items():
                if sem not in _BAKED or keep_baked:
                    baker.claim(a, ("keep", None))
            if "indices" in prim:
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
    reason = _undecodable(doc, prim, sem, where)
    if reason:
        raise doc.error("", f"{reason}: baking needs the raw vertex data; {_NODE_HINT}")
    _check_target(doc, prim["attributes"][sem], f"{where}.attributes.{sem}")


def _check_type(doc, acc, expected, where):
    found = doc.items("accessors")[acc]["type"]
    if found != expected:
        raise doc.error(where, f"accessors[{acc}] has type {found}, expected {expected}")


def _check_target(doc, acc, where):
    entry = doc.items("accessors")[acc]
    _check_type(doc, acc, "VEC4" if where.endswith("attributes.TANGENT") else "VEC3", where)
    if entry["componentType"] != gd.FLOAT:
        raise doc.error(where, f"accessors[{acc}] is quantised (componentType {entry['componentType']}, "
                        f"KHR_mesh_quantization): only FLOAT data can be baked; {_NODE_HINT}")
    for ref in (entry.get("bufferView"), (entry.get("sparse") or {}).get("values", {}).get("bufferView")):
        if ref is not None and "EXT_meshopt_compression" in (doc.items("bufferViews")[ref].get("extensions") or {}):
            raise doc.error(where, f"accessors[{acc}] is meshopt-compressed (EXT_meshopt_compression); {_NODE_HINT}")


# ---------------------------------------------------------------- output

def _companion_name(output_name, b, taken):
    stem = Path(output_name).stem if output_name not in (None, "-") else "rotated"
    for candidate in (f"{stem}.bin", f"{stem}_{b}.bin"):
        if candidate not in taken:
            return candidate
    k = 1
    while f"{stem}_{b}_{k}.bin" in taken:
        k += 1
    return f"{stem}_{b}_{k}.bin"


def _finish(doc, changed, output_name, output_format):
    """Serialise ``doc`` (with changed buffers ``changed``) into a :class:`RotatedFile`."""
    files, copies = {}, {}
    taken = {rel for rel, _ in doc.external.values()} | {rel for rel, _ in doc.image_files.values()}
    bin_chunk = doc.bin_chunk
    buffers = doc.items("buffers")
    glb_out = output_format == "glb"
    for b, buf in enumerate(buffers):
        embedded_bin = doc.container == "glb" and b == 0 and "uri" not in buf
        if embedded_bin and not glb_out and b not in changed:
            changed = {**changed, b: doc.bin_chunk}
        if b in changed:
            data = bytes(changed[b])
            if embedded_bin and glb_out:
                bin_chunk = data
            elif output_name == "-" or not (b in doc.external or embedded_bin):
                buf["uri"] = gd.data_uri(data)
            else:
                name = _companion_name(output_name, b, taken)
                taken.add(name)
                files[name] = data
                buf["uri"] = name
        elif b in doc.external:
            rel, path = doc.external[b]
            copies[rel] = path
    for rel, path in doc.image_files.values():
        copies[rel] = path
    json_bytes = gd.dump_json(doc.json, "glb" if glb_out else "gltf")
    if glb_out:
        data = gd.build_glb(json_bytes, bin_chunk if doc.container == "glb" else None, doc.extra_chunks)
    else:
        data = json_bytes
    return RotatedFile(data=data, files=files, copies=copies, counts=_counts(doc))


def rotate(source, matrix, *, mode="node", output_name=None, output_format=None):
    """Rotate a glTF/GLB file losslessly.

    Parameters
    ----------
    source : rotcli.formats.Source
        ``source.format`` is ``"gltf"`` or ``"glb"``.
    matrix : array_like, shape (4, 4)
        Rigid transform to apply in world space (column vectors, ``p' = M @ p``).
    mode : {"node", "bake"}
        See the module docstring.
    output_name : str, optional
        File name of the main output (``"-"`` for stdout); names new ``.bin`` files
        of a ``.gltf`` bake (``<stem>.bin``), which are embedded as ``data:`` URIs
        for stdout.
    output_format : {"gltf", "glb"}, optional
        Output container; defaults to the input's. A GLB's BIN chunk written as
        ``.gltf`` becomes the companion file ``<stem>.bin`` (a ``data:`` URI for
        stdout); a ``.gltf`` written as GLB keeps its buffers' URIs.

    Returns
    -------
    RotatedFile
        ``counts`` describes the input: vertices, faces, meshes, nodes,
        primitives, scenes, materials, textures, images, animations, skins.

    Raises
    ------
    InputError
        Malformed input, unsafe URIs, or (bake) data that cannot be baked.
    """
    matrix = np.asarray(matrix, dtype=np.float64)
    if matrix.shape != (4, 4) or not np.all(np.isfinite(matrix)):
        raise ValueError("matrix must be a finite 4x4 array")
    if mode not in ("node", "bake"):
        raise ValueError(f"mode must be 'node' or 'bake', not {mode!r}")
    doc = gd.load(source)
    output_format = output_format or doc.container
    if output_format not in NAMES:
        raise ValueError(f"output_format must be 'gltf' or 'glb', not {output_format!r}")
    counts = _counts(doc)
    graph = _Graph(doc)
    if mode == "node":
        _wrap(doc, graph, matrix)
        changed = {}
    else:
        changed = _bake(doc, graph, matrix)
    result = _finish(doc, changed, output_name, output_format)
    result.counts = counts
    return result
