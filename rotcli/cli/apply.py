"""``rotcli apply``: rotate mesh files."""

import json
import sys

import click

from rotcli.cli.batch import batch_options, cluster_executor, progress
from rotcli.cli.output import format_number

MODES = ("node", "bake")


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("inputs", nargs=-1, required=True, metavar="INPUT...")
@click.option(
    "-r",
    "--rotate",
    "-t",
    "--transform",
    "specs",
    multiple=True,
    required=True,
    metavar="SPEC",
    help="A transform spec: rotation, scale, mirror, translate (see 'rotcli matrix --help'; "
    "-t/--transform is the same option); repeat to compose, first applied first.",
)
@click.option(
    "-o", "--output", metavar="OUTPUT", help="Output file ('-' for standard output); its extension picks the format."
)
@click.option(
    "--out-dir", metavar="DIR", help="Write each output into DIR under its input's file name (created if missing)."
)
@click.option("--in-place", is_flag=True, help="Replace each input (atomically).")
@click.option(
    "--pivot",
    default="origin",
    show_default=True,
    metavar="origin|center|centroid|X,Y,Z",
    help="Rotate about the origin, the bounding-box centre, the vertex centroid, or a point.",
)
@click.option(
    "--mode",
    type=click.Choice(MODES),
    help="glTF: node adds a root node (default), bake rewrites vertex data. STL/OBJ are always baked.",
)
@click.option("--check", is_flag=True, help="Re-read each output and verify it independently (exit 1 on failure).")
@click.option(
    "--render",
    "render_path",
    metavar="IMAGE",
    help="Also write each input's before/after picture; with several inputs name them with a field, "
    "e.g. pics/{stem}.png (fields as in 'rotcli render --name').",
)
@click.option("--strict", is_flag=True, help="Fail (exit 3) when a cross-format run cannot carry something over.")
@click.option("--dry-run", is_flag=True, help="Print the plan and the matrix; write nothing.")
@batch_options(
    jobs_help="Process files in parallel.",
    scheduler_help="Run each file as one task on a Dask cluster (tcp://HOST:8786; auto: DASK_SCHEDULER_ADDRESS). "
    "Workers must see the same paths. Needs the dask extra: pip install '.[dask]' in a "
    "rotcli checkout.",
)
@click.option("--json", "as_json", is_flag=True, help="Print one JSON record per file on stdout.")
@click.option(
    "--fsync",
    "durable",
    is_flag=True,
    help="Flush each output to disk before renaming it into place (survives power loss; slower).",
)
@click.option("--from", "input_format", metavar="FORMAT", help="Format of the input (needed for '-').")
@click.option("--to", "output_format", metavar="FORMAT", help="Format of the output (default for '-': the input's).")
def command(
    inputs,
    specs,
    output,
    out_dir,
    in_place,
    pivot,
    mode,
    check,
    render_path,
    strict,
    dry_run,
    jobs,
    scheduler,
    scheduler_timeout,
    as_json,
    durable,
    input_format,
    output_format,
):
    """Rotate mesh files (STL, OBJ, glTF/GLB; PLY, OFF, 3MF through trimesh).

    Same-format runs change only what the rotation changes; cross-format runs
    go through trimesh and say on stderr what could not be carried over.
    Outputs are written atomically; inputs are never modified without
    --in-place.

    Example:

    \b
        rotcli apply part.stl -r zup-to-yup -o part-yup.stl
        rotcli apply scene.glb -r y:90 --pivot center -o turned.glb --check
        rotcli apply *.obj -r x:-90 --out-dir yup/ --jobs 2
        rotcli apply assets/*.glb -r zup-to-yup --out-dir /shared/out --scheduler tcp://HOST:8786
        cat in.stl | rotcli apply - --from stl -r x:90 -o - > out.stl
    """
    from rotcli.core.spec import parse_specs
    from rotcli.errors import UsageError
    from rotcli.ops.scene.pivot import parse_pivot
    from rotcli.ops.transform.apply import plan_outputs

    matrix = parse_specs(specs)
    pivot_value = parse_pivot(pivot)
    if output is None and out_dir is None and not in_place and not dry_run:
        raise UsageError("say where the result goes: -o OUTPUT, --out-dir DIR or --in-place")
    plan = plan_outputs(
        list(inputs),
        output=output,
        out_dir=out_dir,
        in_place=in_place,
        input_format=input_format,
        output_format=output_format,
        mode=mode,
    )
    to_stdout = output == "-"
    if to_stdout and (as_json or dry_run):
        raise UsageError("-o - writes the mesh to standard output; it cannot be combined with --json or --dry-run")
    if check and ("-" in inputs or to_stdout):
        raise UsageError("--check needs a file input and a file output")
    pictures = None
    if render_path:
        if "-" in inputs:
            raise UsageError("--render draws input files, not standard input")
        from rotcli.ops.golden.render_batch import plan_apply_pictures

        pictures = {task.input: task for task in plan_apply_pictures(list(inputs), render_path)}
    from rotcli.ops.run.batch import executor_for, run_batch
    from rotcli.ops.transform.apply import apply_task

    options = {
        "pivot": pivot_value,
        "strict": strict,
        "write": not dry_run,
        "check": check and not dry_run,
        "durable": durable,
    }
    if to_stdout and not dry_run:
        options["stdout"] = sys.stdout.buffer  # one input: the serial executor, this process
    tasks = [(job, matrix, options) for job in plan]
    if scheduler is not None:
        executor = cluster_executor(scheduler, scheduler_timeout, jobs, inputs, output)
    else:
        executor = executor_for(jobs, len(tasks))
    outcomes = run_batch(apply_task, tasks, executor=executor)
    exit_code = 0
    records = []
    for outcome in progress(outcomes, len(tasks), show=len(tasks) > 1 and sys.stderr.isatty(), label="rotating"):
        for message in outcome.warnings:
            click.echo(f"rotcli: warning: {message}", err=True)
        record, data = outcome.value if outcome.value is not None else (None, None)
        if outcome.error is not None:
            from rotcli.cli import batch_exit_code

            click.echo(f"rotcli: error: {' '.join(str(outcome.error).splitlines())}", err=True)
            exit_code = batch_exit_code(exit_code, outcome.error)
            if as_json and record is not None:
                click.echo(json.dumps(record))
            continue
        records.append(record)
        if data is not None:
            sys.stdout.buffer.write(data)
            sys.stdout.buffer.flush()
        elif as_json:
            click.echo(json.dumps(record))
        elif dry_run:
            _print_plan(record)
    if pictures and records and not dry_run:
        exit_code = _render(pictures, records) or exit_code
    return exit_code


def _render(pictures, records):
    """Draw each rotated input before | after its record's matrix, in one process and one
    OpenGL renderer; return the first problem's exit code (0: all drawn)."""
    from rotcli.cli.render import _run
    from rotcli.ops.golden.render_batch import RenderSettings

    code = 0
    for record in records:
        settings = RenderSettings(rotation=_array(record["matrix"]))  # the pivot is in the matrix
        code = code or _run([pictures[record["input"]]], settings, 1, batch=False, report_dir=None, junit_path=None)
    return code


def _array(rows):
    import numpy as np

    return np.array(rows, dtype=np.float64)


def _print_plan(record):
    destination = record["output"] or "(no output named)"
    click.echo(
        f"{record['input']} -> {destination}  [{record['format']} -> {record['output_format']}, "
        f"{record['mode']}, {record['path']}, {record['counts'].get('vertices', 0)} vertices]"
    )
    for row in record["matrix"]:
        click.echo("  " + " ".join(format_number(v) for v in row))
    for loss in record["losses"]:
        click.echo(f"  would lose: {loss}")
