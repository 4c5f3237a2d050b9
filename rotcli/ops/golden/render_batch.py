"""Many pictures in one process: plan the names, render each file, check each picture.

``rotcli render INPUT... --out-dir DIR`` is a list of :class:`FileTask` (one
per input, holding one :class:`PictureTask` per picture it gives) run by
:func:`render_file`, a top-level, picklable function that never raises for a
bad input: it returns one record per picture (schema in
:mod:`rotcli.ops.golden.render_report`). :func:`run_tasks` runs it on the batch
runner (:mod:`rotcli.ops.run.batch`, as ``apply`` does): in the CLI's process
(one shared OpenGL renderer, :mod:`rotcli.ops.render.offscreen`), in worker
processes (``--jobs``: each with its own renderer,
:func:`rotcli.ops.render.offscreen.start_worker`) or on a Dask cluster, so a
picture's bytes never depend on how the batch was run.

Output names come from a template (``--name``, default ``{stem}.png``) with the
fields of :data:`TEMPLATE_FIELDS`. With ``{view}`` in the template each view
is a picture of its own; without it the views make one grid per file, as a
single-file render does.
"""

from __future__ import annotations

import os
import string
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from rotcli.errors import RenderEnvironmentError, RotcliError, RotcliWarning, UsageError

if TYPE_CHECKING:
    from rotcli.records import RenderRecord

DEFAULT_TEMPLATE = "{stem}.png"
#: ``--name`` fields: what each one is for the input ``models/chair.v2.glb``.
TEMPLATE_FIELDS = {
    "stem": "the file name without its last extension (chair.v2)",
    "name": "the file name (chair.v2.glb)",
    "ext": "the extension without its dot (glb)",
    "parent": "the name of the folder holding the file (models)",
    "view": "the view name (iso); with it, every view is a picture of its own",
    "index": "the input's position on the command line, from 1",
}


@dataclass(frozen=True)
class RenderSettings:
    """What every picture of a batch shares (picklable).

    Attributes
    ----------
    rotation : ndarray, shape (4, 4) or None
        The rotation without its pivot (``None``: draw the input alone).
    pivot : str or ndarray
        :func:`rotcli.ops.scene.pivot.parse_pivot` value, resolved per file.
    size : (int, int)
    background : (float, float, float)
    labels : bool
    limits : rotcli.ops.golden.compare.Thresholds or None
        Thresholds for golden checks.
    scope : str or None
        Golden update scope (:data:`rotcli.ops.golden.golden.SCOPES`).
    ci : bool
        ``CI`` is set: missing baselines are never created silently, and a
        baseline written by an update is a ``ci-write`` record.
    allow_ci_writes : bool
        ``--allow-update-in-ci``: a ``ci-write`` record does not fail the batch.
        ``CI`` is set: missing baselines are never created silently.
    per_renderer : bool
        Baselines are always the renderer's own (:func:`renderer_baseline`), created if need be.
    remove_stale : bool
        An ``--out-dir`` batch: an input that errors has its earlier run's pictures removed.
    hashes : dict or None
        ``--hash-library``: its entries (:func:`rotcli.ops.golden.hash_library.load`), ``None`` without it.
    hash_path, hash_root : str or None
        The library file, and the folder its picture names are relative to.
    strict : bool
        ``--strict``: a picture that passed with a warning fails
        (:func:`rotcli.ops.golden.render_report.strict_record`), and no baseline
        is rewritten from an input its reading warned about.
    """

    rotation: object = None
    pivot: object = "origin"
    size: tuple = (512, 512)
    background: tuple = (1.0, 1.0, 1.0)
    labels: bool = True
    limits: object = None
    scope: str | None = None
    ci: bool = False
    allow_ci_writes: bool = False
    per_renderer: bool = False
    remove_stale: bool = False
    hashes: dict | None = None
    hash_path: str | None = None
    hash_root: str | None = None
    strict: bool = False


@dataclass(frozen=True)
class PictureTask:
    """One picture: the views it draws, where it goes, and its baseline (or ``None``)."""

    views: tuple
    output: str
    golden: str | None = None
    before: str | None = None
    after: str | None = None


@dataclass(frozen=True)
class FileTask:
    """One input file and its pictures."""

    input: str
    pictures: tuple = field(default_factory=tuple)


