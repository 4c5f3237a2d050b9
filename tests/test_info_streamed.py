"""Streamed ``info`` and ``--check`` readers (issue 22 item 2) give exactly what the trimesh path gives.

Each streamed reader is compared with the general path it replaces (the
trimesh reader, reached here by turning the streamed reader off), field by
field of ``info --json`` and verdict by verdict of ``apply --check``, on the
corpus, the samples and files made to probe the reader's edges.
"""

import json
import math
import sys

import numpy as np
import pytest

from conftest import CORPUS, SAMPLES, corpus_files, run
from rotcli.core.spec import parse_specs
from rotcli.errors import CheckFailed, InputError
from rotcli.ops.inspect.info import file_info
from rotcli.ops.scene import meshes, plain_stl
from rotcli.ops.transform.check import verify_rotation

FACET = (
    "facet normal 0 0 -1\n outer loop\n  vertex 0 0 0\n  vertex 0 1 0\n  vertex 1 0 0\n endloop\nendfacet\n"
    "facet normal 0 -1 0\n outer loop\n  vertex 0 0 0\n  vertex 1 0 0\n  vertex 0 0 1\n endloop\nendfacet\n"
    "facet normal -1 0 0\n outer loop\n  vertex 0 0 0\n  vertex 0 0 1\n  vertex 0 1 0\n endloop\nendfacet\n"
    "facet normal 1 1 1\n outer loop\n  vertex 1 0 0\n  vertex 0 1 0\n  vertex 0 0 1\n endloop\nendfacet\n"
)

#: Plain ASCII STL files the streamed reader must read (and match trimesh on).
PLAIN = {
    "named": "solid tetra\n" + FACET + "endsolid tetra\n",
    "unnamed": "solid\n" + FACET + "endsolid\n",
    "unnamed-blank": "solid \n" + FACET + "\nendsolid\n",
    "crlf": ("solid crlf part\n" + FACET + "endsolid crlf part\n").replace("\n", "\r\n"),
    "upper": "SOLID Upper\n" + FACET.upper() + "ENDSOLID Upper\n",
    "tabs": "solid\ttabbed\n" + FACET.replace(" ", "\t").replace("normal\t", "normal \t ") + "endsolid\n",
    "no-final-newline": "solid x\n" + FACET + "endsolid x",
    "trailing-space": "solid x  \n" + FACET + "endsolid   \n\n  \n",
    "two-solids": "solid a\n" + FACET + "endsolid a\nsolid b\n" + FACET.replace("1 0 0", "2 0 0") + "endsolid b\n",
    "two-unnamed": "solid\n"
    + FACET
    + "endsolid\nsolid\n"
    + FACET.replace("vertex 0 0 0", "vertex 0 0 -1")
    + "endsolid\n",
    "empty-solid-first": "solid e\nendsolid e\nsolid f\n" + FACET + "endsolid f\n",
    "only-empty": "solid e\nendsolid e\n",
    "numbers": "solid n\n"
    + FACET.replace("vertex 0 0 0", "vertex -0 +0.0 .0").replace("vertex 1 0 0", "vertex 1.e0 1E-0 -2.5e+3")
    + "endsolid n\n",
    "exponents": "solid n\n" + FACET.replace("vertex 0 0 1", "vertex 1e-05 2.5E-7 1.0000000000000002e2") + "endsolid\n",
    "open": "solid open\n" + "".join(FACET.splitlines(keepends=True)[:21]) + "endsolid\n",
    # normals are parsed only when an exponent or a long number could overflow: these are finite
    "normal-exponents": "solid n\n" + FACET.replace("normal 0 0 -1", "normal 1e-5 2.5E+2 -0.0e0") + "endsolid\n",
    "normal-long": "solid n\n" + FACET.replace("normal 1 1 1", "normal 0." + "1" * 400 + " 1 1") + "endsolid\n",
    # each distinct vertex line is parsed once: one point written two ways is two lines, welded
    "point-two-ways": "solid p\n" + FACET.replace("vertex 0 0 0", "vertex 0.0 0 -0", 1) + "endsolid\n",
}

