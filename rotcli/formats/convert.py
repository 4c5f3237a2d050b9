"""The trimesh path: every non-native input format and every cross-format run.

The input is loaded with ``trimesh.load_scene(..., process=False)`` (no vertex
merging, no normals recomputed; ``force="mesh"`` is avoided because it drops
vertex normals), the matrix is applied to the scene
(``Scene.apply_transform``: glTF outputs keep it as a root transform, flat
formats get it baked when trimesh flattens the scene) and the scene is exported
in the output format. What the output cannot hold is listed in
:attr:`RotatedFile.losses <rotcli.formats.RotatedFile>`, worked out from what
the loaded file actually contains.

Compressed glTF (Draco, meshopt) is refused before trimesh sees it: without a
decoder trimesh loads such meshes as all-zero vertices.

``trimesh`` is imported only inside functions: importing this module is cheap.
"""

import io
import json
import logging
import re
import struct
import warnings
from contextlib import contextmanager
from pathlib import PurePosixPath
from typing import Any

import numpy as np

from rotcli.errors import InputError, OutputError, RotcliWarning, UsageError

#: Output formats this path writes.
OUTPUT_FORMATS = ("stl", "obj", "ply", "off", "glb", "gltf", "3mf")

#: glTF extensions whose meshes trimesh cannot decode, with the compression name.
_COMPRESSION = {
    "KHR_draco_mesh_compression": "Draco",
    "EXT_meshopt_compression": "meshopt",
    "KHR_meshopt_compression": "meshopt",
}

#: What each output format can hold (beyond positions and triangles).
_CAN_HOLD = {
    "stl": set(),
    "off": set(),
    "ply": {"vertex normals", "texture coordinates (UVs)", "vertex colours"},
    "obj": {
        "vertex normals",
        "texture coordinates (UVs)",
        "materials",
        "textures",
        "vertex colours",
        "separate meshes",
    },
    "glb": {
        "vertex normals",
        "texture coordinates (UVs)",
        "materials",
        "textures",
        "vertex colours",
        "face colours",
        "node hierarchy",
        "separate meshes",
    },
}
_CAN_HOLD["gltf"] = _CAN_HOLD["glb"]
# trimesh writes a 3MF's meshes as objects and its nodes as components and build items, nothing else
_CAN_HOLD["3mf"] = {"separate meshes", "node hierarchy"}


def gltf_json(data):
    """The JSON of a ``.gltf`` or ``.glb`` file, or ``None`` when it does not parse.

    Parameters
    ----------
    data : bytes

    Returns
    -------
    dict or None
    """
    try:
        if data[:4] == b"glTF":
            if len(data) < 20:
                return None
            length, kind = struct.unpack_from("<II", data, 12)
            if kind != 0x4E4F534A or 20 + length > len(data):
                return None
            return json.loads(data[20 : 20 + length])
        return json.loads(data)
    except (ValueError, UnicodeDecodeError, RecursionError):
        return None


def compression(document):
    """Name of the mesh compression a glTF document uses, or ``None``.

    Looks at ``extensionsUsed``/``extensionsRequired``, primitive extensions and
    bufferView extensions.

    Parameters
    ----------
    document : dict
        Parsed glTF JSON.

    Returns
    -------
    (str, str) or None
        Compression name (``"Draco"``, ``"meshopt"``) and the extension.
    """
    names = set(document.get("extensionsUsed") or []) | set(document.get("extensionsRequired") or [])
    for mesh in document.get("meshes") or []:
        for primitive in mesh.get("primitives") or []:
            names |= set((primitive.get("extensions") or {}).keys())
    for view in document.get("bufferViews") or []:
        names |= set((view.get("extensions") or {}).keys())
    for extension, kind in _COMPRESSION.items():
        if extension in names:
            return kind, extension
    return None


def reject_compressed(source):
    """Raise :class:`InputError` for Draco/meshopt glTF input.

    Parameters
    ----------
    source : rotcli.formats.Source
    """
    if source.format not in ("gltf", "glb"):
        return
    document = gltf_json(source.data)
    found = compression(document) if isinstance(document, dict) else None
    if found:
        kind, extension = found
        raise InputError(
            f"{source.name}: is {kind}-compressed ({extension}); trimesh would load it as zeros;"
            " use --mode node with a glTF output"
        )


