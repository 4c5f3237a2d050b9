"""Every mesh file of ../shared/corpus through ``rotcli apply`` in each sensible mode.

Good inputs must pass ``--check`` (which re-reads the output with a reader
independent of the writer: positions equal M · input within float32
rounding, counts, winding, closedness, volume and area kept); glTF outputs
must add no Khronos glTF-Validator errors. Bad inputs must fail with exit 3,
one ``rotcli: error:`` line and no output file.
"""

from pathlib import PurePosixPath

import pytest

from conftest import CORPUS, assert_one_error_line, corpus_files, corpus_path, run
from validator import error_codes, validate_many

SPEC = ["-r", "axis:1,2,3:40", "-r", "x:90", "--pivot", "0.5,-2,3"]
#: A mirror in an oblique plane and a scale on top of a rotation: winding must be reversed,
#: normals renormalised, volume scaled by s³ (all checked by --check).
SIMILARITY = ["-t", "mirror:1,-2,0.5", "-t", "scale:2.5", *SPEC]
SPECS = {"rotation": SPEC, "similarity": SIMILARITY}
MESH_SUFFIXES = (".stl", ".obj", ".gltf", ".glb", ".ply")

#: Unreadable in every mode.
BROKEN = {
    "broken/glb-WrongJsonLength/WrongJsonLength.glb",
    "broken/gltf-MissingBin/BoxTextured.gltf",
    "broken/gltf-invalid-primitive-indices/invalid-primitive-indices.gltf",
    "obj/number_formats.obj",  # 'v 1e+2 2.e+1 3.1+e2': a number that does not parse is refused, not guessed
}
#: Nothing that trimesh can turn into triangles: same-format runs work, conversions cannot.
NO_TRIANGLES = {
    "broken/glb-empty_nodes/empty_nodes.glb",
    "broken/obj/obj_wireframe.obj",
    "broken/stl/stl_empty_bin.stl",
}
#: Rotated fine, but the independent reader of --check refuses the input (a 2-vertex face).
NOT_CHECKABLE = NO_TRIANGLES | {"broken/obj/notenoughindices.obj"}
#: Bake mode refuses these (skins, animated nodes above geometry). Draco and meshopt are re-encoded.
UNBAKEABLE = {
    "gltf/Fox-glb/Fox.glb",
    "gltf/SimpleSkin-gltf/SimpleSkin.gltf",
    "gltf/AnimatedCube-gltf/AnimatedCube.gltf",
}
COMPRESSED = {"gltf/Box-Draco-gltf/Box.gltf", "gltf/BoxMeshopt-glb/BoxMeshopt.glb"}


def cases():
    for rel in corpus_files("**/*"):
        suffix = PurePosixPath(rel).suffix.lower()
        if suffix not in MESH_SUFFIXES:
            continue
        if suffix in (".gltf", ".glb"):
            targets = [
                (suffix, "node"),
                (suffix, "bake"),
                (".obj", None),
                (".glb" if suffix == ".gltf" else ".gltf", "node"),
            ]
        elif suffix == ".ply":
            targets = [(".stl", None), (".glb", None)]
        else:
            targets = [(suffix, None), (".glb", None), (".stl" if suffix == ".obj" else ".obj", None)]
        for target, mode in targets:
            for spec in SPECS:
                yield pytest.param(rel, target, mode, spec, id=f"{rel}->{target}{':' + mode if mode else ''}:{spec}")


def expected_failure(rel, suffix, target, mode):
    native = target == suffix or {suffix, target} == {".gltf", ".glb"}
    if rel in BROKEN:
        return True
    if rel in NO_TRIANGLES and not native:
        return True
    if rel in COMPRESSED and not native:
        return True
    return mode == "bake" and rel in UNBAKEABLE


@pytest.mark.skipif(not CORPUS.is_dir(), reason=f"corpus folder {CORPUS} is absent")
@pytest.mark.parametrize("rel, target, mode, spec", list(cases()))
def test_corpus_file(tmp_path, rel, target, mode, spec):
    src = corpus_path(rel)
    suffix = src.suffix.lower()
    out = tmp_path / "out" / (src.stem + target)
    args = ["apply", src, *SPECS[spec], "-o", out] + (["--mode", mode] if mode else [])
    if expected_failure(rel, suffix, target, mode):
        result = run(*args)
        assert_one_error_line(result, 3)
        assert not out.exists()
        assert not out.parent.exists() or not any(out.parent.iterdir())
        return
    check = [] if rel in NOT_CHECKABLE else ["--check"]
    result = run(*args, *check)
    assert result.code == 0, result.stderr
    assert "internal error" not in result.stderr
    assert out.exists()
    if target in (".gltf", ".glb"):
        if suffix in (".gltf", ".glb"):
            before, after = validate_many([src, out])
            new_errors = error_codes(after) - error_codes(before)
        else:
            (after,) = validate_many([out])
            new_errors = error_codes(after)
        assert not new_errors, new_errors


def _glb_bake_cases():
    for rel in corpus_files("**/*.glb"):
        if rel not in BROKEN and rel not in UNBAKEABLE:
            yield rel


@pytest.mark.skipif(not CORPUS.is_dir(), reason=f"corpus folder {CORPUS} is absent")
@pytest.mark.parametrize("rel", list(_glb_bake_cases()))
def test_glb_bake_in_place_equals_bake_of_a_copy(tmp_path, rel):
    # a GLB read from a file is baked where its BIN chunk lies; from standard input, into copies
    src = corpus_path(rel)
    out = tmp_path / "o.glb"
    result = run("apply", src, *SPEC, "--mode", "bake", "-o", out)
    piped = run("apply", "-", "--from", "glb", *SPEC, "--mode", "bake", "-o", "-", input=src.read_bytes())
    assert result.code == piped.code
    if result.code == 0:
        assert out.read_bytes() == piped.stdout_bytes
    else:
        assert result.stderr == piped.stderr.replace("<stdin>", str(src))
