"""Writing glTF: deterministic JSON, GLB containers from their pieces, ``data:`` URIs, JSON numbers."""

import base64
import json
import struct

from rotcli.formats.gltf_document import CHUNK_BIN, CHUNK_JSON, GLB_MAGIC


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
    for (kind, pieces, fill), length, size in zip(chunks, lengths, sizes, strict=True):
        out += [struct.pack("<II", size, kind), *pieces, fill * (size - length)]
    return out


def data_uri(data):
    """A base64 ``data:`` URI for buffer bytes."""
    return "data:application/octet-stream;base64," + base64.b64encode(bytes(data)).decode("ascii")
