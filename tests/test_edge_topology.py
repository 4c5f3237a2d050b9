"""The edge list taken a range of vertices at a time, and the streamed weld, against independent oracles.

:func:`rotcli.ops.inspect.topology.edge_topology` is checked against a
``collections.Counter`` of directed edges (closedness) and scipy's
``connected_components`` (pieces), with buckets of a few keys so that every
range boundary is crossed; :class:`rotcli.ops.scene.weld.StreamWelder`
against :func:`rotcli.ops.scene.weld.weld` of all positions at once.
"""

from collections import Counter

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from rotcli.ops.inspect import topology
from rotcli.ops.scene import weld as weld_module
from rotcli.ops.scene.weld import StreamWelder, WeldCollision, weld


def _oracle(faces, vertex_count):
    proper = [f for f in faces.tolist() if len(set(f)) == 3]
    directed = Counter((a, b) for f in proper for a, b in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0])))
    closed = bool(proper) and all(directed[(b, a)] == n for (a, b), n in directed.items())
    used = np.unique(faces)
    rows = np.concatenate([faces[:, 0], faces[:, 1]])
    cols = np.concatenate([faces[:, 1], faces[:, 2]])
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(vertex_count, vertex_count))
    _, labels = connected_components(graph, directed=False)
    return closed, len(np.unique(labels[used])) if len(used) else 0


def _closed_spheres(rng, count):
    """``count`` octahedra, some sharing vertices with the last (pieces touching at a point), relabelled at random."""
    octahedron = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    faces, offset = [], 0
    for _ in range(count):
        shared = rng.random() < 0.3 and offset
        start = offset - 1 if shared else offset  # the first vertex is the last one of the previous piece
        faces.append(octahedron + start)
        offset = start + 6
    faces = np.concatenate(faces)
    relabel = rng.permutation(offset)
    return relabel[faces], offset


@pytest.mark.parametrize("bucket_bytes", [8, 64, 1 << 27])
@pytest.mark.parametrize("seed", range(12))
def test_edge_topology_matches_counter_and_scipy(monkeypatch, bucket_bytes, seed):
    monkeypatch.setattr(topology, "BUCKET_BYTES", bucket_bytes)
    monkeypatch.setattr(topology, "PIECE_FACES", 7)
    monkeypatch.setattr(topology, "JOIN_EDGES", 5 if bucket_bytes < 100 else 1 << 20)
    rng = np.random.default_rng(seed)
    faces, vertex_count = _closed_spheres(rng, int(rng.integers(1, 9)))
    cases = [faces, np.concatenate([faces, faces[::-1]])]  # closed; closed twice over (each edge four times)
    cases.append(faces[1:])  # open
    flipped = faces.copy()
    flipped[0] = flipped[0][::-1]
    cases.append(flipped)  # inconsistently wound
    degenerate = np.concatenate([faces, [[faces[0, 0], faces[0, 0], vertex_count - 1]], [[3, 3, 3]]])
    cases.append(degenerate)  # degenerate triangles join but pair nothing
    cases.append(rng.integers(0, vertex_count, size=(int(rng.integers(1, 40)), 3)))  # a random soup
    for case in cases:
        got = topology.edge_topology(case, vertex_count)
        assert got == _oracle(case, vertex_count)


def test_a_big_mesh_is_taken_in_several_ranges(monkeypatch):
    # The ranges really split the keys (the test above would pass with one range too).
    taken = []
    original = topology._bucket_keys
    monkeypatch.setattr(topology, "BUCKET_BYTES", 8 * 40)
    monkeypatch.setattr(topology, "_bucket_keys", lambda *args: taken.append(args[2]) or original(*args))
    faces, vertex_count = _closed_spheres(np.random.default_rng(0), 20)
    assert topology.edge_topology(faces, vertex_count) == _oracle(faces, vertex_count)
    assert len(taken) > 5 and all(window is not None for window in taken)
    assert max(high - low for low, high in taken) < vertex_count


@pytest.mark.parametrize("seed", range(30))
def test_stream_welder_numbers_as_one_weld(seed):
    rng = np.random.default_rng(seed)
    distinct = int(rng.integers(1, 400))
    base = rng.normal(size=(distinct, 3)).round(int(rng.integers(0, 3)))
    base[rng.random(distinct) < 0.2] = -0.0
    positions = base[rng.integers(0, distinct, size=3 * int(rng.integers(1, 300)))]
    positions[rng.random(len(positions)) < 0.1] *= -1  # signs of zeros, and new points
    points, numbers = weld(positions, np.arange(len(positions)).reshape(-1, 3))
    welder = StreamWelder()
    cuts = np.sort(rng.integers(0, len(positions), size=int(rng.integers(0, 12))))
    got = np.concatenate([welder.add(piece) for piece in np.split(positions, cuts)])
    assert np.array_equal(got, numbers.ravel())
    assert welder.points().tobytes() == points.tobytes()  # the same rows, -0.0 where it came first
    assert len(welder) == len(points)


@pytest.mark.parametrize("across_pieces", [False, True])
def test_stream_welder_refuses_a_hash_collision(monkeypatch, across_pieces):
    # Every position hashes alike: numbering them apart is impossible, and it must say so.
    monkeypatch.setattr(weld_module, "hash_rows", lambda bits: np.zeros(len(bits), dtype=np.uint64))
    welder = StreamWelder()
    first, second = np.array([[0.0, 0.0, 0.0]]), np.array([[1.0, 0.0, 0.0]])
    with pytest.raises(WeldCollision):
        if across_pieces:
            welder.add(first)
            welder.add(second)
        else:
            welder.add(np.concatenate([first, second]))
