"""Load a mesh file as the world-space triangle meshes a picture draws.

Every input goes through the same rotcli/formats reader and checks that
``apply`` uses (:func:`rotcli.formats.read_source`,
:func:`rotcli.formats.convert.validate`) before trimesh sees it, so a
malformed file gets the same one-line message from every command and never
reaches trimesh or pyrender (a GLB whose BIN chunk is empty, a node cycle, a
URI outside the asset's folder). STL is read by rotcli itself
(:func:`rotcli.ops.scene.meshes.load`), which knows the binary/ASCII variants
trimesh gets wrong.
"""

import logging
import warnings
from io import BytesIO
from pathlib import Path

import numpy as np

from rotcli.errors import InputError, RotcliWarning


def load_meshes(path):
    """Load a mesh file for drawing: every mesh instance baked into world space.

    Parameters
    ----------
    path : str or os.PathLike
        Any file trimesh loads (STL, OBJ, glTF/GLB, PLY, ...).

    Returns
    -------
    list of trimesh.Trimesh
        One mesh per scene-graph instance, in the graph's order, vertices in
        world space, with the materials, textures and vertex colours trimesh
        loaded; empty (with a warning) for a scene without triangles.

    Raises
    ------
    InputError
        Missing, unreadable or malformed file, or geometry that cannot be
        framed (non-finite or coincident vertices).
    """
    import trimesh

    path = Path(path)
    if _checked_format(path) == "stl":
        from rotcli.ops.scene.meshes import load

        meshes = [trimesh.Trimesh(m.vertices, m.faces, process=False) for m in load(path).meshes]
        skipped = 0
    else:
        meshes, skipped = _load_scene(trimesh, path)
    if not meshes:
        only = " (only lines or points)" if skipped else ""
        warnings.warn(
            f"{path}: the scene is empty: no triangles to draw{only}; the picture shows the background alone",
            RotcliWarning,
            stacklevel=2,
        )
        return []
    if skipped:
        warnings.warn(
            f"{path}: {skipped} geometries that are not triangle meshes are not drawn", RotcliWarning, stacklevel=2
        )
    points = world_positions(meshes)
    if not np.isfinite(points).all():
        raise InputError(f"cannot render {path}: it has non-finite vertex coordinates")
    if np.ptp(points, axis=0).max() == 0.0:
        raise InputError(f"cannot render {path}: all its vertices coincide")
    return meshes


def world_positions(meshes):
    """All vertex positions of :func:`load_meshes` output, ``ndarray (n, 3)`` float64 (for pivots)."""
    return np.concatenate(
        [np.asarray(m.vertices, dtype=np.float64).reshape(-1, 3) for m in meshes] or [np.empty((0, 3))]
    )


def _checked_format(path):
    """Check the file as ``apply`` does; return its format name (``None``: an extension left to trimesh).

    Raises
    ------
    InputError
        What rotcli's reader refuses (missing file, folder, malformed data).
    """
    from rotcli.formats import format_from_name, read_source
    from rotcli.formats.convert import validate

    try:
        fmt = format_from_name(path.name)
    except InputError:
        fmt = None
    if fmt is None or fmt == "stl":
        # STL is parsed (streamed) by rotcli.ops.scene.meshes.load, apply's reader; reading it whole
        # here first would double the work for large files. Unknown extensions: trimesh decides.
        if path.is_dir():
            raise InputError(f"{path}: is a folder, not a mesh file")
        if not path.is_file():
            raise InputError(f"{path}: no such file")
        return fmt
    source = read_source(path)
    validate(source, images_optional=True)
    if source.format in ("gltf", "glb"):
        from rotcli.formats import gltf_document
        from rotcli.ops.render.textures import check_gltf_images

        # compressed geometry is decoded later, by _trimesh_file; a missing image is a warning
        document = gltf_document.load(source, images_optional=True)
        check_gltf_images(document, str(path))
    return source.format


def _resolver(path):
    """rotcli's URI resolver for glTF (RFC 3986 decoding, as ``apply`` reads it), else trimesh's default."""
    if path.suffix.lower() not in (".gltf", ".glb"):
        return None
    from rotcli.formats.gltf_resolver import GltfResolver

    return GltfResolver(path.parent)


