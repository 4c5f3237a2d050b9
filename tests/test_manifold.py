"""Known answers for :mod:`rotcli.ops.inspect.manifold`: closedness, volume, area, genus, components."""

import numpy as np
import pytest

from conftest import corpus_path
from rotcli.ops.inspect import manifold, topology
from rotcli.ops.inspect.manifold import analyse, surface_measures
from rotcli.ops.scene import meshes, weld as weld_module
from rotcli.ops.scene.weld import weld


def box(size=(1.0, 2.0, 3.0), offset=(0.0, 0.0, 0.0)):
    """An axis-aligned box as 8 vertices and 12 outward (counter-clockwise) triangles."""
    corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=np.float64)
    vertices = corners * np.asarray(size) + np.asarray(offset)
    faces = np.array(
        [
            [0, 1, 3],
            [0, 3, 2],  # x = 0
            [4, 6, 7],
            [4, 7, 5],  # x = 1
            [0, 4, 5],
            [0, 5, 1],  # y = 0
            [2, 3, 7],
            [2, 7, 6],  # y = 1
            [0, 2, 6],
            [0, 6, 4],  # z = 0
            [1, 5, 7],
            [1, 7, 3],  # z = 1
        ]
    )
    return vertices, faces


def torus(major=2.0, minor=0.5, rings=48, sides=24):
    """A closed torus grid (genus 1) with outward triangles."""
    u, v = np.meshgrid(
        np.linspace(0, 2 * np.pi, rings, endpoint=False),
        np.linspace(0, 2 * np.pi, sides, endpoint=False),
        indexing="ij",
    )
    radius = major + minor * np.cos(v)
    vertices = np.stack([radius * np.cos(u), radius * np.sin(u), minor * np.sin(v)], axis=-1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(rings), np.arange(sides), indexing="ij")
    a = i * sides + j
    b = ((i + 1) % rings) * sides + j
    c = ((i + 1) % rings) * sides + (j + 1) % sides
    d = i * sides + (j + 1) % sides
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return vertices, faces


def test_box_1x2x3_is_closed_with_volume_6_area_22_genus_0():
    result = analyse(*box())
    assert result == {
        "closed": True,
        "volume": pytest.approx(6.0),
        "signed_volume": pytest.approx(6.0),
        "area": pytest.approx(22.0),
        "genus": 0,
        "status": "NoError",
        "components": 1,
        "topology": "manifold3d",
    }


def test_box_as_triangle_soup_is_welded_and_still_closed():
    vertices, faces = box()
    soup = vertices[faces].reshape(-1, 3)
    result = analyse(soup, np.arange(len(soup)).reshape(-1, 3))
    assert result["closed"] and result["genus"] == 0 and result["volume"] == pytest.approx(6.0)


def test_torus_has_genus_1_and_its_volume():
    vertices, faces = torus()
    result = analyse(vertices, faces)
    assert result["closed"] and result["genus"] == 1 and result["components"] == 1
    # An inscribed polyhedral torus is a little smaller than 2π²Rr².
    assert result["volume"] == pytest.approx(2 * np.pi**2 * 2.0 * 0.5**2, rel=0.02)
    assert result["volume"] == pytest.approx(result["signed_volume"], rel=1e-6)


def test_open_box_is_not_closed_but_measured_with_numpy():
    vertices, faces = box()
    result = analyse(vertices, faces[:-2])
    assert result["closed"] is False and result["status"] == "NotManifold"
    assert result["volume"] is None and result["genus"] is None
    assert result["area"] == pytest.approx(22.0 - 2.0)


def test_two_component_mesh_sums_volumes_and_genera():
    v1, f1 = box()
    v2, f2 = box((1.0, 1.0, 1.0), offset=(5.0, 0.0, 0.0))
    result = analyse(np.concatenate([v1, v2]), np.concatenate([f1, f2 + len(v1)]))
    assert result["closed"] and result["components"] == 2
    assert result["genus"] == 0  # manifold3d's own genus() says -1 here (1 - χ/2)
    assert result["volume"] == pytest.approx(7.0) and result["area"] == pytest.approx(28.0)


def test_inside_out_box_is_closed_with_negative_volume():
    vertices, faces = box()
    result = analyse(vertices, faces[:, ::-1])
    assert result["closed"] and result["volume"] == pytest.approx(-6.0)
    assert result["signed_volume"] == pytest.approx(-6.0)


def test_one_flipped_face_is_not_an_oriented_manifold():
    vertices, faces = box()
    faces = faces.copy()
    faces[4] = faces[4][::-1]
    assert analyse(vertices, faces)["status"] == "NotManifold"


