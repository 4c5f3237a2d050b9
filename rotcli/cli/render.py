"""``rotcli render``: before/after pictures of one file or a batch, optionally checked against golden images."""

import click

from rotcli.cli.batch import batch_options
from rotcli.cli.compare import threshold_options, thresholds_from

UPDATE_SCOPES = ("missing", "failed", "all")
_UPDATE = "--update-golden"
_UPDATE_SCOPE = "--update-golden-scope"
#: The environment variables worth trying when no OpenGL context can be made (see 'rotcli doctor').
_NO_CONTEXT_VARIABLES = (
    "environment variables to try: PYOPENGL_PLATFORM=egl or PYOPENGL_PLATFORM=osmesa, "
    "EGL_PLATFORM=surfaceless, LIBGL_ALWAYS_SOFTWARE=1; 'rotcli doctor' shows which works"
)


class _RenderCommand(click.Command):
    """``--update-golden`` is a flag; its scope comes only as ``--update-golden=SCOPE``.

    click gives an option with an optional value (``is_flag=False, flag_value=...``)
    the next word as its value when that word is no option, so
    ``--update-golden bracket.obj`` took the file as the scope (click 8.1 and 8.3
    alike). Rewriting ``--update-golden=SCOPE`` into a hidden option before click
    parses keeps the next word an input on every click version.
    """

    def parse_args(self, ctx, args):
        rewritten = []
        for i, arg in enumerate(args):
            if arg == "--":
                rewritten += args[i:]
                break
            if arg.startswith(_UPDATE + "="):
                rewritten += [_UPDATE, _UPDATE_SCOPE, arg[len(_UPDATE) + 1 :]]
            else:
                rewritten.append(arg)
        return super().parse_args(ctx, rewritten)


