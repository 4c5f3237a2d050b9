"""glTF/GLB documents as world-space triangle meshes, read from their accessors without trimesh.

The reader behind ``info`` and ``--check`` for glTF: positions and indices
come straight out of the buffers (:mod:`rotcli.formats.gltf_accessors`, sparse
accessors applied), placed by world matrices computed here from the node
tree, so that a big GLB costs its arrays and not a trimesh scene (trimesh's
import alone is ~80 MiB). It shares nothing with the code that rewrites a
glTF (:mod:`rotcli.formats.gltf`, ``gltf_bake``): a writer's bug cannot hide
by being read back the same wrong way.

What it reports is what the trimesh reader it replaces reported, so that
``info --json`` stays the same:

- one world mesh per triangle primitive (``TRIANGLES`` and
  ``TRIANGLE_STRIP``; fans, lines and points are not triangle meshes here)
  of each mesh node of the default scene (``scene``, else scene 0);
- in the order trimesh's glTF loader visits the nodes: a stack seeded with
  the scene's roots, so the last root first and, under each node, its last
  child first (:func:`scene_order`); a node's primitives in their order;
- named as trimesh names them: the geometry by its mesh's ``name`` (else
  ``"GLTF"``) made unique over all primitives in document order, the node by
  its ``name`` (else its index) made unique over the nodes
  (:func:`unique_name`, trimesh's rule: ``"Cube"``, ``"Cube_1"``, …);
- a skinned mesh node posed by its joints, an ``EXT_mesh_gpu_instancing`` node
  once per instance, and the winding of a mirroring placement reversed so
  that faces stay counter-clockwise seen from outside.

Where trimesh was wrong it is not followed: sparse accessors are applied
(trimesh ignores them), a node's transform is the product the glTF
specification defines (trimesh repairs a nearly rigid world matrix by SVD and
drops near-identity factors: world positions then differ in the last digits,
up to 1e-7 relative on OrientationTest.glb), a node with a camera is placed
like any other (trimesh drops the first camera node, with its mesh), and a
file without ``scenes`` shows its parentless nodes, as ``apply`` rotates them
(trimesh shows nothing).

Conventions: column vectors, ``p' = M @ p``, 4x4 float64; glTF ``node.matrix``
is column-major, ``node.rotation`` is ``[x, y, z, w]``.
"""

import struct

import numpy as np

from rotcli.formats.gltf_accessors import accessor_layout, read_accessor, sparse_parts, strided
from rotcli.formats.gltf_skin import skin_points

#: glTF primitive modes read as triangles.
TRIANGLES, TRIANGLE_STRIP = 4, 5
#: Modes trimesh keeps as (non-triangle) geometry: they take a name, draw no triangles.
_POINTS, _LINES = 0, 1


def world_meshes(doc, skinned=None, instanced=None):
    """The triangle mesh instances of a glTF document, in world space.

    Parameters
    ----------
    doc : rotcli.formats.gltf_document.Document
        A loaded, checked document without compression or quantisation
        (:func:`rotcli.formats.gltf_decode.plain_glb` first where it has any).
    skinned : dict, optional
        :func:`rotcli.formats.gltf.skinned_primitives` of the document: node
        index -> ``(primitive, positions, per-vertex matrices)``.
    instanced : dict, optional
        :func:`rotcli.formats.gltf.node_instances`: node index -> ``(k, 4, 4)``
        local instance matrices.

    Returns
    -------
    list of tuple (str, str, ndarray (n, 3) float64, ndarray (m, 3) int32 or int64)
        ``(geometry name, node name, world positions, faces)`` for each
        placement of a primitive with triangles.

    Raises
    ------
    InputError
        A primitive without POSITION, or an index count that is not whole triangles.
    """
    skinned, instanced = skinned or {}, instanced or {}
    geometry = geometry_names(doc)
    node_names = unique_names([node.get("name", str(i)) for i, node in enumerate(doc.items("nodes"))])
    if "world" in node_names:  # trimesh's own root frame: a node of that name is renamed (trimesh 5)
        node_names[node_names.index("world")] = unique_name("world", set(node_names))
    out = []
    for n, world in scene_order(doc.json):
        node = doc.items("nodes")[n]
        if "mesh" not in node:
            continue
        m = node["mesh"]
        poses = {p: blend for p, _, blend in skinned.get(n, [])}
        for p, prim in enumerate(doc.items("meshes")[m].get("primitives", [])):
            where = f"meshes[{m}].primitives[{p}]"
            if prim.get("mode", TRIANGLES) not in (TRIANGLES, TRIANGLE_STRIP):
                continue
            vertices, faces = primitive_triangles(doc, prim, where)
            if len(faces) == 0:
                continue
            if p in poses:
                placed = [(skin_points(poses[p], vertices), poses[p].mean(axis=0))]  # the mean: handedness
            else:
                frames = [world] if n not in instanced else world @ instanced[n]
                placed = [(vertices @ t[:3, :3].T + t[:3, 3], t) for t in frames]
            for positions, t in placed:
                kept = faces[:, [0, 2, 1]] if np.linalg.det(t[:3, :3]) < 0 else faces
                out.append((geometry[m, p], node_names[n], positions, kept))
    return out


