"""Offscreen before/after pictures of a mesh file with pyrender on EGL.

One picture is a grid: one row per view, columns *before* | *after* (or a
single *input* column when there is no rotation). Every panel of a picture is
drawn with the same camera, fitted to one sphere holding both the original and
the rotated geometry, so the picture shows the rotation itself rather than two
separately framed objects.

Conventions
-----------
Views are named in a **Y-up** frame; each is a direction from the target to
the camera and the direction that is up on screen:

=======  ====================  ==========
view     camera on             screen up
=======  ====================  ==========
iso      (+1, +1, +1)          +Y
front    +Z (looks along -Z)   +Y
back     -Z (looks along +Z)   +Y
left     -X (looks along +X)   +Y
right    +X (looks along -X)   +Y
top      +Y (looks down -Y)    -Z
bottom   -Y (looks up +Y)      +Z
=======  ====================  ==========

Back faces are drawn (lit from the front side) for open or inconsistently
wound meshes and culled for closed, outward-wound ones.

Determinism: no randomness anywhere; lights are fixed relative to the camera
(a key and a fill :class:`pyrender.DirectionalLight` plus ambient light);
anti-aliasing is pyrender's 4x MSAA; all geometry goes into one pyrender mesh
whose primitives keep the file's order, so draw order never depends on object
ids. The same command on the same machine writes the same bytes; another
OpenGL implementation (a GPU, another llvmpipe build) differs by
anti-aliasing-level noise, which is why golden checks use tolerances.

pyrender and trimesh are imported inside functions; ``PYOPENGL_PLATFORM`` is
set to ``egl`` before pyrender is imported unless the user chose a platform.
One :class:`pyrender.OffscreenRenderer` serves the whole process and is
deleted at exit (:func:`close_renderer`).
"""

import atexit
import logging
import math
import os
import threading
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rotcli.errors import InputError, RenderEnvironmentError, RotcliWarning, UsageError

