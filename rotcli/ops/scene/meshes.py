"""Read any supported mesh file into world-space triangle meshes, through rotcli's own readers or trimesh.

This is the *independent* reader used by ``rotcli info`` and ``apply --check``:
it shares no code with the native writers in :mod:`rotcli.formats`, so a
writer bug cannot hide itself by being read back the same wrong way.

- glTF/GLB: read from the accessors by :mod:`rotcli.ops.scene.gltf_scene`
  (no trimesh): one :class:`WorldMesh` per placement of a triangle primitive
  in the default scene, named and ordered as trimesh's loader did.
- OBJ, PLY, …: ``trimesh.load_scene(..., process=False)``; one
  :class:`WorldMesh` per instance of a triangle geometry in the scene graph
  (an OBJ object), in the graph's order, with the node's world transform
  applied here (never ``force='mesh'``, which drops normals, and nothing that
  makes trimesh recompute normals).
- Plain OBJ files (``v``/``vn``/``vt``/``f`` lines only, the form big scans
  take) are read in pieces by :mod:`rotcli.ops.scene.plain_obj`, with the result
  trimesh would give and a fraction of its memory; every other OBJ goes
  through trimesh.
- STL: encoding decided by the size rule (``84 + 50·n == size``, a few
  trailing bytes tolerated, a ``solid`` header does not make a file ASCII);
  binary read with numpy a piece of records at a time (trimesh reads a binary
  STL with trailing bytes as empty); a plain ASCII STL (the form exporters write) in pieces by
  :mod:`rotcli.ops.scene.plain_stl`, any other through trimesh's parser. One mesh per ``solid``; the triangle
  soup is welded by exactly coincident positions so that topology (closed,
  genus) can be measured.
- Draco / meshopt compressed and quantized glTF is first rewritten as plain glTF
  by :mod:`rotcli.formats.gltf_decode`. Where a decoder is missing,
  :attr:`LoadedFile.undecoded` names the primitives, :attr:`LoadedFile.compressed`
  the extensions, and :attr:`LoadedFile.meshes` is empty.

Positions are float64 (file values, float32 or text, converted exactly, then
the world transform applied in float64).
"""

import logging
import os
import re
import stat
import struct
from contextlib import contextmanager
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path

import numpy as np

from rotcli.errors import InputError
from rotcli.formats import format_from_name, gltf_decode, read_source
from rotcli.formats.convert import require_finite, validate
from rotcli.ops.scene import gltf_scene, plain_obj, plain_stl
from rotcli.ops.scene.weld import PieceWelder, weld

#: glTF extensions whose geometry trimesh cannot decode here.
COMPRESSION_EXTENSIONS = ("KHR_draco_mesh_compression", "EXT_meshopt_compression", "KHR_meshopt_compression")

_STL_RECORD = np.dtype([("normal", "<f4", (3,)), ("corners", "<f4", (3, 3)), ("attribute", "<u2")])
_GLB_MAGIC = b"glTF"

# An OBJ face line naming fewer than three vertices ("f 1 2"): trimesh drops it silently.
_SHORT_OBJ_FACE = re.compile(rb"^[ \t]*f(?:[ \t]+[^ \t\r\n#]+){0,2}[ \t]*(?:#[^\r\n]*)?\r?$", re.M)


@dataclass
class WorldMesh:
    """One triangle mesh instance in world space.

    Attributes
    ----------
    name : str
        The geometry's name (glTF mesh/primitive, OBJ object, STL solid).
    node : str or None
        The scene-graph node placing it (``None`` for STL).
    vertices : ndarray, shape (n, 3), float64
        World-space positions.
    faces : ndarray, shape (m, 3), int
        Triangles as indices into ``vertices``, counter-clockwise seen from
        outside (flipped here when the node transform mirrors); int64, or
        int32 from the plain-OBJ reader.
    welded : bool
        Exactly coincident vertices are already merged (STL, and a mesh
        after :meth:`weld_faces`).
    vertex_map : ndarray, shape (n,), int, or None
        Set where the file was read with ``load(..., welded=True)`` (a plain
        OBJ): ``vertices`` are then the distinct positions, stored vertex
        ``i`` is ``vertices[vertex_map[i]]`` and ``faces`` index the stored
        vertices, so that what is held is the distinct points, one index a
        stored vertex and the faces (not 24 bytes a stored vertex).
    stored_vertices : int or None
        The stored vertex count once :meth:`weld_faces` has dropped the map.
    """

    name: str
    node: str | None
    vertices: np.ndarray
    faces: np.ndarray
    welded: bool = False
    vertex_map: np.ndarray | None = None
    stored_vertices: int | None = None

    @property
    def vertex_count(self):
        """Vertices as stored (for an STL, which stores none, its distinct corners)."""
        if self.vertex_map is not None:
            return len(self.vertex_map)
        return len(self.vertices) if self.stored_vertices is None else self.stored_vertices

    def weld_faces(self, piece=1 << 20):
        """Renumber :attr:`faces` in place into the distinct :attr:`vertices` and drop :attr:`vertex_map`.

        Afterwards the mesh is :attr:`welded` (what :func:`rotcli.ops.scene.weld.weld`
        of the stored vertices gives); a mesh without a map is left as it is.
        """
        if self.vertex_map is None:
            return
        for start in range(0, len(self.faces), piece):
            self.faces[start : start + piece] = self.vertex_map[self.faces[start : start + piece]]
        self.stored_vertices, self.vertex_map, self.welded = len(self.vertex_map), None, True