#: ASCII STL files the streamed reader leaves to the general path (which reads them or says why not).
NOT_PLAIN = {
    "bom": "\xef\xbb\xbfsolid x\n" + FACET + "endsolid x\n",
    "leading-blank": "\nsolid x\n" + FACET + "endsolid x\n",
    "blank-between": "solid x\n" + FACET.replace("endfacet\nfacet", "endfacet\n\nfacet", 1) + "endsolid x\n",
    "duplicate-names": "solid a\n" + FACET + "endsolid a\nsolid a\n" + FACET + "endsolid a\n",
    "name-with-vertex": "solid vertex\n" + FACET + "endsolid\n",
    "name-with-solid": "solid a\n" + FACET + "endsolid solidworks\nsolid b\n" + FACET + "endsolid\n",
    "latin1-name": "solid caf\xe9\n" + FACET + "endsolid\n",
    "comment": "solid x\n# made by hand\n" + FACET + "endsolid x\n",
    "four-numbers": "solid x\n" + FACET.replace("vertex 0 1 0", "vertex 0 1 0 7", 1) + "endsolid x\n",
    "glued": "solid x\n" + FACET.replace("vertex 0 1 0", "vertex0 1 0", 1) + "endsolid x\n",
    "letter-in-number": "solid x\n" + FACET.replace("vertex 0 1 0", "vertex 0 1a 0", 1) + "endsolid x\n",
    "number-split": "solid x\n" + FACET.replace("vertex 0 1 0", "vertex 0 1\n0", 1) + "endsolid x\n",
    "misspelt": "solid x\n" + FACET.replace("facet normal", "fact normal", 1) + "endsolid x\n",
    "nan": "solid x\n" + FACET.replace("vertex 0 1 0", "vertex nan 1 0", 1) + "endsolid x\n",
    "overflow": "solid x\n" + FACET.replace("vertex 0 1 0", "vertex 1e999 1 0", 1) + "endsolid x\n",
    "no-endsolid": "solid x\n" + FACET,
    "unterminated": "solid x\n" + FACET[:-10],
    "after-endsolid": "solid x\n" + FACET + "endsolid x\ngarbage\n",
    "cr-only": ("solid x\n" + FACET + "endsolid x\n").replace("\n", "\r"),
    "normal-overflow": "solid x\n" + FACET.replace("normal 0 -1 0", "normal 0 -1e999 0") + "endsolid x\n",
    "normal-overflow-long": "solid x\n" + FACET.replace("normal 1 1 1", "normal 1 " + "1" * 400 + " 1") + "endsolid\n",
    "normal-two-numbers": "solid x\n" + FACET.replace("normal 0 0 -1", "normal 0 0") + "endsolid x\n",
    "normal-glued": "solid x\n" + FACET.replace("normal 0 0 -1", "normal0 0 -1") + "endsolid x\n",
    "bad-vertex-after-good-ones": "solid x\n" + FACET + FACET.replace("vertex 0 1 0", "vertex 0 1 .", 1) + "endsolid\n",
    "vertex-form-feed": "solid x\n" + FACET.replace("vertex 0 1 0", "vertex 0 1\f0", 1) + "endsolid x\n",
}


def _general(monkeypatch):
    """Turn the streamed ASCII STL reader off: :func:`meshes.load` takes today's trimesh path."""
    monkeypatch.setattr(meshes, "_load_plain_ascii_stl", lambda path, fmt: None)


def _both(monkeypatch, function, *args):
    """``function(*args)`` with the streamed readers, then with the general path: (result, error)."""
    outcomes = []
    for general in (False, True):
        if general:
            _general(monkeypatch)
        try:
            outcomes.append((function(*args), None))
        except (InputError, CheckFailed) as exc:
            outcomes.append((getattr(exc, "report", None), str(exc)))
    return outcomes