#: View name -> (direction from the target to the camera, screen-up direction), Y-up.
VIEWS = {
    "iso": ((1.0, 1.0, 1.0), (0.0, 1.0, 0.0)),
    "front": ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),
    "back": ((0.0, 0.0, -1.0), (0.0, 1.0, 0.0)),
    "left": ((-1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    "right": ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    "top": ((0.0, 1.0, 0.0), (0.0, 0.0, -1.0)),
    "bottom": ((0.0, -1.0, 0.0), (0.0, 0.0, 1.0)),
}

#: Named background colours (sRGB, 0-1); ``#rgb`` / ``#rrggbb`` are accepted as well.
COLOURS = {
    "white": (1.0, 1.0, 1.0),
    "black": (0.0, 0.0, 0.0),
    "gray": (0.5, 0.5, 0.5),
    "grey": (0.5, 0.5, 0.5),
    "lightgray": (0.83, 0.83, 0.83),
    "lightgrey": (0.83, 0.83, 0.83),
    "darkgray": (0.25, 0.25, 0.25),
    "darkgrey": (0.25, 0.25, 0.25),
}

DEFAULT_SIZE = (512, 512)
DEFAULT_BACKGROUND = "white"
#: Vertical field of view of the shared perspective camera, degrees.
YFOV_DEGREES = 36.0
#: The fitted sphere's angular radius is the half field of view divided by this.
FRAME_MARGIN = 1.12
#: Pixels between panels.
GUTTER = 4
#: Light intensities (pyrender units) and ambient level; see :func:`_light_poses`.
KEY_INTENSITY = 3.2
FILL_INTENSITY = 1.4
AMBIENT = 0.28
#: Material for geometry that comes without one (STL, plain OBJ): a light blue-grey.
DEFAULT_BASE_COLOUR = (0.52, 0.58, 0.66, 1.0)

NO_OPENGL_HINT = (
    "install Mesa's EGL (Debian/Ubuntu: apt-get install libegl1 libgl1-mesa-dri) or a GPU driver, "
    "and leave PYOPENGL_PLATFORM unset or set it to egl"
)


@dataclass
class Picture:
    """A rendered before/after picture.

    Attributes
    ----------
    grid : ndarray, shape (H, W, 3), uint8
        The whole picture: one row per view, panels separated by a gutter.
    columns : dict of str -> ndarray, shape (h, w, 3), uint8
        Each column alone (``"before"``, ``"after"``, or ``"input"`` when there
        is no rotation), its views stacked with the same gutter.
    """

    grid: np.ndarray
    columns: dict


def parse_size(text):
    """Parse ``--size N`` or ``WxH`` into ``(width, height)`` of one panel.

    Raises
    ------
    UsageError
        Not one or two positive integers (16 to 8192).
    """
    parts = str(text).lower().split("x")
    try:
        values = [int(p) for p in parts]
    except ValueError:
        values = []
    if len(values) == 1:
        values = values * 2
    if len(values) != 2 or not all(16 <= v <= 8192 for v in values):
        raise UsageError(f"bad size {text!r}: expected N or WxH, each between 16 and 8192 pixels")
    return values[0], values[1]


def parse_views(text):
    """Parse ``--view iso,top,...`` into a tuple of view names (order kept).

    Raises
    ------
    UsageError
        An unknown view name, or none at all.
    """
    names = tuple(v.strip().lower() for v in str(text).split(",") if v.strip())
    bad = [v for v in names if v not in VIEWS]
    if bad or not names:
        raise UsageError(f"bad view {text!r}: expected a comma-separated list of {', '.join(VIEWS)}")
    return names


def parse_colour(text):
    """Parse a background colour: a name of :data:`COLOURS`, ``#rgb`` or ``#rrggbb``.

    Returns
    -------
    tuple of 3 float
        sRGB in [0, 1].
    """
    if not isinstance(text, str):
        return tuple(float(c) for c in text)
    word = text.strip().lower()
    if word in COLOURS:
        return COLOURS[word]
    digits = word[1:] if word.startswith("#") else word
    if len(digits) == 3:
        digits = "".join(c * 2 for c in digits)
    try:
        if len(digits) != 6:
            raise ValueError
        return tuple(int(digits[i : i + 2], 16) / 255.0 for i in (0, 2, 4))
    except ValueError:
        raise UsageError(
            f"bad colour {text!r}: expected #rrggbb, #rgb or one of {', '.join(COLOURS)}"
        ) from None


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
        loaded. STL goes through :func:`rotcli.ops.meshes.load`, which reads
        the binary/ASCII variants trimesh gets wrong.

    Raises
    ------
    InputError
        Missing or unreadable file, or nothing that can be drawn.
    """
    import trimesh

    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path}: is a folder, not a mesh file")
    if not path.is_file():
        raise InputError(f"cannot read {path}: no such file")
    if path.suffix.lower() == ".stl":
        from rotcli.ops.meshes import load

        meshes = [trimesh.Trimesh(m.vertices, m.faces, process=False) for m in load(path).meshes]
        skipped = 0
    else:
        _refuse_compressed(path)
        _validate(path)
        meshes, skipped = _load_scene(trimesh, path)
    if not meshes:
        only = " (only lines or points)" if skipped else ""
        raise InputError(f"cannot render {path}: it contains no triangles{only}")
    if skipped:
        warnings.warn(f"{path}: {skipped} geometries that are not triangle meshes are not drawn", RotcliWarning)
    points = world_positions(meshes)
    if not np.isfinite(points).all():
        raise InputError(f"cannot render {path}: it has non-finite vertex coordinates")
    if np.ptp(points, axis=0).max() == 0.0:
        raise InputError(f"cannot render {path}: all its vertices coincide")
    return meshes


def _resolver(path):
    """rotcli's URI resolver for glTF (RFC 3986 decoding, as ``apply`` reads it), else trimesh's default."""
    if path.suffix.lower() not in (".gltf", ".glb"):
        return None
    from rotcli.formats.gltf_resolver import GltfResolver

    return GltfResolver(path.parent)


def _load_scene(trimesh, path):
    """(world-space meshes, number of non-triangle geometries) of a file trimesh reads."""
    logger = logging.getLogger("trimesh")
    level = logger.level
    # trimesh logs tracebacks for what it recovers from (a missing texture); rotcli reports itself.
    logger.setLevel(logging.CRITICAL + 1)
    try:
        scene = trimesh.load_scene(str(path), process=False, resolver=_resolver(path))
    except FileNotFoundError as exc:
        raise InputError(f"cannot read {path}: a file it refers to is missing: {_one_line(exc)}") from exc
    except Exception as exc:  # trimesh raises many types for malformed input
        raise InputError(f"cannot read {path}: {_one_line(exc) or type(exc).__name__}") from exc
    finally:
        logger.setLevel(level)
    meshes, skipped = [], 0
    for node in scene.graph.nodes_geometry:
        world, name = scene.graph[node]
        geometry = scene.geometry.get(name)
        if not isinstance(geometry, trimesh.Trimesh):
            skipped += geometry is not None
            continue
        if len(geometry.faces) == 0:
            continue
        meshes.append(_baked(geometry, np.asarray(world, dtype=np.float64)))
    return meshes, skipped


def _validate(path):
    """The native readers' checks (URIs inside the asset's folder, sizes, node trees) before trimesh reads it."""
    from rotcli.formats import read_source
    from rotcli.formats.convert import validate

    try:
        source = read_source(path)
    except InputError:
        return  # a format rotcli does not know natively: trimesh alone decides
    validate(source)


def _refuse_compressed(path):
    """Raise InputError for Draco/meshopt glTF, which trimesh would load as zeros here."""
    if path.suffix.lower() not in (".gltf", ".glb"):
        return
    from rotcli.ops.meshes import COMPRESSION_EXTENSIONS, read_gltf_json

    document = read_gltf_json(path.read_bytes(), str(path))
    used = set(document.get("extensionsUsed", [])) | set(document.get("extensionsRequired", []))
    found = [ext for ext in COMPRESSION_EXTENSIONS if ext in used]
    if found:
        raise InputError(
            f"cannot render {path}: its geometry is compressed ({', '.join(found)}), which rotcli cannot decode"
        )


def world_positions(meshes):
    """All vertex positions of :func:`load_meshes` output, ``ndarray (n, 3)`` float64 (for pivots)."""
    return np.concatenate([np.asarray(m.vertices, dtype=np.float64) for m in meshes])


def fit_sphere(points, matrix=None):
    """A sphere holding ``points`` and, if given, ``matrix`` applied to them.

    Parameters
    ----------
    points : ndarray, shape (n, 3)
        World-space positions.
    matrix : ndarray, shape (4, 4), optional
        The rotation (with pivot) drawn in the *after* panels.

    Returns
    -------
    centre : ndarray, shape (3,)
        Centre of the bounding box of the original and rotated points together.
    radius : float
        Distance from the centre to the farthest of those points.
    """
    points = np.asarray(points, dtype=np.float64)
    sets = [points]
    if matrix is not None:
        matrix = np.asarray(matrix, dtype=np.float64)
        sets.append(points @ matrix[:3, :3].T + matrix[:3, 3])
    lo = np.min([s.min(axis=0) for s in sets], axis=0)
    hi = np.max([s.max(axis=0) for s in sets], axis=0)
    centre = (lo + hi) / 2.0
    radius = max(float(np.sqrt(((s - centre) ** 2).sum(axis=1)).max()) for s in sets)
    return centre, radius


def camera_pose(view, centre, distance):
    """Camera-to-world pose (4x4) looking at ``centre`` from ``distance`` along ``view``.

    The camera looks along its local -Z with +Y up (OpenGL / pyrender).
    """
    direction, up = VIEWS[view]
    pose = _look_from(np.asarray(direction, dtype=np.float64), np.asarray(up, dtype=np.float64))
    pose[:3, 3] = np.asarray(centre, dtype=np.float64) + pose[:3, 2] * distance
    return pose


def camera_distance(radius, width, height):
    """Distance at which a sphere of ``radius`` fits a ``width x height`` panel with the margin."""
    half_y = math.radians(YFOV_DEGREES) / 2.0
    half_x = math.atan(math.tan(half_y) * width / height)
    return radius / math.sin(min(half_x, half_y) / FRAME_MARGIN)


def render_picture(
    meshes, matrix=None, *, size=DEFAULT_SIZE, views=("iso",), background=DEFAULT_BACKGROUND, labels=True
):
    """Draw ``meshes`` before and after ``matrix`` with one shared camera per view.

    Parameters
    ----------
    meshes : list of trimesh.Trimesh
        World-space meshes (:func:`load_meshes`).
    matrix : ndarray, shape (4, 4), optional
        Rotation (pivot included) for the *after* column; ``None`` draws the
        input alone.
    size : (int, int)
        Width and height of one panel in pixels.
    views : sequence of str
        View names of :data:`VIEWS`, one grid row each.
    background : str or sequence of 3 float
        Opaque background colour (:func:`parse_colour`).
    labels : bool
        Draw small "BEFORE ISO"-style labels in the panels' top-left corners.

    Returns
    -------
    Picture

    Raises
    ------
    RenderEnvironmentError
        No OpenGL context can be created.
    """
    width, height = int(size[0]), int(size[1])
    colour = parse_colour(background)
    points = world_positions(meshes)
    centre, radius = fit_sphere(points, matrix)
    distance = camera_distance(radius, width, height)
    if matrix is None:
        poses = {"input": np.eye(4)}
    else:
        poses = {"before": np.eye(4), "after": np.asarray(matrix, dtype=np.float64)}
    columns = list(poses)

    pyrender = import_pyrender()
    with _GL_LOCK:
        renderer = _renderer(width, height)
        scene = pyrender.Scene(bg_color=[*colour, 1.0], ambient_light=[AMBIENT] * 3)
        mesh_node = scene.add(_pyrender_mesh(pyrender, meshes))
        camera = pyrender.PerspectiveCamera(
            yfov=math.radians(YFOV_DEGREES),
            aspectRatio=width / height,
            znear=max(distance - 1.05 * radius, 1e-4 * radius),
            zfar=distance + 1.05 * radius,
        )
        camera_node = scene.add(camera)
        light_nodes = [
            scene.add(pyrender.DirectionalLight(color=np.ones(3), intensity=KEY_INTENSITY)),
            scene.add(pyrender.DirectionalLight(color=np.ones(3), intensity=FILL_INTENSITY)),
        ]
        panels = {name: [] for name in columns}
        try:
            for view in views:
                cam = camera_pose(view, centre, distance)
                scene.set_pose(camera_node, cam)
                for node, pose in zip(light_nodes, _light_poses(cam)):
                    scene.set_pose(node, pose)
                for name in columns:
                    scene.set_pose(mesh_node, poses[name])
                    rgb = _draw(renderer, scene, pyrender)
                    if labels:
                        draw_label(rgb, f"{name} {view}", colour)
                    panels[name].append(rgb)
        finally:
            scene.clear()
    gutter_colour = _gutter_colour(colour)
    stacked = {name: _stack(panels[name], axis=0, colour=gutter_colour) for name in columns}
    grid = _stack([stacked[name] for name in columns], axis=1, colour=gutter_colour)
    return Picture(grid=grid, columns=stacked)


def render_before_after(
    input_path,
    matrix,
    image_path,
    *,
    size=DEFAULT_SIZE,
    views=("iso",),
    background=DEFAULT_BACKGROUND,
    labels=True,
    before_path=None,
    after_path=None,
):
    """Render a mesh file before | after ``matrix`` and write the picture (the library entry point).

    Parameters
    ----------
    input_path : str or os.PathLike
        The mesh file as it is on disk (before the rotation).
    matrix : ndarray, shape (4, 4) or None
        The rotation with its pivot (``p' = M @ p``); ``None`` draws the input alone.
    image_path : str or os.PathLike
        The picture; the format follows the extension (PNG, EXR, TIFF, JPEG).
    size : (int, int)
        One panel's width and height.
    views, background, labels
        As in :func:`render_picture`.
    before_path, after_path : str or os.PathLike, optional
        Also write the *before* / *after* column alone. ``after_path`` needs a matrix.

    Returns
    -------
    Picture

    Raises
    ------
    InputError, UsageError, OutputError, RenderEnvironmentError
    """
    from rotcli.ops import images

    for path in (image_path, before_path, after_path):
        if path is not None:
            images.check_writable_name(path)
    if after_path is not None and matrix is None:
        raise UsageError("--after needs a rotation (-r SPEC)")
    picture = render_picture(
        load_meshes(input_path), matrix, size=size, views=views, background=background, labels=labels
    )
    write_picture(picture, image_path, before_path=before_path, after_path=after_path)
    return picture


def write_picture(picture, image_path, *, before_path=None, after_path=None):
    """Write a :class:`Picture` and, if asked, its single columns (format by extension).

    ``before_path`` gets the *before* column (the *input* column when there is
    no rotation); ``after_path`` the *after* column.
    """
    from rotcli.ops import images

    images.write_rgb(image_path, picture.grid)
    if before_path is not None:
        images.write_rgb(before_path, picture.columns.get("before", picture.columns.get("input")))
    if after_path is not None:
        images.write_rgb(after_path, picture.columns["after"])


def import_pyrender():
    """Import pyrender on EGL (unless ``PYOPENGL_PLATFORM`` says otherwise).

    Raises
    ------
    RenderEnvironmentError
        pyrender or PyOpenGL cannot be imported on this machine.
    """
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    try:
        import pyrender
    except Exception as exc:  # PyOpenGL raises ImportError, OSError, ValueError... on a bare machine
        raise RenderEnvironmentError(_no_opengl(exc)) from exc
    return pyrender


def gl_renderer_name():
    """The OpenGL renderer string of the shared context (e.g. ``llvmpipe (LLVM 15.0.6, 256 bits)``)."""
    import_pyrender()
    with _GL_LOCK:
        renderer = _renderer(16, 16)
        renderer._platform.make_current()
        from OpenGL import GL

        try:
            return GL.glGetString(GL.GL_RENDERER).decode(errors="replace")
        finally:
            renderer._platform.make_uncurrent()


def close_renderer():
    """Delete the process's shared OpenGL renderer (registered with :mod:`atexit`)."""
    global _RENDERER
    with _GL_LOCK:
        renderer, _RENDERER = _RENDERER, None
        if renderer is not None:
            try:
                renderer.delete()
            except Exception:  # the context may already be gone at interpreter exit
                pass


_RENDERER = None
_GL_LOCK = threading.RLock()


def _renderer(width, height):
    """The shared OffscreenRenderer, resized to ``width x height``."""
    global _RENDERER
    if _RENDERER is None:
        pyrender = import_pyrender()
        try:
            _RENDERER = pyrender.OffscreenRenderer(width, height)
        except Exception as exc:  # EGL failures surface as AssertionError, ValueError, RuntimeError, ...
            raise RenderEnvironmentError(_no_opengl(exc)) from exc
        atexit.register(close_renderer)
    _RENDERER.viewport_width = width
    _RENDERER.viewport_height = height
    return _RENDERER


def _draw(renderer, scene, pyrender):
    try:
        colour, _depth = renderer.render(scene, flags=pyrender.RenderFlags.NONE)
    except Exception as exc:  # a context that was created but cannot draw
        reason = _one_line(exc) or type(exc).__name__
        raise RenderEnvironmentError(f"OpenGL could not draw the picture ({reason}); {NO_OPENGL_HINT}") from exc
    return np.ascontiguousarray(colour[:, :, :3], dtype=np.uint8)


def _no_opengl(exc):
    platform = os.environ.get("PYOPENGL_PLATFORM", "egl")
    reason = _one_line(exc) or type(exc).__name__
    return f"cannot create an OpenGL context (PYOPENGL_PLATFORM={platform}: {reason}); {NO_OPENGL_HINT}"


def _one_line(exc):
    return " ".join(str(exc).split())


def _baked(geometry, world):
    """A copy of ``geometry`` in world space; vertex normals the file brought are kept."""
    mesh = geometry.copy(include_cache=True)
    if not np.array_equal(world, np.eye(4)):
        mesh.apply_transform(world)  # trimesh turns cached normals and flips winding for mirrors
    return mesh


def _pyrender_mesh(pyrender, meshes):
    """One pyrender Mesh with a primitive per input mesh, in order (fixed draw order)."""
    primitives = []
    for mesh in meshes:
        material = None
        visual = mesh.visual
        if visual.kind == "texture" and getattr(visual, "uv", None) is None:
            mesh = mesh.copy(include_cache=True)
            mesh.visual = visual.to_color()
            visual = mesh.visual
        if not visual.defined:
            material = pyrender.MetallicRoughnessMaterial(
                baseColorFactor=list(DEFAULT_BASE_COLOUR), metallicFactor=0.0, roughnessFactor=0.65
            )
        # Smooth shading only with normals the file brought: recomputed vertex normals
        # would round the edges of faceted CAD parts and STL files.
        smooth = "vertex_normals" in mesh._cache and visual.kind != "face"
        converted = pyrender.Mesh.from_trimesh(mesh, material=material, smooth=smooth).primitives
        if not _closed_outward(mesh):
            # Open or inconsistently wound surfaces show their back faces; closed ones are
            # culled, which halves llvmpipe's frame time and cannot change the picture.
            for primitive in converted:
                primitive.material.doubleSided = True
        primitives.extend(converted)
    return pyrender.Mesh(primitives=primitives)


def _closed_outward(mesh):
    """Whether back faces of ``mesh`` can never be seen from outside: closed, consistently and outward wound."""
    return bool(mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0.0)


def _look_from(direction, up):
    """Rotation (4x4) whose +Z is ``direction`` and whose +Y is ``up`` made orthogonal."""
    z = direction / np.linalg.norm(direction)
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2] = x, y, z
    return pose