def plan_batch(inputs, *, out_dir, template=DEFAULT_TEMPLATE, views=("iso",), golden_dir=None, option="--name"):
    """One :class:`FileTask` per input, output names from ``template`` under ``out_dir``.

    Parameters
    ----------
    inputs : list of str
    out_dir : str or os.PathLike
    template : str
        ``--name``: a relative path with ``{field}`` parts (:data:`TEMPLATE_FIELDS`)
        ending in an image extension.
    views : tuple of str
    golden_dir : str or os.PathLike, optional
        Baselines: each picture's baseline has the picture's path relative to ``out_dir``.
    option : str
        The command-line option that gave ``template``, for messages.

    Raises
    ------
    UsageError
        A bad template, a name outside ``out_dir``, or two pictures with one name
        (checked before any work starts).
    """
    from rotcli.ops.render import images

    fields = _template_fields(template, option)
    per_view = "view" in fields
    seen: dict[str, object] = {}
    tasks = []
    for index, path in enumerate(inputs, start=1):
        if str(path) == "-":
            raise UsageError("render reads files, not standard input: give a file name")
        source = Path(path)
        pictures = []
        for group in [(v,) for v in views] if per_view else [tuple(views)]:
            values = {
                "stem": source.stem,
                "name": source.name,
                "ext": source.suffix.lstrip("."),
                "parent": source.resolve().parent.name,
                "view": group[0],
                "index": str(index),
            }
            relative = template.format(**values)
            if Path(relative).is_absolute() or ".." in Path(relative).parts or not Path(relative).name:
                raise UsageError(f"bad {option} {template!r}: {relative!r} must be a file name inside its folder")
            images.check_writable_name(relative)
            output = Path(out_dir) / relative
            key = os.path.normcase(os.path.normpath(str(output)))
            if key in seen:
                raise UsageError(
                    f"{seen[key]} and {path} would both be rendered to {output}: "
                    f"use {option} with {{stem}}, {{parent}}, {{name}} or {{index}} to tell them apart"
                )
            seen[key] = path
            golden = None if golden_dir is None else str(Path(golden_dir) / relative)
            pictures.append(PictureTask(views=group, output=str(output), golden=golden))
        tasks.append(FileTask(input=str(path), pictures=tuple(pictures)))
    return tasks


def render_file(task: FileTask, settings: RenderSettings) -> list[RenderRecord]:
    """Render (and check) every picture of one input; never raises for a problem with this file.

    Only a missing OpenGL context (:class:`~rotcli.errors.RenderEnvironmentError`)
    is raised: it concerns every file, so the batch stops.

    Parameters
    ----------
    task : FileTask
    settings : RenderSettings

    Returns
    -------
    list of dict
        One record per picture (:func:`rotcli.ops.golden.render_report.picture_record`),
        in the task's order, each with a ``warnings`` list of messages.
    """
    import dataclasses

    started = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RotcliWarning)
        records = []
        try:
            meshes, matrix = _load(task.input, settings)
        except RenderEnvironmentError:
            raise  # no OpenGL context: no file can be drawn, the batch stops (exit 4)
        except RotcliError as exc:
            records = [_error_record(task.input, picture, exc, settings.remove_stale) for picture in task.pictures]
        else:
            if settings.strict and any(issubclass(w.category, RotcliWarning) for w in caught):
                settings = dataclasses.replace(settings, scope=None)  # a failing picture makes no baseline
            for picture in task.pictures:
                try:
                    records.append(_picture(task.input, picture, meshes, matrix, settings))
                except RenderEnvironmentError:
                    raise
                except RotcliError as exc:
                    records.append(_error_record(task.input, picture, exc, settings.remove_stale))
    messages = [str(w.message) for w in caught if issubclass(w.category, RotcliWarning)]
    seconds = (time.perf_counter() - started) / max(1, len(records))
    for i, record in enumerate(records):
        record["seconds"] = round(seconds, 4)
        record["warnings"] = messages if i == 0 else []
    if settings.strict:
        from rotcli.ops.golden.render_report import strict_record

        records = [strict_record(record, messages) for record in records]
    return records


def environment_records(tasks, exc, *, remove_stale=False):
    """Error records for every picture of ``tasks``, none of which could be drawn because of ``exc``.

    For a batch stopped by a :class:`~rotcli.errors.RenderEnvironmentError`
    (no OpenGL context): each input still gets its record, and pictures of an
    earlier run are removed as for any error (:func:`remove_stale_outputs`).
    """
    records = []
    for task in tasks:
        for picture in task.pictures:
            record = _error_record(task.input, picture, exc, remove_stale)
            record["seconds"], record["warnings"] = 0.0, []
            records.append(record)
    return records


def remove_stale_outputs(picture):
    """Delete what an earlier run wrote for ``picture`` (picture, columns, diff, triptych); return the paths removed.

    Called when the picture cannot be drawn now, so that nothing in the output
    folder describes an earlier run.
    """
    from rotcli.ops.golden import golden

    removed = []
    paths = [picture.output, picture.before, picture.after]
    paths += [golden.diff_path(picture.output), golden.triptych_path(picture.output)]
    for path in paths:
        if path is None:
            continue
        try:
            Path(path).unlink()
        except OSError:
            continue  # absent, or not ours to remove: the error record still says the picture failed
        removed.append(str(path))
    return removed


