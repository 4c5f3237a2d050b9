"""The shared camera and the fixed lights of rotcli's pictures.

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

Poses are camera-to-world 4x4 matrices; the camera looks along its local -Z
with +Y up (OpenGL / pyrender). Every panel of a picture uses one camera
fitted to a sphere holding the original and the rotated geometry
(:func:`fit_sphere`), so the picture shows the rotation rather than two
separately framed objects. Pure numpy: no pyrender here.
"""

import math

import numpy as np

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

#: Vertical field of view of the shared perspective camera, degrees.
YFOV_DEGREES = 36.0
#: The fitted sphere's angular radius is the half field of view divided by this.
FRAME_MARGIN = 1.12
#: Light intensities (pyrender units) and ambient level; see :func:`light_poses`.
KEY_INTENSITY = 3.2
FILL_INTENSITY = 1.4
AMBIENT = 0.28
#: The lighting preset's name and numbers, as recorded in every picture (:mod:`rotcli.ops.render.provenance`).
LIGHTING = f"key-fill: key {KEY_INTENSITY}, fill {FILL_INTENSITY}, ambient {AMBIENT}, fixed to the camera"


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
        Distance from the centre to the farthest of those points. No points (an
        empty scene): the unit sphere about the origin.
    """
    points = np.asarray(points, dtype=np.float64)
    if len(points) == 0:
        return np.zeros(3), 1.0
    sets = [points]
    if matrix is not None:
        matrix = np.asarray(matrix, dtype=np.float64)
        sets.append(points @ matrix[:3, :3].T + matrix[:3, 3])
    lo = np.min([s.min(axis=0) for s in sets], axis=0)
    hi = np.max([s.max(axis=0) for s in sets], axis=0)
    centre = (lo + hi) / 2.0
    radius = max(float(np.sqrt(((s - centre) ** 2).sum(axis=1)).max()) for s in sets)
    return centre, radius


def describe(views, centre, distance, znear, zfar):
    """The camera of a picture as plain data (JSON-ready; floats round-trip exactly).

    Returns
    -------
    dict
        ``projection``, ``yfov_degrees``, ``target`` (3 floats), ``distance``,
        ``znear``, ``zfar`` and ``views``: view name -> ``{"eye", "up"}`` (3 floats each).
    """
    poses = {}
    for view in views:
        pose = camera_pose(view, centre, distance)
        poses[view] = {"eye": [float(v) for v in pose[:3, 3]], "up": [float(v) for v in pose[:3, 1]]}
    return {
        "projection": "perspective",
        "yfov_degrees": YFOV_DEGREES,
        "target": [float(v) for v in centre],
        "distance": float(distance),
        "znear": float(znear),
        "zfar": float(zfar),
        "views": poses,
    }


def camera_pose(view, centre, distance):
    """Camera-to-world pose (4x4) looking at ``centre`` from ``distance`` along ``view``."""
    direction, up = VIEWS[view]
    pose = look_from(np.asarray(direction, dtype=np.float64), np.asarray(up, dtype=np.float64))
    pose[:3, 3] = np.asarray(centre, dtype=np.float64) + pose[:3, 2] * distance
    return pose


def camera_distance(radius, width, height):
    """Distance at which a sphere of ``radius`` fits a ``width x height`` panel with the margin."""
    half_y = math.radians(YFOV_DEGREES) / 2.0
    half_x = math.atan(math.tan(half_y) * width / height)
    return radius / math.sin(min(half_x, half_y) / FRAME_MARGIN)


def clip_planes(distance, radius):
    """``(znear, zfar)`` holding the fitted sphere seen from ``distance``."""
    return max(distance - 1.05 * radius, 1e-4 * radius), distance + 1.05 * radius


def look_from(direction, up):
    """Rotation (4x4) whose +Z is ``direction`` and whose +Y is ``up`` made orthogonal."""
    z = direction / np.linalg.norm(direction)
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2] = x, y, z
    return pose


def light_poses(camera):
    """Poses of the key and fill lights, fixed relative to the camera pose ``camera`` (4x4).

    The key comes from the camera's upper left, the fill (weaker) from its
    right and slightly below, so faces of different orientation get different
    shades and the shape reads in every view.
    """
    poses = []
    for offset in ((-0.6, 0.9, 1.0), (0.9, -0.25, 0.7)):
        local = look_from(np.asarray(offset), np.array([0.0, 1.0, 0.0]))
        pose = camera @ local
        pose[:3, 3] = camera[:3, 3]
        poses.append(pose)
    return poses