def _light_poses(camera):
    """Poses of the key and fill lights, fixed relative to the camera.

    The key comes from the camera's upper left, the fill (weaker) from its
    right and slightly below, so faces of different orientation get different
    shades and the shape reads in every view.
    """
    poses = []
    for offset in ((-0.6, 0.9, 1.0), (0.9, -0.25, 0.7)):
        local = _look_from(np.asarray(offset), np.array([0.0, 1.0, 0.0]))
        pose = camera @ local
        pose[:3, 3] = camera[:3, 3]
        poses.append(pose)
    return poses


def _gutter_colour(background):
    """A grey a little darker (or lighter, on dark backgrounds) than the background."""
    bg = np.asarray(background, dtype=np.float64)
    target = 0.0 if _luminance(bg) > 0.5 else 1.0
    return np.round((bg * 0.82 + target * 0.18) * 255).astype(np.uint8)


def _luminance(rgb):
    return float(np.dot(rgb, (0.2126, 0.7152, 0.0722)))


def _stack(tiles, axis, colour):
    """Concatenate images along ``axis`` (0 rows, 1 columns) with a :data:`GUTTER` between them."""
    parts = []
    for i, tile in enumerate(tiles):
        if i:
            shape = list(tile.shape)
            shape[axis] = GUTTER
            parts.append(np.broadcast_to(colour, shape).astype(np.uint8))
        parts.append(tile)
    return np.ascontiguousarray(np.concatenate(parts, axis=axis))