def validate(source, *, images_optional=False):
    """Run rotcli's own checks on an input before trimesh reads it.

    trimesh trusts much of what it reads: it crashes on node cycles and short
    ``v`` lines, indexes with out-of-range glTF indices, reads OBJ face ``0``
    as the last vertex, and whether it refuses URIs outside the asset's folder
    depends on its version. The native readers check sizes, URIs and the node
    tree against the bytes present, so every path that hands a file to trimesh
    (cross-format ``apply``, ``info``, ``--check``, ``render``) calls this
    first and reports the same one-line error as the lossless path.

    Parameters
    ----------
    source : rotcli.formats.Source
    images_optional : bool
        A glTF image whose file is missing is not an error (``render``).

    Returns
    -------
    rotcli.formats.gltf_document.Document or None
        The checked document of a glTF/GLB (``None`` for other formats).

    Raises
    ------
    InputError
        Empty file, or what the native reader of the format refuses.
    """
    if not source.data.strip():
        raise InputError(f"{source.name}: empty file")
    if source.format in ("gltf", "glb"):
        from rotcli.formats import gltf_accessors, gltf_document

        document = gltf_document.load(source, images_optional=images_optional)
        if compression(document.json) is None:
            gltf_accessors.check_data(document)
        return document
    if source.format == "obj":
        from rotcli.formats import obj

        _check_obj_faces(_utf8(source), len(obj.world_positions(source)))
    return None


_OBJ_FACE = re.compile(rb"(?m)^[ \t]*f[ \t]+([^\r\n#]*)")
_AFTER_SLASH = re.compile(rb"/[^ ]*")


def _check_obj_faces(source, vertices):
    """Every ``f`` corner names an existing vertex (1..n, or -n..-1 counted back)."""
    text = b" ".join(_OBJ_FACE.findall(source.data)).replace(b"\t", b" ")
    firsts = _AFTER_SLASH.sub(b"", text)  # each corner up to its first "/"
    expected = len(firsts.split())
    if not expected:
        return
    try:
        numbers = np.fromstring(firsts, dtype=np.int64, sep=" ")
    except ValueError:
        numbers = None
    if numbers is None or len(numbers) != expected:
        raise InputError(f"{source.name}: malformed OBJ: a face refers to a vertex by something other than a number")
    bad = (numbers == 0) | (numbers > vertices) | (numbers < -vertices)
    if bad.any():
        raise InputError(
            f"{source.name}: malformed OBJ: a face refers to vertex {int(numbers[bad][0])}, "
            f"but the file has {vertices} vertices"
        )


def require_finite(name, arrays):
    """Raise :class:`InputError` unless every array holds only finite numbers."""
    for values in arrays:
        if not np.isfinite(np.asarray(values, dtype=np.float64)).all():
            raise InputError(f"{name}: vertex coordinates are not all finite (NaN or infinity)")


class _Collect(logging.Handler):
    """Keeps the messages trimesh logs while loading (it logs instead of raising)."""

    def __init__(self):
        super().__init__(logging.WARNING)
        self.messages = []

    def emit(self, record):
        lines = record.getMessage().strip().splitlines()
        if lines:
            self.messages.append(lines[0])


@contextmanager
def _quiet_trimesh(name):
    """Route trimesh's log output to one-line :class:`RotcliWarning`\\ s."""
    logger = logging.getLogger("trimesh")
    handler = _Collect()
    old_propagate, old_level = logger.propagate, logger.level
    logger.addHandler(handler)
    logger.propagate = False
    logger.setLevel(logging.WARNING)
    try:
        yield
    finally:
        logger.removeHandler(handler)
        logger.propagate, logger.level = old_propagate, old_level
        for message in dict.fromkeys(handler.messages):
            warnings.warn(f"{name}: trimesh: {message}", RotcliWarning, stacklevel=3)


def load_scene(source):
    """Load any input with trimesh as a scene, never merging vertices.

    Parameters
    ----------
    source : rotcli.formats.Source

    Returns
    -------
    trimesh.Scene

    Raises
    ------
    InputError
        Compressed glTF, or trimesh cannot load the file.
    """
    import trimesh
    from trimesh.resolvers import FilePathResolver

    from rotcli.formats.gltf_resolver import GltfResolver

    source = _utf8(source)
    reject_compressed(source)
    validate(source)
    if source.format == "stl":
        scene = _stl_scene(source)
        require_finite(source.name, [g.vertices for g in scene.geometry.values()])
        return scene
    if source.format == "3mf":
        _require_lxml(InputError, f"{source.name}: cannot read 3MF")
    # glTF URIs are decoded as the native reader does; OBJ's mtllib/map names are plain file names
    gltf = source.format in ("gltf", "glb")
    resolver = (GltfResolver if gltf else FilePathResolver)(str(source.base_dir))
    with _quiet_trimesh(source.name):
        try:
            scene = trimesh.load_scene(
                file_obj=io.BytesIO(source.data), file_type=source.format, resolver=resolver, process=False
            )
        except Exception as exc:  # trimesh raises anything from KeyError to struct.error
            text = str(exc).strip().splitlines()
            detail = text[0] if text else type(exc).__name__
            raise InputError(f"{source.name}: cannot load as {source.format.upper()}: {detail}") from None
    require_finite(source.name, [g.vertices for g in scene.geometry.values() if hasattr(g, "vertices")])
    return scene


