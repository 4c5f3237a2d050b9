"""Moving a glTF asset between containers: ``.gltf`` -> GLB embeds, GLB -> ``.gltf`` writes files beside.

A GLB is one file (what glTF-Transform and gltf-pipeline mean by "to GLB"):
:func:`embed` moves every buffer (external ``.bin`` and ``data:`` URIs) into
the BIN chunk and every image with a URI into a bufferView of it. A ``.gltf``
keeps its binary data beside it: :func:`extract_images` writes each image that
lives in a bufferView as a file. Nothing else changes: accessors, bufferViews
(indices, offsets within their data, strides), images' order and every other
JSON member stay as they were, so renderers draw the same asset.
"""

import base64
import posixpath
import urllib.parse

from rotcli.formats.gltf_document import decode_data_uri

#: MIME type -> file extension of the image formats glTF and its extensions use.
IMAGE_TYPES = {
    "image/png": ".png",
    "image/jpeg": ".jpg",
    "image/webp": ".webp",
    "image/ktx2": ".ktx2",
    "image/vnd-ms.dds": ".dds",
}
_EXTENSION_TYPES = {
    ".png": "image/png",
    ".jpg": "image/jpeg",
    ".jpeg": "image/jpeg",
    ".webp": "image/webp",
    ".ktx2": "image/ktx2",
    ".dds": "image/vnd-ms.dds",
}
#: Byte alignment of each embedded buffer and image: glTF aligns accessors to their component size (<= 4).
ALIGN = 4


def image_type(data, name_hint=""):
    """The MIME type of image bytes from their signature, else from the file name's extension, else ``None``."""
    head = bytes(data[:12])
    if head.startswith(b"\x89PNG\r\n\x1a\n"):
        return "image/png"
    if head.startswith(b"\xff\xd8\xff"):
        return "image/jpeg"
    if head[:4] == b"RIFF" and head[8:12] == b"WEBP":
        return "image/webp"
    if head.startswith(b"\xabKTX 20\xbb"):
        return "image/ktx2"
    if head.startswith(b"DDS "):
        return "image/vnd-ms.dds"
    return _EXTENSION_TYPES.get(posixpath.splitext(name_hint.lower())[1])


def embed(doc, contents):
    """Rewrite ``doc.json`` for a GLB holding every buffer and image in its BIN chunk.

    Parameters
    ----------
    doc : rotcli.formats.gltf_document.Document
        A ``.gltf`` document (its buffers and images may be external or ``data:``).
    contents : list of (list of bytes-like) or None
        Each buffer's content as pieces in order (at least ``byteLength`` bytes),
        or ``None`` for a buffer with no data (an ``EXT_meshopt_compression``
        fallback), which stays a separate buffer.

    Returns
    -------
    list of bytes-like
        The BIN chunk's pieces (unpadded), or ``None`` when there is nothing to hold.

    Raises
    ------
    InputError
        An image whose format cannot be told (no ``mimeType``, unknown signature).
    """
    buffers = doc.items("buffers")
    pieces: list[bytes | memoryview] = []
    size, moved = 0, {}
    for b, (buf, content) in enumerate(zip(buffers, contents, strict=True)):
        if content is None:
            continue
        size = _pad(pieces, size)
        moved[b] = size
        size += _take(pieces, content, buf["byteLength"])
    images = [(i, image) for i, image in enumerate(doc.items("images")) if isinstance(image.get("uri"), str)]
    views = doc.json.get("bufferViews", [])
    old_views = len(views)
    for i, image in images:
        data = image_bytes(doc, i)
        mime = image.get("mimeType") or image_type(data, image["uri"])
        if mime is None:
            raise doc.error(
                f"images[{i}]",
                f"cannot tell the format of {image['uri'][:60]!r} to embed it "
                "(no mimeType, not PNG/JPEG/WebP/KTX2/DDS)",
            )
        size = _pad(pieces, size)
        views.append({"buffer": 0, "byteOffset": size, "byteLength": len(data)})
        pieces.append(data)
        size += len(data)
        rebuilt = {}
        for key, value in image.items():
            if key == "uri":
                rebuilt["bufferView"], rebuilt["mimeType"] = len(views) - 1, mime
            elif key != "mimeType":
                rebuilt[key] = value
        image.clear()
        image.update(rebuilt)
    if images:
        doc.json["bufferViews"] = views
    if not moved and not images:
        return None
    kept = [b for b in range(len(buffers)) if b not in moved]
    first = next(iter(moved), None)
    merged = {k: v for k, v in buffers[first].items() if k not in ("uri", "byteLength")} if first is not None else {}
    merged["byteLength"] = size
    index = dict.fromkeys(moved, 0) | {b: k + 1 for k, b in enumerate(kept)}
    doc.json["buffers"] = [merged] + [buffers[b] for b in kept]
    for view in views[:old_views]:
        offset = moved.get(view["buffer"])
        if offset is not None:
            view["byteOffset"] = view.get("byteOffset", 0) + offset
        view["buffer"] = index[view["buffer"]]
        meshopt = (view.get("extensions") or {}).get("EXT_meshopt_compression")
        if isinstance(meshopt, dict) and isinstance(meshopt.get("buffer"), int):
            offset = moved.get(meshopt["buffer"])
            if offset is not None:
                meshopt["byteOffset"] = meshopt.get("byteOffset", 0) + offset
            meshopt["buffer"] = index[meshopt["buffer"]]
    return pieces


