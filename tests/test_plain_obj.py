"""The streamed plain-OBJ reader gives what trimesh gives, and declines everything else."""

import subprocess
import sys

import numpy as np
import pytest

from conftest import corpus_path
from rotcli.errors import InputError
from rotcli.formats import read_source
from rotcli.ops.scene import meshes, plain_obj, weld as weld_module
from rotcli.ops.scene.weld import weld
from test_manifold import torus


def general(path):
    """The meshes of the general (trimesh) path, bypassing the plain reader."""
    loaded = meshes._load(read_source(path))
    return loaded.meshes


def write_obj(path, vertices, faces, form="{v}", newline="\n", extra=(), normals=True, texcoords=2):
    """An OBJ with ``v`` (and ``vn``/``vt``) lines and faces written with ``form`` per corner."""
    lines = list(extra)
    lines += [f"v {x!r} {y!r} {z!r}" for x, y, z in vertices.tolist()]
    if normals:
        units = vertices / np.linalg.norm(vertices, axis=1, keepdims=True)
        lines += [f"vn {x!r} {y!r} {z!r}" for x, y, z in units.tolist()]
    if texcoords:
        lines += ["vt " + " ".join(["0.25"] * texcoords) for _ in vertices]
    lines.append("s 1")
    for face in (faces + 1).tolist():
        lines.append("f " + " ".join(form.format(v=i, t=i, n=i) for i in face))
    path.write_bytes((newline.join(lines) + newline).encode())
    return path


def assert_same_as_trimesh(path):
    found = plain_obj.read_plain_obj(path)
    assert found is not None, "the file should be plain"
    (mesh,) = general(path)
    vertices, faces = found
    assert np.array_equal(vertices, mesh.vertices)
    assert np.array_equal(faces, mesh.faces)
    (loaded,) = meshes.load(path).meshes
    assert (loaded.name, loaded.node) == (mesh.name, mesh.node)
    assert_welded_read_is_the_weld(path, vertices, faces)
    return vertices, faces


def assert_welded_read_is_the_weld(path, vertices, faces, collision=False):
    """The read that welds as it goes holds the distinct points and which one each vertex is:
    exactly ``weld`` of the plain read once the faces are renumbered."""
    points, numbers, stored_faces = plain_obj.read_plain_obj(path, welded=True)
    assert np.array_equal(stored_faces, faces) and stored_faces.dtype == faces.dtype
    want_points, want_faces = weld(vertices, faces)
    if collision:
        assert numbers is None and points.tobytes() == vertices.tobytes()
    else:
        assert points[numbers].tobytes() == vertices.tobytes()
        assert points.tobytes() == want_points.tobytes()
        assert np.array_equal(numbers[faces], want_faces) and numbers.dtype == faces.dtype
    (mesh,) = meshes.load(path, welded=True).meshes
    assert mesh.vertex_count == len(vertices) and not mesh.welded
    mesh.weld_faces()
    assert mesh.vertex_count == len(vertices) and mesh.vertex_map is None
    if not collision:
        assert mesh.welded and np.array_equal(mesh.faces, want_faces)


@pytest.mark.parametrize("form", ["{v}", "{v}/{t}", "{v}//{n}", "{v}/{t}/{n}"])
@pytest.mark.parametrize("newline", ["\n", "\r\n"])
def test_every_face_form_and_line_ending_reads_as_trimesh_reads_it(tmp_path, form, newline):
    vertices, faces = torus(rings=12, sides=7)
    path = write_obj(tmp_path / "t.obj", vertices, faces, form, newline, extra=["# scan", ""])
    _, got = assert_same_as_trimesh(path)
    assert len(got) == len(faces)


def test_unreferenced_vertices_are_dropped_as_trimesh_drops_them(tmp_path):
    vertices, faces = torus(rings=8, sides=5)
    path = write_obj(tmp_path / "t.obj", vertices, faces[faces.max(axis=1) < 30], "{v}//{n}")
    got, _ = assert_same_as_trimesh(path)
    assert len(got) < len(vertices)


@pytest.mark.parametrize("piece", [64, 1 << 22])
def test_coincident_copies_weld_as_they_are_read(tmp_path, monkeypatch, piece):
    # Three copies of a torus on the same positions, the last one's first vertices unreferenced: the
    # welded read holds one copy's points, numbered by their first referenced occurrence.
    vertices, faces = torus(rings=9, sides=5)
    copies = np.concatenate([vertices] * 3)
    kept = np.concatenate([faces, faces + len(vertices), (faces + 2 * len(vertices))[faces.min(axis=1) >= 4]])
    path = write_obj(tmp_path / "x3.obj", copies, kept, "{v}//{n}")
    monkeypatch.setattr(plain_obj, "PIECE_BYTES", piece)
    plain, plain_faces = plain_obj.read_plain_obj(path)
    assert_welded_read_is_the_weld(path, plain, plain_faces)
    assert len(plain_obj.read_plain_obj(path, welded=True)[0]) == len(vertices)  # one copy's points