def primitive_triangles(doc, prim, where):
    """Mesh-space positions and triangles of one ``TRIANGLES`` or ``TRIANGLE_STRIP`` primitive.

    Returns
    -------
    vertices : ndarray, shape (n, 3), float64
        POSITION as stored (float32 widened exactly; sparse applied).
    faces : ndarray, shape (m, 3), int32 (int64 past 2**31 vertices)
        A strip's triangles every other one reversed, as OpenGL draws them.

    Raises
    ------
    InputError
        No POSITION, or an index count that is not whole triangles.
    """
    attributes = prim.get("attributes") or {}
    if "POSITION" not in attributes:
        raise doc.error(where, "has no POSITION attribute")
    vertices = read_accessor(doc, attributes["POSITION"])
    if vertices.shape[1] != 3:
        raise doc.error(f"{where}.attributes.POSITION", f"has {vertices.shape[1]} components, expected 3")
    if "indices" in prim:
        corners = _indices(doc, prim["indices"], len(vertices))
    else:
        corners = np.arange(len(vertices), dtype=np.int32 if len(vertices) < 2**31 else np.int64)
    if prim.get("mode", TRIANGLES) == TRIANGLE_STRIP:
        if len(corners) < 3:
            return vertices, np.zeros((0, 3), dtype=np.int64)
        faces = np.stack([corners[:-2], corners[1:-1], corners[2:]], axis=1)
        faces[1::2] = faces[1::2, [1, 0, 2]]
        return vertices, faces
    if len(corners) % 3:
        raise doc.error(where, f"has {len(corners)} indices, not a whole number of triangles")
    return vertices, corners.reshape(-1, 3)


def _indices(doc, index, vertices):
    # The indices straight from the buffer (not through float64, as read_accessor gives them), in
    # int32 where the vertices allow: half the memory of int64 on a big mesh.
    dtype = np.int32 if vertices < 2**31 else np.int64
    layout = accessor_layout(doc, index)
    if layout["buffer"] is None or sparse_parts(doc, index) is not None:
        return read_accessor(doc, index).astype(dtype).ravel()
    return strided(doc.buffer(layout["buffer"]), layout).astype(dtype).ravel()


def scene_order(document):
    """The nodes of the default scene with their world matrices, in trimesh's visiting order.

    A stack seeded with the scene's roots in order, each node's children
    pushed in order when it is visited: the last root first, and under each
    node its last child first. The roots are those of scene ``scene`` (else
    scene 0), or without ``scenes`` the nodes that have no parent.

    Parameters
    ----------
    document : dict
        The glTF JSON.

    Returns
    -------
    list of tuple (int, ndarray (4, 4) float64)
        ``(node index, world matrix)``.
    """
    nodes, scenes = document.get("nodes", []), document.get("scenes", [])
    if scenes:
        roots = scenes[document.get("scene", 0)].get("nodes", [])
    else:
        children = {c for node in nodes for c in node.get("children", [])}
        roots = [n for n in range(len(nodes)) if n not in children]
    out, seen = [], set()
    stack = [(r, np.eye(4)) for r in roots]
    while stack:
        n, parent = stack.pop()
        if n in seen:  # a node reached twice (not a tree): visited once
            continue
        seen.add(n)
        world = parent @ node_matrix(nodes[n])
        out.append((n, world))
        stack.extend((c, world) for c in nodes[n].get("children", []))
    return out


