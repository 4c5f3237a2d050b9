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
    is duplicated; GPU instances (``EXT_mesh_gpu_instancing``) get their
    TRS turned by ``L`` instead. Optimised files stay optimised, within one
    quantisation step: ``KHR_mesh_quantization`` integers are rounded back to
    their type, their dequantising nodes refitted (the one node change a bake
    makes); Draco primitives and a GLB's meshopt views are decoded, baked and
    encoded again. Skins and animated transforms at or above geometry cannot
    be baked: they raise :class:`rotcli.errors.InputError` suggesting
    ``--mode node``; so does what the re-encoders cannot write. The baking
    itself lives in :mod:`rotcli.formats.gltf_bake`; the container, accessors
    and checks in :mod:`rotcli.formats.gltf_document`.

Conventions: column vectors, ``p' = M @ p``, 4x4 float64; glTF ``node.matrix``
is column-major and ``node.rotation`` is ``[x, y, z, w]``.
"""

import posixpath
from pathlib import Path

import numpy as np

from rotcli.core.quaternion import matrix_from_quaternion
from rotcli.formats import RotatedFile, Source, gltf_container as gc, gltf_decode, gltf_document as gd
from rotcli.formats.gltf_accessors import check_type, read_accessor, undecodable
from rotcli.formats.gltf_bake import bake, product
from rotcli.formats.gltf_instancing import EXTENSION, instance_matrices
from rotcli.formats.gltf_skin import blend_matrices, skin_points
from rotcli.formats.gltf_write import build_glb, data_uri, dump_json, json_number

NAMES = ("gltf", "glb")
NODE_NAME = "rotcli"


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
        self.parent: list[int | None] = [None] * len(nodes)
        for n, node in enumerate(nodes):
            for c in node.get("children", []):
                if self.parent[c] is not None or c == n:
                    raise doc.error(f"nodes[{n}].children", f"nodes[{c}] has more than one parent or is its own child")
                self.parent[c] = n
        self.world: list[np.ndarray | None] = [None] * len(nodes)
        stack = [(n, np.eye(4)) for n in range(len(nodes)) if self.parent[n] is None]
        while stack:
            n, parent_world = stack.pop()
            world = parent_world @ _local_matrix(nodes[n])
            self.world[n] = world
            stack.extend((c, world) for c in nodes[n].get("children", []))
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
    counts = {
        "vertices": vertices,
        "faces": faces,
        "meshes": len(meshes),
        "nodes": len(doc.items("nodes")),
        "primitives": primitives,
    }
    for key in ("scenes", "materials", "textures", "images", "animations", "skins"):
        counts[key] = len(doc.items(key))
    return counts


def world_positions(source):
    """World positions of a glTF/GLB (:mod:`rotcli.formats` interface): those of every displayed mesh instance.

    POSITION of each primitive of each mesh node reachable from the default
    scene (else all scenes, else the parentless nodes), transformed by the
    node's world matrix, or for a skinned mesh node by its joints
    (:mod:`rotcli.formats.gltf_skin`; the node's own transform is ignored, as
    glTF specifies); a node with ``EXT_mesh_gpu_instancing`` once per
    instance. Morph targets are not applied.

    Raises
    ------
    InputError
        Malformed input, a compressed stream that does not decode, or Draco
        without the ``rotcli[draco]`` extra (:mod:`rotcli.formats.gltf_decode`).
    """
    doc = gd.load(source)
    if gltf_decode.needs_decoding(doc.json):
        doc = gd.load(Source(gltf_decode.plain_glb(doc), source.path, "glb"))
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
            reason = undecodable(doc, prim, "POSITION", where)
            if reason:
                raise doc.error("", f"{reason}; rotcli cannot decode it")
            check_type(doc, prim["attributes"]["POSITION"], "VEC3", f"{where}.attributes.POSITION")
            pos = read_accessor(doc, prim["attributes"]["POSITION"])
            blend = blend_matrices(doc, graph.world, n, prim, where) if "skin" in node else None
            if blend is not None:
                out.append(skin_points(blend, pos))
                continue
            instances = instance_matrices(doc, n)
            for world in [graph.world[n]] if instances is None else graph.world[n] @ instances:
                out.append(product(pos, world[:3, :3]) + world[:3, 3])
    return np.concatenate(out) if out else np.zeros((0, 3))


def node_instances(source):
    """Mesh nodes of what is displayed that use ``EXT_mesh_gpu_instancing``.

    Returns
    -------
    dict of int to ndarray (k, 4, 4) float64
        Node index -> the local matrices of its instances
        (:func:`rotcli.formats.gltf_instancing.instance_matrices`).

    Raises
    ------
    InputError
        Malformed input or instance accessors.
    """
    doc = gd.load(source)
    if EXTENSION not in doc.json.get("extensionsUsed", []):
        return {}
    graph = _Graph(doc)
    out = {}
    for n in graph.descendants(graph.shown_roots(doc)):
        if "mesh" in doc.items("nodes")[n]:
            instances = instance_matrices(doc, n)
            if instances is not None:
                out[n] = instances
    return out


def skinned_primitives(source):
    """The skinned primitives of what is displayed, for readers that place meshes by node transforms.

    Returns
    -------
    dict of int to list of tuple (int, ndarray (n, 3), ndarray (n, 4, 4))
        Node index -> ``(primitive index, mesh-space POSITION, per-vertex
        skinning matrix)`` for each primitive with JOINTS_0/WEIGHTS_0 of each
        skinned mesh node (:func:`rotcli.formats.gltf_skin.blend_matrices`).

    Raises
    ------
    InputError
        Malformed input or skin data.
    """
    doc = gd.load(source)
    if not doc.items("skins"):
        return {}
    graph = _Graph(doc)
    out: dict[int, list[tuple[int, np.ndarray, np.ndarray]]] = {}
    for n in graph.descendants(graph.shown_roots(doc)):
        node = doc.items("nodes")[n]
        if "skin" not in node or "mesh" not in node:
            continue
        for p, prim in enumerate(doc.items("meshes")[node["mesh"]]["primitives"]):
            where = f"meshes[{node['mesh']}].primitives[{p}]"
            if "POSITION" not in (prim.get("attributes") or {}) or undecodable(doc, prim, "POSITION", where):
                continue
            blend = blend_matrices(doc, graph.world, n, prim, where)
            if blend is not None:
                out.setdefault(n, []).append((p, read_accessor(doc, prim["attributes"]["POSITION"]), blend))
    return out


# ---------------------------------------------------------------- node mode


def _matrix_json(matrix):
    """The 16 column-major numbers of a glTF ``node.matrix`` (integral values as ints)."""
    return [json_number(v) for v in np.asarray(matrix, dtype=np.float64).T.reshape(16)]


def _kept_at_root(doc, graph, roots):
    """The roots node mode leaves beside the rotation node: skinned mesh nodes without children.

    A skinned mesh node's own transform and its parents' are ignored (glTF 2.0
    §3.7.3.3; the validator warns NODE_SKINNED_MESH_NON_ROOT under a parent):
    its joints carry the pose. So such a root stays a root, and is rotated
    through its joints, provided every joint is under a root that is wrapped.
    """
    skins = doc.items("skins")
    nodes = graph.nodes
    candidates = [n for n in roots if "skin" in nodes[n] and "mesh" in nodes[n] and not nodes[n].get("children")]
    if not candidates:
        return []
    wrapped = set(graph.descendants([n for n in roots if n not in candidates]))
    return [n for n in candidates if set(skins[nodes[n]["skin"]].get("joints") or [None]) <= wrapped]


def _wrap(doc, graph, matrix):
    """Append the rotation root node(s) to ``doc.json``; return how many were added."""
    nodes = doc.items("nodes")
    roots_by_scene = graph.wrapped_roots(doc)
    made: dict[tuple[int, ...], int] = {}
    owner: dict[int, tuple[int, ...]] = {}
    scene_roots = {}
    for roots in roots_by_scene:
        key = tuple(roots)
        if key in made:
            continue
        for n in key:
            if owner.get(n, key) != key:
                raise doc.error(
                    "scenes",
                    f"nodes[{n}] is a root of scenes with different root lists; one rotation node cannot wrap both",
                )
            owner[n] = key
        kept = set(_kept_at_root(doc, graph, key))
        node = {"name": NODE_NAME, "matrix": _matrix_json(matrix)}
        if key:
            node["children"] = [n for n in key if n not in kept]
        made[key] = len(nodes)
        nodes.append(node)
        # The rotation node takes the place of the first root it wraps; skinned roots keep theirs.
        first = next((n for n in key if n not in kept), None)
        scene_roots[key] = [made[key] if n == first else n for n in key if n == first or n in kept]
        if first is None:
            scene_roots[key].append(made[key])
    if made:
        doc.json["nodes"] = nodes
    # without scenes there is one root list and no scene to point at it
    for scene, roots in zip(doc.items("scenes"), roots_by_scene, strict=False):
        scene["nodes"] = scene_roots[tuple(roots)]
    return len(made)


# ---------------------------------------------------------------- output


def _companion_name(output_name, taken, first, numbered):
    """A new companion file name beside the output: ``first``, else ``numbered``, else ``numbered`` + ``_k``.

    ``first`` and ``numbered`` are ``str.format`` templates of ``stem`` (the
    output's stem, ``rotated`` for stdout); the name is added to ``taken``.
    """
    stem = Path(output_name).stem if output_name not in (None, "-") else "rotated"
    root, ext = posixpath.splitext(numbered.format(stem=stem))
    candidates = [first.format(stem=stem), root + ext] if first else [root + ext]
    name = next((c for c in candidates if c not in taken), None)
    k = 1
    while name is None:
        name = f"{root}_{k}{ext}" if f"{root}_{k}{ext}" not in taken else None
        k += 1
    taken.add(name)
    return name


def _finish(doc, changed, output_name, output_format, counts):
    """Serialise ``doc`` (with changed buffers ``changed``) into a :class:`RotatedFile` carrying ``counts``.

    Same container: buffers and images stay where they are (changed external
    buffers become new ``.bin`` files). ``.gltf`` -> GLB embeds every buffer and
    image in the BIN chunk; GLB -> ``.gltf`` writes the BIN chunk and the images
    stored in it beside the output (``data:`` URIs for stdout).
    """
    files, copies = {}, {}
    taken = {rel for rel, _ in doc.external.values()} | {rel for rel, _ in doc.image_files.values()}
    bin_chunk = doc.bin_chunk
    buffers = doc.items("buffers")
    glb_out = output_format == "glb"
    to_stdout = output_name == "-"
    if glb_out and doc.container == "gltf":
        contents = [
            changed[b] if b in changed else [doc.buffer(b)] if doc.buffer_size(b) is not None else None
            for b in range(len(buffers))
        ]
        bin_chunk = gc.embed(doc, contents)
        json_bytes = dump_json(doc.json, "glb")
        return RotatedFile(data=build_glb(json_bytes, bin_chunk), counts=counts)
    if not glb_out and doc.container == "glb":
        views = doc.items("bufferViews")

        def view_bytes(v):
            view = views[v]
            start = view.get("byteOffset", 0)
            return memoryview(doc.buffer(view["buffer"])).cast("B")[start : start + view["byteLength"]]

        files.update(
            gc.extract_images(
                doc,
                view_bytes,
                lambda i, ext: _companion_name(output_name, taken, None, f"{{stem}}_image{i}{ext}"),
                to_stdout,
            )
        )
    for b, buf in enumerate(buffers):
        embedded_bin = doc.container == "glb" and b == 0 and "uri" not in buf
        if embedded_bin and not glb_out and b not in changed:
            changed = {**changed, b: [doc.bin_chunk]}
        if b in changed:
            if embedded_bin and glb_out:
                bin_chunk = changed[b]  # written piece by piece, never joined
                continue
            data = b"".join(changed[b])
            if to_stdout or not (b in doc.external or embedded_bin):
                buf["uri"] = data_uri(data)
            else:
                name = _companion_name(output_name, taken, "{stem}.bin", f"{{stem}}_{b}.bin")
                files[name] = data
                buf["uri"] = gc.file_uri(name)
        elif b in doc.external:
            rel, path = doc.external[b]
            copies[rel] = path
    for rel, path in doc.image_files.values():
        copies[rel] = path
    json_bytes = dump_json(doc.json, "glb" if glb_out else "gltf")
    if glb_out:
        data = build_glb(json_bytes, bin_chunk, doc.extra_chunks)
    else:
        data = json_bytes
    return RotatedFile(data=data, files=files, copies=copies, counts=counts)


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
        ``.gltf`` becomes the companion file ``<stem>.bin`` and its embedded
        images ``<stem>_image<i>.<ext>`` (``data:`` URIs for stdout); a ``.gltf``
        written as GLB embeds every buffer and image in the BIN chunk
        (:mod:`rotcli.formats.gltf_container`).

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
        changed = bake(doc, graph, matrix)
    return _finish(doc, changed, output_name, output_format, counts)


# ---------------------------------------------------------------- node mode as a copy


class NodeStream:
    """Node mode of a GLB on disk: the JSON chunk edited, the BIN chunk copied file to file.

    Made by :func:`open_node_stream`, which has already made every check
    :func:`rotate` makes (container, JSON, references, sizes, node tree, the
    wrap itself), so :meth:`write_rotated` only writes. See
    :mod:`rotcli.formats` for the stream interface.

    Attributes
    ----------
    counts : dict of str to int
        As :func:`rotate`'s ``RotatedFile.counts``.
    """

    def __init__(self, path, file, doc):
        self.path, self.file, self.doc = path, file, doc
        self.counts = _counts(doc)
        first_new = len(doc.items("nodes"))
        _wrap(doc, _Graph(doc), np.eye(4))
        self.new_nodes = range(first_new, len(doc.items("nodes")))

    def extreme_positions(self):
        """World positions for ``--pivot center`` (this reads the whole file: only pivots need the geometry)."""
        from rotcli.formats import read_source

        return world_positions(read_source(self.path, "glb"))

    def write_rotated(self, handle, matrix):
        """Write the rotated GLB to ``handle`` (binary, at its start), or nothing when ``handle`` is None.

        Raises
        ------
        InputError
            The file got shorter while it was copied.
        """
        from rotcli.atomic import copy_range

        try:
            for n in self.new_nodes:
                self.doc.json["nodes"][n]["matrix"] = _matrix_json(matrix)
            if handle is None:
                return
            json_bytes = dump_json(self.doc.json, "glb")
            for piece in build_glb(json_bytes, self.doc.bin_chunk, self.doc.extra_chunks):
                if isinstance(piece, gd.FileSpan):
                    if copy_range(handle, piece.file, piece.offset, piece.size) != piece.size:
                        raise gd.changed_while_read(self.doc.name)
                else:
                    handle.write(piece)
        finally:
            self.file.close()


def open_node_stream(path, fmt):
    """A :class:`NodeStream` for a GLB file rotated in node mode into a GLB, else ``None``.

    ``None`` (the caller takes the in-memory path, which words every error)
    unless ``fmt`` is ``"glb"`` and the file is a well-formed GLB whose buffers
    and images all live in it: external ``.bin`` or image files need the
    companion handling of the in-memory path, and a malformed file is
    reported there with the same message as ever.

    Parameters
    ----------
    path : str or os.PathLike
        The input file.
    fmt : str
        The input's and the output's format name.
    """
    from rotcli.errors import InputError

    if fmt != "glb":
        return None
    path = Path(path)
    try:
        file = open(path, "rb")  # noqa: SIM115 - the NodeStream returned owns it; closed below on failure
    except OSError:
        return None
    try:
        if file.read(4) != gd.GLB_MAGIC:
            raise InputError("not a GLB")
        doc = gd.load_glb_file(file, str(path), path.parent)
        if doc.external or doc.image_files:
            raise InputError("external files")
        return NodeStream(path, file, doc)
    except (InputError, OSError):
        file.close()
        return None
