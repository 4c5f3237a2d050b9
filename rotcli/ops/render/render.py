"""Before/after pictures of a mesh file: scene, panels and grid (pyrender on EGL).

One picture is a grid: one row per view, columns *before* | *after* (or a
single *input* column when there is no rotation), every panel drawn with the
same camera (:mod:`rotcli.ops.render.camera`) so the picture shows the rotation.
The pieces live in their own modules: loading and checking the file
(:mod:`rotcli.ops.render.drawable`), camera and lights (:mod:`rotcli.ops.render.camera`),
the process's one OpenGL renderer (:mod:`rotcli.ops.render.offscreen`) and the label
font (:mod:`rotcli.ops.render.bitmap_font`); this module builds the scene, draws the
panels and lays out the grid.

Back faces are drawn (lit from the front side) for open or inconsistently
wound meshes and culled for closed, outward-wound ones.

Determinism: no randomness anywhere; lights are fixed relative to the camera
(a key and a fill :class:`pyrender.DirectionalLight` plus ambient light);
anti-aliasing is pyrender's 4x MSAA; all geometry goes into one pyrender mesh
whose primitives keep the file's order, so draw order never depends on object
ids; each picture's GPU buffers are freed before the next one is drawn. The
same command on the same machine writes the same bytes, whether the file is
drawn alone or in a batch; another OpenGL implementation (a GPU, another
llvmpipe build) differs by anti-aliasing-level noise, which is why golden
checks use tolerances.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rotcli.core.matrix import is_mirror
from rotcli.errors import InputError, RotcliWarning, UsageError
from rotcli.ops.render import camera
from rotcli.ops.render.bitmap_font import draw_label, luminance, text_mask  # noqa: F401 (text_mask: part of the API)
from rotcli.ops.render.camera import VIEWS
from rotcli.ops.render.drawable import load_meshes, world_positions
from rotcli.ops.render.offscreen import (
    GL_LOCK,
    draw,
    gl_renderer_name,
    import_pyrender,
    one_line,
    release_scene,
    shared_renderer,
)

__all__ = [
    "COLOURS",
    "DEFAULT_BACKGROUND",
    "DEFAULT_SIZE",
    "GUTTER",
    "VIEWS",
    "Picture",
    "gl_renderer_name",
    "import_pyrender",
    "load_meshes",
    "parse_colour",
    "parse_size",
    "parse_views",
    "render_before_after",
    "render_picture",
    "world_positions",
    "write_picture",
]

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
#: Pixels between panels.
GUTTER = 4
#: Material for geometry that comes without one (STL, plain OBJ): a light blue-grey.
DEFAULT_BASE_COLOUR = (0.52, 0.58, 0.66, 1.0)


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
    camera : dict
        The camera every panel was drawn with (:func:`rotcli.ops.render.camera.describe`).
    """

    grid: np.ndarray
    columns: dict
    camera: dict | None = None


def parse_size(text: str | int) -> tuple[int, int]:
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


def parse_views(text: str) -> tuple[str, ...]:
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


def parse_colour(text: str | Sequence[float]) -> tuple[float, ...]:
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
        raise UsageError(f"bad colour {text!r}: expected #rrggbb, #rgb or one of {', '.join(COLOURS)}") from None


def _check_camera(source, centre, distance, znear, zfar, radius):
    """Refuse a camera OpenGL cannot use (pyrender raised ValueError for it, or drew an empty picture).

    GL works in 32-bit floats: a part 1e-300 across fitted a camera with
    ``zfar == 0`` (pyrender: "zfar must be >0 and >znear"), one 1e300 across
    drew only the background. ``radius`` is ``None`` for a recorded camera.

    Raises
    ------
    InputError
        The fitted camera (the geometry's size or position) or the recorded one is out of range.
    """
    limits = np.finfo(np.float32)
    reach = float(np.abs(np.asarray(centre, dtype=np.float64)).max()) + distance
    values = np.array([reach, distance, znear, zfar], dtype=np.float64)
    # margins measured on llvmpipe: a triangle 1e-38 or 3e37 across drew nothing, 3e-38 and 1e37 drew
    usable = np.isfinite(values).all() and 0.0 < znear < zfar and 4 * reach < limits.max
    if usable and zfar - znear > 2 * limits.tiny:
        return
    if radius is None:
        raise InputError(
            f"cannot render {source} with the recorded camera (distance {distance!r}, znear {znear!r}, "
            f"zfar {zfar!r}): OpenGL cannot use it"
        )
    raise InputError(
        f"cannot render {source}: its size ({2 * radius:.3g} across, {reach:.3g} from the origin) is outside what "
        f"OpenGL's 32-bit floats can draw (about {limits.tiny:.1e} to {limits.max:.1e})"
    )


