"""Image files through OpenImageIO: read as opaque RGB, write by extension.

Pixels in memory are ``ndarray`` of shape ``(height, width, 3)``, row 0 at the
top, display-referred sRGB: ``uint8`` (0-255) for rendered pictures, ``float32``
in [0, 1] for comparison.

Colour rules
------------
- PNG, TIFF, JPEG are written as 8-bit sRGB. OpenEXR is written as half-float
  *linear* Rec.709 (the EXR convention), so :func:`read_rgb` converts float
  images from EXR/HDR files back to sRGB before they are compared.
- Images with alpha are composited over ``background`` (OpenImageIO holds
  alpha premultiplied in memory, so over black the colour channels are used as
  they are).
- Written files carry no time stamp (OpenImageIO adds ``DateTime`` to TIFF and
  EXR unless told otherwise), so the same pixels give the same bytes.
- PNG and OpenEXR files carry text metadata (PNG ``tEXt`` chunks, EXR string
  attributes; :func:`write_rgb`'s ``metadata``, read back by :func:`read_metadata`):
  rotcli's provenance (:mod:`rotcli.ops.render.provenance`). TIFF and JPEG are written without it.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from rotcli.atomic import write_atomic
from rotcli.errors import InputError, OutputError, UsageError

#: Extension -> (OpenImageIO format name, pixel storage) for the files rotcli writes.
WRITE_FORMATS = {
    ".png": "png",
    ".exr": "exr",
    ".tif": "tiff",
    ".tiff": "tiff",
    ".jpg": "jpeg",
    ".jpeg": "jpeg",
}

#: Extensions whose files carry text metadata (PNG tEXt chunks, OpenEXR string attributes).
METADATA_EXTENSIONS = (".png", ".exr")
#: JPEG quality (0-100) and chroma sampling: high, so thin lines and labels stay crisp.
JPEG_QUALITY = 95


def check_writable_name(path: str | os.PathLike[str]) -> None:
    """Raise :class:`UsageError` unless ``path`` ends in an extension rotcli can write.

    Called before any expensive work so a typo fails fast.
    """
    ext = Path(path).suffix.lower()
    if ext not in WRITE_FORMATS:
        known = ", ".join(sorted(WRITE_FORMATS))
        raise UsageError(f"cannot write image {path}: unknown extension {ext or '(none)'!r} (use one of {known})")


def write_rgb(path, pixels, metadata=None):
    """Write an opaque RGB picture, the format chosen by the extension, atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Destination; ``.png``, ``.exr``, ``.tif``/``.tiff`` or ``.jpg``/``.jpeg``.
    pixels : ndarray, shape (h, w, 3), uint8 or float
        sRGB pixels (float in [0, 1]).
    metadata : dict of str -> str, optional
        Text written as PNG ``tEXt`` chunks or EXR attributes, in sorted name order (ignored for TIFF, JPEG).

    Raises
    ------
    UsageError
        Unknown extension.
    OutputError
        The file cannot be written.
    """
    import OpenImageIO as oiio

    check_writable_name(path)
    ext = Path(path).suffix.lower()
    rgb = _as_float(pixels)
    if ext == ".exr":
        buf = oiio.ImageBuf(np.ascontiguousarray(srgb_to_linear(rgb), dtype=np.float32))
        buf.set_write_format(oiio.HALF)
        buf.specmod().attribute("compression", "zip")
    else:
        data = np.ascontiguousarray(np.round(rgb * 255.0).astype(np.uint8))
        buf = oiio.ImageBuf(data)
        if WRITE_FORMATS[ext] == "jpeg":
            buf.specmod().attribute("Compression", f"jpeg:{JPEG_QUALITY}")
            buf.specmod().attribute("jpeg:subsampling", "4:4:4")
        buf.specmod().attribute("oiio:ColorSpace", "sRGB")
    if ext in METADATA_EXTENSIONS:
        for name in sorted(metadata or {}):
            buf.specmod().attribute(name, str(metadata[name]))
    # An empty DateTime keeps OpenImageIO from stamping the current time (TIFF, EXR).
    buf.specmod().attribute("DateTime", "")
    # OpenImageIO writes to a path; write next to nothing shared, then move atomically.
    with tempfile.TemporaryDirectory(prefix="rotcli-img-") as tmp:
        scratch = os.path.join(tmp, "image" + ext)
        if not buf.write(scratch, WRITE_FORMATS[ext]):
            raise OutputError(f"cannot write {path}: {_oiio_error(buf)}")
        with open(scratch, "rb") as handle:
            encoded = handle.read()
    write_atomic(path, encoded)


def read_rgb(path, background=(0.0, 0.0, 0.0)):
    """Read any image OpenImageIO can read as opaque sRGB floats.

    Parameters
    ----------
    path : str or os.PathLike
        The image file.
    background : sequence of 3 float, optional
        sRGB colour under transparent pixels (alpha is composited over it).

    Returns
    -------
    ndarray, shape (h, w, 3), float32
        sRGB values in [0, 1] (float images are clipped to that range).

    Raises
    ------
    InputError
        Missing or unreadable file.
    """
    import OpenImageIO as oiio

    path = Path(path)
    if not path.is_file():
        raise InputError(f"cannot read image {path}: no such file")
    buf = oiio.ImageBuf(str(path))
    pixels = buf.get_pixels(oiio.FLOAT) if not buf.has_error else None
    if pixels is None or buf.has_error:
        raise InputError(f"cannot read image {path}: {_oiio_error(buf)}")
    spec = buf.spec()
    pixels = np.asarray(pixels, dtype=np.float32).reshape(spec.height, spec.width, spec.nchannels)
    rgb = _opaque_rgb(pixels, spec.alpha_channel, np.asarray(background, dtype=np.float32))
    if _is_linear(spec, path):
        rgb = linear_to_srgb(rgb)
    return np.clip(rgb, 0.0, 1.0).astype(np.float32)


def read_metadata(path):
    """The string metadata of an image file (PNG text chunks and the like), ``{name: text}``.

    OpenImageIO's own ``oiio:*`` entries are left out.

    Raises
    ------
    InputError
        Missing or unreadable file.
    """
    import OpenImageIO as oiio

    path = Path(path)
    if not path.is_file():
        raise InputError(f"cannot read image {path}: no such file")
    image = oiio.ImageInput.open(str(path))
    if image is None:
        raise InputError(f"cannot read image {path}: {' '.join((oiio.geterror() or 'unknown error').split())}")
    try:
        spec = image.spec()
        return {
            p.name: p.value for p in spec.extra_attribs if isinstance(p.value, str) and not p.name.startswith("oiio:")
        }
    finally:
        image.close()


def srgb_to_linear(rgb):
    """sRGB-encoded values in [0, 1] to linear light (IEC 61966-2-1), same shape."""
    rgb = np.asarray(rgb, dtype=np.float64)
    return np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(rgb):
    """Linear light to sRGB-encoded values (inverse of :func:`srgb_to_linear`), same shape."""
    rgb = np.clip(np.asarray(rgb, dtype=np.float64), 0.0, None)
    return np.where(rgb <= 0.0031308, rgb * 12.92, 1.055 * rgb ** (1.0 / 2.4) - 0.055)


def _as_float(pixels):
    pixels = np.asarray(pixels)
    if pixels.ndim != 3 or pixels.shape[2] != 3:
        raise ValueError(f"expected (h, w, 3) pixels, got shape {pixels.shape}")
    if pixels.dtype == np.uint8:
        return pixels.astype(np.float64) / 255.0
    return np.clip(pixels.astype(np.float64), 0.0, 1.0)


def _opaque_rgb(pixels, alpha_channel, background):
    """(h, w, c) -> (h, w, 3): grey is repeated, alpha (premultiplied) composited over background."""
    channels = pixels.shape[2]
    if alpha_channel < 0 and channels == 2:
        alpha_channel = 1
    alpha = pixels[..., alpha_channel] if 0 <= alpha_channel < channels else None
    colour = [c for c in range(channels) if c != alpha_channel][:3]
    rgb = pixels[..., colour]
    if rgb.shape[2] == 1:
        rgb = np.repeat(rgb, 3, axis=2)
    elif rgb.shape[2] == 2:
        rgb = np.concatenate([rgb, np.zeros_like(rgb[..., :1])], axis=2)
    if alpha is not None:
        rgb = rgb + (1.0 - alpha[..., None]) * background
    return rgb


def _is_linear(spec, path):
    """Whether the pixel values are linear light (EXR/HDR convention, or tagged so)."""
    import OpenImageIO as oiio

    space = str(spec.getattribute("oiio:ColorSpace") or "").lower()
    if space:
        return "lin" in space or space in ("scene_linear", "acescg")
    floating = spec.format.basetype in (oiio.HALF, oiio.FLOAT, oiio.DOUBLE)
    return floating and path.suffix.lower() in (".exr", ".hdr")


def _oiio_error(buf):
    import OpenImageIO as oiio

    message = (buf.geterror() or oiio.geterror() or "unknown OpenImageIO error").strip()
    return " ".join(message.split())
