"""The public Python API: what each ``rotcli`` command does, as functions.

Layer 3 of the design (between :mod:`rotcli.ops` and :mod:`rotcli.cli`): the
commands are thin click wrappers over these functions, so a script and the
command line run the same code. Every name here is also reachable as
``rotcli.<name>`` without importing this module first (``rotcli/__init__.py``
loads it on first use, so ``import rotcli`` stays free of numpy).

Conventions (written once in :mod:`rotcli.core`): right-handed coordinates,
**active** rotations, column vectors ``p' = M @ p``; angles in degrees unless
suffixed (``rad``, ``turn``); several specs compose with the **first applied
first**, ``M = S_n ··· S_1``; a pivot ``c`` gives ``T(c) · M · T(−c)``.

Results are plain JSON-ready dicts (the same objects the commands print with
``--json``), described by the :class:`typing.TypedDict` classes of
:mod:`rotcli.records`, so they pickle, travel between processes
(``concurrent.futures``, Dask) and serialise as they are. Problems raise :class:`rotcli.errors.RotcliError` subclasses
(never :class:`SystemExit`); lesser news goes through :mod:`warnings` as
:class:`rotcli.errors.RotcliWarning`. Every function is a top-level function
with plain arguments: ``client.map(rotcli.apply_file, sources, targets, ...)``
works as it stands.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

from rotcli.errors import UsageError

if TYPE_CHECKING:  # the record types cost start-up time to create; rotcli.<name> loads them on use
    from collections.abc import Sequence

    import numpy as np
    from numpy.typing import NDArray

    from rotcli.records import ApplyRecord, CompareReport, RenderRecord

    #: A path as the functions take it.
    PathArg = str | os.PathLike[str]
    #: ``--pivot``: a word (``origin``, ``center``, ``centroid``), ``"X,Y,Z"`` or three numbers.
    PivotArg = str | Sequence[float]

__all__ = [
    "apply_file",
    "compare_images",
    "doctor",
    "explain",
    "info",
    "matrix",
    "render_file",
    "versions",
]


def matrix(*specs: str, pivot: PivotArg | None = None) -> NDArray[np.float64]:
    """The 4x4 matrix of one or more rotation specs (``rotcli matrix``).

    Parameters
    ----------
    *specs : str
        Specs such as ``"y:90"``, ``"axis:1,1,0:45"``, ``"quat:1,0,0,0"``,
        ``"zup-to-yup"``, ``"scale:0.01"``; the first is applied first.
    pivot : str or sequence of 3 float, optional
        Rotate about this point: ``T(c) · M · T(−c)``. ``"X,Y,Z"`` or three
        numbers (a matrix has no geometry, so ``center``/``centroid`` are refused).

    Returns
    -------
    numpy.ndarray, shape (4, 4), float64
        Active, for column vectors: ``p' = M @ p``. Right-angle turns about
        the coordinate axes are exact (entries 0 and ±1).

    Raises
    ------
    SpecError
        A spec does not parse or is not an allowed transform.
    UsageError
        No spec, or a bad pivot.

    Examples
    --------
    >>> import rotcli
    >>> rotcli.matrix("y:90") @ [1, 0, 0, 1]
    array([ 0.,  0., -1.,  1.])
    """
    from rotcli.core.matrix import about_pivot

    m = _parse(specs)
    if pivot is not None:
        point = _pivot_value(pivot)
        if isinstance(point, str):
            raise UsageError(f"pivot {pivot!r}: a matrix has no geometry to find the {point} of; give X,Y,Z")
        m = about_pivot(m, point)
    return m


def explain(*specs: str) -> dict[str, Any]:
    """One rotation every way (``rotcli explain --json``).

    Parameters
    ----------
    *specs : str
        As in :func:`matrix`; they are composed first.

    Returns
    -------
    dict
        ``specs``, ``matrix`` (4 rows), ``determinant``, ``orthonormality_error``,
        ``quaternion_wxyz`` / ``quaternion_xyzw`` (canonical, w ≥ 0), ``axis``,
        ``angle_deg``, ``angle_rad``, ``rotation_vector`` (radians),
        ``euler`` (each of the 24 sequences → ``angles_deg`` and
        ``gimbal_lock``) and ``axis_alignment`` (``alpha_deg``, ``beta_deg``,
        ``theta_deg``, ``max_error``, ``note``). Plain floats and lists.

    Raises
    ------
    SpecError, UsageError

    Examples
    --------
    >>> import rotcli
    >>> rotcli.explain("axis:0,0,1:90")["quaternion_xyzw"]
    [0.0, 0.0, 0.7071067811865475, 0.7071067811865476]
    """
    from rotcli.core.describe import describe_transform

    return {"specs": list(specs), **describe_transform(_parse(specs))}


def info(path: PathArg, *, fmt: str | None = None) -> dict[str, Any]:
    """Format, counts, bounds and manifold properties of a mesh file (``rotcli info --json``).

    Parameters
    ----------
    path : str or os.PathLike
        The mesh file (``-`` reads standard input; give ``fmt`` then).
    fmt : str, optional
        The format when the extension does not say (``stl``, ``obj``, ``glb``, ...).

    Returns
    -------
    dict
        ``file``, ``format``, ``encoding``, ``geometry``, ``counts`` (vertices,
        faces, meshes, instances, nodes, materials, textures, animations,
        skins), ``bounds`` (``min``, ``max``, ``center``, ``centroid``, or
        ``None`` without vertices) and ``meshes`` (one row per mesh instance:
        ``closed``, ``volume``, ``area``, ``genus``, ``status`` through manifold3d).

    Raises
    ------
    InputError
        Missing, unreadable, malformed or unsupported input.
    """
    from rotcli.ops.inspect.info import file_info

    return file_info(os.fspath(path), fmt)


def compare_images(
    reference: PathArg,
    actual: PathArg,
    *,
    metric: str = "abs",
    fail: float | None = None,
    failpercent: float | None = None,
    warn: float | None = None,
    warnpercent: float | None = None,
    diff: PathArg | None = None,
) -> CompareReport:
    """Compare an image with a golden reference, like ``idiff`` (``rotcli compare --json``).

    A pixel fails when its error (``abs``: the largest channel difference of
    opaque sRGB in [0, 1]; ``flip``: NVIDIA FLIP) exceeds ``fail``; the
    verdict is ``fail`` when more than ``failpercent`` % of the pixels fail,
    else ``warn`` when more than ``warnpercent`` % exceed ``warn``, else
    ``pass``. Images of different sizes fail. ``None`` thresholds take the
    metric's defaults (:data:`rotcli.ops.golden.compare.DEFAULTS`), which pass
    renderer noise and fail a rotation 2° off.

    A mismatch is a result, not an error: read ``report["verdict"]``.

    Parameters
    ----------
    reference, actual : str or os.PathLike
        Image files (PNG, EXR, TIFF, JPEG, ...).
    metric : {"abs", "flip"}
    fail, failpercent, warn, warnpercent : float, optional
    diff : str or os.PathLike, optional
        Also write a difference image here (when the sizes match).

    Returns
    -------
    CompareReport

    Raises
    ------
    InputError
        An image is missing or unreadable.
    UsageError
        A bad metric or threshold, or a ``diff`` name of no known image format.
    """
    from rotcli.ops.golden import compare
    from rotcli.ops.render import images

    limits = compare.thresholds(metric, fail=fail, failpercent=failpercent, warn=warn, warnpercent=warnpercent)
    if diff is not None:
        images.check_writable_name(diff)
    report = compare.compare_files(reference, actual, limits)
    if diff is not None and report.mean_error is not None:
        compare.write_diff(diff, reference, actual, limits)
    return report.to_dict()


def render_file(
    src: PathArg,
    image: PathArg,
    *specs: str,
    pivot: PivotArg = "origin",
    size: int | tuple[int, int] | list[int] | str = 512,
    views: str | Sequence[str] = "iso",
    background: str | Sequence[float] = "white",
    labels: bool = True,
    before: PathArg | None = None,
    after: PathArg | None = None,
    golden: PathArg | None = None,
    update_golden: bool | str = False,
    metric: str = "abs",
    fail: float | None = None,
    failpercent: float | None = None,
    warn: float | None = None,
    warnpercent: float | None = None,
) -> RenderRecord:
    """Render a mesh file before | after a rotation with one shared camera (``rotcli render -o``).

    The picture is drawn by the same per-file step as ``rotcli render`` and its
    batches (:func:`rotcli.ops.golden.render_batch.render_file`), so its bytes are
    those of the command.

    Parameters
    ----------
    src : str or os.PathLike
        The mesh file.
    image : str or os.PathLike
        The picture; its extension picks the format (``.png``, ``.exr``, ``.tif``, ``.jpg``).
    *specs : str
        The rotation (as in :func:`matrix`); none draws the input alone.
    pivot : str or sequence of 3 float
        ``"origin"``, ``"center"`` (bounding box), ``"centroid"``, ``"X,Y,Z"`` or a point.
    size : int, (int, int) or str
        One panel: ``512``, ``(640, 480)`` or ``"640x480"``.
    views : str or sequence of str
        ``iso``, ``front``, ``back``, ``left``, ``right``, ``top``, ``bottom``;
        several make a grid, one row each (``"iso,top"`` or ``["iso", "top"]``).
    background : str or sequence of 3 float
        Opaque background: a name, ``#rrggbb`` or sRGB in [0, 1].
    labels : bool
        Small "BEFORE ISO" labels in the panels.
    before, after : str or os.PathLike, optional
        Also write the before / after column alone.
    golden : str or os.PathLike, optional
        Compare the picture with this baseline (thresholds as in
        :func:`compare_images`). A missing baseline is written for review
        and fails (with ``CI`` set it is not written).
    update_golden : bool or {"missing", "failed", "all"}
        With ``golden``: rewrite the baseline when it is missing, missing or
        failing (``True``), or always; also ``ROTCLI_UPDATE_GOLDEN``.
    metric, fail, failpercent, warn, warnpercent
        Golden thresholds, as in :func:`compare_images`.

    Returns
    -------
    RenderRecord
        The picture's record, as in ``rotcli render --report``'s ``report.json``.

    Raises
    ------
    CheckFailed
        The golden check failed or the baseline was missing; ``.record`` is the
        record (``diff`` and ``triptych`` name the images written beside the picture).
    InputError, UsageError, OutputError
    RenderEnvironmentError
        No OpenGL context (EGL) can be created.
    """
    import warnings

    from rotcli import errors
    from rotcli.ops.golden import compare, golden as golden_check
    from rotcli.ops.golden.render_batch import FileTask, PictureTask, RenderSettings, render_file as render_planned
    from rotcli.ops.render import images, render

    panel = render.parse_size(_size_text(size))
    view_names = render.parse_views(views if isinstance(views, str) else ",".join(views))
    colour = render.parse_colour(background)
    limits = compare.thresholds(metric, fail=fail, failpercent=failpercent, warn=warn, warnpercent=warnpercent)
    src, image = os.fspath(src), os.fspath(image)
    before, after, golden = (None if p is None else os.fspath(p) for p in (before, after, golden))
    for path in (image, before, after, golden):
        if path is not None:
            images.check_writable_name(path)
    if after is not None and not specs:
        raise UsageError("--after needs a rotation (-r SPEC)")
    if update_golden and golden is None:
        raise UsageError("--update-golden needs --golden REF")
    pivot_value = _pivot_value(pivot)
    rotation = _parse(specs) if specs else None
    if rotation is None and not (isinstance(pivot_value, str) and pivot_value == "origin"):
        raise UsageError("--pivot needs a rotation (-r SPEC)")
    scope = golden_check.update_scope(update_golden or None) if golden is not None else None
    settings = RenderSettings(
        rotation=rotation,
        pivot=pivot_value,
        size=panel,
        background=colour,
        labels=labels,
        limits=limits if golden is not None else None,
        scope=scope,
        ci=golden_check.in_ci(),
    )
    task = FileTask(src, (PictureTask(view_names, image, golden, before, after),))
    (record,) = render_planned(task, settings)
    for message in record["warnings"]:
        warnings.warn(message, errors.RotcliWarning, stacklevel=2)
    if record["status"] == "error":  # the per-file step records errors; a Python caller gets the exception
        cls = getattr(errors, str(record["error"]), None)
        cls = cls if isinstance(cls, type) and issubclass(cls, errors.RotcliError) else errors.RotcliError
        failure = cls.__new__(cls)
        Exception.__init__(failure, record["message"])
        raise failure
    if not record["passed"]:
        failure = errors.CheckFailed(record["message"])
        failure.record = record
        raise failure
    if record["status"] == "warn":
        warnings.warn(f"golden check: {record['message']}", errors.RotcliWarning, stacklevel=2)
    return record


def apply_file(
    src: PathArg,
    dst: PathArg | None,
    *specs: str,
    mode: str | None = None,
    pivot: PivotArg = "origin",
    check: bool = False,
    strict: bool = False,
    dry_run: bool = False,
    durable: bool = False,
    input_format: str | None = None,
    output_format: str | None = None,
) -> ApplyRecord:
    """Rotate one mesh file into ``dst``, atomically (``rotcli apply SRC -o DST``).

    Same-format runs change only what the rotation changes (lossless: see the
    README's fidelity table); another output extension converts through
    trimesh and warns (:class:`~rotcli.errors.RotcliWarning`) about what could
    not be carried over. ``dst`` is written through a temporary file in its
    folder and renamed into place, so it is always either the old file or the
    complete new one; a task that runs twice (a Dask retry) writes the same bytes.

    Parameters
    ----------
    src, dst : str or os.PathLike
        Input and output paths; the output's extension picks its format.
        ``dst`` may be ``None`` only with ``dry_run``. To replace ``src``,
        pass the same path as ``dst``.
    *specs : str
        The rotation (as in :func:`matrix`); the first is applied first.
    mode : {None, "node", "bake"}
        glTF/GLB: ``node`` adds a root node carrying the transform, ``bake``
        rewrites the vertex data. ``None``: ``node`` for glTF/GLB outputs,
        ``bake`` otherwise (STL and OBJ are always baked).
    pivot : str or sequence of 3 float
        ``"origin"``, ``"center"`` (bounding-box centre), ``"centroid"`` (mean
        of the distinct vertices), ``"X,Y,Z"`` or a point.
    check : bool
        Verify the written output independently (world positions, counts,
        volume, area, winding, closedness: the README's ``--check``) before
        it replaces ``dst``.
    strict : bool
        Make any loss of a cross-format run an :class:`~rotcli.errors.InputError`.
    dry_run : bool
        Compute the record, write nothing.
    durable : bool
        ``fsync`` each file before renaming it into place.
    input_format, output_format : str, optional
        Override the formats the file names imply.

    Returns
    -------
    ApplyRecord

    Raises
    ------
    CheckFailed
        ``check`` found a difference; ``dst`` is as it was. ``.record``
        holds the record, with its ``check`` report.
    SpecError, UsageError
        A bad spec, pivot or destination.
    InputError
        Unreadable, malformed or unsupported input, or a loss under ``strict``.
    OutputError
        ``dst`` cannot be written.
    """
    from rotcli.ops.transform.apply import apply_file as apply_planned, plan_outputs

    if dst is None and not dry_run:
        raise UsageError("say where the result goes: give dst (or dry_run=True)")
    m = _parse(specs)
    src, dst = os.fspath(src), None if dst is None else os.fspath(dst)
    if "-" in (src, dst):
        raise UsageError("apply_file reads and writes files; '-' (standard input/output) is for the command line")
    in_place = dst is not None and os.path.exists(dst) and os.path.exists(src) and os.path.samefile(src, dst)
    job = plan_outputs(
        [src],
        output=None if in_place else dst,
        in_place=in_place,
        input_format=input_format,
        output_format=output_format,
        mode=mode,
    )[0]
    record, _ = apply_planned(
        job,
        m,
        pivot=_pivot_value(pivot),
        strict=strict,
        write=not dry_run,
        durable=durable,
        check=check and not dry_run,
    )
    return record


def versions() -> dict[str, Any]:
    """rotcli's, Python's and its dependencies' versions (``rotcli --version --json``).

    Read from the installed distributions' metadata; nothing is imported.

    Returns
    -------
    dict
        ``rotcli``, ``python`` (``version``, ``implementation``), ``platform``
        and ``packages``: name -> version for numpy, trimesh, manifold3d,
        OpenImageIO, pyrender, PyOpenGL, click, orjson, lxml (``None`` when
        missing), and dask/distributed when installed.

    Examples
    --------
    >>> import rotcli
    >>> rotcli.versions()["rotcli"] == rotcli.__version__
    True
    """
    from rotcli.ops.doctor.environment import stack_versions

    return stack_versions()


def doctor(*, timeout: float = 30.0) -> dict[str, Any]:
    """What this machine gives rotcli, for a bug report (``rotcli doctor --json``).

    Everything :func:`versions` says, plus the renderer, vendor and version
    strings of an offscreen OpenGL context created on each platform (EGL,
    OSMesa) in a child process, or why none could be created; whether the
    Khronos glTF-Validator (node and the npm package) and a Draco decoder
    (``DracoPy``) are available.

    Parameters
    ----------
    timeout : float
        Seconds each platform's child process may take before it is stopped.

    Returns
    -------
    dict
        The keys of :func:`versions`, ``rendering`` (``platform``: the one
        ``rotcli render`` uses, ``usable``, ``platforms``: per platform ``ok``,
        ``renderer``, ``vendor``, ``version``, ``error``; ``hint``),
        ``gltf_validator``, ``draco`` and ``ok`` (rendering is usable). Never
        raises for what is missing: that is the report.
    """
    from rotcli.ops.doctor.environment import report

    return report(timeout=timeout)


def _parse(specs: Sequence[str]) -> NDArray[np.float64]:
    """Compose spec strings (at least one) into a 4x4 matrix."""
    from rotcli.core.spec import parse_specs

    if not specs:
        raise UsageError("give at least one rotation spec, e.g. 'y:90'")
    for spec in specs:
        if not isinstance(spec, str):
            raise UsageError(
                f"a spec is a string such as 'y:90', got {type(spec).__name__} {spec!r}; "
                "pass several specs as separate arguments (*specs)"
            )
    return parse_specs(specs)


def _pivot_value(pivot: PivotArg) -> str | NDArray[np.float64]:
    """A pivot word or point from a string (``--pivot`` syntax) or a sequence of three numbers."""
    from rotcli.ops.scene.pivot import parse_pivot

    if isinstance(pivot, str):
        return parse_pivot(pivot)
    try:
        values = [float(v) for v in pivot]
    except (TypeError, ValueError):
        values = []
    if len(values) != 3:
        raise UsageError(f"bad pivot {pivot!r}: expected origin, center, centroid, 'X,Y,Z' or three numbers")
    return parse_pivot(",".join(repr(v) for v in values))


def _size_text(size: int | tuple[int, int] | list[int] | str) -> str:
    if isinstance(size, (tuple, list)):
        return "x".join(str(v) for v in size)
    return str(size)