def gltf_instances(document):
    """Mesh instances of a glTF document's default scene, from the JSON alone, in :func:`scene_order`.

    Used where the geometry cannot be decoded (compressed): counts come from
    the accessors and placements from the node transforms.

    Parameters
    ----------
    document : dict
        The glTF JSON.

    Returns
    -------
    list of tuple (int, int, ndarray (4, 4) float64)
        ``(node index, mesh index, world matrix)``.
    """
    nodes = document.get("nodes", [])
    return [(n, nodes[n]["mesh"], world) for n, world in scene_order(document) if "mesh" in nodes[n]]


def node_matrix(node):
    """The local 4x4 transform of a glTF node: its ``matrix``, else translation · rotation · scale.

    The rotation quaternion ``[x, y, z, w]`` is normalised first (the file's
    numbers are rounded; glTF requires unit quaternions).
    """
    if "matrix" in node:
        return np.asarray(node["matrix"], dtype=np.float64).reshape(4, 4).T
    x, y, z, w = np.asarray(node.get("rotation", (0.0, 0.0, 0.0, 1.0)), dtype=np.float64)
    norm = np.sqrt(x * x + y * y + z * z + w * w)
    if norm > 0:
        x, y, z, w = x / norm, y / norm, z / norm, w / norm
    rotation = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    matrix = np.eye(4)
    matrix[:3, :3] = rotation * np.asarray(node.get("scale", (1.0, 1.0, 1.0)), dtype=np.float64)
    matrix[:3, 3] = node.get("translation", (0.0, 0.0, 0.0))
    return matrix


def geometry_names(doc):
    """The name of each primitive's geometry, as trimesh's glTF loader names it.

    The mesh's ``name`` (else ``"GLTF"``) made unique by :func:`unique_name`
    over the primitives trimesh keeps (triangles, strips, lines, points), in
    document order.

    Returns
    -------
    dict of (int, int) to str
        ``(mesh index, primitive index)`` -> name, for the primitives kept.
    """
    taken: set[str] = set()
    counts: dict[str | None, int] = {}
    names = {}
    for m, mesh in enumerate(doc.items("meshes")):
        for p, prim in enumerate(mesh.get("primitives", [])):
            name = unique_name(str(mesh.get("name", "GLTF")), taken, counts)
            if prim.get("mode", TRIANGLES) in (TRIANGLES, TRIANGLE_STRIP, _POINTS, _LINES):
                taken.add(name)
                names[m, p] = name
    return names


def unique_names(starts):
    """Each of ``starts`` made unique against those before it by :func:`unique_name` (one shared count)."""
    taken: set[str] = set()
    counts: dict[str | None, int] = {}
    out = []
    for start in starts:
        name = unique_name(start, taken, counts)
        taken.add(name)
        out.append(name)
    return out


def unique_name(start, taken, counts=None):
    """``start``, or the first ``start_<k>`` not in ``taken``: trimesh's rule for names (``trimesh.util.unique_name``).

    A ``start`` ending in ``_<integer>`` counts on from that integer
    (``"a_3"`` -> ``"a_4"``); an empty or ``None`` start becomes
    ``"geometry_<k>"``. ``counts`` (updated) remembers where each start got to,
    so that a later search begins there.
    """
    if start and start not in taken:
        return start
    increment = 0 if counts is None else counts.get(start, 0)
    if start:
        formatter = start + "_{}"
        head, underscore, tail = start.rpartition("_")
        if underscore and increment == 0:
            try:
                increment = int(tail)
                formatter = head + "_{}"
            except ValueError:
                pass
    else:
        formatter = "geometry_{}"
    for i in range(increment + 1, 2 + increment + len(taken)):
        candidate = formatter.format(i)
        if candidate not in taken:
            if counts is not None:
                counts[start] = i
            return candidate
    raise AssertionError("unreachable: fewer names are taken than were tried")


