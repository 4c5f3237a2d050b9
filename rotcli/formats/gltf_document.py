"""glTF 2.0 container and accessor layer: parse ``.gltf``/``.glb``, check, read, write.

Pure ``json`` + numpy. A :class:`Document` holds the parsed JSON (key order as in
the file) and gives access to each buffer's bytes, read lazily: node mode never
reads a ``.bin``. Every index reference and every accessor / bufferView / buffer
size is checked up front (:func:`load`) against the JSON and the sizes of the
data actually present, so later slicing cannot run past the end; problems raise
:class:`rotcli.errors.InputError` with one line naming the file and the JSON path
(``accessors[3]: …``).

External URIs are resolved against the asset's folder and refused (never read)
when they are absolute, carry a scheme other than ``data:``, or resolve -- after
symlinks -- outside that folder.
"""

import base64
import binascii
import json
import os
import posixpath
import re
import struct
import urllib.parse
from pathlib import Path

import numpy as np

from rotcli.errors import InputError

GLB_MAGIC = b"glTF"
CHUNK_JSON = 0x4E4F534A
CHUNK_BIN = 0x004E4942

#: componentType -> numpy little-endian dtype.
COMPONENT_DTYPES = {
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


class Document:
    """One parsed glTF asset.

    Attributes
    ----------
    json : dict
        The glTF JSON, key order as in the input.
    container : str
        ``"gltf"`` or ``"glb"``.
    name : str
        The file name used in messages.
    base_dir : pathlib.Path
        Folder against which relative URIs resolve.
    bin_chunk : memoryview or bytes-like or None
        The GLB BIN chunk exactly as stored (padding included; a view into the
        file's bytes), else ``None``.
    extra_chunks : list of (int, memoryview)
        GLB chunks after BIN of unknown type, kept verbatim.
    external : dict of int to (str, pathlib.Path)
        Buffers with a relative URI: index -> (normalised relative POSIX path, resolved file).
    image_files : dict of int to (str, pathlib.Path)
        Images with a relative URI, likewise.
    """

    def __init__(self, doc, container, name, base_dir):
        self.json = doc
        self.container = container
        self.name = name
        self.base_dir = base_dir
        self.bin_chunk = None
        self.extra_chunks = []
        self.external = {}
        self.image_files = {}
        self._data = {}
        self._sizes = {}

    def error(self, where, problem):
        """An :class:`InputError` naming the file and the JSON path ``where``."""
        return InputError(f"{self.name}: {where}: {problem}" if where else f"{self.name}: {problem}")

    def items(self, key):
        """The top-level array ``key`` (``[]`` when absent)."""
        return self.json.get(key, [])

    def buffer_size(self, index):
        """Bytes available for buffer ``index`` (``None``: no data, e.g. a meshopt fallback)."""
        return self._sizes.get(index)

    def buffer(self, index):
        """The bytes of buffer ``index`` (read from disk on first use)."""
        if isinstance(self._data.get(index), FileSpan):  # a GLB opened without its BIN chunk
            self._data[index] = self._data[index].read()
        if index not in self._data:
            if index in self.external:
                rel, path = self.external[index]
                try:
                    self._data[index] = path.read_bytes()
                except OSError as exc:
                    raise self.error(f"buffers[{index}]", f"cannot read {rel!r}: {exc.strerror or exc}") from None
            else:
                raise self.error(f"buffers[{index}]", "has no data (compressed-only fallback buffer)")
        return self._data[index]


def _index(doc, value, key, where):
    """Check that ``value`` is a valid index into the top-level array ``key``."""
    count = len(doc.items(key))
    if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value < count:
        raise doc.error(where, f"refers to {key}[{value}], but the file has {count} {key}")
    return value


class FileSpan:
    """Bytes ``offset .. offset + size`` of an open file, not read: a GLB chunk node mode copies as it is.

    ``len()`` is its size; :meth:`read` reads it (what a consumer that needs
    the bytes after all gets from :meth:`Document.buffer`).

    Attributes
    ----------
    file : binary file object
        Open for reading (``fileno()`` is used for ``os.pread`` / ``copy_file_range``).
    offset, size : int
    name : str
        The file name for messages.
    """

    def __init__(self, file, offset, size, name):
        self.file, self.offset, self.size, self.name = file, offset, size, name

    def __len__(self):
        return self.size

    def read(self):
        """The bytes (``InputError`` when the file got shorter since it was opened)."""
        data = read_at(self.file, self.offset, self.size)
        if len(data) != self.size:
            raise changed_while_read(self.name)
        return data


def changed_while_read(name):
    """The InputError for a file that got shorter between its header and its data."""
    return InputError(f"{name}: the file changed while rotcli read it (it is shorter than its GLB header says)")


def read_at(file, offset, size):
    """Up to ``size`` bytes of an open file from ``offset`` (fewer only at its end)."""
    parts, done = [], 0
    while done < size:
        part = os.pread(file.fileno(), min(size - done, 1 << 24), offset + done)
        if not part:
            break
        parts.append(part)
        done += len(part)
    return b"".join(parts)


def _glb_layout(read, length, name):
    """The chunks of a GLB of ``length`` bytes as ``(kind, offset, size)``, checked.

    ``read(offset, n)`` returns ``n`` bytes of the file (only headers are read).
    Every container-level check lives here, so a file read whole and a file
    copied chunk by chunk are refused alike, with the same words.

    Returns
    -------
    json_chunk : (int, int, int)
    bin_chunk : (int, int, int) or None
    extra : list of (int, int, int)
        Chunks after BIN of unknown type.
    """
    if length < 12:
        raise InputError(f"{name}: malformed GLB: too short for a GLB header ({length} bytes)")
    magic, version, declared = struct.unpack("<4sII", read(0, 12))
    if magic != GLB_MAGIC:
        raise InputError(f"{name}: malformed GLB: not a GLB file (magic {magic!r}, expected b'glTF')")
    if version != 2:
        raise InputError(f"{name}: GLB version {version} is not supported (only glTF 2.0)")
    if declared != length:
        raise InputError(f"{name}: malformed GLB: its header says {declared} bytes, the file has {length}")
    chunks, pos = [], 12
    while pos < length:
        if pos + 8 > length:
            raise InputError(f"{name}: malformed GLB: chunk header at byte {pos} runs past the end of the file")
        size, kind = struct.unpack("<II", read(pos, 8))
        if pos + 8 + size > length:
            raise InputError(f"{name}: malformed GLB: chunk at byte {pos} says {size} bytes, only {length - pos - 8} remain")
        chunks.append((kind, pos + 8, size))
        pos += 8 + size
    if not chunks or chunks[0][0] != CHUNK_JSON:
        raise InputError(f"{name}: malformed GLB: it does not start with a JSON chunk")
    rest = chunks[1:]
    bin_chunk = None
    if rest and rest[0][0] == CHUNK_BIN:
        bin_chunk = rest.pop(0)
    if any(kind == CHUNK_BIN for kind, _, _ in rest):
        raise InputError(f"{name}: malformed GLB: more than one BIN chunk or a BIN chunk out of place")
    return chunks[0], bin_chunk, rest


def _parse_glb(data, name):
    """Split a GLB held in memory into (JSON, BIN chunk or None, unknown chunks), as memoryviews of ``data``."""
    view = memoryview(data)  # chunks are views: a 30 MB BIN chunk is not copied
    json_chunk, bin_chunk, rest = _glb_layout(lambda at, n: data[at:at + n], len(data), name)

    def part(chunk):
        return view[chunk[1]:chunk[1] + chunk[2]]

    return part(json_chunk), part(bin_chunk) if bin_chunk else None, [(chunk[0], part(chunk)) for chunk in rest]


def load_glb_file(file, name, base_dir):
    """:func:`load` for a GLB on disk, reading its JSON chunk but not its BIN chunk.

    Parameters
    ----------
    file : binary file object
        The GLB, open for reading; it must stay open while the document is used
        (``Document.bin_chunk`` and unknown chunks are :class:`FileSpan` of it).
    name : str
        The file name for messages.
    base_dir : pathlib.Path
        Folder against which relative URIs resolve.

    Returns
    -------
    Document
        As :func:`load` returns it for the same bytes, with the same checks and
        errors; only the BIN chunk's bytes are not held.
    """
    length = os.fstat(file.fileno()).st_size

    def read(at, n):
        data = read_at(file, at, n)
        if len(data) != n:
            raise changed_while_read(name)
        return data

    json_chunk, bin_chunk, rest = _glb_layout(read, length, name)
    json_bytes = read(json_chunk[1], json_chunk[2])
    spans = [FileSpan(file, offset, size, name) for _, offset, size in ([bin_chunk] if bin_chunk else [])]
    extra = [(kind, FileSpan(file, offset, size, name)) for kind, offset, size in rest]
    return _document(json_bytes, "glb", spans[0] if spans else None, extra, name, base_dir)


def decode_data_uri(doc, uri, where):
    """Bytes of a ``data:`` URI."""
    head, sep, payload = uri.partition(",")
    if not sep:
        raise doc.error(where, "malformed data: URI (no comma)")
    if head.endswith(";base64"):
        try:
            return base64.b64decode(payload, validate=True)
        except (binascii.Error, ValueError):
            raise doc.error(where, "data: URI is not valid base64") from None
    return urllib.parse.unquote_to_bytes(payload)


#: Nothing but ASCII white space (what ``bytes.strip`` removes), matched without copying a large file.
_BLANK = re.compile(rb"[ \t\n\r\x0b\x0c]*\Z")
#: RFC 3986 §3.1: a reference that starts with ``scheme:`` is absolute (``C:/x`` too).
_SCHEME = re.compile(r"[A-Za-z][A-Za-z0-9+.-]*:")


def uri_path(uri):
    """The file path a relative URI reference names: RFC 3986 percent-decoding and nothing else.

    Everything before the first ``?`` or ``#`` is the path (RFC 3986 §4.2);
    ``%XX`` sequences are decoded as UTF-8 bytes. Spaces -- leading, trailing,
    repeated -- and ``+`` are file-name characters, unlike in
    :func:`urllib.parse.urlsplit` (which strips leading and trailing spaces
    and control characters) and form decoding (``+`` for space).

    Returns
    -------
    str or None
        The decoded path, or ``None`` when ``uri`` has a scheme or an authority
        (``//host``), or its percent-encoded bytes are not UTF-8.
    """
    if _SCHEME.match(uri) or uri.startswith("//"):
        return None
    path = re.split(r"[?#]", uri, maxsplit=1)[0]
    try:
        return urllib.parse.unquote_to_bytes(path).decode("utf-8")
    except UnicodeDecodeError:
        return None


def _resolve_uri(doc, uri, where):
    """(relative POSIX path, resolved path) of an external URI, refusing unsafe ones."""
    rel = uri_path(uri)
    if rel is None:
        raise doc.error(where, f"refusing URI {uri!r}: only data: URIs and relative paths (UTF-8) are allowed")
    if not rel or rel.startswith(("/", "\\")) or "\\" in rel or "\0" in rel:
        raise doc.error(where, f"refusing URI {uri!r}: absolute or not a plain relative path")
    base = Path(doc.base_dir).resolve()
    target = (base / rel).resolve()
    if not target.is_relative_to(base):
        raise doc.error(where, f"refusing URI {uri!r}: it points outside the asset's folder")
    norm = posixpath.normpath(rel)
    if not target.is_file():
        raise doc.error(where, f"referenced file {rel!r} is missing")
    return norm, target


#: The JSON types rotcli relies on, per object kind: field -> expected type.
_SCHEMA = {
    "scenes": {"nodes": "intlist", "extensions": "dict"},
    "nodes": {"children": "intlist", "mesh": "int", "skin": "int", "camera": "int", "extensions": "dict"},
    "meshes": {"primitives": ("list", "primitive")},
    "primitive": {"attributes": "intmap", "indices": "int", "targets": ("list", "intmap"), "mode": "int",
                  "extensions": "dict"},
    "accessors": {"bufferView": "int", "byteOffset": "int", "componentType": "int", "count": "int", "type": "str",
                  "normalized": "bool", "sparse": ("dict", "sparse"), "min": "numlist", "max": "numlist"},
    "sparse": {"count": "int", "indices": ("dict", "sparse.indices"), "values": ("dict", "sparse.values")},
    "sparse.indices": {"bufferView": "int", "byteOffset": "int", "componentType": "int"},
    "sparse.values": {"bufferView": "int", "byteOffset": "int"},
    "bufferViews": {"buffer": "int", "byteOffset": "int", "byteLength": "int", "byteStride": "int",
                    "extensions": "dict"},
    "buffers": {"uri": "str", "byteLength": "int", "extensions": ("dict", "extensions")},
    "images": {"uri": "str", "bufferView": "int"},
    "animations": {"channels": ("list", "channel"), "samplers": ("list", "sampler")},
    "channel": {"sampler": "int", "target": ("dict", "target")},
    "target": {"node": "int", "path": "str", "extensions": ("dict", "extensions")},
    "sampler": {"input": "int", "output": "int"},
    "skins": {"joints": "intlist", "inverseBindMatrices": "int"},
    "extensions": {name: "dict" for name in ("EXT_meshopt_compression", "KHR_animation_pointer")},
}


_TOP_ARRAYS = {"accessors", "animations", "buffers", "bufferViews", "cameras", "images", "materials",
               "meshes", "nodes", "samplers", "scenes", "skins", "textures"}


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


def _check_types(doc):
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


def _no_constant(name):
    raise ValueError(f"{name} is not valid JSON")


def _finite_float(text):
    value = float(text)
    if not np.isfinite(value):
        raise ValueError(f"number {text} is out of range")
    return value


_NODE_VECTORS = {"matrix": 16, "translation": 3, "rotation": 4, "scale": 3}


def _check_node_transform(doc, n, node):
    for key, size in _NODE_VECTORS.items():
        if key in node:
            value = node[key]
            if not (isinstance(value, list) and len(value) == size
                    and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
                raise doc.error(f"nodes[{n}].{key}", f"must be an array of {size} numbers")


def load(source):
    """Parse and check a glTF/GLB :class:`rotcli.formats.Source` into a :class:`Document`.

    Raises
    ------
    InputError
        Malformed container or JSON, glTF 1.0, unsafe or missing external files,
        out-of-range indices, or sizes that run past the data present.
    """
    name, data = source.name, source.data
    bin_chunk, extra = None, []
    if _BLANK.match(data):
        raise InputError(f"{name}: empty file")
    if source.format == "glb" or data[:4] == GLB_MAGIC:
        container = "glb"
        json_bytes, bin_chunk, extra = _parse_glb(data, name)
    else:
        container, json_bytes = "gltf", data
    return _document(json_bytes, container, bin_chunk, extra, name, source.base_dir)


def read_json(data, name, fmt=None):
    """The JSON object of a ``.gltf`` or GLB held in memory, nothing else checked.

    For readers that only look at the JSON (which extensions a file uses):
    the container and the JSON are refused here exactly as :func:`load` refuses
    them, so every command words a malformed file alike.

    Parameters
    ----------
    data : bytes-like
    name : str
        The file name for messages.
    fmt : {"gltf", "glb"}, optional
        The format; by default ``glb`` when ``name`` ends in ``.glb``. Bytes that
        start with the GLB magic are read as a GLB whatever the name says.

    Raises
    ------
    InputError
    """
    if fmt is None:
        fmt = "glb" if str(name).lower().endswith(".glb") else "gltf"
    if _BLANK.match(data):
        raise InputError(f"{name}: empty file")
    json_bytes = _parse_glb(data, name)[0] if fmt == "glb" or data[:4] == GLB_MAGIC else data
    return _parse_json(json_bytes, name)


def _parse_json(json_bytes, name):
    try:
        doc_json = json.loads(str(json_bytes, "utf-8-sig").rstrip(" \0\t\r\n"), parse_constant=_no_constant,
                              parse_float=_finite_float)
    except (UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"{name}: malformed glTF JSON: {exc}") from None
    except RecursionError:
        raise InputError(f"{name}: malformed glTF JSON: nested too deeply") from None
    if not isinstance(doc_json, dict):
        raise InputError(f"{name}: glTF JSON must be an object")
    return doc_json


def _document(json_bytes, container, bin_chunk, extra, name, base_dir):
    """Parse the JSON and check the document (the part of :func:`load` after the container)."""
    doc_json = _parse_json(json_bytes, name)
    doc = Document(doc_json, container, name, base_dir)
    doc.bin_chunk, doc.extra_chunks = bin_chunk, extra
    asset = doc_json.get("asset")
    version = str(asset.get("version", "")) if isinstance(asset, dict) else ""
    if not version.startswith("2"):
        raise doc.error("asset.version", f"{version!r} is not glTF 2.0")
    _check_types(doc)
    _load_buffers(doc)
    _check_references(doc)
    _check_sizes(doc)
    return doc


def _load_buffers(doc):
    for i, buf in enumerate(doc.items("buffers")):
        where = f"buffers[{i}]"
        uri = buf.get("uri")
        if uri is None:
            if doc.container == "glb" and i == 0 and doc.bin_chunk is not None:
                doc._data[0] = doc.bin_chunk
                doc._sizes[0] = len(doc.bin_chunk)
            elif not (buf.get("extensions") or {}).get("EXT_meshopt_compression", {}).get("fallback"):
                raise doc.error(where, "has no uri and no GLB BIN chunk holds it")
            continue
        if not isinstance(uri, str):
            raise doc.error(where, "uri must be a string")
        if uri.startswith("data:"):
            doc._data[i] = decode_data_uri(doc, uri, where)
            doc._sizes[i] = len(doc._data[i])
        else:
            doc.external[i] = _resolve_uri(doc, uri, where)
            doc._sizes[i] = doc.external[i][1].stat().st_size
    for i, image in enumerate(doc.items("images")):
        uri = image.get("uri")
        if isinstance(uri, str) and uri.startswith("data:"):
            decode_data_uri(doc, uri, f"images[{i}]")
        elif isinstance(uri, str):
            doc.image_files[i] = _resolve_uri(doc, uri, f"images[{i}]")


def _check_references(doc):
    """Every index the scene graph and the meshes use is in range."""
    if "scene" in doc.json:
        _index(doc, doc.json["scene"], "scenes", "scene")
    for s, scene in enumerate(doc.items("scenes")):
        for k, n in enumerate(scene.get("nodes", [])):
            _index(doc, n, "nodes", f"scenes[{s}].nodes[{k}]")
    parents = {}
    for n, node in enumerate(doc.items("nodes")):
        _check_node_transform(doc, n, node)
        for k, c in enumerate(node.get("children", [])):
            _index(doc, c, "nodes", f"nodes[{n}].children[{k}]")
            if c in parents:
                raise doc.error(f"nodes[{n}].children[{k}]", f"nodes[{c}] already has the parent nodes[{parents[c]}]"
                                " (the node hierarchy must be a set of trees)")
            parents[c] = n
        for key, array in (("mesh", "meshes"), ("skin", "skins"), ("camera", "cameras")):
            if key in node:
                _index(doc, node[key], array, f"nodes[{n}].{key}")
    _check_acyclic(doc, parents)
    for s, scene in enumerate(doc.items("scenes")):
        for k, n in enumerate(scene.get("nodes", [])):
            if n in parents:
                raise doc.error(f"scenes[{s}].nodes[{k}]", f"nodes[{n}] is not a root node (its parent is nodes[{parents[n]}])")
    for m, mesh in enumerate(doc.items("meshes")):
        prims = mesh.get("primitives")
        if not isinstance(prims, list) or not all(isinstance(p, dict) for p in prims):
            raise doc.error(f"meshes[{m}].primitives", "must be an array of objects")
        for p, prim in enumerate(prims):
            where = f"meshes[{m}].primitives[{p}]"
            for sem, a in (prim.get("attributes") or {}).items():
                _index(doc, a, "accessors", f"{where}.attributes.{sem}")
            if "indices" in prim:
                _index(doc, prim["indices"], "accessors", f"{where}.indices")
            for t, target in enumerate(prim.get("targets", [])):
                for sem, a in target.items():
                    _index(doc, a, "accessors", f"{where}.targets[{t}].{sem}")
    for s, skin in enumerate(doc.items("skins")):
        for k, j in enumerate(skin.get("joints", [])):
            _index(doc, j, "nodes", f"skins[{s}].joints[{k}]")
    for a, anim in enumerate(doc.items("animations")):
        for c, chan in enumerate(anim.get("channels", [])):
            node = (chan.get("target") or {}).get("node")
            if node is not None:
                _index(doc, node, "nodes", f"animations[{a}].channels[{c}].target.node")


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


def _int(doc, value, where, minimum=0):
    if not isinstance(value, int) or isinstance(value, bool) or value < minimum:
        raise doc.error(where, f"must be an integer >= {minimum}, not {value!r}")
    return value


def _check_sizes(doc):
    """bufferViews fit their buffers and accessors fit their bufferViews."""
    for b, buf in enumerate(doc.items("buffers")):
        length = _int(doc, buf.get("byteLength"), f"buffers[{b}].byteLength", 1)
        have = doc.buffer_size(b)
        if have is not None and have < length:
            raise doc.error(f"buffers[{b}]", f"byteLength is {length} but only {have} bytes are present")
    for v, view in enumerate(doc.items("bufferViews")):
        where = f"bufferViews[{v}]"
        b = _index(doc, view.get("buffer"), "buffers", f"{where}.buffer")
        offset = _int(doc, view.get("byteOffset", 0), f"{where}.byteOffset")
        length = _int(doc, view.get("byteLength"), f"{where}.byteLength", 1)
        if "byteStride" in view:
            _int(doc, view["byteStride"], f"{where}.byteStride", 4)
        if offset + length > doc.items("buffers")[b]["byteLength"]:
            raise doc.error(where, f"bytes {offset}..{offset + length} run past buffers[{b}] ({doc.items('buffers')[b]['byteLength']} bytes)")
    for a, acc in enumerate(doc.items("accessors")):
        accessor_layout(doc, a)
        sparse = acc.get("sparse")
        if sparse is not None:
            where = f"accessors[{a}].sparse"
            count = _int(doc, sparse.get("count"), f"{where}.count", 1)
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
    v = _index(doc, ref.get("bufferView"), "bufferViews", f"{where}.bufferView")
    offset = _int(doc, ref.get("byteOffset", 0), f"{where}.byteOffset")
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
    count = _int(doc, acc.get("count"), f"{where}.count", 1)
    dtype, ncomp = COMPONENT_DTYPES[ctype], TYPE_SIZES[acc["type"]]
    elem = dtype.itemsize * ncomp
    layout = {"dtype": dtype, "ncomp": ncomp, "count": count, "elem": elem, "buffer": None}
    if "bufferView" not in acc:
        if count * ncomp > MAX_ZERO_ELEMENTS:
            raise doc.error(where, f"count {count} is implausibly large for an accessor without a bufferView")
        return layout
    v = _index(doc, acc["bufferView"], "bufferViews", f"{where}.bufferView")
    view = doc.items("bufferViews")[v]
    offset = _int(doc, acc.get("byteOffset", 0), f"{where}.byteOffset")
    stride = view.get("byteStride", elem)
    if stride < elem:
        raise doc.error(where, f"bufferViews[{v}].byteStride {stride} is smaller than one element ({elem} bytes)")
    end = offset + stride * (count - 1) + elem
    if end > view["byteLength"]:
        raise doc.error(where, f"{count} elements of {elem} bytes (stride {stride}) need {end} bytes, bufferViews[{v}] has {view['byteLength']}")
    layout.update(buffer=view["buffer"], view=v, start=view.get("byteOffset", 0) + offset, stride=stride)
    return layout


def strided(buf, layout):
    """A (count, ncomp) view of a layout's elements inside ``buf`` (bytes or bytearray)."""
    dtype, ncomp = layout["dtype"], layout["ncomp"]
    return np.ndarray(
        (layout["count"], ncomp), dtype=dtype, buffer=buf, offset=layout["start"],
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
        "dtype": dtype, "ncomp": ncomp, "count": count, "elem": dtype.itemsize * ncomp,
        "buffer": vv["buffer"], "view": val["bufferView"],
        "start": vv.get("byteOffset", 0) + val.get("byteOffset", 0), "stride": dtype.itemsize * ncomp,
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
            raise doc.error(f"accessors[{index}]", f"count {layout['count']} is implausibly large "
                            "for an accessor without a bufferView")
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

    Node mode copies buffers and bake mode never reads faces, so :func:`load`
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
                    raise doc.error(f"{where}.{here}", f"accessors[{a}] has no bufferView (its values are implicit "
                                    "zeros), which the trimesh reader behind info, --check, render and "
                                    "cross-format runs cannot load")
            if "POSITION" not in attributes:
                continue
            positions = read_accessor(doc, attributes["POSITION"])
            if not np.isfinite(positions).all():
                raise doc.error(f"{where}.attributes.POSITION", "has NaN or infinite values")
            if "indices" in prim:
                indices = read_accessor(doc, prim["indices"])
                if indices.size and indices.max() >= len(positions):
                    raise doc.error(f"{where}.indices", f"index {int(indices.max())} is out of range "
                                    f"({len(positions)} vertices)")


def json_number(value):
    """A float as the JSON number to write: an int when integral (``-0.0`` -> ``0``)."""
    value = float(value)
    if value.is_integer() and abs(value) < 2**53:
        return int(value)
    return value


def dump_json(doc_json, container):
    """Deterministic JSON bytes: indented for ``.gltf``, compact for GLB."""
    if container == "glb":
        text = json.dumps(doc_json, ensure_ascii=False, separators=(",", ":"), allow_nan=False)
    else:
        text = json.dumps(doc_json, ensure_ascii=False, indent=2, allow_nan=False) + "\n"
    return text.encode("utf-8")


def build_glb(json_bytes, bin_chunk, extra_chunks=()):
    """A GLB from JSON bytes (space-padded) and an optional BIN chunk (zero-padded).

    Parameters
    ----------
    json_bytes : bytes-like
    bin_chunk : bytes-like or list of bytes-like or None
        The BIN chunk, or its pieces in order.
    extra_chunks : list of (int, bytes-like)

    Returns
    -------
    list of bytes-like
        The file's pieces in order (headers, chunks, padding): the chunks are
        not copied. ``b"".join`` them for one bytes object.
    """
    chunks = [(CHUNK_JSON, [json_bytes], b" ")]
    if bin_chunk is not None:
        chunks.append((CHUNK_BIN, bin_chunk if isinstance(bin_chunk, list) else [bin_chunk], b"\0"))
    chunks += [(kind, [data], b"\0") for kind, data in extra_chunks]
    lengths = [sum(len(piece) for piece in pieces) for _, pieces, _ in chunks]
    sizes = [length + -length % 4 for length in lengths]
    out = [struct.pack("<4sII", GLB_MAGIC, 2, 12 + sum(8 + size for size in sizes))]
    for (kind, pieces, fill), length, size in zip(chunks, lengths, sizes):
        out += [struct.pack("<II", size, kind), *pieces, fill * (size - length)]
    return out


def data_uri(data):
    """A base64 ``data:`` URI for buffer bytes."""
    return "data:application/octet-stream;base64," + base64.b64encode(bytes(data)).decode("ascii")


def undecodable(doc, prim, semantic, where):
    """Why a primitive's ``semantic`` accessor cannot be read or rewritten, else ``None``."""
    if "KHR_draco_mesh_compression" in (prim.get("extensions") or {}):
        return f"{where} is Draco-compressed (KHR_draco_mesh_compression)"
    acc = doc.items("accessors")[prim["attributes"][semantic]]
    views = [acc.get("bufferView")] + [(acc.get("sparse") or {}).get(k, {}).get("bufferView") for k in ("indices", "values")]
    for v in views:
        if v is not None and "EXT_meshopt_compression" in (doc.items("bufferViews")[v].get("extensions") or {}):
            return f"{where} is meshopt-compressed (EXT_meshopt_compression)"
    return None


def check_type(doc, acc, expected, where):
    """Raise the document's InputError unless ``accessors[acc]`` has glTF type ``expected`` (``"VEC3"``…)."""
    found = doc.items("accessors")[acc]["type"]
    if found != expected:
        raise doc.error(where, f"accessors[{acc}] has type {found}, expected {expected}")