# 5x7 bitmap capitals: each glyph is seven rows of five bits (bit 4 = leftmost column).
_FONT = {
    "A": (14, 17, 17, 31, 17, 17, 17), "B": (30, 17, 17, 30, 17, 17, 30),
    "C": (14, 17, 16, 16, 16, 17, 14), "D": (28, 18, 17, 17, 17, 18, 28),
    "E": (31, 16, 16, 30, 16, 16, 31), "F": (31, 16, 16, 30, 16, 16, 16),
    "G": (14, 17, 16, 23, 17, 17, 15), "H": (17, 17, 17, 31, 17, 17, 17),
    "I": (14, 4, 4, 4, 4, 4, 14), "J": (7, 2, 2, 2, 2, 18, 12),
    "K": (17, 18, 20, 24, 20, 18, 17), "L": (16, 16, 16, 16, 16, 16, 31),
    "M": (17, 27, 21, 21, 17, 17, 17), "N": (17, 17, 25, 21, 19, 17, 17),
    "O": (14, 17, 17, 17, 17, 17, 14), "P": (30, 17, 17, 30, 16, 16, 16),
    "Q": (14, 17, 17, 17, 21, 18, 13), "R": (30, 17, 17, 30, 20, 18, 17),
    "S": (15, 16, 16, 14, 1, 1, 30), "T": (31, 4, 4, 4, 4, 4, 4),
    "U": (17, 17, 17, 17, 17, 17, 14), "V": (17, 17, 17, 17, 17, 10, 4),
    "W": (17, 17, 17, 21, 21, 21, 10), "X": (17, 17, 10, 4, 10, 17, 17),
    "Y": (17, 17, 17, 10, 4, 4, 4), "Z": (31, 1, 2, 4, 8, 16, 31),
    "-": (0, 0, 0, 31, 0, 0, 0), " ": (0, 0, 0, 0, 0, 0, 0),
}