@dataclass
class LoadedFile:
    """A mesh file as :func:`load` read it.

    Attributes
    ----------
    name : str
        The path, for messages.
    format : str
        Format name (``stl``, ``obj``, ``gltf``, ``glb``, ``ply``, …).
    encoding : str or None
        ``binary``/``ascii`` (STL, PLY), ``ascii`` or ``utf-16-le``/``utf-16-be`` (OBJ), ``json`` (.gltf),
        ``binary`` (GLB); ``None`` when not known.
    meshes : list of WorldMesh
        Triangle mesh instances, in the file's scene order.
    gltf : dict or None
        The glTF JSON document (glTF/GLB only).
    compressed : tuple of str
        Compression extensions used by a glTF (geometry then not decoded).
    data : bytes
        The main file's bytes (an OBJ's text in UTF-8, without a byte-order mark); for a
        glTF only when it has TANGENT attributes or Draco streams, which ``--check`` reads
        again, else empty.
    undecoded : list of str
        glTF primitives whose geometry could not be decoded, each with the reason
        (a missing decoder); then ``meshes`` is empty and ``compressed`` is set.
    """

    name: str
    format: str
    encoding: str | None
    meshes: list = field(default_factory=list)
    gltf: dict | None = None
    compressed: tuple = ()
    data: bytes = b""
    undecoded: list = field(default_factory=list)


def load(path, fmt=None, *, welded=False):
    """Read a mesh file into world-space triangle meshes.

    Parameters
    ----------
    path : str or os.PathLike
        The file (companions such as ``.bin``, ``.mtl`` resolve beside it).
    fmt : str, optional
        Format name overriding the extension.
    welded : bool, optional
        A plain OBJ's coincident vertices are merged as it is read, so that
        only its distinct points are held (:attr:`WorldMesh.vertex_map`;
        ``info`` and ``apply --check`` of big scans); other formats are read
        as without it.

    Returns
    -------
    LoadedFile

    Raises
    ------
    InputError
        Missing, unreadable, malformed or unsupported input; one line naming
        the file.
    """
    loaded = (
        _load_plain_obj(path, fmt, welded)
        or _load_binary_stl(path, fmt)
        or _load_plain_ascii_stl(path, fmt)
        or _load(read_source(path, fmt))
    )
    require_finite(loaded.name, [m.vertices for m in loaded.meshes])
    return loaded


def _load_plain_obj(path, fmt, welded):
    # A plain OBJ (the form big scans take) is read in pieces without trimesh, with the
    # same result; any other file, or a plain one with a flaw, goes the general way.
    if not plain_obj.is_candidate(path, fmt):
        return None
    found = plain_obj.read_plain_obj(path, welded=welded)
    if found is None:
        return None
    label = Path(path).name
    if welded:
        points, numbers, faces = found
        mesh = WorldMesh(label, label, points, faces, vertex_map=numbers)
    else:
        mesh = WorldMesh(label, label, *found)
    return LoadedFile(str(path), "obj", "ascii", [mesh])