def _require_lxml(error, what):
    """Raise ``error`` saying what needs lxml when it is missing (trimesh's 3MF code then fails with a NameError)."""
    import importlib

    try:
        importlib.import_module("lxml.etree")
    except ImportError as exc:
        raise error(f"{what}: trimesh's 3MF reader and writer need lxml, which cannot be imported ({exc})") from None


def _utf8(source):
    """An OBJ re-encoded as UTF-8 without a byte-order mark, the only text trimesh reads; other sources as they are."""
    if source.format != "obj":
        return source
    from rotcli.formats.obj_text import utf8_source

    return utf8_source(source)


def _stl_scene(source):
    """An STL as a one-mesh scene, read by rotcli's own reader.

    trimesh misreads binary STL whose header starts with ``solid`` when a few
    trailing bytes follow, and merges vertices of ASCII files; the native
    reader has neither problem. The attribute words and the number of solids
    are kept in ``mesh.metadata`` for :func:`_present`.
    """
    import trimesh

    from rotcli.formats import stl

    triangles, attributes, solids = stl.read_facets(source)
    count = len(triangles)
    mesh = trimesh.Trimesh(
        vertices=triangles.reshape(-1, 3),
        faces=np.arange(3 * count, dtype=np.int64).reshape(count, 3),
        process=False,
        # two spaces (0x2020) in every word is filler some exporters write, not colour
        metadata={"stl_attributes": bool(attributes.any() and (attributes != 0x2020).any()), "stl_solids": solids},
    )
    name = source.path.stem if source.path is not None else "stl"
    named: dict[str, Any] = {name: mesh}
    return trimesh.Scene(named)


def _flat_meshes(scene):
    """The scene's geometry in world space (node transforms applied), one item per instance."""
    return [g for g in scene.dump() if hasattr(g, "vertices")]


def world_positions(source):
    """World positions (:mod:`rotcli.formats` interface) of any input trimesh can load, node transforms applied."""
    meshes = _flat_meshes(load_scene(source))
    if not meshes:
        return np.zeros((0, 3))
    return np.concatenate([np.asarray(g.vertices, dtype=np.float64) for g in meshes])


def _present(scene, source):
    """What the loaded input holds that an output format might not carry.

    Returns
    -------
    list of str
        Feature names as used in :data:`_CAN_HOLD` and free-form ones.
    """
    import trimesh

    found = []
    meshes = list(scene.geometry.values())
    triangles = [g for g in meshes if isinstance(g, trimesh.Trimesh)]
    if any("vertex_normals" in g._cache for g in triangles):
        found.append("vertex normals")
    visuals = [g.visual for g in triangles if g.visual is not None]
    if any(v.kind == "texture" and getattr(v, "uv", None) is not None for v in visuals):
        found.append("texture coordinates (UVs)")
    materials = [getattr(v, "material", None) for v in visuals if v.kind == "texture"]
    # PLY/STL/OFF cannot name materials: a material there is trimesh's stand-in for a UV texture
    if source.format == "obj":
        has_materials = any(name.lower().endswith(".mtl") for name in _obj_companions(source))
    else:
        has_materials = source.format in ("gltf", "glb", "3mf", "dae") and any(m is not None for m in materials)
    if has_materials:
        found.append("materials")
    if _has_textures(source, materials):
        found.append("textures")
    if any(v.kind == "vertex" for v in visuals):
        found.append("vertex colours")
    if any(v.kind == "face" for v in visuals):
        found.append("face colours")
    if len(scene.graph.nodes_geometry) > 1:
        found.append("separate meshes")
    if len(triangles) < len(meshes):
        found.append("point/line geometry (trimesh loads it without faces)")
    found.extend(_format_features(source))
    for mesh in triangles:
        if mesh.metadata.get("stl_attributes"):
            found.append("STL facet attribute words (colours in some dialects)")
        if mesh.metadata.get("stl_solids", 1) > 1:
            found.append(f"separate STL solids ({mesh.metadata['stl_solids']}, merged into one mesh)")
    if source.format == "ply" and "vertex colours" not in found:
        header = source.data[: source.data.find(b"end_header")]
        if re.search(rb"property\s+\w+\s+(?:red|r)\b", header):
            found.append("vertex colours (trimesh keeps only the UV texture)")
    return found


