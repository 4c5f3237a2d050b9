"""``apply --check``: re-read a written file and verify it is the input rotated by M.

Both files are read with :func:`rotcli.ops.scene.meshes.load` (rotcli's own
readers of glTF, STL and plain OBJ, trimesh for the rest), never with the
native writers' code in :mod:`rotcli.formats`. Files of one format family are compared mesh by mesh
in file order (the native writers keep meshes, vertices and faces in place).
A cross-format run goes through a converter that may split, merge and reorder
meshes, vertices and faces, so all faces of each file are compared as one set,
matched by position (every input face must have an output face with the same
corners within the position tolerance, and the other way round). The tests,
in the order a failure is reported:

``counts``
    Same number of meshes; per mesh the same number of faces, and of vertices
    when both files are of one indexed format family (glTF, OBJ). An STL is a
    triangle soup, so only its facets are counted; a cross-format run only
    needs the same total number of faces.
``positions``
    Every world-space vertex ``p_out`` is within ``tol`` (max-norm) of
    ``M · p_in``: by vertex index for indexed formats, by facet corner for
    STL, by matched faces for cross-format runs (a face listing its corners
    in another order is the same triangle here; its orientation is the
    winding test's).
    ``tol = 16 · 2⁻²⁴ · S`` with ``S`` the largest coordinate magnitude of the
    mesh before or after and of M's translation: storing a coordinate in
    float32 is exact to ``2⁻²⁴ |x|``; a writer that computes ``M · p`` in
    float32 adds at most about 6 more such roundings (three products and two
    sums with ‖row‖₁ ≤ √3), so 16 leaves a margin of two. Float32 rounding is
    relative to the coordinates' magnitude, not to the mesh's size, which is
    why ``S`` is a magnitude and not the bounding-box diagonal. Text formats
    written with round-trip formatting are far inside this bound. A glTF
    output whose positions are integers adds one world-space step of its
    grid (:func:`position_step`): a bake rounds ``M · p`` to it.
    Draco-compressed glTF (either file) is compared by matched faces, as a
    cross-format run is: its encoder may reorder and merge vertices.
``winding``
    No face's normal points against the expected one (cosine below −0.5;
    slivers too thin for their orientation to survive rounding are skipped),
    and a closed mesh's signed volume keeps its sign (unless the volume is
    within its tolerance of zero). When ``M`` mirrors, the expected face is
    the input face with its winding reversed, ``(a, b, c) → (a, c, b)``: a
    mirrored mesh written without that is inside out and fails here.
``closed``
    A mesh that was a closed oriented manifold still is: manifold3d decides,
    or past :func:`rotcli.ops.inspect.manifold.manifold_face_limit` faces the sorted
    half-edge list of :mod:`rotcli.ops.inspect.topology`; each mesh record's
    ``topology`` says which, before and after.
``volume``
    With ``s`` the transform's uniform scale (1 for rotations) and the
    expected ``V = s³ V_in``, ``A = s² A_in``:
    for closed meshes ``|V_out − V| ≤ max(1e-6 |V|, √3 · tol · A)``;
    the second term is the most that moving every vertex by the position
    tolerance can change the volume (first order: area × displacement), the
    absolute floor that keeps tiny or far-from-origin meshes from failing on
    float32 rounding. Volumes of open meshes depend on the reference point
    and are not compared.
``area``
    ``|A_out − A| ≤ max(1e-6 A, √3 · tol · s P_in)`` with ``P`` the sum of
    all face perimeters (the area's sensitivity to vertex displacement).
``faces``
    The triangles index the same vertices in the same order (indexed formats
    of one family only); under a mirror, the input's triangles reversed as
    above, in any order and rotation (a reversed polygon may be triangulated
    from another corner).
``tangents``
    glTF to glTF: every TANGENT's w (the bitangent sign) times the sign of
    its instance's world determinant equals the input's times the sign of
    ``det M``: a bake under a mirror negates w, node mode keeps it (the
    mirror is in the node).

Volumes and areas are computed in float64 from the files' values
(:func:`rotcli.ops.inspect.manifold.surface_measures`). Draco, meshopt and quantized
glTF is compared after decoding (:mod:`rotcli.formats.gltf_decode`); a primitive
that could not be decoded (a missing decoder) fails ``positions``, naming it.
"""

from pathlib import Path
from typing import Any

import numpy as np

