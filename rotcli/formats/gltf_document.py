"""glTF 2.0 documents: parse ``.gltf``/``.glb`` into a checked :class:`Document` with lazily read buffers.

Pure ``json`` + numpy. A :class:`Document` holds the parsed JSON (key order as in
the file) and gives access to each buffer's bytes, read lazily: node mode never
reads a ``.bin``. Every index reference and every accessor / bufferView / buffer
size is checked up front (:func:`load`: the JSON by :mod:`rotcli.formats.gltf_checks`,
the sizes by :func:`rotcli.formats.gltf_accessors.check_sizes`) against the JSON
and the sizes of the data actually present, so later slicing cannot run past
the end; problems raise :class:`rotcli.errors.InputError` with one line naming
the file and the JSON path (``accessors[3]: …``).

External URIs are resolved against the asset's folder and refused (never read)
when they are absolute, carry a scheme other than ``data:``, or resolve -- after
symlinks -- outside that folder.

Reading accessors is :mod:`rotcli.formats.gltf_accessors`; writing JSON and GLB
files, :mod:`rotcli.formats.gltf_write`.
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
from rotcli.formats.gltf_accessors import check_sizes
from rotcli.formats.gltf_checks import check_references, check_types

GLB_MAGIC = b"glTF"
CHUNK_JSON = 0x4E4F534A
CHUNK_BIN = 0x004E4942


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
    missing_images : dict of int to (str, pathlib.Path)
        Images whose relative URI names no file, likewise: only ever filled by
        ``load(..., images_optional=True)``, which draws without them.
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
        self.missing_images = {}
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
            raise InputError(
                f"{name}: malformed GLB: chunk at byte {pos} says {size} bytes, only {length - pos - 8} remain"
            )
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
    json_chunk, bin_chunk, rest = _glb_layout(lambda at, n: data[at : at + n], len(data), name)

    def part(chunk):
        return view[chunk[1] : chunk[1] + chunk[2]]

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


def _resolve_uri(doc, uri, where, *, must_exist=True):
    """(relative POSIX path, resolved path) of an external URI, refusing unsafe (and, by default, missing) ones."""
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
    if must_exist and not target.is_file():
        raise doc.error(where, f"referenced file {rel!r} is missing")
    return norm, target


def _no_constant(name):
    raise ValueError(f"{name} is not valid JSON")


def _finite_float(text):
    value = float(text)
    if not np.isfinite(value):
        raise ValueError(f"number {text} is out of range")
    return value


def load(source, *, images_optional=False):
    """Parse and check a glTF/GLB :class:`rotcli.formats.Source` into a :class:`Document`.

    ``images_optional``: an image whose file is missing goes into
    :attr:`Document.missing_images` instead of raising (``render`` draws
    without it and warns; ``apply`` cannot write the asset whole without it).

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
    return _document(json_bytes, container, bin_chunk, extra, name, source.base_dir, images_optional)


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
        doc_json = json.loads(
            str(json_bytes, "utf-8-sig").rstrip(" \0\t\r\n"), parse_constant=_no_constant, parse_float=_finite_float
        )
    except (UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"{name}: malformed glTF JSON: {exc}") from None
    except RecursionError:
        raise InputError(f"{name}: malformed glTF JSON: nested too deeply") from None
    if not isinstance(doc_json, dict):
        raise InputError(f"{name}: glTF JSON must be an object")
    return doc_json


def _document(json_bytes, container, bin_chunk, extra, name, base_dir, images_optional=False):
    """Parse the JSON and check the document (the part of :func:`load` after the container)."""
    doc_json = _parse_json(json_bytes, name)
    doc = Document(doc_json, container, name, base_dir)
    doc.bin_chunk, doc.extra_chunks = bin_chunk, extra
    asset = doc_json.get("asset")
    version = str(asset.get("version", "")) if isinstance(asset, dict) else ""
    if not version.startswith("2"):
        raise doc.error("asset.version", f"{version!r} is not glTF 2.0")
    check_types(doc)
    _load_buffers(doc, images_optional)
    check_references(doc)
    check_sizes(doc)
    return doc


def _load_buffers(doc, images_optional):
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
            rel, target = _resolve_uri(doc, uri, f"images[{i}]", must_exist=not images_optional)
            (doc.image_files if target.is_file() else doc.missing_images)[i] = rel, target
