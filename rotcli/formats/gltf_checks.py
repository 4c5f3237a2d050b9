"""The glTF JSON checked before anything is read: field types, index references, the node hierarchy.

:func:`rotcli.formats.gltf_document.load` runs :func:`check_types` and
:func:`check_references` on every document, so later code can index without
looking: every problem is the document's :class:`~rotcli.errors.InputError`
naming the JSON path (``nodes[3].children[0]: …``). The checks use only the
document's ``json``, ``items`` and ``error``.
"""

from typing import Any


def checked_index(doc, value, key, where):
    """Check that ``value`` is a valid index into the top-level array ``key``."""
    count = len(doc.items(key))
    if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value < count:
        raise doc.error(where, f"refers to {key}[{value}], but the file has {count} {key}")
    return value


#: The JSON types rotcli relies on, per object kind: field -> expected type.
_SCHEMA: dict[str, dict[str, Any]] = {
    "scenes": {"nodes": "intlist", "extensions": "dict"},
    "nodes": {"children": "intlist", "mesh": "int", "skin": "int", "camera": "int", "extensions": "dict"},
    "meshes": {"primitives": ("list", "primitive")},
    "primitive": {
        "attributes": "intmap",
        "indices": "int",
        "targets": ("list", "intmap"),
        "mode": "int",
        "extensions": "dict",
    },
    "accessors": {
        "bufferView": "int",
        "byteOffset": "int",
        "componentType": "int",
        "count": "int",
        "type": "str",
        "normalized": "bool",
        "sparse": ("dict", "sparse"),
        "min": "numlist",
        "max": "numlist",
    },
    "sparse": {"count": "int", "indices": ("dict", "sparse.indices"), "values": ("dict", "sparse.values")},
    "sparse.indices": {"bufferView": "int", "byteOffset": "int", "componentType": "int"},
    "sparse.values": {"bufferView": "int", "byteOffset": "int"},
    "bufferViews": {
        "buffer": "int",
        "byteOffset": "int",
        "byteLength": "int",
        "byteStride": "int",
        "extensions": "dict",
    },
    "buffers": {"uri": "str", "byteLength": "int", "extensions": ("dict", "extensions")},
    "images": {"uri": "str", "bufferView": "int"},
    "animations": {"channels": ("list", "channel"), "samplers": ("list", "sampler")},
    "channel": {"sampler": "int", "target": ("dict", "target")},
    "target": {"node": "int", "path": "str", "extensions": ("dict", "extensions")},
    "sampler": {"input": "int", "output": "int"},
    "skins": {"joints": "intlist", "inverseBindMatrices": "int"},
    "extensions": dict.fromkeys(("EXT_meshopt_compression", "KHR_animation_pointer"), "dict"),
}


_TOP_ARRAYS = {
    "accessors",
    "animations",
    "buffers",
    "bufferViews",
    "cameras",
    "images",
    "materials",
    "meshes",
    "nodes",
    "samplers",
    "scenes",
    "skins",
    "textures",
}


def _is_int(v):
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


_TYPE_TESTS = {
    "int": (_is_int, "an integer"),
    "str": (lambda v: isinstance(v, str), "a string"),
    "bool": (lambda v: isinstance(v, bool), "true or false"),
    "dict": (lambda v: isinstance(v, dict), "an object"),
    "intlist": (lambda v: isinstance(v, list) and all(map(_is_int, v)), "an array of integers"),
    "numlist": (lambda v: isinstance(v, list) and all(map(_is_num, v)), "an array of numbers"),
    "intmap": (lambda v: isinstance(v, dict) and all(map(_is_int, v.values())), "an object of integers"),
}


def _check_object(doc, obj, kind, where):
    if not isinstance(obj, dict):
        raise doc.error(where, "must be an object")
    for field, expected in _SCHEMA[kind].items():
        if field not in obj:
            continue
        value, here = obj[field], f"{where}.{field}"
        if isinstance(expected, tuple):
            container, sub = expected
            if container == "list":
                if not isinstance(value, list):
                    raise doc.error(here, "must be an array")
                for i, item in enumerate(value):
                    _check_value(doc, item, sub, f"{here}[{i}]")
            else:
                _check_value(doc, value, sub, here)
        else:
            _check_value(doc, value, expected, here)


def _check_value(doc, value, kind, where):
    if kind in _SCHEMA:
        _check_object(doc, value, kind, where)
        return
    test, text = _TYPE_TESTS[kind]
    if not test(value):
        raise doc.error(where, f"must be {text}")