from rotcli.core.matrix import is_mirror, linear_scale
from rotcli.errors import CheckFailed
from rotcli.ops.inspect.manifold import analyse, surface_measures
from rotcli.ops.scene import gltf_scene, meshes as mesh_io
from rotcli.ops.transform.correspondence import (
    corner_errors,
    in_pieces,
    magnitude,
    match_faces,
    rotated_match,
    turned_faces,
    vertex_errors,
)

#: Test names in the order a failure is reported.
TESTS = ("counts", "positions", "winding", "closed", "volume", "area", "faces", "tangents")
#: Relative tolerance on volume and area (DESIGN §5).
RELATIVE = 1e-6
#: Position tolerance as a multiple of the largest coordinate magnitude (see module docstring).
POSITION_FACTOR = 16.0 * 2.0**-24

_FAMILY = {"glb": "gltf"}
_DRACO = "KHR_draco_mesh_compression"
_FLOAT = 5126
_INTEGER_MAX = {5120: 127, 5121: 255, 5122: 32767, 5123: 65535}
#: Position bits assumed for a Draco stream whose quantisation cannot be parsed
#: (:func:`rotcli.formats.draco_bitstream.read_quantization`): the coarsest common encoder
#: default (``draco_encoder -qp 11``).
DRACO_POSITION_BITS = 11
#: How a failed ``closed`` test names the judge (see :mod:`rotcli.ops.inspect.manifold`).
_JUDGE = {"manifold3d": "manifold3d", "edges": "edge list"}


def verify_rotation(input_path, output_path, matrix, *, input_format=None, output_format=None):
    """Check that ``output_path`` holds ``input_path`` transformed by ``matrix``.

    Parameters
    ----------
    input_path, output_path : str or os.PathLike
        The original and the written file.
    matrix : array_like, shape (4, 4)
        The similarity transform that was applied (column vectors,
        ``p' = M p``, pivot included): ``M = [s Q, t]`` with a uniform scale
        ``s`` and an orthogonal ``Q`` (a mirror when ``det Q = −1``).
    input_format, output_format : str, optional
        Format names overriding the extensions.

    Returns
    -------
    dict
        ``input``, ``output``, ``passed`` (True), ``failed`` ([]), ``tests``
        (test name → ``"pass"``, or ``"skipped"`` where it applied to no
        mesh: ``closed``/``volume`` for open meshes, ``faces`` for STL); the
        summary numbers ``max_position_error`` with ``position_tolerance`` (the
        tolerance of the mesh where that error is), ``volume_before`` /
        ``volume_after`` (sums of the closed meshes' signed volumes),
        ``area_before`` / ``area_after``, ``max_volume_rel_error``,
        ``max_area_rel_error``; and ``meshes``: one record per mesh pair with
        its own numbers, ``closed_before`` / ``closed_after``, ``topology``
        (``[before, after]``, each ``"manifold3d"`` or ``"edges"``: how
        closedness was decided) and ``faces_turned``.

    Raises
    ------
    CheckFailed
        A test failed; the message names the output file and the first failed
        test (and lists the others). The exception's ``report`` attribute holds
        the dict above with ``passed`` False and ``failed`` listing every
        failed test.
    InputError
        Either file cannot be read.
    """
    matrix = np.asarray(matrix, dtype=np.float64).reshape(4, 4)
    # A plain OBJ is held as its distinct points and one index a stored vertex (WorldMesh.vertex_map).
    before = mesh_io.load(input_path, input_format, welded=True)
    after = mesh_io.load(output_path, output_format, welded=True)
    report = {"input": before.name, "output": after.name, "passed": True, "failed": []}
    failures: dict[str, str] = {}
    applied = {"counts"}
    if before.undecoded or after.undecoded:
        # Counting what could not be decoded is no proof: the check fails, naming the primitive.
        records = []
        for loaded in (before, after):
            if loaded.undecoded:
                _fail(
                    failures,
                    "positions",
                    f"{loaded.name}: {loaded.undecoded[0]}: its geometry was not decoded, so it was not checked",
                )
    else:
        records = _check_meshes(before, after, matrix, failures, applied)
        if before.gltf is not None and after.gltf is not None and not failures.get("counts"):
            _check_tangents(before, after, Path(input_path).parent, Path(output_path).parent, matrix, failures, applied)
    tests = {test: "fail" if test in failures else "pass" if test in applied else "skipped" for test in TESTS}
    report["tests"] = tests
    report.update(_summary(records))
    report["meshes"] = records
    failed = [test for test in TESTS if test in failures]
    if failed:
        report["passed"] = False
        report["failed"] = failed
        first = failed[0]
        message = f"{after.name}: check failed: {first}: {failures[first]}"
        if len(failed) > 1:
            message += f" (also failed: {', '.join(failed[1:])})"
        error = CheckFailed(message)
        error.report = report
        raise error
    return report