def _error_record(input_path, picture, exc, remove_stale):
    from rotcli.ops.golden import render_report

    record = render_report.error_record(input_path, picture, exc)
    # an --out-dir batch holds no picture of an earlier run; a single -o destination stays as it was on error
    record["removed"] = remove_stale_outputs(picture) if remove_stale else []
    if record["removed"]:
        record["message"] += f" (removed the earlier run's {', '.join(record['removed'])})"
    return record


def run_tasks(tasks, settings, jobs=1, executor=None):
    """Yield the records of every task (``list`` per task), in input order.

    Parameters
    ----------
    tasks : list of FileTask
    settings : RenderSettings
    jobs : int
        Worker processes (:func:`rotcli.ops.run.batch.executor_for`); 1 renders
        in this process with its shared renderer.
    executor : object, optional
        An executor of :mod:`rotcli.ops.run.batch` (``--scheduler``: a Dask
        cluster whose worker processes each hold their own OpenGL context);
        ``jobs`` is then unused.

    Raises
    ------
    rotcli.interrupt.Interrupted
        A termination signal arrived (after the workers were stopped).
    RenderEnvironmentError
        No OpenGL context.
    """
    import functools

    from rotcli.ops.render.offscreen import start_worker
    from rotcli.ops.run.batch import executor_for, run_batch

    if executor is None:
        executor = executor_for(jobs, len(tasks), initializer=functools.partial(start_worker, *settings.size))
    yield from run_batch(render_task, [(task, settings) for task in tasks], executor=executor)


def render_task(arguments):
    """:func:`render_file` of one ``(FileTask, RenderSettings)`` batch task (top-level, for worker processes)."""
    return render_file(*arguments)


def _load(path, settings):
    from rotcli.core.matrix import about_pivot
    from rotcli.ops.render import render
    from rotcli.ops.scene.pivot import pivot_point

    meshes = render.load_meshes(path)
    matrix = None
    if settings.rotation is not None:
        points = render.world_positions(meshes)
        # an empty scene has no centre; nothing is drawn, so any pivot draws the same picture
        pivot = settings.pivot if len(points) else "origin"
        matrix = about_pivot(settings.rotation, pivot_point(pivot, points))
    return meshes, matrix


def _picture(input_path, picture, meshes, matrix, settings):
    """Draw one picture (with its baseline's camera when there is one) and check it against its baseline."""
    import dataclasses

    from rotcli.ops.golden import golden, render_report

    if picture.golden is not None:
        picture = dataclasses.replace(picture, golden=str(renderer_baseline(picture.golden, settings.per_renderer)))
    if settings.hashes is not None:
        from rotcli.ops.golden import hash_library

        return hash_library.check_picture(input_path, picture, meshes, matrix, settings, _draw)
    baseline = _baseline_fields(picture, settings)
    framing = None
    if baseline is not None and settings.scope != "all":
        framing = _baseline_camera(picture, baseline)
    _draw(input_path, picture, meshes, matrix, settings, framing)
    if picture.golden is None:
        return render_report.picture_record(input_path, picture, "rendered", "")
    result = golden.judge(
        picture.output,
        picture.golden,
        settings.limits,
        scope=settings.scope,
        ci=settings.ci,
        background=settings.background,
    )
    if result.status == "updated" and framing is not None:
        # a rewritten baseline records the camera fitted to the new geometry, not the old baseline's
        _draw(input_path, picture, meshes, matrix, settings, None)
        result = golden.judge(
            picture.output, picture.golden, settings.limits, scope="all", ci=settings.ci, background=settings.background
        )
    change = _renderer_change(baseline)
    message = result.message
    if change is not None and not result.passed:
        message += f"; {change['message']}"
    elif change is not None:
        warnings.warn(f"golden image {picture.golden}: {change['message']}", RotcliWarning, stacklevel=2)
    if settings.ci and result.reference_written:
        record = render_report.ci_write_record(input_path, picture, result, allowed=settings.allow_ci_writes)
    else:
        record = render_report.picture_record(input_path, picture, result.status, message, result)
    return {**record, "renderer_change": change}


def renderer_baseline(path, always=False):
    """The baseline to use for ``path`` on this process's GL renderer: ``{stem}.{renderer}{ext}`` or ``path``.

    The renderer's own baseline (:func:`rotcli.ops.render.provenance.renderer_slug`
    of its GL_RENDERER string, as Playwright names per-platform snapshots) is
    used when it exists, or always with ``always`` (``--golden-per-renderer``),
    so a team can keep baselines of several renderers side by side.
    """
    from rotcli.ops.render.offscreen import gl_strings
    from rotcli.ops.render.provenance import renderer_slug

    path = Path(path)
    own = path.with_name(f"{path.stem}.{renderer_slug(gl_strings()['renderer'])}{path.suffix}")
    return own if always or own.is_file() else path