def _same(a, b):
    """Exact equality of JSON-able values, floats compared bit for bit (-0.0 is not 0.0)."""
    if isinstance(a, float) and isinstance(b, float):
        return a.hex() == b.hex() or (math.isnan(a) and math.isnan(b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return type(a) is type(b) and a == b


def _ascii_stls():
    found = [CORPUS / p for p in corpus_files("stl/*") + corpus_files("broken/stl/*")]
    return found + sorted(SAMPLES.glob("*.stl"))


@pytest.fixture(params=sorted(PLAIN), ids=sorted(PLAIN))
def plain_file(request, tmp_path):
    path = tmp_path / f"{request.param}.stl"
    path.write_bytes(PLAIN[request.param].encode("latin-1"))
    return path


def test_plain_files_are_streamed_with_the_general_paths_result(plain_file, monkeypatch):
    assert meshes._load_plain_ascii_stl(plain_file, None) is not None
    (new, _), (old, _) = _both(monkeypatch, file_info, str(plain_file))
    assert _same(new, old), (new, old)


@pytest.mark.parametrize("name", sorted(NOT_PLAIN))
def test_other_files_go_the_general_way(name, tmp_path, monkeypatch):
    path = tmp_path / f"{name}.stl"
    path.write_bytes(NOT_PLAIN[name].encode("latin-1"))
    assert plain_stl.read_plain_ascii_stl(path) is None
    new, old = _both(monkeypatch, file_info, str(path))
    assert new[1] == old[1] and _same(new[0], old[0])


@pytest.mark.skipif(sys.version_info < (3, 11), reason="possessive quantifiers need Python 3.11")
@pytest.mark.parametrize("name", sorted(PLAIN) + sorted(NOT_PLAIN))
def test_the_python_310_grammar_reads_the_same(name, tmp_path, monkeypatch):
    # Python 3.10 gets the facet grammar without possessive quantifiers: the same files, the same bits
    path = tmp_path / f"{name}.stl"
    path.write_bytes({**PLAIN, **NOT_PLAIN}[name].encode("latin-1"))
    possessive = plain_stl.read_plain_ascii_stl(path)
    facet, numbers = plain_stl._facet_patterns("")
    assert b"++" not in facet.pattern + numbers.pattern
    monkeypatch.setattr(plain_stl, "_FACET", facet)
    monkeypatch.setattr(plain_stl, "_NUMBERS", numbers)
    plain = plain_stl.read_plain_ascii_stl(path)
    assert (possessive is None) == (plain is None) == (name in NOT_PLAIN)
    for (a, p, t), (b, q, u) in zip(possessive or [], plain or [], strict=True):
        assert a == b and p.tobytes() == q.tobytes() and np.array_equal(t, u)


@pytest.mark.parametrize("name", sorted(NOT_PLAIN))
def test_malformed_files_keep_their_cli_error(name, tmp_path):
    path = tmp_path / f"{name}.stl"
    path.write_bytes(NOT_PLAIN[name].encode("latin-1"))
    info, check = run("info", path, "--json"), run("apply", path, "-r", "x:90", "-o", tmp_path / "o.stl", "--check")
    assert info.code == check.code
    assert info.code in (0, 3)


@pytest.mark.parametrize("path", _ascii_stls(), ids=lambda p: p.name)
def test_corpus_and_sample_stl_info_is_unchanged(path, monkeypatch):
    (new, new_error), (old, old_error) = _both(monkeypatch, file_info, str(path))
    assert new_error == old_error
    assert _same(new, old), (new, old)


@pytest.mark.parametrize("piece", [256, 1000, 4096])
@pytest.mark.parametrize("path", [p for p in _ascii_stls() if p.read_bytes()[:5].lower() == b"solid"], ids=str)
def test_any_piece_size_reads_the_same(path, piece, monkeypatch):
    # each piece's corners are welded as it is read: the corners, and the welded mesh, are the same
    whole = plain_stl.read_plain_ascii_stl(path)
    whole_meshes = meshes._load_plain_ascii_stl(path, None)
    monkeypatch.setattr(plain_stl, "PIECE_BYTES", piece)
    pieces = plain_stl.read_plain_ascii_stl(path)
    if whole is None:
        assert pieces is None
        return
    assert [name for name, _, _ in pieces] == [name for name, _, _ in whole]
    for (_, a, f), (_, b, g) in zip(pieces, whole, strict=True):
        assert a[f].tobytes() == b[g].tobytes()
    for a, b in zip(meshes._load_plain_ascii_stl(path, None).meshes, whole_meshes.meshes, strict=True):
        assert a.name == b.name and a.vertices.tobytes() == b.vertices.tobytes() and np.array_equal(a.faces, b.faces)


def test_a_facet_or_line_longer_than_four_pieces_is_refused(tmp_path, monkeypatch):
    # the bound that keeps a file without line ends (binary, "\r" alone) from being held whole:
    # what waits for more of the file, whole lines of a facet or the start of a line, is bounded
    monkeypatch.setattr(plain_stl, "PIECE_BYTES", 64)
    lines = FACET.splitlines(keepends=True)
    wide = "".join(line.replace(" ", " " * 10) for line in lines)  # lines under 64 bytes, facets over 256
    # facets over 256 bytes whose first six lines are under: the seventh is the start of a line
    near = "".join(line.replace(" ", " " * 8).replace("endfacet", "endfacet" + " " * 50) for line in lines)
    files = {
        "near": "solid x\n" + near * 8 + "endsolid x\n",  # every way a piece can end in a facet
        "wide": "solid x\n" + wide + "endsolid x\n",
        "long-name": f"solid {'x' * 400}\n" + FACET + "endsolid\n",
        "short-name": f"solid {'x' * 250}\n" + FACET + "endsolid\n",
    }
    read = {}
    for name, text in files.items():
        path = tmp_path / f"{name}.stl"
        path.write_text(text)
        read[name] = plain_stl.read_plain_ascii_stl(path) is not None
    assert max(map(len, wide.splitlines())) < 64 and len("".join(near.splitlines(True)[:6])) < 256 < len(near) // 4
    assert read == {"near": True, "wide": False, "long-name": False, "short-name": True}


@pytest.mark.parametrize("spec", ["x:90", "axis:1,2,3:37", "mirror:y"])
@pytest.mark.parametrize("source", ["multibody", "bracket", "two-solids", "crlf"])
def test_check_verdicts_are_unchanged(source, spec, tmp_path, monkeypatch):
    if source in PLAIN:
        path = tmp_path / f"{source}.stl"
        path.write_bytes(PLAIN[source].encode())
    elif source == "multibody":
        path = CORPUS / "stl" / "multibody.stl"
        if not path.exists():
            pytest.skip("corpus absent")
    else:
        path = SAMPLES / "bracket_ascii.stl"
    out = tmp_path / "out.stl"
    result = run("apply", path, "-r", spec, "-o", out)
    assert result.code == 0, result.stderr
    assert meshes._load_plain_ascii_stl(out, None) is not None
    matrix = parse_specs([spec])
    (new, new_error), (old, old_error) = _both(monkeypatch, verify_rotation, path, out, matrix)
    assert new_error is None and old_error is None
    assert _same(new, old), (new, old)
    # a wrong claim fails the same way on both paths
    wrong = np.diag([1.0, 1.0, 1.0, 1.0]) if spec != "mirror:y" else parse_specs(["x:90"])
    monkeypatch.undo()
    (new, new_error), (old, old_error) = _both(monkeypatch, verify_rotation, path, out, wrong)
    assert new_error is not None and new_error == old_error
    assert _same(new, old)


def test_cli_json_is_byte_identical(tmp_path, monkeypatch):
    path = tmp_path / "two.stl"
    path.write_bytes(PLAIN["two-solids"].encode())
    streamed = run("info", path, "--json")
    _general(monkeypatch)
    general = run("info", path, "--json")
    assert streamed.code == general.code == 0
    assert streamed.stdout_bytes == general.stdout_bytes
    assert [m["name"] for m in json.loads(streamed.stdout)["meshes"]] == ["a", "b"]


def _position_sets():
    rng = np.random.default_rng(22)
    grid = rng.integers(-3, 4, size=(5000, 3)).astype(np.float64) * 0.25  # many repeats and ties
    grid[::7, 1] = -0.0
    spread = rng.normal(size=(3000, 3))
    soup = np.repeat(spread, 3, axis=0)[rng.permutation(9000)]
    sets = {"grid": grid, "soup": soup, "one": spread[:1], "two-equal": np.repeat(spread[:1], 2, axis=0)}
    for path in _ascii_stls()[:6] + sorted(SAMPLES.glob("*.obj")):
        try:
            sets[path.name] = meshes.all_positions(meshes.load(path).meshes)
        except InputError:
            continue
    return sets


@pytest.mark.parametrize("name", sorted(_position_sets()))
@pytest.mark.parametrize("key_limit", [None, 64])
def test_centroid_rows_are_np_unique_rows(name, key_limit, monkeypatch):
    from rotcli.ops.scene import pivot

    if key_limit is not None:
        monkeypatch.setattr(pivot, "KEY_LIMIT", key_limit)  # every column re-ranks the keys before it
    points = _position_sets()[name]
    reference = np.unique(points, axis=0)
    rows = pivot.distinct_rows(points)
    assert np.array_equal(rows, reference)
    assert rows.mean(axis=0).tobytes() == reference.mean(axis=0).tobytes()
    assert pivot.pivot_point("centroid", points).tobytes() == reference.mean(axis=0).tobytes()


def test_lexicographic_keys_order_rows_as_lexsort():
    from rotcli.ops.scene.pivot import lexicographic_keys

    rng = np.random.default_rng(5)
    points = rng.integers(-2, 3, size=(2000, 3)).astype(np.float64)
    points[rng.random(2000) < 0.2, 2] = -0.0
    keys = lexicographic_keys(points)
    order = np.lexsort(points.T[::-1])
    assert (np.diff(keys[order]) >= 0).all()
    same = (points[order][1:] == points[order][:-1]).all(axis=1)
    assert np.array_equal(np.diff(keys[order]) == 0, same)


def test_distinct_rows_keeps_the_first_of_rows_equal_but_for_a_zero_sign():
    from rotcli.ops.scene.pivot import distinct_rows

    points = np.array([[1.0, 0.0, 2.0], [0.0, -0.0, 0.0], [1.0, -0.0, 2.0], [0.0, 0.0, 0.0]] * 50)
    rows = distinct_rows(points)
    assert rows.tolist() == [[0.0, 0.0, 0.0], [1.0, 0.0, 2.0]]
    assert np.signbit(rows).tolist() == [[False, True, False], [False, False, False]]


def test_distinct_rows_refuses_more_positions_than_its_keys_can_order():
    from rotcli.ops.scene.pivot import distinct_rows

    many = np.broadcast_to(np.ones((1, 3)), (2**31, 3))  # no memory: one row seen 2**31 times
    with pytest.raises(InputError, match="at most 2\\*\\*31"):
        distinct_rows(many)