def _check_meshes(before, after, matrix, failures, applied):
    same_family = _FAMILY.get(before.format, before.format) == _FAMILY.get(after.format, after.format)
    # An STL is a triangle soup: its welded vertices are not stored data, so compare facet corners.
    soup = "stl" in (before.format, after.format)
    step = position_step(after.gltf, draco_steps(after)) if after.gltf is not None else 0.0
    draco = any(_DRACO in _extensions(f.gltf) for f in (before, after) if f.gltf is not None)
    if not same_family or draco or soup:
        # Only the index mode pairs stored vertices; the others compare positions of face corners.
        for mesh in before.meshes + after.meshes:
            mesh.weld_faces()
    if not same_family or draco:
        # A converter (or a Draco encoder) may split, merge and reorder meshes and faces:
        # compare all faces of each file as one set, matched by position.
        mesh_in, mesh_out = _concatenate(before.meshes), _concatenate(after.meshes)
        return [_check_pair(0, mesh_in, mesh_out, matrix, "match", failures, applied, step)]
    if len(before.meshes) != len(after.meshes):
        _fail(failures, "counts", f"{len(after.meshes)} meshes, the input has {len(before.meshes)}")
        return []
    mode = "corner" if soup else "index"
    return [
        _check_pair(index, mesh_in, mesh_out, matrix, mode, failures, applied, step)
        for index, (mesh_in, mesh_out) in enumerate(zip(before.meshes, after.meshes, strict=True))
    ]