def test_a_hash_collision_falls_back_to_the_read_as_stored(tmp_path, monkeypatch):
    vertices, faces = torus(rings=6, sides=4)
    path = write_obj(tmp_path / "t.obj", np.concatenate([vertices] * 2), np.concatenate([faces, faces + 24]))
    plain, plain_faces = plain_obj.read_plain_obj(path)
    monkeypatch.setattr(weld_module, "hash_rows", lambda bits: np.zeros(len(bits), dtype=np.uint64))
    assert_welded_read_is_the_weld(path, plain, plain_faces, collision=True)


def test_three_texture_coordinates_and_no_normals(tmp_path):
    vertices, faces = torus(rings=8, sides=5)
    assert_same_as_trimesh(write_obj(tmp_path / "t.obj", vertices, faces, "{v}/{t}", normals=False, texcoords=3))


def test_corpus_plain_file_reads_as_trimesh_reads_it():
    assert_same_as_trimesh(corpus_path("obj/fandisk.obj"))


@pytest.mark.parametrize("piece", [7, 64, 1000])
def test_piece_boundaries_anywhere_give_the_same_arrays(tmp_path, monkeypatch, piece):
    vertices, faces = torus(rings=10, sides=6)
    path = write_obj(tmp_path / "t.obj", vertices, faces, "{v}/{t}/{n}", "\r\n")
    whole = plain_obj.read_plain_obj(path)
    monkeypatch.setattr(plain_obj, "PIECE_BYTES", piece)  # shorter than one line at 7
    pieces = plain_obj.read_plain_obj(path)
    assert np.array_equal(whole[0], pieces[0]) and np.array_equal(whole[1], pieces[1])


def test_negative_zero_and_odd_number_forms_read_as_trimesh_reads_them(tmp_path):
    path = tmp_path / "odd.obj"
    path.write_text("v -0.0 +.5 1.\nv -.0 01 1E+05\nv 5e-400 0 -0\nf 1 2 3\n")
    vertices, _ = assert_same_as_trimesh(path)
    assert not np.signbit(vertices).any()  # the same bits, not only equal numbers


@pytest.mark.parametrize("piece", [16, 1 << 22])
def test_blank_lines_at_the_end_are_read(tmp_path, monkeypatch, piece):
    monkeypatch.setattr(plain_obj, "PIECE_BYTES", piece)
    vertices, faces = torus(rings=5, sides=4)
    path = write_obj(tmp_path / "t.obj", vertices, faces, "{v}//{n}")
    path.write_bytes(path.read_bytes() + b"\n\n")
    assert_same_as_trimesh(path)


def test_a_last_line_without_newline_is_read(tmp_path):
    vertices, faces = torus(rings=6, sides=4)
    path = write_obj(tmp_path / "t.obj", vertices, faces)
    path.write_bytes(path.read_bytes().rstrip(b"\n"))
    assert_same_as_trimesh(path)


NOT_PLAIN = {
    "object": lambda t: "o thing\n" + t,
    "group": lambda t: "g part\n" + t,
    "material": lambda t: "mtllib a.mtl\nusemtl red\n" + t,
    "byte-order mark": lambda t: "\ufeff" + t,
    "non-ASCII comment": lambda t: "# café\n" + t,
    "leading blank": lambda t: t.replace("v ", " v ", 1),
    "quad": lambda t: t + "f 1 2 3 4\n",
    "relative index": lambda t: t + "f -1 -2 -3\n",
    "index 0": lambda t: t + "f 0 1 2\n",
    "index past the end": lambda t: t + "f 1 2 99999\n",
    "mixed face forms": lambda t: t + "f 1/1 2/2 3/3\n",
    "w column": lambda t: t.replace("\nv ", "\nv 1.0 ", 1),
    "vertex colour": lambda t: t + "v 1 2 3 0.5 0.5 0.5\n",
    "short v": lambda t: t + "v 1 2\n",
    "not a number": lambda t: t + "v 1 2 x\n",
    "nan": lambda t: t + "v nan 0 0\n",
    "trailing comment": lambda t: t + "f 1 2 3 # tri\n",
    "tab": lambda t: t + "f 1\t2 3\n",
    "other keyword": lambda t: t + "vp 0.5 0.5\n",
    "vt widths differ": lambda t: t + "vt 0.5\nvt 0.5 0.5\n",
    "vt not a number": lambda t: t + "vt 0.5 y\n",
    "short vn": lambda t: t + "vn 0.5 0.5\n",
    "long vn": lambda t: t + "vn 0.5 0.5 0.5 0.5\n",
    "vn not a number": lambda t: t + "vn 0.5 x 0.5\n",
    "vn of two numbers and one": lambda t: t + "vn 1.2.3 0.5\n",
    "corners of two forms": lambda t: t.replace("\nf ", "\nf 1/1 2/2/2 3\nf ", 1),
    "no faces": lambda t: "\n".join(line for line in t.splitlines() if not line.startswith("f ")) + "\n",
}


