"""manifold3d behind one function, the same verdict on every supported version.

This is the only module that imports manifold3d. The versions rotcli supports
report a mesh it refuses in three styles:

- 2.x: ``Manifold(mesh)`` returns; ``status()`` is a pybind11 enum without
  ``.name`` (``str()`` gives ``manifold3d.Error.NotManifold``).
- 3.x: ``Manifold(mesh)`` returns; ``status()`` is an enum member with ``.name``.
- 4.x: ``Manifold(mesh)`` raises ``manifold3d.ManifoldError`` (its ``code`` the
  status, its message e.g. ``Not manifold``) for a mesh 3.x accepted with a
  status; queries such as ``volume()`` may raise the same way.

:func:`measure_solid` turns each of them into a status name from
:data:`STATUS_NAMES` (``NoError``, ``NotManifold``, ``NonFiniteVertex``, …) and
manifold3d's volume and area when the mesh is a closed manifold.
"""

import re

import numpy as np

#: The status names manifold3d's ``Error`` enum has had (2.4 to 4.0); rotcli reports these.
STATUS_NAMES = (
    "NoError",
    "NonFiniteVertex",
    "NotManifold",
    "VertexOutOfBounds",
    "PropertiesWrongLength",
    "MissingPositionProperties",
    "MergeVectorsDifferentLengths",
    "MergeIndexOutOfBounds",
    "TransformWrongLength",
    "RunIndexWrongLength",
    "FaceIDWrongLength",
    "InvalidConstruction",
    "ResultTooLarge",
    "InvalidTangents",
    "Cancelled",
)

#: ManifoldError messages (4.x) whose words are not the status name; the rest camel-case to it.
_MESSAGE_NAMES = {
    "vertex index out of bounds": "VertexOutOfBounds",
    "vertex out of bounds": "VertexOutOfBounds",
    "non-finite vertex": "NonFiniteVertex",
    "not manifold": "NotManifold",
}


def measure_solid(vertices, faces, *, module=None):
    """Hand one triangle mesh to manifold3d and read its verdict.

    Parameters
    ----------
    vertices : array_like, shape (n, 3)
        Positions; passed to manifold3d as float32.
    faces : array_like, shape (m, 3), int
        Triangles indexing ``vertices``, counter-clockwise seen from outside.
    module : module, optional
        The manifold3d module to use (tests pass stand-ins of each version's style).

    Returns
    -------
    status : str
        A name from :data:`STATUS_NAMES`: ``"NoError"`` when manifold3d built the solid.
    volume, area : float or None
        manifold3d's volume (negative when inside out) and surface area when
        ``status`` is ``"NoError"`` and the solid is not empty, else ``None``.
    """
    manifold3d = module if module is not None else _import()
    failure = _failure_type(manifold3d)
    with np.errstate(over="ignore"):  # a coordinate past float32's range: manifold3d says NonFiniteVertex
        positions = np.ascontiguousarray(vertices, dtype=np.float32).reshape(-1, 3)
    triangles = np.ascontiguousarray(faces, dtype=np.uint32).reshape(-1, 3)
    mesh = manifold3d.Mesh(vert_properties=positions, tri_verts=triangles)
    try:
        solid = manifold3d.Manifold(mesh)
        status = status_name(solid.status())
        if status != "NoError" or solid.is_empty():
            return status, None, None
        return status, float(solid.volume()), float(solid.surface_area())
    except failure as exc:
        return error_name(exc), None, None


def status_name(status):
    """The name of a manifold3d ``Error`` value, whichever version made it.

    >>> class Enum2x:  # manifold3d 2.x: no .name, str() holds it
    ...     def __str__(self):
    ...         return "manifold3d.Error.NotManifold"
    >>> status_name(Enum2x())
    'NotManifold'
    """
    name = getattr(status, "name", None)
    if not isinstance(name, str):
        name = str(status).rsplit(".", 1)[-1]
    return name


def error_name(exc):
    """The status name a manifold3d exception stands for (``code`` when it has one, else its message)."""
    code = getattr(exc, "code", None)
    if code is not None:
        return status_name(code)
    message = " ".join(str(exc).split()).strip(" .").lower()
    if message in _MESSAGE_NAMES:
        return _MESSAGE_NAMES[message]
    camel = "".join(word.capitalize() for word in re.split(r"[^a-z0-9]+", message) if word)
    return camel if camel in STATUS_NAMES else "InvalidConstruction"


def _failure_type(manifold3d):
    # 4.x raises ManifoldError; older versions raise nothing of their own for bad meshes.
    error = getattr(manifold3d, "ManifoldError", None)
    return error if isinstance(error, type) and issubclass(error, Exception) else ()


def _import():
    import manifold3d

    return manifold3d