def _check_pair(index, mesh_in, mesh_out, matrix, mode, failures, applied, step=0.0):
    """Run the tests on one mesh pair; ``mode`` pairs vertices by ``index``, faces by
    ``corner`` in file order, or faces by ``match``-ing positions in any order;
    ``step`` (the output's quantisation step) widens the position tolerance."""
    indexed = mode == "index"
    label = f"mesh {index} ({mesh_out.name})" if mesh_out.name else f"mesh {index}"
    record = {
        "name": mesh_out.name,
        "vertices": [mesh_in.vertex_count, mesh_out.vertex_count],
        "faces": [len(mesh_in.faces), len(mesh_out.faces)],
    }
    if len(mesh_in.faces) != len(mesh_out.faces) or (indexed and mesh_in.vertex_count != mesh_out.vertex_count):
        _fail(
            failures,
            "counts",
            f"{label} has {mesh_out.vertex_count} vertices and {len(mesh_out.faces)} faces, "
            f"the input {mesh_in.vertex_count} and {len(mesh_in.faces)}",
        )
        return record
    applied.update(("positions", "winding", "area"))
    linear = matrix[:3, :3]
    expected = mesh_in.vertices @ linear.T + matrix[:3, 3]
    # a mirror must come with reversed winding: (a, b, c) -> (a, c, b)
    mirrored = is_mirror(matrix)
    faces_in = mesh_in.faces[:, [0, 2, 1]] if mirrored else mesh_in.faces
    faces_out = mesh_out.faces
    same_faces = indexed and np.array_equal(faces_in, faces_out)
    if mirrored and indexed and not same_faces:
        # a reversed polygon may be triangulated from another corner: the same triangles,
        # in another order and rotation; pair them up before comparing
        order = rotated_match(faces_in, faces_out)
        same_faces = order is not None
        faces_out = faces_out if order is None else faces_out[order]
    if indexed:
        applied.add("faces")
    if indexed and not same_faces:
        first = int(np.flatnonzero((faces_in != faces_out).any(axis=1))[0])
        reversed_note = " reversed (the transform mirrors)" if mirrored else ""
        _fail(
            failures,
            "faces",
            f"{label} face {first} indexes vertices {faces_out[first].tolist()}, "
            f"the input{reversed_note} {faces_in[first].tolist()}",
        )
    s = linear_scale(matrix)
    scale = max(magnitude(mesh_in.vertices), magnitude(mesh_out.vertices), float(np.abs(matrix[:3, 3]).max()))
    tolerance = POSITION_FACTOR * scale + step
    want_corners = (expected, mesh_in.vertex_map, faces_in)
    got_corners = (mesh_out.vertices, mesh_out.vertex_map, faces_out)
    where = "face {}"
    if indexed:
        errors = vertex_errors(got_corners[:2], want_corners[:2], mesh_in.vertex_count)  # worst of each piece
        where = "vertex {}"
        turned = in_pieces(turned_faces, want_corners, got_corners, tolerance)
    elif mode == "corner":
        errors = in_pieces(corner_errors, want_corners, got_corners, tolerance)
        turned = in_pieces(turned_faces, want_corners, got_corners, tolerance)
    else:
        want, got = expected[faces_in], mesh_out.vertices[faces_out]
        found, unfound = match_faces(want, got, tolerance), match_faces(got, want, tolerance)
        if (found < 0).any() or (unfound < 0).any():
            side, face = ("input", np.argmax(found < 0)) if (found < 0).any() else ("output", np.argmax(unfound < 0))
            _fail(
                failures,
                "positions",
                f"{side} face {int(face)} has no counterpart within {tolerance:.3g} "
                "in the other file (M·input vs output, faces matched by position)",
            )
            found = np.where(found < 0, 0, found)
        got = got[found]
        errors = corner_errors(want, got, tolerance)
        turned = turned_faces(want, got, tolerance)
        del want, got
    del expected, want_corners, got_corners, faces_in, faces_out
    if indexed:
        worst, max_error = errors
    else:
        worst = int(np.argmax(errors)) if len(errors) else 0
        max_error = float(errors[worst]) if len(errors) else 0.0
    record["max_position_error"] = max_error
    record["position_tolerance"] = tolerance
    if not max_error <= tolerance:
        _fail(
            failures,
            "positions",
            f"{label} {where.format(worst)} is {max_error:.3g} from M·input (tolerance {tolerance:.3g})",
        )

    record["faces_turned"] = len(turned)
    if len(turned):
        _fail(failures, "winding", f"{label} face {int(turned[0])} is turned over ({len(turned)} faces in all)")

    # What follows measures surfaces, not stored vertices: the faces become indices of the distinct points.
    mesh_in.weld_faces()
    mesh_out.weld_faces()
    state_in = analyse(mesh_in.vertices, mesh_in.faces, welded=mesh_in.welded)
    state_out = analyse(mesh_out.vertices, mesh_out.faces, welded=mesh_out.welded)
    volume_in, area_in, perimeter_in = surface_measures(mesh_in.vertices, mesh_in.faces)
    volume_out, area_out, _ = surface_measures(mesh_out.vertices, mesh_out.faces)
    closed = state_in["closed"]
    record.update(
        closed_before=closed, closed_after=state_out["closed"], topology=[state_in["topology"], state_out["topology"]]
    )
    if closed:
        applied.update(("closed", "volume"))
    if closed and not state_out["closed"]:
        _fail(
            failures,
            "closed",
            f"{label} was a closed manifold and is not any more ({_JUDGE[state_out['topology']]}: "
            f"{state_out['status']})",
        )

    # coordinates near float64's limit (1e308) overflow the sums: such a mesh's volume and area cannot
    # be measured, so they are not compared (nor reported as NaN, which JSON cannot hold); positions were
    measurable = bool(np.isfinite([volume_in, area_in, perimeter_in, volume_out, area_out]).all())
    volume_want, area_want = volume_in * s**3, area_in * s**2
    closed_measured = closed and measurable
    record["signed_volume_before"] = volume_in if closed_measured else None
    record["signed_volume_after"] = volume_out if closed_measured else None
    record["volume_rel_error"] = _relative(volume_out, volume_want) if closed_measured else None
    record["volume_tolerance"] = (
        max(RELATIVE * abs(volume_want), np.sqrt(3.0) * tolerance * area_want) if closed_measured else None
    )
    meaningful = closed_measured and abs(volume_want) > record["volume_tolerance"]
    if meaningful and state_out["closed"] and np.sign(volume_in) != np.sign(volume_out):
        _fail(
            failures,
            "winding",
            f"{label}'s signed volume changed sign ({volume_in:.9g} -> {volume_out:.9g}): turned inside out",
        )
    scaled = f" (s³ · input = {volume_want:.9g})" if s != 1.0 else ""
    if closed_measured and not abs(volume_out - volume_want) <= record["volume_tolerance"]:
        _fail(
            failures,
            "volume",
            f"{label}'s volume changed from {volume_in:.9g} to {volume_out:.9g}{scaled} "
            f"(relative {record['volume_rel_error']:.3g})",
        )

    if measurable:
        area_tolerance = max(RELATIVE * area_want, np.sqrt(3.0) * tolerance * perimeter_in * s)
        record.update(
            area_before=area_in,
            area_after=area_out,
            area_rel_error=_relative(area_out, area_want),
            area_tolerance=area_tolerance,
        )
    else:
        record.update(area_before=None, area_after=None, area_rel_error=None, area_tolerance=None)
    if measurable and not abs(area_out - area_want) <= area_tolerance:
        scaled = f" (s² · input = {area_want:.9g})" if s != 1.0 else ""
        _fail(
            failures,
            "area",
            f"{label}'s surface area changed from {area_in:.9g} to {area_out:.9g}{scaled} "
            f"(relative {record['area_rel_error']:.3g})",
        )

    return record