def test_empty_mesh_and_bad_indices():
    empty = analyse(np.zeros((0, 3)), np.zeros((0, 3), dtype=int))
    assert empty["closed"] is False and empty["area"] == 0.0 and empty["components"] == 0
    vertices, faces = box()
    assert analyse(vertices, faces + 100)["status"] == "VertexOutOfBounds"


def test_non_finite_vertex_is_refused():
    vertices, faces = box()
    vertices = vertices.copy()
    vertices[0, 0] = np.nan
    result = analyse(vertices, faces)
    assert result["closed"] is False and result["status"] == "NonFiniteVertex"


def test_surface_measures_do_not_change_with_translation_and_rotation_for_open_meshes():
    vertices, faces = box()
    faces = faces[:-2]
    rotation = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    moved = vertices @ rotation.T + [10.0, -3.0, 7.0]
    assert surface_measures(moved, faces)[:2] == pytest.approx(surface_measures(vertices, faces)[:2])
    # Two of each 1x2, 2x3, 1x3 rectangle, each two triangles with perimeter a + b + diagonal.
    diagonals = np.hypot(1, 2) + np.hypot(2, 3) + np.hypot(1, 3)
    assert surface_measures(*box())[2] == pytest.approx(4 * (2 * (1 + 2 + 3) + diagonals))


def test_components_on_chains_of_pieces():
    faces = np.array([[0, 1, 2], [2, 3, 4], [10, 11, 12], [20, 21, 22], [22, 23, 20]])
    assert topology.edge_topology(faces, 24)[1] == 3
    assert topology.edge_topology(np.zeros((0, 3), dtype=int), 0) == (False, 0)
    # Degenerate triangles have no half-edges to pair but connect their vertices; a point is a piece.
    degenerate = np.array([[0, 0, 1], [1, 2, 3], [5, 5, 5], [7, 8, 7]])
    assert topology.edge_topology(degenerate, 9) == (False, 3)


@pytest.mark.parametrize("relative, genus", [("stl/cylinder.stl", 0), ("stl/round.stl", 1), ("obj/quadknot.obj", 1)])
def test_closed_corpus_meshes(relative, genus):
    (mesh,) = meshes.load(corpus_path(relative)).meshes
    result = analyse(mesh.vertices, mesh.faces)
    assert result["closed"] and result["genus"] == genus and result["volume"] > 0
    assert result["volume"] == pytest.approx(result["signed_volume"], rel=1e-5)


def test_inconsistently_wound_corpus_stl_is_refused():
    loaded = meshes.load(corpus_path("stl/multibody.stl"))
    assert [analyse(m.vertices, m.faces)["status"] for m in loaded.meshes] == ["NotManifold", "NotManifold"]


# The edge-list path (meshes too big for manifold3d) must say what manifold3d says.


def _open_box():
    vertices, faces = box()
    return vertices, faces[:-2]


def _two_boxes():
    v1, f1 = box()
    v2, f2 = box((1.0, 1.0, 1.0), offset=(5.0, 0.0, 0.0))
    return np.concatenate([v1, v2]), np.concatenate([f1, f2 + len(v1)])


def _flipped_face():
    vertices, faces = box()
    faces = faces.copy()
    faces[4] = faces[4][::-1]
    return vertices, faces


def _inside_out():
    vertices, faces = box()
    return vertices, faces[:, ::-1]


def _soup():
    vertices, faces = box()
    soup = vertices[faces].reshape(-1, 3)
    return soup, np.arange(len(soup)).reshape(-1, 3)


def _with_degenerate_face():
    vertices, faces = box()
    return vertices, np.concatenate([faces, [[0, 0, 1]]])


def _duplicated_face():
    vertices, faces = box()
    return vertices, np.concatenate([faces, faces[:1]])


def _pinched_tetrahedra():
    # Two tetrahedra touching at one vertex: an edge-manifold that manifold3d accepts.
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [0, 1, 1], [0, 0, 2]], dtype=float)
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3], [3, 5, 4], [3, 4, 6], [3, 6, 5], [4, 5, 6]])
    return v, f


def _two_boxes_on_an_edge():
    # Two unit cubes sharing the edge x = y = 1: four faces meet there, two each way.
    v1, f1 = box((1.0, 1.0, 1.0))
    v2, f2 = box((1.0, 1.0, 1.0), offset=(1.0, 1.0, 0.0))
    return np.concatenate([v1, v2]), np.concatenate([f1, f2 + len(v1)])


def _non_finite():
    vertices, faces = box()
    vertices = vertices.copy()
    vertices[0, 0] = np.inf
    return vertices, faces


MESHES = {
    "box": box,
    "torus": torus,
    "open box": _open_box,
    "two boxes": _two_boxes,
    "flipped face": _flipped_face,
    "inside out": _inside_out,
    "soup": _soup,
    "degenerate face": _with_degenerate_face,
    "duplicated face": _duplicated_face,
    "pinched": _pinched_tetrahedra,
    "non-finite": _non_finite,
    "edge of four faces": _two_boxes_on_an_edge,
}


