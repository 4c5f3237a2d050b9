""":mod:`rotcli.ops.inspect.manifold_adapter`: one verdict whichever style the installed manifold3d reports in.

Stand-ins imitate the three styles of the supported versions (2.x enum without
``.name``, 3.x enum with ``.name``, 4.x ``ManifoldError`` with and without a
``code``); the real module is checked on the same meshes.
"""

import enum
import types

import numpy as np
import pytest

from rotcli.ops.inspect.manifold_adapter import STATUS_NAMES, error_name, measure_solid, status_name

CUBE_VERTICES = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=np.float64)
CUBE_FACES = np.array(
    [
        [0, 1, 3],
        [0, 3, 2],
        [4, 6, 7],
        [4, 7, 5],
        [0, 4, 5],
        [0, 5, 1],
        [2, 3, 7],
        [2, 7, 6],
        [0, 2, 6],
        [0, 6, 4],
        [1, 5, 7],
        [1, 7, 3],
    ]
)


def verdict_of(vertices, faces):
    """What a real manifold would say: the name each stand-in reports."""
    if not np.isfinite(vertices).all():
        return "NonFiniteVertex"
    if len(faces) and faces.max() >= len(vertices):
        return "VertexOutOfBounds"
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    forward = {tuple(e) for e in edges.tolist()}
    closed = len(forward) == len(edges) and all((b, a) in forward for a, b in forward)
    return "NoError" if closed else "NotManifold"


class Error3x(enum.Enum):
    NoError = 0
    NonFiniteVertex = 1
    NotManifold = 2
    VertexOutOfBounds = 3


class Error2x:
    """pybind11's enum of manifold3d 2.x: no ``.name``; ``str()`` is ``manifold3d.Error.<Name>``."""

    def __init__(self, name):
        self._text = f"manifold3d.Error.{name}"

    def __str__(self):
        return self._text


class ManifoldError(Exception):
    pass


MESSAGES_4X = {
    "NotManifold": "Not manifold",
    "NonFiniteVertex": "Non-finite vertex",
    "VertexOutOfBounds": "Vertex index out of bounds",
}


def fake_module(style):
    """A stand-in manifold3d module reporting in ``style`` ("2x", "3x", "4x", "4x-no-code")."""

    class Mesh:
        def __init__(self, vert_properties, tri_verts):
            self.vertices, self.faces = vert_properties, tri_verts

    class Manifold:
        def __init__(self, mesh):
            self.name = verdict_of(mesh.vertices, mesh.faces.astype(np.int64))
            self.empty = self.name != "NoError" or len(mesh.faces) == 0
            if style.startswith("4x") and self.name != "NoError":
                error = ManifoldError(MESSAGES_4X[self.name])
                if style == "4x":
                    error.code = Error3x[self.name]
                raise error

        def status(self):
            return Error2x(self.name) if style == "2x" else Error3x[self.name]

        def is_empty(self):
            return self.empty

        def volume(self):
            return 1.0

        def surface_area(self):
            return 6.0

    module = types.SimpleNamespace(Mesh=Mesh, Manifold=Manifold)
    if style.startswith("4x"):
        module.ManifoldError = ManifoldError
    return module


def hostile_meshes():
    nan = CUBE_VERTICES.copy()
    nan[3] = np.nan
    return {
        "closed": (CUBE_VERTICES, CUBE_FACES, "NoError"),
        "open": (CUBE_VERTICES, CUBE_FACES[:-1], "NotManifold"),
        "nan": (nan, CUBE_FACES, "NonFiniteVertex"),
        "out_of_range": (CUBE_VERTICES, np.where(CUBE_FACES == 7, 9, CUBE_FACES), "VertexOutOfBounds"),
    }


@pytest.mark.parametrize("style", ["2x", "3x", "4x", "4x-no-code", "installed"])
@pytest.mark.parametrize("case", sorted(hostile_meshes()))
def test_every_style_gives_the_same_status_name(style, case):
    vertices, faces, expected = hostile_meshes()[case]
    module = None if style == "installed" else fake_module(style)
    status, volume, area = measure_solid(vertices, faces, module=module)
    assert status == expected
    if expected == "NoError":
        assert volume == pytest.approx(1.0) and area == pytest.approx(6.0)
    else:
        assert volume is None and area is None


def test_status_names_of_2x_3x_and_4x_values_agree():
    for name in ("NoError", "NotManifold", "NonFiniteVertex", "VertexOutOfBounds"):
        assert status_name(Error2x(name)) == status_name(Error3x[name]) == name


@pytest.mark.parametrize(
    "message, name",
    [
        ("Not manifold", "NotManifold"),
        ("Non-finite vertex", "NonFiniteVertex"),
        ("Vertex index out of bounds", "VertexOutOfBounds"),
        ("Result too large", "ResultTooLarge"),
        ("Invalid tangents", "InvalidTangents"),
        ("something new in 5.0", "InvalidConstruction"),
    ],
)
def test_a_4x_error_without_code_is_named_from_its_message(message, name):
    assert error_name(ManifoldError(message)) == name
    assert name in STATUS_NAMES


def test_an_error_that_is_not_manifold3ds_is_not_swallowed():
    module = fake_module("3x")

    class Broken(module.Manifold):
        def __init__(self, mesh):
            raise TypeError("a bug in the caller")

    module.Manifold = Broken
    with pytest.raises(TypeError):
        measure_solid(CUBE_VERTICES, CUBE_FACES, module=module)
