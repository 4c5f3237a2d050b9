"""``rotcli info``: format, counts, bounds and manifold properties of a mesh file."""

import click

from rotcli.cli.output import echo_json, format_readable


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("input_path", metavar="INPUT", type=click.Path(allow_dash=True))
@click.option("--from", "fmt", metavar="FORMAT",
              help="Format of INPUT when its extension does not say (stl, obj, gltf, glb, ...).")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON document (full float precision) instead of text.")
def command(input_path, fmt, as_json):
    """Report counts, bounds and manifold properties of a mesh file.

    Shows the format and encoding (binary/ASCII STL, glTF/GLB, OBJ), counts
    (vertices, faces, meshes, nodes, materials, textures, animations, skins),
    the world-space bounding box, its centre and the centroid (mean of the
    distinct vertex positions), and for every mesh whether it is a closed
    oriented 2-manifold, its volume, area and genus, and which judged it
    (topology: manifold3d, or past ROTCLI_MANIFOLD_MAX_FACES faces, default
    4194304, a sorted edge list that needs a twelfth of the memory). STL
    triangles are welded at coincident corners first. Draco/meshopt glTF is
    counted but not decoded.

    Example:

    \b
        $ rotcli info part.stl
        $ rotcli info scene.glb --json | jq '.meshes[] | select(.closed | not)'
    """
    from rotcli.api import info as file_info

    info = file_info(input_path, fmt=fmt)
    if as_json:
        echo_json(info)
        return
    for line in format_text(info):
        click.echo(line)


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
        size = [hi - lo if hi is not None and lo is not None else None for lo, hi in zip(bounds["min"], bounds["max"])]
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
        "  ".join(cell.rjust(w) if i in right else cell.ljust(w) for i, (cell, w) in enumerate(zip(r, widths))).rstrip()
        for r in table
    ]


def _mesh_label(row):
    name = row["name"] or "-"
    return name if row["node"] in (None, row["name"]) else f"{name} @ {row['node']}"


def _number(value):
    return "-" if value is None else format_readable(value)


def _vector(values):
    return " ".join(_number(v) for v in values)