def _check_tangents(before, after, folder_in, folder_out, matrix, failures, applied):
    """TANGENT w, the bitangent sign, must follow the handedness: ``w · sign(det W)`` of every
    vertex is the input's times ``sign(det M)`` (bake negates w under a mirror; node mode puts the
    mirror in ``W`` instead)."""
    try:
        signs_in = gltf_scene.gltf_tangent_signs(_plain(before), folder_in)
        signs_out = gltf_scene.gltf_tangent_signs(_plain(after), folder_out)
    except (KeyError, IndexError, TypeError, ValueError, OSError):
        return  # a layout the plain tangent reader cannot follow: the test is reported skipped
    if not signs_in:
        return
    applied.add("tangents")
    if [(n, p, len(w)) for n, p, _, w in signs_in] != [(n, p, len(w)) for n, p, _, w in signs_out]:
        _fail(failures, "tangents", "the TANGENT attributes of the mesh instances differ in number or length")
        return
    flip = float(np.sign(np.linalg.det(matrix[:3, :3])))
    for (node, p, hand_in, w_in), (_, _, hand_out, w_out) in zip(signs_in, signs_out, strict=True):
        wrong = np.flatnonzero(w_out * hand_out != w_in * hand_in * flip)
        if len(wrong):
            expected = "negated, the transform mirrors" if flip < 0 else "kept"
            _fail(
                failures,
                "tangents",
                f"nodes[{node}] primitive {p}: TANGENT w (bitangent sign) of vertex "
                f"{int(wrong[0])} is wrong ({len(wrong)} vertices in all; expected {expected})",
            )
            return


def _plain(loaded):
    """A glTF whose buffers the plain tangent reader cannot read (meshopt, Draco, integers) as its decoded GLB."""
    from rotcli.formats import Source
    from rotcli.formats.gltf_decode import needs_decoding

    if not needs_decoding(loaded.gltf) or not gltf_scene.has_tangents(loaded.gltf):
        return loaded  # (without tangents there is nothing to decode, and the loader kept no bytes)
    source = mesh_io.decoded_source(Source(loaded.data, Path(loaded.name), loaded.format))
    return mesh_io.LoadedFile(
        loaded.name, "glb", "binary", [], mesh_io.read_gltf_json(source.data, loaded.name, "glb"), (), source.data
    )


def _summary(records):
    def values(key):
        return [r[key] for r in records if r.get(key) is not None]

    measured = [r for r in records if "max_position_error" in r]
    worst: dict[str, Any] = max(measured, key=lambda r: r["max_position_error"], default={})
    return {
        "max_position_error": worst.get("max_position_error", 0.0),
        "position_tolerance": worst.get("position_tolerance", 0.0),
        "volume_before": float(sum(values("signed_volume_before"))),
        "volume_after": float(sum(values("signed_volume_after"))),
        "area_before": float(sum(values("area_before"))),
        "area_after": float(sum(values("area_after"))),
        "max_volume_rel_error": max(values("volume_rel_error"), default=0.0),
        "max_area_rel_error": max(values("area_rel_error"), default=0.0),
    }