def text_mask(text, scale=1):
    """Boolean mask ``(7*scale, 6*len(text)*scale - scale)`` of ``text`` in the 5x7 font.

    Letters are upper-cased; characters outside A-Z, space and '-' are blank.
    """
    glyphs = [_FONT.get(c, _FONT[" "]) for c in text.upper()]
    bits = np.array([[[(row >> (4 - col)) & 1 for col in range(5)] + [0] for row in g] for g in glyphs], dtype=bool)
    mask = np.concatenate(list(bits), axis=1)[:, :-1] if glyphs else np.zeros((7, 0), dtype=bool)
    return np.kron(mask, np.ones((scale, scale), dtype=bool))


def draw_label(rgb, text, background):
    """Draw ``text`` into the top-left corner of ``rgb`` (in place), contrasting with ``background``.

    The scale grows with the panel (1 below 256 px high, 2 up to 767, then 3);
    panels narrower than the text get no label.
    """
    height, width = rgb.shape[:2]
    scale = 1 + (height >= 256) + (height >= 768)
    mask = text_mask(text, scale)
    margin = 3 * scale
    if mask.shape[1] + 2 * margin > width or mask.shape[0] + 2 * margin > height:
        return
    ink = 40 if _luminance(np.asarray(background)) > 0.5 else 220
    region = rgb[margin : margin + mask.shape[0], margin : margin + mask.shape[1]]
    region[mask] = ink