def _obj_companions(source):
    """The ``.mtl`` files and textures an OBJ names that exist (relative paths)."""
    from rotcli.formats.obj_materials import companions

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RotcliWarning)  # trimesh reports missing files itself
        mtllibs = [(0, m[1]) for m in re.finditer(rb"(?m)^[ \t]*mtllib[ \t]+(.+?)[ \t\r]*$", source.data)]
        return companions(source, mtllibs)


def _has_textures(source, materials):
    """Whether the input really has texture images.

    trimesh gives UV-mapped meshes without a texture a 2x2 stand-in image, so
    the file itself is asked where it can be.
    """
    if source.format == "ply":
        header = source.data[: source.data.find(b"end_header")]
        named = re.search(rb"(?m)^comment\s+TextureFile\s+(.+?)\s*$", header)
        return named is not None and (source.base_dir / named[1].decode("utf-8", "replace")).is_file()
    if source.format == "obj":
        return any(not name.lower().endswith(".mtl") for name in _obj_companions(source))
    if source.format in ("gltf", "glb"):
        return bool((gltf_json(source.data) or {}).get("images"))
    return any(
        getattr(m, "image", None) is not None or getattr(m, "baseColorTexture", None) is not None for m in materials
    )


def _format_features(source):
    """Features visible only in the input file itself (trimesh drops them on load)."""
    found = []
    if source.format == "obj":
        text = source.data
        if re.search(rb"(?m)^[ \t]*[og][ \t]+\S", text):
            found.append("OBJ object/group names (o/g)")
        if re.search(rb"(?m)^[ \t]*s[ \t]+(?!off\b|0\b)\S", text):
            found.append("OBJ smoothing groups (s)")
        if re.search(rb"(?m)^[ \t]*l[ \t]", text):
            found.append("OBJ line elements (l)")
        if re.search(rb"(?m)^[ \t]*f(?:[ \t]+\S+){4,}", text):
            found.append("polygon faces (triangulated)")
    elif source.format in ("gltf", "glb"):
        document = gltf_json(source.data) or {}
        for key, label in (("animations", "animations"), ("skins", "skins"), ("cameras", "cameras")):
            if document.get(key):
                found.append(f"{label} ({len(document[key])})")
        if any(p.get("targets") for m in document.get("meshes") or [] for p in m.get("primitives") or []):
            found.append("morph targets")
        if any(
            "TANGENT" in (p.get("attributes") or {})
            for m in document.get("meshes") or []
            for p in m.get("primitives") or []
        ):
            found.append("tangents")
        if document.get("extensionsUsed"):
            found.append("glTF extensions: " + ", ".join(sorted(document["extensionsUsed"])))
        if any(n.get("children") for n in document.get("nodes") or []) or len(document.get("nodes") or []) > 1:
            found.append("node hierarchy")
    return found


def losses_for(present, to_format):
    """Which of the present features the output format cannot hold.

    Parameters
    ----------
    present : list of str
    to_format : str

    Returns
    -------
    list of str
    """
    keeps = _CAN_HOLD[to_format]
    lost = []
    for feature in present:
        if feature in keeps:
            continue
        if feature == "separate meshes":
            lost.append("separate meshes (merged into one)")
        else:
            lost.append(feature)
    return lost


def _stem(output_name):
    name = PurePosixPath(str(output_name).replace("\\", "/")).name
    return PurePosixPath(name).stem if name not in ("", "-") else "rotcli"