def extract_images(doc, bin_bytes, name_for, to_stdout):
    """Move images stored in bufferViews of a GLB's BIN chunk out to files (or ``data:`` URIs for stdout).

    The bufferView and its bytes stay where they are (other data may use them,
    and renumbering views could break extensions that refer to them).

    Parameters
    ----------
    doc : rotcli.formats.gltf_document.Document
    bin_bytes : callable
        ``bin_bytes(view_index)`` -> the bytes of a bufferView.
    name_for : callable
        ``name_for(image_index, extension)`` -> a new companion file name (relative POSIX path).
    to_stdout : bool
        Embed as ``data:`` URIs instead of files.

    Returns
    -------
    dict of str to bytes
        The image files to write beside the output.
    """
    files = {}
    for i, image in enumerate(doc.items("images")):
        if "bufferView" not in image or "uri" in image:
            continue
        data = bytes(bin_bytes(image["bufferView"]))
        mime = image.get("mimeType") or image_type(data) or "application/octet-stream"
        if to_stdout:
            uri = f"data:{mime};base64," + base64.b64encode(data).decode("ascii")
        else:
            name = name_for(i, IMAGE_TYPES.get(mime, ".bin"))
            files[name] = data
            uri = file_uri(name)
        rebuilt = {}
        for key, value in image.items():
            if key == "bufferView":
                rebuilt["uri"] = uri
            elif key != "mimeType" or to_stdout:
                rebuilt[key] = value
        image.clear()
        image.update(rebuilt)
    return files


def image_bytes(doc, index):
    """The bytes of ``images[index]`` given by a URI (a file beside the asset or a ``data:`` URI)."""
    uri = doc.items("images")[index]["uri"]
    if uri.startswith("data:"):
        return decode_data_uri(doc, uri, f"images[{index}]")
    rel, path = doc.image_files[index]
    try:
        return path.read_bytes()
    except OSError as exc:
        raise doc.error(f"images[{index}]", f"cannot read {rel!r}: {exc.strerror or exc}") from None


def file_uri(name):
    """The URI reference of a relative file name: RFC 3986 percent-encoding (a space is ``%20``)."""
    return urllib.parse.quote(name, safe="/")


def _pad(pieces, size):
    fill = -size % ALIGN
    if fill:
        pieces.append(b"\0" * fill)
    return size + fill


def _take(pieces, content, length):
    """Append the first ``length`` bytes of ``content`` (pieces) to ``pieces``; return ``length``."""
    left = length
    for piece in content:
        if left <= 0:
            break
        view = memoryview(piece).cast("B")
        pieces.append(view[:left])
        left -= len(view[:left])
    if left > 0:
        raise ValueError("buffer content shorter than its byteLength")  # load() checked the sizes
    return length