def _same_answer(vertices, faces):
    by_manifold = analyse(vertices, faces, path="manifold3d")
    by_edges = analyse(vertices, faces, path="edges")
    assert by_manifold.pop("topology") == "manifold3d" and by_edges.pop("topology") == "edges"
    assert by_edges["closed"] == by_manifold["closed"]
    assert by_edges["status"] == by_manifold["status"]
    assert by_edges["genus"] == by_manifold["genus"]
    assert by_edges["components"] == by_manifold["components"]
    assert by_edges["signed_volume"] == pytest.approx(by_manifold["signed_volume"], nan_ok=True)
    if by_manifold["volume"] is None:
        assert by_edges["volume"] is None
    else:  # manifold3d measures the float32 copy it was given; numpy the float64 positions
        assert by_edges["volume"] == pytest.approx(by_manifold["volume"], rel=1e-6)
    assert by_edges["area"] == pytest.approx(by_manifold["area"], rel=1e-6, nan_ok=True)
    return by_edges


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")
@pytest.mark.parametrize("name", MESHES)
def test_edge_path_agrees_with_manifold3d(name):
    vertices, faces = MESHES[name]()
    _same_answer(vertices, faces)


@pytest.mark.parametrize(
    "relative", ["stl/cylinder.stl", "stl/round.stl", "obj/quadknot.obj", "stl/multibody.stl", "obj/two_objects.obj"]
)
def test_edge_path_agrees_with_manifold3d_on_corpus_files(relative):
    for mesh in meshes.load(corpus_path(relative)).meshes:
        _same_answer(mesh.vertices, mesh.faces)


def test_edge_path_on_known_answers():
    assert _same_answer(*torus())["genus"] == 1
    two = _same_answer(*_two_boxes())
    assert two["closed"] and two["components"] == 2 and two["genus"] == 0
    assert _same_answer(*_open_box())["status"] == "NotManifold"


def test_edge_list_built_in_pieces_sees_twins_across_pieces(monkeypatch):
    # Pieces of 5 faces: most half-edges find their twin in another piece.
    monkeypatch.setattr(topology, "PIECE_FACES", 5)
    vertices, faces = torus(rings=6, sides=5)
    assert topology.edge_topology(faces, len(vertices)) == (True, 1)
    assert topology.edge_topology(faces[:-1], len(vertices)) == (False, 1)
    faces = faces.copy()
    faces[7] = faces[7][::-1]
    assert topology.edge_topology(faces, len(vertices)) == (False, 1)


def test_edge_list_pairs_an_edge_four_faces_share_as_manifold3d_does():
    # A box with a folded pair on one face: the face's edges are walked twice each way.
    vertices, faces = box()
    folded = np.concatenate([faces, faces[:1], faces[:1, ::-1]])
    assert topology.edge_topology(folded, len(vertices)) == (True, 1)
    # Both call it closed; manifold3d's area leaves out the collapsed fold, numpy's counts it.
    assert analyse(vertices, folded, path="manifold3d")["closed"] and analyse(vertices, folded, path="edges")["closed"]


def test_the_face_count_picks_the_path(monkeypatch):
    vertices, faces = box()
    monkeypatch.setenv("ROTCLI_MANIFOLD_MAX_FACES", "12")
    assert analyse(vertices, faces)["topology"] == "manifold3d"
    monkeypatch.setenv("ROTCLI_MANIFOLD_MAX_FACES", "11")
    assert analyse(vertices, faces)["topology"] == "edges"
    monkeypatch.setenv("ROTCLI_MANIFOLD_MAX_FACES", "lots")
    assert manifold.manifold_face_limit() == manifold.MANIFOLD_MAX_FACES


def test_surface_measures_summed_in_pieces_equal_one_piece(monkeypatch):
    vertices, faces = torus()
    whole = surface_measures(vertices, faces)
    monkeypatch.setattr(manifold, "PIECE_FACES", 100)
    assert surface_measures(vertices, faces) == pytest.approx(whole, rel=1e-12)


def test_weld_survives_hash_collisions(monkeypatch):
    # Every position hashing alike must not merge distinct points: the exact fallback takes over.
    vertices, faces = box()
    soup = vertices[faces].reshape(-1, 3)
    expected = weld(soup, np.arange(len(soup)).reshape(-1, 3))
    monkeypatch.setattr(weld_module, "hash_rows", lambda bits: np.zeros(len(bits), dtype=np.uint64))
    welded, refaced = weld(soup, np.arange(len(soup)).reshape(-1, 3))
    assert np.array_equal(welded, expected[0]) and np.array_equal(refaced, expected[1])
    assert len(welded) == 8