def _load_binary_stl(path, fmt, piece=1 << 18):
    # A binary STL file is read a piece of records at a time, each piece's corners welded as
    # read (float32 as stored: only the distinct positions become float64, in _stl_meshes),
    # without holding its bytes (50 per facet) or all its corners; anything else goes the general way.
    try:
        if str(path) == "-" or format_from_name(fmt if fmt is not None else Path(path).name) != "stl":
            return None
    except InputError:
        return None  # the general reader says what is wrong with the name
    welder = PieceWelder()
    try:
        with open(path, "rb") as handle:
            size = os.fstat(handle.fileno()).st_size
            header = handle.read(84)
            if len(header) < 84 or not stat.S_ISREG(os.fstat(handle.fileno()).st_mode):
                return None
            count = struct.unpack_from("<I", header, 80)[0]
            if not 84 + 50 * count <= size < 84 + 50 * count + 50:
                return None
            for start in range(0, count, piece):
                records = np.fromfile(handle, dtype=_STL_RECORD, count=min(piece, count - start))
                if len(records) != min(piece, count - start):
                    return None  # shorter than it was a moment ago: let the general reader say so
                with np.errstate(invalid="ignore"):  # signalling NaNs; refused by require_finite after loading
                    welder.add(records["corners"].reshape(-1, 3))
    except OSError:
        return None
    points, triangles = welder.result()
    return LoadedFile(str(path), "stl", "binary", _stl_meshes([("", points, triangles)]))


def _load_plain_ascii_stl(path, fmt):
    # A plain ASCII STL (the form exporters write) is read in pieces without trimesh, with the
    # same result; any other file, or a plain one with a flaw, goes the general way.
    try:
        if str(path) == "-" or format_from_name(fmt if fmt is not None else Path(path).name) != "stl":
            return None
        if not os.path.isfile(path):
            return None
        size = os.path.getsize(path)
        with open(path, "rb") as handle:
            header = handle.read(84)
    except (InputError, OSError):
        return None  # the general reader says what is wrong
    if len(header) == 84:
        count = struct.unpack_from("<I", header, 80)[0]
        if 84 + 50 * count <= size < 84 + 50 * count + 50:
            return None  # binary by the size rule
    solids = plain_stl.read_plain_ascii_stl(path)
    if solids is None:
        return None
    return LoadedFile(str(path), "stl", "ascii", _stl_meshes(solids))


def _load(source):
    name, data = source.name, source.data
    if not data.strip():
        raise InputError(f"{name}: empty file")
    if source.format == "stl":
        encoding = stl_encoding(data, name)
        meshes = _load_stl(source, encoding)
        return LoadedFile(name, "stl", encoding, meshes, data=data)
    if source.format in ("gltf", "glb"):
        doc = validate(source)
        document = doc.json
        encoding = "binary" if data[:4] == _GLB_MAGIC else "json"
        used = {str(e) for key in ("extensionsUsed", "extensionsRequired") for e in _list(document.get(key))}
        compressed = tuple(ext for ext in COMPRESSION_EXTENSIONS if ext in used)
        undecoded = []
        if gltf_decode.needs_decoding(document):
            try:
                meshes = _load_gltf(decoded_source(source))
                compressed = ()
            except gltf_decode.Undecoded as exc:
                meshes, undecoded = [], exc.primitives
                compressed = compressed or (gltf_decode.QUANTIZATION,)
        else:
            meshes = [] if compressed else _load_gltf(source, doc)
        # The bytes stay only where --check reads them again (its TANGENT reader, the Draco streams'
        # stated steps): a big GLB's buffers are not held beside its arrays.
        rereads = gltf_scene.has_tangents(document) or "KHR_draco_mesh_compression" in used
        kept = data if rereads else b""
        return LoadedFile(name, source.format, encoding, meshes, document, compressed, kept, undecoded)
    if source.format == "obj":
        from rotcli.formats.obj_text import text_encoding, utf8_source

        encoding = text_encoding(data[:4], name)[1] or "ascii"
        text = utf8_source(source)  # trimesh reads UTF-8 without a byte-order mark only
        short = _SHORT_OBJ_FACE.search(text.data)
        if short is not None:
            line = text.data.count(b"\n", 0, short.start()) + 1
            raise InputError(f"{name}: malformed OBJ: line {line}: a face needs at least 3 vertices")
        validate(text)
        meshes = _load_trimesh(text, from_bytes=text is not source)
        return LoadedFile(name, "obj", encoding, meshes, data=text.data)
    encoding = _ply_encoding(data) if source.format == "ply" else None
    return LoadedFile(name, source.format, encoding, _load_trimesh(source), data=data)


