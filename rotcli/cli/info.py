"""``rotcli info``: format, counts, bounds and manifold properties of a mesh file."""

import click

from rotcli.cli.batch import batch_options, cluster_executor, progress
from rotcli.cli.output import echo_json, format_readable


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("inputs", nargs=-1, required=True, metavar="INPUT...")
@click.option(
    "--from",
    "fmt",
    metavar="FORMAT",
    help="Format of the inputs when their extensions do not say (stl, obj, gltf, glb, ...).",
)
@click.option(
    "--json",
    "as_json",
    is_flag=True,
    help="Print one JSON document (full float precision) instead of text; with several inputs, "
    "one compact JSON object per line (JSON Lines).",
)
@batch_options(
    jobs_help="Read files in parallel.",
    scheduler_help="Read each file as one task on a Dask cluster (tcp://HOST:8786; auto: DASK_SCHEDULER_ADDRESS). "
    "Workers must see the same paths. Needs the dask extra: pip install '.[dask]' in a "
    "rotcli checkout.",
)
def command(inputs, fmt, as_json, jobs, scheduler, scheduler_timeout):
    """Report counts, bounds and manifold properties of mesh files.

    Shows the format and encoding (binary/ASCII STL, glTF/GLB, OBJ), counts
    (vertices, faces, meshes, nodes, materials, textures, animations, skins),
    the world-space bounding box, its centre and the centroid (mean of the
    distinct vertex positions), and for every mesh whether it is a closed
    oriented 2-manifold, its volume, area and genus, and which judged it
    (topology: manifold3d, or past ROTCLI_MANIFOLD_MAX_FACES faces, default
    524288, a sorted edge list that needs a twelfth of the memory). STL
    triangles are welded at coincident corners first. Draco, meshopt and
    quantized glTF is decoded (Draco needs: pip install 'rotcli[draco]').

    With several inputs the text report has one block per file under a
    "==> FILE <==" line, and --json prints one object per line, in input
    order, each with its "file"; an unreadable input gets one error line on
    stderr (and with --json a {"file", "error", "exit"} record), the others
    are still read, and the exit code is the first failure's (as in apply).

    Example:

    \b
        $ rotcli info part.stl
        $ rotcli info scene.glb --json | jq '.meshes[] | select(.closed | not)'
        $ rotcli info library/*.stl --json --jobs 2 > library.jsonl
    """
    from rotcli.errors import UsageError

    if list(inputs).count("-") > 1:
        raise UsageError("'-' (standard input) can be read only once")
    if len(inputs) == 1 and scheduler is None:
        from rotcli.api import info as file_info

        info = file_info(inputs[0], fmt=fmt)
        if as_json:
            echo_json(info)
            return
        for line in format_text(info):
            click.echo(line)
        return
    return _batch(list(inputs), fmt, as_json, jobs, scheduler, scheduler_timeout)


def _batch(inputs, fmt, as_json, jobs, scheduler, scheduler_timeout):
    """Report on files through the batch runner (input order, per-file errors); return the exit code.

    One input (on a cluster) prints what it prints locally: one document, no header, no error record.
    """
    import json
    import sys

    from rotcli.cli import batch_exit_code, exit_code_for
    from rotcli.ops.inspect.info import info_task
    from rotcli.ops.run.batch import executor_for, run_batch

    tasks = [(path, fmt) for path in inputs]
    if scheduler is not None:
        executor = cluster_executor(scheduler, scheduler_timeout, jobs, inputs, None)
    else:
        executor = executor_for(jobs, len(tasks))
    outcomes = run_batch(info_task, tasks, executor=executor)
    exit_code = 0
    first = True
    several = len(inputs) > 1
    shown = progress(outcomes, len(tasks), show=several and sys.stderr.isatty(), label="reading")
    for path, outcome in zip(inputs, shown, strict=True):
        for message in outcome.warnings:
            click.echo(f"rotcli: warning: {message}", err=True)
        if outcome.error is not None:
            message = " ".join(str(outcome.error).splitlines())
            click.echo(f"rotcli: error: {message}", err=True)
            exit_code = batch_exit_code(exit_code, outcome.error)
            if as_json and several:
                record = {"file": path, "error": message, "exit": exit_code_for(outcome.error)}
                click.echo(json.dumps(record, ensure_ascii=False, separators=(",", ":")))
            continue
        if as_json:
            if several:
                click.echo(json.dumps(outcome.value, ensure_ascii=False, allow_nan=False, separators=(",", ":")))
            else:
                echo_json(outcome.value)
            continue
        if not first:
            click.echo("")
        first = False
        if several:
            click.echo(f"==> {path} <==")
        for line in format_text(outcome.value):
            click.echo(line)
    return exit_code


def format_text(info):
    """Lines of the text report for a :func:`rotcli.ops.inspect.info.file_info` dict."""
    counts = info["counts"]
    pairs = [
        ("file", info["file"]),
        ("format", info["format"] + (f" ({info['encoding']})" if info["encoding"] else "")),
        ("geometry", info["geometry"]),
    ]
    pairs += [(key, str(counts[key])) for key in counts]
    bounds = info["bounds"]
    if bounds is None:
        pairs.append(("bounds", "none (no vertices)"))
    else:
        size = [
            hi - lo if hi is not None and lo is not None else None
            for lo, hi in zip(bounds["min"], bounds["max"], strict=True)
        ]
        pairs += [
            ("bbox min", _vector(bounds["min"])),
            ("bbox max", _vector(bounds["max"])),
            ("bbox size", _vector(size)),
            ("center", _vector(bounds["center"])),
            ("centroid", _vector(bounds["centroid"])),
        ]
    width = max(len(key) for key, _ in pairs)
    lines = [f"{key + ':':<{width + 1}} {value}" for key, value in pairs]
    if info["meshes"]:
        lines.append("")
        lines += _table(info["meshes"])
    return lines


def _table(rows):
    header = ("#", "name", "vertices", "faces", "closed", "volume", "area", "genus", "status", "topology")
    table = [header]
    for index, row in enumerate(rows):
        closed = "-" if row["closed"] is None else ("yes" if row["closed"] else "no")
        table.append(
            (
                str(index),
                _mesh_label(row),
                str(row["vertices"]),
                str(row["faces"]),
                closed,
                _number(row["volume"]),
                _number(row["area"]),
                "-" if row["genus"] is None else str(row["genus"]),
                row["status"],
                row["topology"] or "-",
            )
        )
    widths = [max(len(r[i]) for r in table) for i in range(len(header))]
    right = {0, 2, 3, 5, 6, 7}
    return [
        "  ".join(
            cell.rjust(w) if i in right else cell.ljust(w) for i, (cell, w) in enumerate(zip(r, widths, strict=True))
        ).rstrip()
        for r in table
    ]


def _mesh_label(row):
    name = row["name"] or "-"
    return name if row["node"] in (None, row["name"]) else f"{name} @ {row['node']}"


def _number(value):
    return "-" if value is None else format_readable(value)


def _vector(values):
    return " ".join(_number(v) for v in values)