def _load_scene(trimesh, path):
    """(world-space meshes, number of non-triangle geometries) of a file trimesh reads."""
    from rotcli.ops.render.offscreen import one_line
    from rotcli.ops.render.textures import untextured_warning

    logger = logging.getLogger("trimesh")
    level = logger.level
    # trimesh logs tracebacks for what it recovers from (a missing texture); rotcli reports itself.
    logger.setLevel(logging.CRITICAL + 1)
    try:
        arguments = _trimesh_file(path)
        scene = trimesh.load_scene(**arguments, process=False)
    except FileNotFoundError as exc:
        raise InputError(f"cannot read {path}: a file it refers to is missing: {one_line(exc)}") from exc
    except Exception as exc:  # trimesh raises many types for malformed input
        raise InputError(f"cannot read {path}: {one_line(exc) or type(exc).__name__}") from exc
    finally:
        logger.setLevel(level)
    skinned, instanced = _gltf_frames(scene, path)
    meshes, skipped, checked = [], 0, set()
    for node in scene.graph.nodes_geometry:
        world, name = scene.graph[node]
        geometry = scene.geometry.get(name)
        if not isinstance(geometry, trimesh.Trimesh):
            skipped += geometry is not None
            continue
        if len(geometry.faces) == 0:
            continue
        if name not in checked:  # once per geometry, however many nodes place it
            checked.add(name)
            untextured_warning(path, geometry, arguments.get("resolver"))
        world = np.asarray(world, dtype=np.float64)
        if node in skinned:
            meshes.append(_skinned(trimesh, geometry, skinned[node], path))
        elif node in instanced:
            meshes.extend(_baked(trimesh, geometry, world @ instance, path) for instance in instanced[node])
        else:
            meshes.append(_baked(trimesh, geometry, world, path))
    return meshes, skipped


def _gltf_frames(scene, path):
    """The skinned and the GPU-instanced frames of a glTF/GLB file (:mod:`rotcli.ops.render.gltf_frames`).

    ``({}, {})`` for other formats.
    """
    from rotcli.formats import format_from_name, read_source
    from rotcli.ops.render.gltf_frames import gltf_instanced_frames, gltf_skinned_frames

    try:
        fmt = format_from_name(path.name)
    except InputError:
        return {}, {}
    if fmt not in ("gltf", "glb"):
        return {}, {}
    source = read_source(path)
    return gltf_skinned_frames(scene, source), gltf_instanced_frames(scene, source)


def _skinned(trimesh, geometry, blend, path):
    """A copy of ``geometry`` posed by its joints (``blend``: one 4x4 skinning matrix per vertex)."""
    from rotcli.formats.gltf_skin import skin_points

    normals = np.asarray(geometry.vertex_normals, dtype=np.float64) if "vertex_normals" in geometry._cache else None
    mesh = _baked(trimesh, geometry, np.eye(4), path)
    mesh.vertices = skin_points(blend, np.asarray(geometry.vertices, dtype=np.float64))
    if np.linalg.det(blend.mean(axis=0)[:3, :3]) < 0:
        mesh.faces = mesh.faces[:, ::-1]  # a mirroring pose turns front faces inside out
    if normals is not None:
        # Normals go by the inverse transpose (the matrix itself for the rigid joints of a rotation).
        turned = np.einsum("nji,nj->ni", np.linalg.inv(blend[:, :3, :3]), normals)
        mesh.vertex_normals = turned / np.maximum(np.linalg.norm(turned, axis=1, keepdims=True), 1e-300)
    return mesh


def _trimesh_file(path):
    """``load_scene`` arguments for ``path``.

    An OBJ in UTF-16 or with a byte-order mark is read re-encoded; a compressed or
    quantized glTF is read decoded (:func:`rotcli.ops.scene.meshes.decoded_source`).
    """
    from rotcli.formats import read_source

    if path.suffix.lower() in (".gltf", ".glb"):
        from rotcli.formats.gltf_decode import needs_decoding
        from rotcli.ops.scene.meshes import decoded_source, read_gltf_json

        source = read_source(path)
        if needs_decoding(read_gltf_json(source.data, source.name, source.format)):
            return {"file_obj": BytesIO(decoded_source(source).data), "file_type": "glb", "resolver": _resolver(path)}
    if path.suffix.lower() != ".obj":
        return {"file_obj": str(path), "resolver": _resolver(path)}
    from rotcli.formats.obj_text import utf8_source
    from rotcli.ops.render.textures import ObjAssets
    from rotcli.ops.scene.meshes import trimesh_file

    source = read_source(path)
    text = utf8_source(source)
    # rotcli finds the materials and textures (Windows paths, letter case, beside the MTL), warning about the rest
    assets = ObjAssets(path, text.data, str(path))
    return {**trimesh_file(text, from_bytes=text is not source, resolver=assets), "file_type": "obj"}


def _baked(trimesh, geometry, world, path):
    """A copy of ``geometry`` in world space; vertex normals the file brought are kept."""
    from rotcli.ops.render.offscreen import one_line

    try:
        mesh = geometry.copy(include_cache=True)
    except Exception as exc:  # trimesh decodes a texture image only now (PIL): a broken one fails here
        if path.suffix.lower() not in (".obj", ".gltf", ".glb"):  # those: named by rotcli.ops.render.textures
            warnings.warn(
                f"{path}: a texture image cannot be decoded ({one_line(exc) or type(exc).__name__}); drawn without it",
                RotcliWarning,
                stacklevel=2,
            )
        geometry.visual = trimesh.visual.ColorVisuals()
        mesh = geometry.copy(include_cache=True)
    if not np.array_equal(world, np.eye(4)):
        mesh.apply_transform(world)  # trimesh turns cached normals and flips winding for mirrors
    return mesh