@pytest.mark.parametrize("name", NOT_PLAIN)
def test_anything_else_is_left_to_the_general_reader(tmp_path, name):
    vertices, faces = torus(rings=6, sides=4)
    path = write_obj(tmp_path / "t.obj", vertices, faces, normals=False, texcoords=0, extra=["# x"])
    path.write_bytes(NOT_PLAIN[name](path.read_text()).encode())
    assert plain_obj.read_plain_obj(path) is None


def test_normals_in_other_number_forms_are_parsed_and_read(tmp_path):
    # Normals written as plain decimals are only checked, the others parsed: both read.
    vertices, faces = torus(rings=6, sides=4)
    path = write_obj(tmp_path / "t.obj", vertices, faces, "{v}//{n}")
    path.write_text(path.read_text().replace("\nvn ", "\nvn 1e-3 +2 -.5\nvn ", 1))
    assert_same_as_trimesh(path)


def _tokens_of(text):
    data = np.frombuffer(text.encode(), dtype=np.uint8).copy()
    blank = np.isin(data, list(b" \t\r\n"))
    start = ~blank
    start[1:] &= blank[:-1]
    return data, blank, np.flatnonzero(start)


def test_plain_decimals_are_exactly_the_tokens_numpy_reads_as_one_number_each():
    # Random lines of digits, dots, signs, exponents and blanks: where the check says
    # "plain decimals", numpy parses one number per token; and it says so of %f output.
    rng = np.random.default_rng(3)
    alphabet = list("0123456789" * 3 + "..--+eE") + [" ", " ", "\t"]
    accepted = 0
    for _ in range(3000):
        text = "".join(rng.choice(alphabet, size=int(rng.integers(1, 14)))) + "\n"
        data, blank, found = _tokens_of(text)
        if len(found) and plain_obj._plain_decimals(data, blank, found):
            accepted += 1
            assert len(found) == len(text.split())
            assert all(float(token) == float(token) for token in text.split())
            assert len(np.fromstring(text, dtype=np.float64, sep=" ")) == len(found), text
    assert accepted > 50
    written = " ".join(f"{x:f}" for x in rng.normal(size=300) * 10.0 ** rng.integers(-3, 8, size=300)) + "\n"
    assert plain_obj._plain_decimals(*_tokens_of(written))
    for token in ["1.2.3", "1e5", "-.5", "5.", ".5", "--1", "1-2", "+1.0", "1.0-", "nan", "1", "1.5e3"]:
        assert not plain_obj._plain_decimals(*_tokens_of(f"0.5 {token} 0.5\n")), token


def test_a_vertex_paired_with_two_normals_is_left_to_trimesh(tmp_path):
    # trimesh splits such a vertex in two; the plain reader does not try to.
    vertices, faces = torus(rings=6, sides=4)
    path = write_obj(tmp_path / "t.obj", vertices, faces, "{v}//{n}")
    path.write_bytes(path.read_bytes() + b"f 1//2 2//2 3//3\n")
    assert plain_obj.read_plain_obj(path) is None
    assert len(meshes.load(path).meshes[0].vertices) == len(general(path)[0].vertices) > len(vertices)


@pytest.mark.parametrize("name", ["index 0", "index past the end", "short v", "nan", "quad"])
def test_bad_plain_looking_input_fails_with_the_general_readers_error(tmp_path, name):
    vertices, faces = torus(rings=6, sides=4)
    path = write_obj(tmp_path / "t.obj", vertices, faces, normals=False, texcoords=0)
    path.write_bytes(NOT_PLAIN[name](path.read_text()).encode())
    try:
        loaded = meshes._load(read_source(path))
        meshes.require_finite(loaded.name, [m.vertices for m in loaded.meshes])
        expected = None
    except InputError as exc:
        expected = str(exc)
    result = subprocess.run([sys.executable, "-m", "rotcli", "info", str(path)], capture_output=True, text=True)
    if expected is None:
        assert result.returncode == 0, result.stderr  # a quad is fine, just not plain
    else:
        assert (result.returncode, result.stderr) == (3, f"rotcli: error: {expected}\n")


def test_info_on_a_plain_obj_never_imports_trimesh(tmp_path):
    vertices, faces = torus()
    path = write_obj(tmp_path / "t.obj", vertices, faces, "{v}//{n}")
    code = (
        "import sys, json; from rotcli.ops.inspect.info import file_info; "
        "from rotcli.ops.transform.check import verify_rotation;"
        f"info = file_info({str(path)!r}); verify_rotation({str(path)!r}, {str(path)!r}, __import__('numpy').eye(4));"
        "print(json.dumps([info['meshes'][0]['genus'], 'trimesh' in sys.modules]))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "[1, false]"
