"""How a picture was made, written into the picture file and read back from it.

Every PNG rotcli draws carries ``tEXt`` chunks (OpenImageIO metadata) named
``rotcli:FIELD``; the fields are :data:`FIELDS`. Values are plain text, or
JSON (ASCII, floats written so they read back exactly) for ``camera`` and
``thresholds``. Nothing in them depends on the time or the machine's state
beyond the OpenGL strings, so the same command still writes the same bytes.

The recorded camera is what a golden check draws the new picture with
(:func:`recorded_camera`), so a picture that moved or changed size no longer
gets re-framed until it matches.
"""

import hashlib
import json
import re

import numpy as np

#: Prefix of rotcli's metadata names in image files.
PREFIX = "rotcli:"
#: Field -> what it holds (also the order ``render --describe`` prints them in).
FIELDS = {
    "version": "the rotcli version that drew the picture",
    "gl_renderer": "OpenGL GL_RENDERER string",
    "gl_vendor": "OpenGL GL_VENDOR string",
    "gl_version": "OpenGL GL_VERSION string",
    "input": "the input's file name",
    "geometry_sha256": "SHA-256 of the world-space triangles drawn (and of the transform, if any)",
    "size": "one panel's WIDTHxHEIGHT in pixels",
    "views": "the views, one grid row each, comma-separated",
    "camera": "JSON: projection, yfov_degrees, target, distance, znear, zfar and per view eye and up",
    "lighting": "the lighting preset",
    "background": "the background colour, sRGB #rrggbb",
    "thresholds": "JSON: the golden-check thresholds (only for pictures drawn for a golden check)",
}
JSON_FIELDS = ("camera", "thresholds")


def geometry_hash(meshes, matrix=None):
    """SHA-256 (hex) of the world-space triangles of ``meshes`` and the transform ``matrix``.

    Parameters
    ----------
    meshes : list of trimesh.Trimesh
        World-space meshes, in drawing order.
    matrix : ndarray, shape (4, 4), optional
        The transform drawn in the *after* column.

    Returns
    -------
    str
        64 hex digits; the same file gives the same hash on every run and
        platform (little-endian float64 corner positions, mesh by mesh).
    """
    digest = hashlib.sha256()
    for mesh in meshes:
        triangles = np.asarray(mesh.vertices, dtype="<f8")[np.asarray(mesh.faces, dtype=np.int64)]
        digest.update(f"mesh {len(triangles)}\n".encode())
        digest.update(np.ascontiguousarray(triangles).tobytes())
    if matrix is not None:
        digest.update(b"matrix\n")
        digest.update(np.ascontiguousarray(np.asarray(matrix, dtype="<f8")).tobytes())
    return digest.hexdigest()


def picture_metadata(camera, *, input_path, meshes, matrix, size, views, background, thresholds=None):
    """The ``rotcli:*`` metadata of one picture (name -> text), ready for :func:`rotcli.ops.render.images.write_rgb`.

    Parameters
    ----------
    camera : dict
        :attr:`rotcli.ops.render.render.Picture.camera`.
    input_path : str or os.PathLike
    meshes : list of trimesh.Trimesh
    matrix : ndarray, shape (4, 4) or None
    size : (int, int)
    views : sequence of str
    background : sequence of 3 float
    thresholds : dict, optional
        :meth:`rotcli.ops.golden.compare.Thresholds` as a dict, for golden checks.
    """
    from pathlib import PurePath

    from rotcli import __version__
    from rotcli.ops.render import camera as camera_module
    from rotcli.ops.render.offscreen import gl_strings

    gl = gl_strings()
    fields = {
        "version": __version__,
        "gl_renderer": gl["renderer"],
        "gl_vendor": gl["vendor"],
        "gl_version": gl["version"],
        "input": PurePath(str(input_path)).name,
        "geometry_sha256": geometry_hash(meshes, matrix),
        "size": f"{int(size[0])}x{int(size[1])}",
        "views": ",".join(views),
        "camera": camera,
        "lighting": camera_module.LIGHTING,
        "background": "#" + "".join(f"{round(float(c) * 255):02x}" for c in background),
        "thresholds": thresholds,
    }
    return encode(fields)


def encode(fields):
    """``{field: value}`` -> ``{"rotcli:field": text}`` (JSON fields dumped; ``None`` values left out)."""
    out = {}
    for name, value in fields.items():
        if value is None:
            continue
        text = json.dumps(value, sort_keys=True) if name in JSON_FIELDS else str(value)
        out[PREFIX + name] = text
    return out


def decode(metadata):
    """``{"rotcli:field": text}`` (as :func:`rotcli.ops.render.images.read_metadata` gives) -> ``{field: value}``.

    JSON fields that do not parse are kept as text; names without the prefix are ignored.
    """
    fields = {}
    for name, text in metadata.items():
        if not name.startswith(PREFIX):
            continue
        field = name[len(PREFIX) :]
        value = text
        if field in JSON_FIELDS:
            try:
                value = json.loads(text)
            except ValueError:
                pass
        fields[field] = value
    return fields


def read(path):
    """The rotcli fields recorded in the image at ``path`` (``{}`` for none). Raises InputError if unreadable."""
    from rotcli.ops.render import images

    return decode(images.read_metadata(path))


def recorded_camera(fields, views):
    """The camera recorded in ``fields`` if it holds every view of ``views``, else ``None``."""
    camera = fields.get("camera")
    if not isinstance(camera, dict):
        return None
    try:
        known = camera["views"]
        if not all(view in known for view in views):
            return None
        float(camera["distance"]), float(camera["znear"]), float(camera["zfar"]), float(camera["yfov_degrees"])
        if len(camera["target"]) != 3:
            return None
    except (KeyError, TypeError, ValueError):
        return None
    return camera


def renderer_slug(renderer):
    """A file-name-safe form of a GL renderer string.

    ``llvmpipe (LLVM 15.0.6, 256 bits)`` gives ``llvmpipe-llvm-15-0-6-256-bits``:

    lower case ASCII letters, digits and single hyphens, at most 48 characters
    (cut at a hyphen), ``unknown`` for an empty string.
    """
    slug = re.sub(r"[^a-z0-9]+", "-", str(renderer).lower()).strip("-")
    if len(slug) > 48:
        slug = slug[:48].rsplit("-", 1)[0] if "-" in slug[:48] else slug[:48]
    return slug or "unknown"


def describe_lines(path, fields):
    """``render --describe`` text: the file, then one ``field: value`` line per recorded field."""
    if not fields:
        return [f"{path}: no rotcli provenance (not drawn by rotcli, or by a version before it was recorded)"]
    lines = [f"{path}:"]
    for name in [*FIELDS, *sorted(set(fields) - set(FIELDS))]:
        if name not in fields:
            continue
        value = fields[name]
        if name == "camera" and isinstance(value, dict):
            lines.append(
                f"  camera: {value.get('projection', '?')}, vertical field of view "
                f"{value.get('yfov_degrees')} deg, target {_vector(value.get('target'))}, "
                f"distance {value.get('distance')}, clip {value.get('znear')}..{value.get('zfar')}"
            )
            for view, pose in (value.get("views") or {}).items():
                lines.append(f"    {view}: eye {_vector(pose.get('eye'))}, up {_vector(pose.get('up'))}")
        elif isinstance(value, (dict, list)):
            lines.append(f"  {name}: {json.dumps(value, sort_keys=True)}")
        else:
            lines.append(f"  {name}: {value}")
    return lines


def _vector(values):
    try:
        return "(" + ", ".join(f"{float(v):.6g}" for v in values) + ")"
    except (TypeError, ValueError):
        return str(values)