def stl_encoding(data, name="<stl>"):
    """``"binary"`` or ``"ascii"`` for STL bytes, by the size rule.

    A file is binary when ``84 + 50·n`` bytes (``n`` = the facet count at
    offset 80) fit in it with fewer than 50 bytes left over, whatever its
    header says; otherwise it is ASCII when it starts with ``solid``.

    Raises
    ------
    InputError
        Neither (e.g. a truncated binary file).
    """
    size = len(data)
    if size >= 84:
        count = struct.unpack_from("<I", data, 80)[0]
        needed = 84 + 50 * count
        if needed <= size < needed + 50:
            return "binary"
    if data.lstrip()[:5].lower() == b"solid":
        return "ascii"
    if size < 84:
        raise InputError(f"{name}: not an STL file: {size} bytes, shorter than a binary STL header")
    raise InputError(
        f"{name}: malformed binary STL: header says {count} facets ({needed} bytes) but the file has {size} bytes"
    )


def read_stl_binary(data):
    """Corner positions of a binary STL, read with numpy.

    Parameters
    ----------
    data : bytes
        The whole file (trailing bytes after the last record are ignored).

    Returns
    -------
    ndarray, shape (n, 3, 3), float32
        ``[facet, corner, xyz]``.
    """
    count = struct.unpack_from("<I", data, 80)[0]
    records = np.frombuffer(data, dtype=_STL_RECORD, count=count, offset=84)
    return records["corners"]


def all_positions(meshes):
    """World-space positions of all meshes stacked, shape (n, 3) float64 (read-only use).

    A single mesh's own array is returned, not a copy (a big scan's 24 bytes a vertex).
    """
    if not meshes:
        return np.zeros((0, 3))
    if len(meshes) == 1:
        return np.asarray(meshes[0].vertices).reshape(-1, 3)
    return np.concatenate([m.vertices for m in meshes]).reshape(-1, 3)


def read_gltf_json(data, name="<gltf>", fmt=None):
    """The JSON document of a ``.gltf`` or ``.glb`` file (``fmt``: by default from ``name``).

    Parsed by :func:`rotcli.formats.gltf_document.read_json`, so a malformed
    file gets the words ``apply`` gives it.

    Raises
    ------
    InputError
        Malformed GLB container or JSON.
    """
    from rotcli.formats.gltf_document import read_json

    return read_json(data, name, fmt)


def _load_stl(source, encoding):
    if encoding == "binary":
        corners = read_stl_binary(source.data).reshape(-1, 3)  # float32: _stl_meshes widens after welding
        solids = [("", corners, None)]
    else:
        solids = _read_stl_ascii(source)
    return _stl_meshes(solids)


def _stl_meshes(solids):
    """Welded float64 meshes of ``(name, points (n, 3), triangles (k, 3) or None)`` solids (empty ones left out).

    ``points[triangles]`` are the facets' corners (``triangles`` ``None``: ``points`` are the
    corners themselves, three a facet). float32 points (binary STL) are welded as read: float64
    holds every float32 exactly, so the groups are the same, and only the distinct positions are widened.
    """
    meshes = []
    while solids:
        solid_name, points, faces = solids.pop(0)
        if len(points) == 0:
            continue
        if faces is None:
            faces = np.arange(len(points), dtype=np.int32 if len(points) < 2**31 else np.int64).reshape(-1, 3)
        with np.errstate(invalid="ignore"):  # signalling NaNs; refused by require_finite after loading
            vertices, faces = weld(points, faces)
            del points
            vertices = vertices.astype(np.float64, copy=False)
        meshes.append(WorldMesh(solid_name, None, vertices, faces, welded=True))
    return meshes


def _read_stl_ascii(source):
    from trimesh.exchange.stl import load_stl_ascii

    from rotcli.formats import stl

    # rotcli's grammar decides what is an ASCII STL, with apply's messages (trimesh 4.0 reads a
    # solid without "endsolid" that later versions refuse); trimesh then reads the numbers, independently.
    stl.world_positions(source)
    data, name = source.data, source.name
    try:
        with _quiet_trimesh():
            loaded = load_stl_ascii(BytesIO(data))
    except Exception as exc:
        raise InputError(f"{name}: malformed ASCII STL: {_one_line(exc)}") from None
    if "geometry" in loaded:
        parts = loaded["geometry"]
    else:  # trimesh 4.0 gives a lone solid no "metadata"
        parts = {loaded.get("metadata", {}).get("name", ""): loaded}
    if not parts and re.search(rb"(?i)\bvertex\b", data):
        raise InputError(f"{name}: malformed ASCII STL: facets outside a complete 'solid … endsolid' block")
    solids = []
    for solid_name, part in parts.items():
        corners = np.asarray(part["vertices"], dtype=np.float64).reshape(-1, 3)
        solids.append((str(part.get("metadata", {}).get("name", solid_name)), corners, None))
    return solids