#: glTF componentType -> numpy dtype (little-endian), for :func:`gltf_tangent_signs`.
_COMPONENT_DTYPES = {5120: "i1", 5121: "u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}


def gltf_tangent_signs(loaded, folder):
    """The TANGENT w (bitangent sign) of every triangle primitive of every mesh instance.

    Read from the JSON and the buffers directly (trimesh drops tangents), so
    ``--check`` can verify the handedness a mirror must flip.

    Parameters
    ----------
    loaded : LoadedFile
        A glTF/GLB file read by :func:`load`.
    folder : pathlib.Path
        Where its external buffers are.

    Returns
    -------
    list of tuple (int, int, float, ndarray (n,) float64)
        ``(node, primitive, sign of det(world), sign of w per vertex)`` in
        depth-first scene order, for primitives that have a TANGENT.

    Raises
    ------
    KeyError, IndexError, ValueError, OSError
        For references this plain reader cannot follow.
    """
    import base64

    from rotcli.formats.gltf_document import uri_path

    doc = loaded.gltf
    buffers = {}

    def buffer(index):
        if index not in buffers:
            uri = doc["buffers"][index].get("uri")
            if uri is None:
                length = struct.unpack_from("<I", loaded.data, 12)[0]
                buffers[index] = loaded.data[28 + length :]
            elif uri.startswith("data:"):
                buffers[index] = base64.b64decode(uri.split(",", 1)[1])
            else:
                buffers[index] = (folder / uri_path(uri)).read_bytes()
        return buffers[index]

    def column(index, k):
        acc = doc["accessors"][index]
        dtype, width = np.dtype(_COMPONENT_DTYPES[acc["componentType"]]), 4
        values = np.zeros(acc["count"])
        if "bufferView" in acc:
            view = doc["bufferViews"][acc["bufferView"]]
            stride = view.get("byteStride", dtype.itemsize * width)
            start = view.get("byteOffset", 0) + acc.get("byteOffset", 0) + k * dtype.itemsize
            values = np.ndarray((acc["count"],), dtype, buffer(view["buffer"]), start, (stride,)).astype(np.float64)
        sparse = acc.get("sparse")
        if sparse:
            ind, val = sparse["indices"], sparse["values"]
            iv, vv = doc["bufferViews"][ind["bufferView"]], doc["bufferViews"][val["bufferView"]]
            rows = np.frombuffer(
                buffer(iv["buffer"]),
                _COMPONENT_DTYPES[ind["componentType"]],
                sparse["count"],
                iv.get("byteOffset", 0) + ind.get("byteOffset", 0),
            )
            packed = np.frombuffer(
                buffer(vv["buffer"]), dtype, sparse["count"] * width, vv.get("byteOffset", 0) + val.get("byteOffset", 0)
            )
            values[rows.astype(np.int64)] = packed.reshape(-1, width)[:, k]
        return values

    found = []
    for node, mesh, world in gltf_instances(doc):
        handedness = float(np.sign(np.linalg.det(world[:3, :3])))
        for p, primitive in enumerate(doc["meshes"][mesh].get("primitives", [])):
            tangent = primitive.get("attributes", {}).get("TANGENT")
            if tangent is not None and primitive.get("mode", 4) in (4, 5, 6):
                found.append((node, p, handedness, np.sign(column(tangent, 3))))
    return found


def has_tangents(document):
    """Whether any primitive of the glTF JSON ``document`` has a TANGENT attribute."""
    return any(
        "TANGENT" in (prim.get("attributes") or {})
        for mesh in document.get("meshes", [])
        for prim in mesh.get("primitives", [])
    )


def gltf_mesh_counts(document, mesh_index):
    """``(vertices, faces)`` of a glTF mesh from its accessors' counts (triangle primitives only)."""
    accessors = document.get("accessors", [])
    vertices = faces = 0
    for primitive in document["meshes"][mesh_index].get("primitives", []):
        if primitive.get("mode", 4) != 4 or "POSITION" not in primitive.get("attributes", {}):
            continue
        count = accessors[primitive["attributes"]["POSITION"]]["count"]
        vertices += count
        corners = accessors[primitive["indices"]]["count"] if "indices" in primitive else count
        faces += corners // 3
    return vertices, faces