def check_types(doc):
    """The fields rotcli reads have the JSON types the glTF schema gives them."""
    if "scene" in doc.json and not _is_int(doc.json["scene"]):
        raise doc.error("scene", "must be an integer")
    for key, value in doc.json.items():
        if key in ("extensionsUsed", "extensionsRequired"):
            continue
        if key in _TOP_ARRAYS and not isinstance(value, list):
            raise doc.error(key, "must be an array")
        if isinstance(value, list):
            for i, item in enumerate(value):
                if key in _SCHEMA:
                    _check_object(doc, item, key, f"{key}[{i}]")
                elif not isinstance(item, dict):
                    raise doc.error(f"{key}[{i}]", "must be an object")


_NODE_VECTORS = {"matrix": 16, "translation": 3, "rotation": 4, "scale": 3}


def _check_node_transform(doc, n, node):
    for key, size in _NODE_VECTORS.items():
        if key in node:
            value = node[key]
            if not (
                isinstance(value, list)
                and len(value) == size
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
            ):
                raise doc.error(f"nodes[{n}].{key}", f"must be an array of {size} numbers")


def check_references(doc):
    """Every index the scene graph, the meshes, skins, animations and embedded images use is in range."""
    if "scene" in doc.json:
        checked_index(doc, doc.json["scene"], "scenes", "scene")
    for s, scene in enumerate(doc.items("scenes")):
        for k, n in enumerate(scene.get("nodes", [])):
            checked_index(doc, n, "nodes", f"scenes[{s}].nodes[{k}]")
    parents: dict[int, int] = {}
    for n, node in enumerate(doc.items("nodes")):
        _check_node_transform(doc, n, node)
        for k, c in enumerate(node.get("children", [])):
            checked_index(doc, c, "nodes", f"nodes[{n}].children[{k}]")
            if c in parents:
                raise doc.error(
                    f"nodes[{n}].children[{k}]",
                    f"nodes[{c}] already has the parent nodes[{parents[c]}]"
                    " (the node hierarchy must be a set of trees)",
                )
            parents[c] = n
        for key, array in (("mesh", "meshes"), ("skin", "skins"), ("camera", "cameras")):
            if key in node:
                checked_index(doc, node[key], array, f"nodes[{n}].{key}")
    _check_acyclic(doc, parents)
    for s, scene in enumerate(doc.items("scenes")):
        for k, n in enumerate(scene.get("nodes", [])):
            if n in parents:
                raise doc.error(
                    f"scenes[{s}].nodes[{k}]", f"nodes[{n}] is not a root node (its parent is nodes[{parents[n]}])"
                )
    for m, mesh in enumerate(doc.items("meshes")):
        prims = mesh.get("primitives")
        if not isinstance(prims, list) or not all(isinstance(p, dict) for p in prims):
            raise doc.error(f"meshes[{m}].primitives", "must be an array of objects")
        for p, prim in enumerate(prims):
            where = f"meshes[{m}].primitives[{p}]"
            for sem, a in (prim.get("attributes") or {}).items():
                checked_index(doc, a, "accessors", f"{where}.attributes.{sem}")
            if "indices" in prim:
                checked_index(doc, prim["indices"], "accessors", f"{where}.indices")
            for t, target in enumerate(prim.get("targets", [])):
                for sem, a in target.items():
                    checked_index(doc, a, "accessors", f"{where}.targets[{t}].{sem}")
    for s, skin in enumerate(doc.items("skins")):
        for k, j in enumerate(skin.get("joints", [])):
            checked_index(doc, j, "nodes", f"skins[{s}].joints[{k}]")
        if "inverseBindMatrices" in skin:
            checked_index(doc, skin["inverseBindMatrices"], "accessors", f"skins[{s}].inverseBindMatrices")
    for a, anim in enumerate(doc.items("animations")):
        for c, chan in enumerate(anim.get("channels", [])):
            node = (chan.get("target") or {}).get("node")
            if node is not None:
                checked_index(doc, node, "nodes", f"animations[{a}].channels[{c}].target.node")
    for i, image in enumerate(doc.items("images")):
        if "bufferView" in image:
            checked_index(doc, image["bufferView"], "bufferViews", f"images[{i}].bufferView")


def _check_acyclic(doc, parents):
    """No node is its own ancestor (each node has at most one parent, so follow parents up)."""
    done = set()
    for start in parents:
        path, n = set(), start
        while n in parents and n not in done:
            if n in path:
                raise doc.error(f"nodes[{n}]", "the node hierarchy has a cycle (a node is its own ancestor)")
            path.add(n)
            n = parents[n]
        done |= path


def checked_int(doc, value, where, minimum=0):
    if not isinstance(value, int) or isinstance(value, bool) or value < minimum:
        raise doc.error(where, f"must be an integer >= {minimum}, not {value!r}")
    return value