def _load_gltf(source, doc=None):
    # The native reader (gltf_scene), with skinned and GPU-instanced nodes posed as viewers draw them.
    from rotcli.formats.gltf import node_instances, skinned_primitives
    from rotcli.formats.gltf_instancing import EXTENSION

    if doc is None:
        doc = validate(source)
    skinned = skinned_primitives(source) if doc.items("skins") else {}
    instanced = node_instances(source) if EXTENSION in _list(doc.json.get("extensionsUsed")) else {}
    return [WorldMesh(*placed) for placed in gltf_scene.world_meshes(doc, skinned, instanced)]


def _load_trimesh(source, from_bytes=False):
    # OBJ, PLY and the other formats trimesh reads (glTF has its own reader, gltf_scene).
    import trimesh

    try:
        with _quiet_trimesh():
            scene = trimesh.load_scene(**trimesh_file(source, from_bytes), file_type=source.format, process=False)
    except Exception as exc:
        raise InputError(f"{source.name}: cannot read {source.format.upper()}: {_one_line(exc)}") from None
    meshes = []
    for node in scene.graph.nodes_geometry:
        transform, geometry_name = scene.graph[node]
        geometry = scene.geometry.get(geometry_name)
        if not isinstance(geometry, trimesh.Trimesh):
            continue
        vertices = np.asarray(geometry.vertices, dtype=np.float64).reshape(-1, 3)
        faces = np.asarray(geometry.faces, dtype=np.int64).reshape(-1, 3)
        if len(faces) == 0:
            continue
        t = np.asarray(transform, dtype=np.float64)
        # A mirroring node turns the front faces inside out: restore outward winding.
        kept = faces[:, [0, 2, 1]] if np.linalg.det(t[:3, :3]) < 0 else faces
        meshes.append(WorldMesh(str(geometry_name), _node_name(scene, node), vertices @ t[:3, :3].T + t[:3, 3], kept))
    return meshes


def decoded_source(source):
    """A glTF/GLB :class:`~rotcli.formats.Source` as plain GLB bytes (see :mod:`rotcli.formats.gltf_decode`).

    Raises
    ------
    rotcli.formats.gltf_decode.Undecoded
        A primitive needs a decoder that is missing.
    InputError
        Malformed input or a compressed stream that does not decode.
    """
    from rotcli.formats import Source, gltf_document

    glb = gltf_decode.plain_glb(gltf_document.load(source))
    return Source(glb, source.path, "glb")


def trimesh_file(source, from_bytes=False, resolver=None):
    """Where ``trimesh.load_scene`` reads a :class:`~rotcli.formats.Source` from, as keyword arguments.

    Parameters
    ----------
    source : rotcli.formats.Source
    from_bytes : bool
        ``source.data`` is not what the file holds (an OBJ re-encoded by
        :func:`rotcli.formats.obj_text.utf8_source`): read the bytes, resolving
        companions beside the file. Standard input is always read from its bytes.
    resolver : trimesh.resolvers.Resolver, optional
        The resolver to use (else trimesh's, or the file's folder for ``from_bytes``).
    """
    from trimesh.resolvers import FilePathResolver

    if source.path is None:
        return {"file_obj": BytesIO(source.data), "resolver": resolver}
    if not from_bytes:
        return {"file_obj": str(source.path), "resolver": resolver}
    return {"file_obj": BytesIO(source.data), "resolver": resolver or FilePathResolver(str(source.base_dir))}


def _node_name(scene, node):
    # trimesh gives the primitives of a multi-primitive glTF node child frames named
    # "<node>_<6 random hex digits>" (4.x) or "<node>_<n>" (5.x): report the glTF node, so that
    # output is deterministic and the same with either.
    parent = scene.graph.transforms.parents.get(node)
    name = str(node)
    if parent is not None and re.fullmatch(re.escape(str(parent)) + r"_(?:[0-9a-f]{6}|[0-9]+)", name):
        return str(parent)
    return name


def _list(value):
    return value if isinstance(value, list) else []


def _ply_encoding(data):
    match = re.search(rb"^format[ \t]+(\w+)", data[:4096], re.M)
    if match is None:
        return None
    word = match.group(1).decode("ascii", "replace")
    return "ascii" if word == "ascii" else word


def _one_line(exc):
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


@contextmanager
def _quiet_trimesh():
    # trimesh logs tracebacks for things it recovers from (e.g. a missing texture);
    # rotcli reports problems itself, one line each.
    logger = logging.getLogger("trimesh")
    level = logger.level
    logger.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        logger.setLevel(level)
