"""``--mode bake`` of ``EXT_meshopt_compression`` files: buffer views decoded for the bake, encoded again after.

:func:`unpack` decodes every meshopt-compressed bufferView
(:func:`rotcli.formats.gltf_decode.meshopt_view`, the decoder ``info`` and
``--check`` use) into one temporary buffer and points the view there, so the
bake reads and rewrites plain bytes (glTF-Transform's meshopt files are
quantised too: :mod:`rotcli.formats.gltf_requantize` does their numbers).
:func:`pack` then gives every view its extension back: a view whose bytes the
bake left as they were keeps its compressed bytes untouched; a rewritten one
is encoded again (:mod:`rotcli.formats.meshopt_encode`: ``ATTRIBUTES``
without a filter, since the stored bytes are the decoded ones, and index data
as ``INDICES``) into its old place, or at the buffer's end when it no longer
fits (the buffer then compacted). New views the bake adds (duplicated meshes,
generated indices) are plain, which a meshopt file may hold beside compressed
ones. The fallback buffer is not touched: a view's decoded size does not
change.

The temporary buffer is the last one while the bake runs; views the bake
adds beside an unpacked one go into :func:`home_buffer` instead, the buffer
the compressed streams live in (a GLB's into its BIN chunk), so a ``.gltf``
with its buffers in files is baked as a GLB is.
"""

import copy

import numpy as np

from rotcli.formats.gltf_decode import MESHOPT, meshopt_view
from rotcli.formats.gltf_reencode import compacted
from rotcli.formats.meshopt_encode import encode_attributes, encode_indices


def _extension(view):
    ext = view.get("extensions") or {}
    return next(((name, ext[name]) for name in MESHOPT if name in ext), (None, None))


def unpack(doc):
    """Decode a file's meshopt views into a temporary last buffer.

    Returns
    -------
    list or None
        ``(view index, its original JSON, decoded bytes)`` per unpacked view, for
        :func:`pack`; ``None`` (nothing changed) for a file without meshopt views.

    Raises
    ------
    InputError
        A compressed view that does not decode.
    """
    views = doc.items("bufferViews")
    if not any(_extension(view)[0] for view in views):
        return None
    target = len(doc.json["buffers"])
    blob, state = bytearray(), []
    for v, view in enumerate(views):
        name, ext = _extension(view)
        if name is None:
            continue
        data = meshopt_view(doc, v, view, ext)
        blob.extend(b"\0" * (-len(blob) % 4))
        state.append((v, copy.deepcopy(view), data))
        view.update(buffer=target, byteOffset=len(blob))
        blob.extend(data)
        del view["extensions"][name]
        if not view["extensions"]:
            del view["extensions"]
    doc.json["buffers"].append({"byteLength": len(blob)})
    doc._data[target] = bytes(blob)
    doc._sizes[target] = len(blob)
    return state


def home_buffer(doc):
    """Where new views go that would otherwise join the temporary buffer: the first buffer with data.

    That is the buffer the compressed streams live in, in glTF-Transform's and
    gltfpack's files (the fallback buffer has no data).

    Raises
    ------
    InputError
        No buffer but the temporary one has data.
    """
    temporary = len(doc.json["buffers"]) - 1
    for b in range(temporary):
        if doc.buffer_size(b) is not None:
            return b
    raise doc.error("buffers", "no buffer holds data, so the baked meshopt data has nowhere to go")


def pack(doc, state, changed):
    """Give the unpacked views their compression back and drop the temporary buffer.

    Parameters
    ----------
    doc : rotcli.formats.gltf_document.Document
    state : list
        :func:`unpack`'s result.
    changed : dict of int to list of bytes-like
        The bake's new buffer contents by index (updated here and returned).

    Returns
    -------
    dict of int to list of bytes-like
    """
    views = doc.items("bufferViews")
    target = len(doc.json["buffers"]) - 1
    content = b"".join(bytes(p) for p in changed.pop(target)) if target in changed else doc.buffer(target)
    homes = {}
    for v, original, old in state:
        view = views[v]
        new = content[view["byteOffset"] : view["byteOffset"] + view["byteLength"]]
        views[v] = original
        if new == old:
            continue
        ext = _extension(original)[1]
        if ext["mode"] == "ATTRIBUTES":
            stream = encode_attributes(new, int(ext["count"]), int(ext["byteStride"]))
            ext.pop("filter", None)
        else:
            indices = np.frombuffer(new, "<u2" if int(ext["byteStride"]) == 2 else "<u4")
            stream = encode_indices(indices)
            ext["mode"] = "INDICES"
        b = int(ext["buffer"])
        if b not in homes:
            homes[b] = bytearray(b"".join(bytes(p) for p in changed[b]) if b in changed else doc.buffer(b))
        home, start, length = homes[b], int(ext.get("byteOffset", 0)), int(ext["byteLength"])
        if len(stream) <= length:
            home[start : start + length] = stream + bytes(length - len(stream))
        else:
            home.extend(b"\0" * (-len(home) % 4))
            start = len(home)
            home.extend(stream)
        ext.update(byteOffset=start, byteLength=len(stream))
    for b, home in homes.items():
        changed[b] = [compacted(doc, b, bytes(home))]
    doc.json["buffers"].pop()
    for key in (doc._data, doc._sizes):
        key.pop(target, None)
    return changed