def _draw(input_path, picture, meshes, matrix, settings, framing):
    """Render and write ``picture`` with its provenance; return the :class:`~rotcli.ops.render.render.Picture`.

    ``framing``: a recorded camera, or ``None`` to fit one.
    """
    from rotcli.ops.golden import render_report
    from rotcli.ops.render import provenance, render

    drawn = render.render_picture(
        meshes,
        matrix,
        size=settings.size,
        views=picture.views,
        background=settings.background,
        labels=settings.labels,
        source=str(input_path),
        framing=framing,
    )
    thresholds = render_report.thresholds_dict(settings.limits) if picture.golden is not None else None
    metadata = provenance.picture_metadata(
        drawn.camera,
        input_path=input_path,
        meshes=meshes,
        matrix=matrix,
        size=settings.size,
        views=picture.views,
        background=settings.background,
        thresholds=thresholds,
    )
    render.write_picture(drawn, picture.output, before_path=picture.before, after_path=picture.after, metadata=metadata)
    return drawn


def _baseline_fields(picture, settings):
    """The provenance recorded in the picture's baseline, ``{}`` when it has none, ``None`` without a baseline."""
    from rotcli.ops.render import provenance

    if picture.golden is None or not Path(picture.golden).is_file():
        return None
    try:
        return provenance.read(picture.golden)
    except RotcliError:
        return {}  # the comparison reports the unreadable baseline


def _baseline_camera(picture, baseline):
    """The camera recorded in ``baseline`` for the picture's views, or ``None`` (with a warning) when it has none."""
    from rotcli.ops.render import images, provenance

    framing = provenance.recorded_camera(baseline, picture.views)
    if framing is None:
        if Path(picture.golden).suffix.lower() not in images.METADATA_EXTENSIONS:
            what, why = "no recorded camera", "a TIFF or JPEG baseline cannot hold one: use PNG or EXR"
        elif "camera" not in baseline:
            what, why = "no recorded camera", "made by an older rotcli"
        else:
            what, why = f"no recorded camera for view {','.join(picture.views)}", "drawn with other views"
        warnings.warn(
            f"golden image {picture.golden} has {what} ({why}): the camera was fitted to the new "
            f"geometry, so a scale or a move of it goes unnoticed; refresh the baseline with "
            f"--update-golden=all",
            RotcliWarning,
            stacklevel=2,
        )
    return framing


def _renderer_change(baseline):
    """``{"baseline", "current", "message"}`` when the baseline was drawn by another GL renderer, else ``None``."""
    from rotcli.ops.render.offscreen import gl_strings

    if not baseline or "gl_renderer" not in baseline:
        return None
    current = gl_strings()["renderer"]
    if baseline["gl_renderer"] == current:
        return None
    message = (
        f"renderer changed: the baseline was drawn by {baseline['gl_renderer']!r}, this picture by "
        f"{current!r} (differences may come from the renderer)"
    )
    return {"baseline": baseline["gl_renderer"], "current": current, "message": message}


def plan_apply_pictures(inputs, path_template):
    """``apply --render``: one before/after picture per input, at ``path_template``.

    Parameters
    ----------
    inputs : list of str
    path_template : str
        A picture path whose file name may hold :data:`TEMPLATE_FIELDS`
        (``pics/{stem}.png``); several inputs need a field that tells them apart.

    Returns
    -------
    list of FileTask

    Raises
    ------
    UsageError
        Fields in the folder part, a bad template, or two inputs with one picture.
    """
    folder, name = os.path.split(path_template)
    if "{" in folder or "}" in folder:
        raise UsageError(f"bad --render {path_template!r}: fields go in the file name, not the folder")
    return plan_batch(inputs, out_dir=folder or ".", template=name, option="--render")


def _template_fields(template, option="--name"):
    """The field names of ``template``; raises UsageError for unknown fields or bad braces."""
    try:
        parsed = list(string.Formatter().parse(template))
    except ValueError as exc:
        raise UsageError(f"bad {option} {template!r}: {exc}") from None
    names = {name for _text, name, _spec, _conv in parsed if name is not None}
    unknown = sorted(n for n in names if n not in TEMPLATE_FIELDS)
    if unknown or any(spec or conv for _t, n, spec, conv in parsed if n is not None):
        raise UsageError(
            f"bad {option} {template!r}: fields are {', '.join('{' + f + '}' for f in TEMPLATE_FIELDS)}"
            " (no format specs)"
        )
    return names