@click.command(cls=_RenderCommand, context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("inputs", nargs=-1, required=True, metavar="INPUT...")
@click.option(
    "-r",
    "--rotate",
    "-t",
    "--transform",
    "specs",
    multiple=True,
    metavar="SPEC",
    help="A transform spec: rotation, scale, mirror, translate (see 'rotcli matrix --help'; "
    "-t/--transform is the same option); repeat to compose. Without -r the input is drawn alone.",
)
@click.option(
    "--pivot",
    default="origin",
    show_default=True,
    metavar="origin|center|centroid|X,Y,Z",
    help="Rotate about the origin, the bounding-box centre, the vertex centroid, or a point.",
)
@click.option(
    "-o",
    "--output",
    metavar="IMAGE",
    help="The picture of a single INPUT; its extension picks the format (.png, .exr, .tif, .jpg).",
)
@click.option("--out-dir", metavar="DIR", help="Write one picture per INPUT into DIR (names from --name).")
@click.option(
    "--name",
    "template",
    default="{stem}.png",
    show_default=True,
    metavar="TEMPLATE",
    help="With --out-dir: picture names, fields {stem} {name} {ext} {parent} {index} {view} "
    "(with {view}, one picture per view).",
)
@click.option("--size", default="512", show_default=True, metavar="N|WxH", help="Size of one panel in pixels.")
@click.option(
    "--view",
    "view",
    default="iso",
    show_default=True,
    metavar="VIEW[,VIEW...]",
    help="iso, front, back, left, right, top, bottom; several make a grid, one row per view.",
)
@click.option(
    "--background",
    default="white",
    show_default=True,
    metavar="COLOR",
    help="Opaque background: white, black, gray, lightgray, darkgray, #rrggbb or #rgb.",
)
@click.option("--labels/--no-labels", default=True, show_default=True, help="Small 'BEFORE ISO' labels in the panels.")
@click.option("--before", "before_path", metavar="PATH", help="Also write the before column alone (with -o).")
@click.option("--after", "after_path", metavar="PATH", help="Also write the after column alone (with -o).")
@click.option(
    "--golden",
    "golden_path",
    metavar="REF",
    help="With -o: compare the picture with REF (thresholds as in 'rotcli compare').",
)
@click.option(
    "--golden-dir",
    metavar="DIR",
    help="With --out-dir: compare each picture with the baseline of the same name in DIR.",
)
@click.option(
    _UPDATE,
    "update_flag",
    is_flag=True,
    help="Rewrite baselines: --update-golden=missing (absent ones), --update-golden=failed (missing or "
    "failed ones; a bare --update-golden), --update-golden=all. The scope takes '=' only. "
    "Also ROTCLI_UPDATE_GOLDEN=SCOPE (1 = failed).",
)
@click.option(_UPDATE_SCOPE, "update_scope", type=click.Choice(UPDATE_SCOPES), hidden=True)
@click.option(
    "--allow-update-in-ci",
    is_flag=True,
    help="With CI set: a baseline written by this run does not fail it (it is still reported as a "
    "write made on CI, never as a pass).",
)
@click.option(
    "--golden-per-renderer",
    "per_renderer",
    is_flag=True,
    help="Check and write each baseline under the GL renderer's own name, {stem}.{renderer}.png "
    "(without it, such a file is used when it exists).",
)
@click.option(
    "--hash-library",
    "hash_path",
    metavar="FILE.json",
    help="Check each picture's pixel hash against FILE (as pytest-mpl): an equal hash passes without reading "
    "a baseline; baselines are read only on a mismatch, for the diff; --update-golden writes hashes into it.",
)
@click.option(
    "--strict",
    is_flag=True,
    help="A picture with a warning fails (exit 1, 'fail' in the reports, the warning as the reason): a "
    "material library or texture not found or not decodable, a material not defined, a golden check's "
    "warning verdict; no baseline is rewritten from an input that warned.",
)
@click.option("--report", "report_dir", metavar="DIR", help="Write DIR/index.html and DIR/report.json.")
@click.option("--junit", "junit_path", metavar="FILE", help="Write JUnit XML, one testcase per picture.")
@batch_options(
    jobs_help="Worker processes, each with its own OpenGL context.",
    scheduler_help="Render each file as one task on a Dask cluster (as in 'rotcli apply --scheduler').",
)
@click.option(
    "--describe",
    is_flag=True,
    help="Print how each INPUT picture was made (its rotcli provenance: version, GL renderer, size, "
    "views, camera, lighting, thresholds, input name, geometry hash) instead of rendering.",
)
@click.option("--json", "as_json", is_flag=True, help="With --describe: one JSON object per picture, in a list.")
@threshold_options
def command(
    inputs,
    specs,
    pivot,
    output,
    out_dir,
    template,
    size,
    view,
    background,
    labels,
    before_path,
    after_path,
    golden_path,
    golden_dir,
    update_flag,
    update_scope,
    allow_update_in_ci,
    per_renderer,
    hash_path,
    strict,
    report_dir,
    junit_path,
    jobs,
    scheduler,
    scheduler_timeout,
    describe,
    as_json,
    metric,
    fail,
    failpercent,
    warn,
    warnpercent,
):
    """Render INPUT before | after a rotation, side by side, with one shared camera.

    Both panels use the same camera, fitted to a sphere holding the original
    and the rotated geometry, so the picture shows the rotation itself.
    Views use a Y-up frame: front looks along -Z from +Z, top looks down -Y
    (screen up = -Z), iso looks from (+1,+1,+1). Lights are fixed relative to
    the camera, anti-aliasing is 4x MSAA and nothing is random: the same
    command writes the same bytes, alone or in a batch. Rendering uses EGL
    (PYOPENGL_PLATFORM=egl unless set); without an OpenGL context it exits 4.

    Many inputs with --out-dir are drawn in one process with one OpenGL
    context (--jobs N: N processes). --golden-dir checks each picture
    against the baseline of the same name: a mismatch writes NAME.diff.png
    and NAME.triptych.png (EXPECTED | ACTUAL | DIFF) beside the picture; a
    missing baseline is written for review and fails (with CI=true it is not
    written); --update-golden rewrites missing or failed baselines
    (--update-golden=missing|failed|all: the scope takes '=' only). With CI
    set, a baseline written by an update is reported as written on CI and
    exits 1 unless --allow-update-in-ci. Exit 0
    when every picture passes (warnings included), 1 on a failure or a
    missing baseline (with --strict, a picture with a warning is a failure);
    an unreadable input is reported and the batch goes on.
    When problems mix, the batch's code is the same for any input order: 4
    (no OpenGL context, an output that cannot be written) over 3 (an
    unreadable input) over 2 over 1 (a failed check, a missing baseline, a
    baseline written on CI). Without an OpenGL context every input gets an
    error record, the reports are still written and the exit code is 4.
    A picture, diff or triptych of an earlier run is removed when its input
    now fails with an error.

    OBJ textures are found as viewers find them (beside the MTL, '\\' as
    '/', any letter case, after map_Kd options); a material library or
    texture not found or not decodable, a glTF image that does not decode or
    a material no library defines is one warning line, naming the file and
    where it was looked for, and is in every report.

    Example:

    \b
        rotcli render part.stl -r x:-90 -o part.png
        rotcli render scene.glb -r y:90 --pivot center --view iso,top --size 256 -o turn.png
        rotcli render part.stl -r zup-to-yup -o out/part.png --golden tests/golden/part.png
        rotcli render assets/*.glb --out-dir out --golden-dir golden --report report --junit junit.xml
        rotcli render --describe golden/part.png

    Every PNG carries its provenance in text chunks (rotcli version, GL
    renderer, size, views, the camera, lighting, thresholds, the input's
    name and a hash of its triangles); --describe prints it. A golden
    check draws the new picture with the baseline's recorded camera, so a
    scale, a move or a mirror of the asset fails; a baseline without one is
    checked with a fitted camera and a warning to refresh it. A baseline
    drawn by another GL renderer is named in the result; NAME.RENDERER.png
    beside NAME.png (RENDERER: the GL renderer string in lower case, runs of
    other characters as '-', e.g. llvmpipe-llvm-15-0-6-256-bits) is that
    renderer's own baseline, used when it exists (--golden-per-renderer:
    always, created if missing).
    """
    import os

    from rotcli.errors import UsageError

    if describe:
        return _describe(inputs, as_json)
    if as_json:
        raise UsageError("--json goes with --describe")
    from rotcli.ops.golden import golden
    from rotcli.ops.golden.render_batch import DEFAULT_TEMPLATE, FileTask, PictureTask, RenderSettings, plan_batch
    from rotcli.ops.render import images, render

    panel = render.parse_size(size)
    views = render.parse_views(view)
    colour = render.parse_colour(background)
    limits = thresholds_from(metric, fail, failpercent, warn, warnpercent)
    batch = out_dir is not None
    if batch == (output is not None):
        raise UsageError("say where the pictures go: -o IMAGE for one input, or --out-dir DIR")
    if not batch and len(inputs) > 1:
        raise UsageError(f"-o names one picture but {len(inputs)} inputs were given: use --out-dir DIR")
    named = template if template != DEFAULT_TEMPLATE else None
    for flag, value, mode in (
        ("--golden", golden_path, "-o"),
        ("--before", before_path, "-o"),
        ("--after", after_path, "-o"),
        ("--golden-dir", golden_dir, "--out-dir"),
        ("--name", named, "--out-dir"),
    ):
        if value is not None and mode != ("--out-dir" if batch else "-o"):
            raise UsageError(f"{flag} goes with {mode}")
    for path in (output, before_path, after_path, golden_path):
        if path is not None:
            images.check_writable_name(path)
    if after_path is not None and not specs:
        raise UsageError("--after needs a rotation (-r SPEC)")
    update_scope = update_scope or ("failed" if update_flag else None)
    if per_renderer and golden_path is None and golden_dir is None:
        raise UsageError("--golden-per-renderer needs --golden REF or --golden-dir DIR")
    if update_scope is not None and golden_path is None and golden_dir is None and hash_path is None:
        raise UsageError("--update-golden needs --golden REF, --golden-dir DIR or --hash-library FILE")
    _check_scope_words(inputs, update_flag)
    checking = golden_path is not None or golden_dir is not None
    scope = golden.update_scope(update_scope) if checking or hash_path is not None else None
    hashes = None
    if hash_path is not None:
        from rotcli.ops.golden import hash_library

        hashes = hash_library.load(hash_path)
    rotation, pivot_value = _rotation(specs, pivot)
    if batch:
        tasks = plan_batch(list(inputs), out_dir=out_dir, template=template, views=views, golden_dir=golden_dir)
    else:
        tasks = [FileTask(inputs[0], (PictureTask(views, output, golden_path, before_path, after_path),))]
    settings = RenderSettings(
        rotation=rotation,
        pivot=pivot_value,
        size=panel,
        background=colour,
        labels=labels,
        limits=limits if checking else None,
        scope=scope,
        ci=golden.in_ci(),
        allow_ci_writes=allow_update_in_ci,
        per_renderer=per_renderer,
        remove_stale=batch,
        hashes=hashes,
        hash_path=hash_path,
        hash_root=out_dir if batch else os.path.dirname(os.path.abspath(output)),
        strict=strict,
    )
    executor = None
    if scheduler is not None:
        from rotcli.ops.run.cluster import cluster_executor

        executor = cluster_executor(scheduler, scheduler_timeout, jobs=jobs)
    # with a hash library a missing baseline is only a missing diff, said in each picture's message
    absent = golden_dir if golden_dir is not None and hash_path is None and not os.path.isdir(golden_dir) else None
    return _run(
        tasks,
        settings,
        jobs,
        batch=batch,
        report_dir=report_dir,
        junit_path=junit_path,
        executor=executor,
        absent_golden_dir=absent,
    )


def _run(tasks, settings, jobs, *, batch, report_dir, junit_path, executor=None, absent_golden_dir=None):
    """Render every task, print one line per problem, write the reports; return the exit code.

    When ``absent_golden_dir`` (a ``--golden-dir`` that did not exist) leaves
    every picture ``missing``, that is said in one line instead of one per picture.
    """
    from rotcli.cli import exit_code_for
    from rotcli.errors import RenderEnvironmentError
    from rotcli.ops.golden import render_report
    from rotcli.ops.golden.render_batch import environment_records, run_tasks

    records = []
    no_context = None
    done = 0
    # a termination signal raises rotcli.interrupt.Interrupted here; rotcli.cli.main reports it (exit 128 + N)
    try:
        for file_records in run_tasks(tasks, settings, jobs, executor=executor):
            done += 1
            for record in file_records:
                if record["status"] == "error":
                    record["exit_code"] = exit_code_for(_error_instance(record["error"]))
                if absent_golden_dir is None or record["status"] != "missing":
                    _print_record(record)
                records.append(record)
    except RenderEnvironmentError as exc:
        # no OpenGL context: nothing can be drawn, but every input still gets its record and the reports
        no_context = exc
        for record in environment_records(tasks[done:], exc, remove_stale=settings.remove_stale):
            record["exit_code"] = exit_code_for(exc)
            records.append(record)
    if settings.hashes is not None:
        from rotcli.ops.golden import hash_library

        hash_library.store_entries(settings.hash_path, settings.hashes, records)
    code = render_report.batch_exit_code(records)
    if report_dir is not None or junit_path is not None:
        _write_reports(records, settings, code, report_dir, junit_path)
    if no_context is not None:
        failed = sum(1 for r in records if r["status"] == "error")
        click.echo(
            f"rotcli: error: {no_context} ({failed} of {len(records)} pictures not drawn; {_NO_CONTEXT_VARIABLES})",
            err=True,
        )
        return code
    missing = sum(1 for r in records if r["status"] == "missing")
    if absent_golden_dir is not None and missing:
        if settings.ci:
            advice = (
                "CI is set, so none was created; run the same command with --update-golden=missing outside CI, "
                "check the new images and commit them"
            )
        else:
            them = "it" if missing == 1 else "them"
            advice = f"wrote {them} from the pictures: check {them} and keep {them} (a missing baseline is not a pass)"
        click.echo(
            f"rotcli: error: golden directory {absent_golden_dir} does not exist: {missing} "
            f"{'baseline' if missing == 1 else 'baselines'} missing; {advice}",
            err=True,
        )
        if missing == len(records):
            return code
    if batch:
        click.echo(
            f"rotcli: {_summary(render_report.totals(records))}"
            + (f" (report: {report_dir}/index.html)" if report_dir else ""),
            err=True,
        )
    return code


def _print_record(record):
    from rotcli.ops.golden.render_report import STRICT

    status = record["status"]
    warned = record.get("warnings", [])
    strict = status == "fail" and record["message"].startswith(STRICT)
    for message in warned:
        click.echo(f"rotcli: {'error: ' + STRICT if strict else 'warning: '}{message}", err=True)
    if strict and warned and record["message"].startswith(STRICT + warned[0]):
        return  # each reason is on a line above
    if status in ("error", "fail", "missing"):
        click.echo(f"rotcli: error: {record['message']}", err=True)
    elif status == "warn":
        click.echo(f"rotcli: warning: golden check: {record['message']}", err=True)
    elif status in ("updated", "created") and record.get("hash"):
        click.echo(f"rotcli: {record['message']}", err=True)
    elif status in ("updated", "created"):
        click.echo(f"rotcli: {status} golden image {record['golden']}", err=True)
    elif status == "ci-write":
        click.echo(f"rotcli: {'error' if record['exit_code'] else 'warning'}: {record['message']}", err=True)


def _summary(totals):
    """``9 pictures: 5 passed, 2 failed, 1 missing, 1 error``."""
    parts = []
    words = {"ci_writes": "written on CI"}
    for key in ("passed", "warned", "failed", "missing", "ci_writes", "errors", "updated", "created", "rendered"):
        if totals[key]:
            word = "error" if key == "errors" and totals[key] == 1 else words.get(key, key)
            parts.append(f"{totals[key]} {word}")
    noun = "picture" if totals["pictures"] == 1 else "pictures"
    return f"{totals['pictures']} {noun}: " + ", ".join(parts) if parts else f"no {noun}"


def _write_reports(records, settings, code, report_dir, junit_path):
    from pathlib import Path

    from rotcli.ops.golden import render_report
    from rotcli.ops.render.offscreen import gl_renderer_name

    drawn = any(r["image"] for r in records)
    document = render_report.build_report(
        records, limits=settings.limits, gl_renderer=gl_renderer_name() if drawn else None, exit_code=code
    )
    if report_dir is not None:
        from rotcli.ops.golden.render_html import write_html_report

        render_report.write_json(Path(report_dir) / "report.json", document)
        write_html_report(report_dir, document)
    if junit_path is not None:
        from rotcli.ops.golden.render_junit import write_junit

        write_junit(junit_path, records, gl_renderer=document["gl_renderer"], rotcli_version=document["rotcli_version"])


def _describe(paths, as_json):
    """Print the provenance recorded in each picture (``render --describe``); exit 0."""
    import json

    from rotcli.ops.render import provenance

    described = [(path, provenance.read(path)) for path in paths]
    if as_json:
        click.echo(
            json.dumps(
                [{"file": str(path), "provenance": fields or None} for path, fields in described],
                indent=2,
                sort_keys=True,
            )
        )
    else:
        for path, fields in described:
            click.echo("\n".join(provenance.describe_lines(path, fields)))
    return 0


def _error_instance(name):
    """An instance of the rotcli error class called ``name`` (for its exit code)."""
    from rotcli import errors

    cls = getattr(errors, str(name), None)
    if not (isinstance(cls, type) and issubclass(cls, errors.RotcliError)):
        cls = errors.RotcliError
    return cls.__new__(cls)


def _check_scope_words(inputs, update_flag):
    """``--update-golden all`` (the old spelling) leaves ``all`` an input: say how to write it instead."""
    import os

    from rotcli.errors import UsageError

    for word in inputs:
        if update_flag and word in UPDATE_SCOPES and not os.path.exists(word):
            raise UsageError(f"no input file {word!r}: an update scope takes '=' (--update-golden={word})")


def _rotation(specs, pivot):
    """Parse the specs (``None`` when there are none) and the pivot, before any file is read."""
    from rotcli.core.spec import parse_specs
    from rotcli.errors import UsageError
    from rotcli.ops.scene.pivot import parse_pivot

    pivot_value = parse_pivot(pivot)
    if not specs:
        if not (isinstance(pivot_value, str) and pivot_value == "origin"):
            raise UsageError("--pivot needs a rotation (-r SPEC)")
        return None, pivot_value
    return parse_specs(list(specs)), pivot_value