def _export(scene, to_format, output_name):
    """Export a scene: the main bytes and new companion files by relative path."""
    import trimesh

    if to_format == "glb":
        return trimesh.exchange.gltf.export_glb(scene), {}
    if to_format == "gltf":
        files = trimesh.exchange.gltf.export_gltf(scene, merge_buffers=True)
        document = json.loads(files.pop("model.gltf"))
        renamed = {}
        buffers = [b for b in document.get("buffers", []) if b.get("uri") in files]
        for number, buffer in enumerate(buffers):
            new = f"{_stem(output_name)}.bin" if len(buffers) == 1 else f"{_stem(output_name)}_{number}.bin"
            renamed[new] = files[buffer["uri"]]
            buffer["uri"] = new
        return json.dumps(document, indent=2, sort_keys=True).encode(), renamed
    if to_format == "obj":
        stem = _stem(output_name)
        text, textures = trimesh.exchange.obj.export_obj(scene, return_texture=True, mtl_name=f"{stem}.mtl")
        files = {}
        mtl = textures.pop(f"{stem}.mtl", None)
        for old, data in textures.items():
            new = f"{stem}_{old}"
            files[new] = data
            if mtl is not None:
                reference = rb"(?m)(\s)" + re.escape(old.encode()) + rb"(\s*)$"
                mtl = re.sub(reference, rb"\g<1>" + new.encode() + rb"\g<2>", mtl)
        if mtl is not None:
            files[f"{stem}.mtl"] = mtl
        return text.encode(), files
    if to_format == "3mf":
        _require_lxml(OutputError, "cannot write 3MF")
        return _stable_3mf(trimesh.exchange.threemf.export_3MF(scene)), {}
    meshes = [g for g in _flat_meshes(scene) if isinstance(g, trimesh.Trimesh)]
    mesh = trimesh.util.concatenate(meshes) if len(meshes) > 1 else meshes[0]
    if to_format == "stl":
        return trimesh.exchange.stl.export_stl(mesh), {}
    if to_format == "ply":
        return trimesh.exchange.ply.export_ply(mesh, encoding="binary"), {}
    return trimesh.exchange.off.export_off(mesh).encode(), {}


_UUID = re.compile(rb'(UUID=")[0-9a-fA-F-]{36}(")')


def _stable_3mf(data):
    """trimesh's 3MF with the same bytes on every run: its random ``p:UUID`` values derived from the content.

    The UUIDs (3MF production extension) become name-based UUIDs of the model
    with its UUIDs blanked and their position, so a file keeps its identifiers
    from run to run and two different files do not share them.
    """
    import hashlib
    import uuid
    import zipfile

    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        entries = [(info, archive.read(info)) for info in archive.infolist()]
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as archive:
        for info, original in entries:
            content = original
            if info.filename.endswith(".model"):
                digest = hashlib.sha256(_UUID.sub(rb"\g<1>\g<2>", content)).hexdigest()
                numbers = iter(range(1, len(content)))

                def stable_uuid(m, digest=digest, numbers=numbers):
                    return (
                        m[1]
                        + str(uuid.uuid5(uuid.NAMESPACE_URL, f"rotcli:3mf:{digest}:{next(numbers)}")).encode()
                        + m[2]
                    )

                content = _UUID.sub(stable_uuid, content)
            stable = zipfile.ZipInfo(info.filename, date_time=(1980, 1, 1, 0, 0, 0))
            stable.compress_type, stable.external_attr = info.compress_type, info.external_attr
            archive.writestr(stable, content)
    return out.getvalue()


def convert(source, matrix, *, to_format, output_name):
    """Rotate a file through trimesh and write it in ``to_format``.

    Parameters
    ----------
    source : rotcli.formats.Source
    matrix : ndarray, shape (4, 4), float64
        Rigid transform, column vectors (``p' = M @ p``).
    to_format : str
        One of :data:`OUTPUT_FORMATS`.
    output_name : str
        File name of the main output (``"-"`` for stdout); new companion files
        (``.bin``, ``.mtl``, textures) are named after its stem.

    Returns
    -------
    rotcli.formats.RotatedFile
        ``files`` holds the new companions, ``losses`` what the output lacks.

    Raises
    ------
    InputError
        Unloadable or compressed input, or no triangle mesh in it.
    UsageError
        An output format trimesh cannot write.
    """
    import trimesh

    from rotcli.formats import RotatedFile

    if to_format not in OUTPUT_FORMATS:
        raise UsageError(f"{output_name}: cannot write {to_format!r} output (can: {', '.join(OUTPUT_FORMATS)})")
    source = _utf8(source)
    scene = load_scene(source)
    triangles = [g for g in scene.geometry.values() if isinstance(g, trimesh.Trimesh)]
    # trimesh writes an empty mesh as an OBJ with bare "v"/"f" lines that nothing can read back.
    if not any(len(g.faces) for g in triangles):
        raise InputError(f"{source.name}: no triangle mesh to convert")
    present = _present(scene, source)
    scene.apply_transform(np.asarray(matrix, dtype=np.float64))
    with _quiet_trimesh(source.name):
        data, files = _export(scene, to_format, output_name)
    flat = [g for g in _flat_meshes(scene) if isinstance(g, trimesh.Trimesh)]
    counts = {
        "vertices": int(sum(len(g.vertices) for g in flat)),
        "faces": int(sum(len(g.faces) for g in flat)),
    }
    return RotatedFile(data=data, files=files, counts=counts, losses=losses_for(present, to_format))