def _concatenate(meshes):
    vertices, faces, offset = [], [], 0
    for mesh in meshes:
        vertices.append(mesh.vertices)
        faces.append(mesh.faces + offset)
        offset += len(mesh.vertices)
    if not meshes:
        return mesh_io.WorldMesh("", None, np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64))
    return mesh_io.WorldMesh(
        "all meshes",
        None,
        np.concatenate(vertices),
        np.concatenate(faces),
        welded=all(m.welded for m in meshes) and len(meshes) == 1,
    )


def _relative(value, reference):
    scale = abs(reference)
    return float(abs(value - reference) / scale) if scale > 0 else float(abs(value - reference))


def _fail(failures, test, message):
    failures.setdefault(test, message)


def _extensions(document):
    used = document.get("extensionsUsed")
    return used if isinstance(used, list) else []


def draco_steps(loaded):
    """Mesh-space position steps of a glTF's Draco streams, as the streams state them.

    A stream's POSITION quantisation (range over ``2^bits - 1``) is parsed
    from its bitstream; a stream that cannot be parsed is left out
    (:func:`position_step` then assumes :data:`DRACO_POSITION_BITS`).

    Parameters
    ----------
    loaded : rotcli.ops.scene.meshes.LoadedFile
        A glTF or GLB.

    Returns
    -------
    dict
        ``{bufferView index: step}``.
    """
    if loaded.gltf is None or _DRACO not in _extensions(loaded.gltf):
        return {}
    from rotcli.errors import RotcliError
    from rotcli.formats import Source, gltf_document
    from rotcli.formats.draco_bitstream import read_quantization

    try:
        doc = gltf_document.load(Source(loaded.data, Path(loaded.name), loaded.format))
    except RotcliError:
        return {}
    steps = {}
    for mesh in doc.items("meshes"):
        for prim in mesh.get("primitives", []):
            ext = (prim.get("extensions") or {}).get(_DRACO) or {}
            index, ids = ext.get("bufferView"), ext.get("attributes") or {}
            if not isinstance(index, int) or index in steps or "POSITION" not in ids:
                continue
            try:
                view = doc.items("bufferViews")[index]
                start = view.get("byteOffset", 0)
                stream = bytes(memoryview(doc.buffer(view["buffer"]))[start : start + view["byteLength"]])
                attributes = read_quantization(stream)
            except (RotcliError, LookupError, TypeError):
                continue
            for attribute in attributes:
                q = attribute.quantization
                if attribute.unique_id == ids["POSITION"] and q is not None and q.transform == "quantization":
                    steps[index] = q.range / (2**q.bits - 1)
    return steps


def position_step(document, draco=None):
    """The largest world-space step of a glTF's integer position grid (0.0 when every position is a float).

    ``KHR_mesh_quantization`` integers step by one (``1 / max`` when
    normalised) in mesh space; a Draco primitive's positions by the step its
    stream states (``draco``, from :func:`draco_steps`), else by its bounding
    box's longest side over ``2^11 - 1`` (:data:`DRACO_POSITION_BITS`). Each is
    scaled by the largest column norm of the instance's world matrix.

    Parameters
    ----------
    document : dict
        The glTF JSON.
    draco : dict, optional
        ``{bufferView index: mesh-space step}`` of the Draco streams whose quantisation was parsed.

    Returns
    -------
    float
    """
    accessors, meshes, step = document.get("accessors", []), document.get("meshes", []), 0.0
    for _, m, world in gltf_scene.gltf_instances(document):
        stretch = float(np.linalg.norm(world[:3, :3], axis=0).max())
        for prim in meshes[m].get("primitives", []):
            position = (prim.get("attributes") or {}).get("POSITION")
            acc = accessors[position] if position is not None else {}
            ctype = acc.get("componentType", _FLOAT)
            ext = (prim.get("extensions") or {}).get(_DRACO)
            stated = (draco or {}).get(ext.get("bufferView")) if isinstance(ext, dict) else None
            if stated is not None:
                step = max(step, stretch * stated)
            elif ext is not None and "min" in acc and "max" in acc:
                side = max(float(hi) - float(lo) for hi, lo in zip(acc["max"], acc["min"], strict=False))
                step = max(step, stretch * side / (2**DRACO_POSITION_BITS - 1))
            elif ctype != _FLOAT and ctype in _INTEGER_MAX:
                step = max(step, stretch / (_INTEGER_MAX[ctype] if acc.get("normalized") else 1.0))
    return step