def render_picture(
    meshes,
    matrix=None,
    *,
    size=DEFAULT_SIZE,
    views=("iso",),
    background=DEFAULT_BACKGROUND,
    labels=True,
    source="the mesh",
    framing=None,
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
    source : str
        What warnings call the meshes (the file's path).
    framing : dict, optional
        A recorded camera (:attr:`Picture.camera`, e.g. a golden baseline's)
        holding every view of ``views``: the panels are drawn with it instead of
        a camera fitted to ``meshes``.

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
    if framing is None:
        centre, radius = camera.fit_sphere(world_positions(meshes), matrix)
        distance = camera.camera_distance(radius, width, height)
        znear, zfar = camera.clip_planes(distance, radius)
    else:
        centre = np.asarray(framing["target"], dtype=np.float64)
        distance, znear, zfar = (float(framing[key]) for key in ("distance", "znear", "zfar"))
        radius = None
    _check_camera(source, centre, distance, znear, zfar, radius)
    if matrix is None:
        poses = {"input": np.eye(4)}
    else:
        poses = {"before": np.eye(4), "after": np.asarray(matrix, dtype=np.float64)}
    columns = list(poses)

    pyrender = import_pyrender()
    with GL_LOCK:
        renderer = shared_renderer(width, height)
        scene = pyrender.Scene(bg_color=[*colour, 1.0], ambient_light=[camera.AMBIENT] * 3)
        drawn = {}
        if meshes:
            mesh_node = scene.add(_pyrender_mesh(pyrender, meshes, source))
            drawn = {name: (mesh_node, pose) for name, pose in poses.items()}
        if meshes and matrix is not None and is_mirror(matrix):
            # OpenGL keeps counter-clockwise front faces under a node pose with det < 0, so a
            # mirror as a pose shows the inside: draw a copy that trimesh transformed and rewound
            mirrored = [mesh.copy(include_cache=True).apply_transform(poses["after"]) for mesh in meshes]
            drawn["after"] = (scene.add(_pyrender_mesh(pyrender, mirrored, source)), np.eye(4))
        lens = pyrender.PerspectiveCamera(
            yfov=math.radians(camera.YFOV_DEGREES), aspectRatio=width / height, znear=znear, zfar=zfar
        )
        camera_node = scene.add(lens)
        light_nodes = [
            scene.add(pyrender.DirectionalLight(color=np.ones(3), intensity=camera.KEY_INTENSITY)),
            scene.add(pyrender.DirectionalLight(color=np.ones(3), intensity=camera.FILL_INTENSITY)),
        ]
        panels: dict[str, list[np.ndarray]] = {name: [] for name in columns}
        try:
            for view in views:
                pose = camera.camera_pose(view, centre, distance)
                scene.set_pose(camera_node, pose)
                for node, light_pose in zip(light_nodes, camera.light_poses(pose), strict=True):
                    scene.set_pose(node, light_pose)
                for name in columns:
                    if name in drawn:  # absent: an empty scene, the background alone
                        node, node_pose = drawn[name]
                        for other, _ in drawn.values():
                            other.mesh.is_visible = other is node
                        scene.set_pose(node, node_pose)
                    rgb = draw(renderer, scene)
                    if labels:
                        draw_label(rgb, f"{name} {view}", colour)
                    panels[name].append(rgb)
        finally:
            scene.clear()
            release_scene(renderer, scene)
    gutter_colour = _gutter_colour(colour)
    stacked = {name: _stack(panels[name], axis=0, colour=gutter_colour) for name in columns}
    grid = _stack([stacked[name] for name in columns], axis=1, colour=gutter_colour)
    return Picture(grid=grid, columns=stacked, camera=camera.describe(views, centre, distance, znear, zfar))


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
    from rotcli.ops.render import images

    for path in (image_path, before_path, after_path):
        if path is not None:
            images.check_writable_name(path)
    if after_path is not None and matrix is None:
        raise UsageError("--after needs a rotation (-r SPEC)")
    from rotcli.ops.render import provenance

    meshes = load_meshes(input_path)
    picture = render_picture(
        meshes,
        matrix,
        size=size,
        views=views,
        background=background,
        labels=labels,
        source=str(input_path),
    )
    metadata = provenance.picture_metadata(
        picture.camera,
        input_path=input_path,
        meshes=meshes,
        matrix=matrix,
        size=size,
        views=views,
        background=parse_colour(background),
    )
    write_picture(picture, image_path, before_path=before_path, after_path=after_path, metadata=metadata)
    return picture


def write_picture(picture, image_path, *, before_path=None, after_path=None, metadata=None):
    """Write a :class:`Picture` and, if asked, its single columns (format by extension).

    ``before_path`` gets the *before* column (the *input* column when there is
    no rotation); ``after_path`` the *after* column. ``metadata`` (PNG text,
    :func:`rotcli.ops.render.provenance.picture_metadata`) goes into each.
    """
    from rotcli.ops.render import images

    images.write_rgb(image_path, picture.grid, metadata)
    if before_path is not None:
        images.write_rgb(before_path, picture.columns.get("before", picture.columns.get("input")), metadata)
    if after_path is not None:
        images.write_rgb(after_path, picture.columns["after"], metadata)


def _pyrender_mesh(pyrender, meshes, name="the mesh"):
    """One pyrender Mesh with a primitive per input mesh, in order (fixed draw order)."""
    primitives = []
    for index, given in enumerate(meshes):
        mesh, material = given, None
        visual = mesh.visual
        if visual.kind == "texture" and getattr(visual, "uv", None) is None:
            mesh = mesh.copy(include_cache=True)
            mesh.visual = _material_colour(mesh, visual)
            visual = mesh.visual
        if not visual.defined or _placeholder_texture(visual):
            material = pyrender.MetallicRoughnessMaterial(
                baseColorFactor=list(DEFAULT_BASE_COLOUR), metallicFactor=0.0, roughnessFactor=0.65
            )
        # Smooth shading only with normals the file brought: recomputed vertex normals
        # would round the edges of faceted CAD parts and STL files.
        smooth = "vertex_normals" in mesh._cache and visual.kind != "face"
        try:
            converted = pyrender.Mesh.from_trimesh(mesh, material=material, smooth=smooth).primitives
        except Exception as exc:  # pyrender refuses texture coordinates and colours trimesh accepts
            warnings.warn(
                f"{name}: mesh {index}: pyrender cannot draw its colours or texture "
                f"({one_line(exc) or type(exc).__name__}); drawn in the default colour",
                RotcliWarning,
                stacklevel=2,
            )
            converted = _plain_primitives(pyrender, mesh, name)
        if not _closed_outward(mesh):
            # Open or inconsistently wound surfaces show their back faces; closed ones are
            # culled, which halves llvmpipe's frame time and cannot change the picture.
            for primitive in converted:
                primitive.material.doubleSided = True
        primitives.extend(converted)
    return pyrender.Mesh(primitives=primitives)


def _material_colour(mesh, visual):
    """Vertex colours of a material without texture coordinates (a glTF ``baseColorFactor`` alone)."""
    import trimesh

    mesh.visual = visual.to_color()
    colours = np.asarray(mesh.visual.vertex_colors)
    if colours.ndim == 1:  # trimesh may give one colour, which pyrender's flat shading cannot index (IndexError)
        mesh.visual = trimesh.visual.ColorVisuals(mesh, vertex_colors=np.tile(colours, (len(mesh.vertices), 1)))
    return mesh.visual


def _plain_primitives(pyrender, mesh, name):
    """The primitives of ``mesh``'s triangles alone, in the default material, flat shaded."""
    import trimesh

    plain = trimesh.Trimesh(np.asarray(mesh.vertices), np.asarray(mesh.faces), process=False)
    material = pyrender.MetallicRoughnessMaterial(
        baseColorFactor=list(DEFAULT_BASE_COLOUR), metallicFactor=0.0, roughnessFactor=0.65
    )
    try:
        return pyrender.Mesh.from_trimesh(plain, material=material, smooth=False).primitives
    except Exception as exc:
        reason = one_line(exc) or type(exc).__name__
        raise InputError(f"cannot render {name}: pyrender refuses its triangles ({reason})") from exc


def _placeholder_texture(visual):
    """Whether ``visual`` is trimesh's stand-in for texture coordinates without a material.

    trimesh gives an OBJ with ``vt`` lines but no ``usemtl`` a material
    holding nothing but a tiny grey image (``empty_material``), which pyrender draws almost black; such
    a mesh is drawn like the same mesh without ``vt`` lines.
    """
    from trimesh.visual.material import SimpleMaterial, empty_material

    material = getattr(visual, "material", None)
    if visual.kind != "texture" or not isinstance(material, SimpleMaterial):
        return False
    image, stand_in = material.image, empty_material().image
    return image is not None and image.size == stand_in.size and image.tobytes() == stand_in.tobytes()


def _closed_outward(mesh):
    """Whether back faces of ``mesh`` can never be seen from outside: closed, consistently and outward wound."""
    return bool(mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0.0)


def _gutter_colour(background):
    """A grey a little darker (or lighter, on dark backgrounds) than the background."""
    bg = np.asarray(background, dtype=np.float64)
    target = 0.0 if luminance(bg) > 0.5 else 1.0
    return np.round((bg * 0.82 + target * 0.18) * 255).astype(np.uint8)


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
