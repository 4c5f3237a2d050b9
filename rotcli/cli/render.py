"""``rotcli render``: before/after pictures, optionally checked against a golden image."""

import click

from rotcli.cli.compare import threshold_options, thresholds_from


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("input_path", metavar="INPUT")
@click.option("-r", "--rotate", "specs", multiple=True, metavar="SPEC",
              help="A rotation spec (see 'rotcli matrix --help'); repeat to compose. "
                   "Without -r the input is drawn alone.")
@click.option("--pivot", default="origin", show_default=True, metavar="origin|center|centroid|X,Y,Z",
              help="Rotate about the origin, the bounding-box centre, the vertex centroid, or a point.")
@click.option("-o", "--output", required=True, metavar="IMAGE",
              help="The picture; its extension picks the format (.png, .exr, .tif, .jpg).")
@click.option("--size", default="512", show_default=True, metavar="N|WxH", help="Size of one panel in pixels.")
@click.option("--view", "view", default="iso", show_default=True, metavar="VIEW[,VIEW...]",
              help="iso, front, back, left, right, top, bottom; several make a grid, one row per view.")
@click.option("--background", default="white", show_default=True, metavar="COLOR",
              help="Opaque background: white, black, gray, lightgray, darkgray, #rrggbb or #rgb.")
@click.option("--labels/--no-labels", default=True, show_default=True, help="Small 'BEFORE ISO' labels in the panels.")
@click.option("--before", "before_path", metavar="PATH", help="Also write the before column alone.")
@click.option("--after", "after_path", metavar="PATH", help="Also write the after column alone.")
@click.option("--golden", "golden_path", metavar="REF",
              help="Compare the picture with REF (thresholds as in 'rotcli compare'); "
                   "exit 1 on mismatch or missing REF.")
@click.option("--update-golden", is_flag=True,
              help="With --golden: rewrite REF from this picture and exit 0 (also ROTCLI_UPDATE_GOLDEN=1).")
@threshold_options
def command(input_path, specs, pivot, output, size, view, background, labels, before_path, after_path,
            golden_path, update_golden, metric, fail, failpercent, warn, warnpercent):
    """Render INPUT before | after a rotation, side by side, with one shared camera.

    Both panels use the same camera, fitted to a sphere holding the original
    and the rotated geometry, so the picture shows the rotation itself.
    Views use a Y-up frame: front looks along -Z from +Z, top looks down -Y
    (screen up = -Z), iso looks from (+1,+1,+1). Lights are fixed relative to
    the camera, anti-aliasing is 4x MSAA and nothing is random: the same
    command writes the same bytes. Rendering uses EGL (PYOPENGL_PLATFORM=egl
    unless set); without an OpenGL context it exits 4.

    With --golden REF, a mismatch exits 1 and writes NAME.diff.png beside the
    output; a missing REF is written and exits 1 (a missing baseline is not a
    pass); --update-golden rewrites REF and exits 0.

    Example:

    \b
        rotcli render part.stl -r x:-90 -o part.png
        rotcli render scene.glb -r y:90 --pivot center --view iso,top --size 256 -o turn.png
        rotcli render part.stl -r zup-to-yup -o out/part.png --golden tests/golden/part.png
    """
    from rotcli.errors import UsageError
    from rotcli.ops import golden, images, render

    panel = render.parse_size(size)
    views = render.parse_views(view)
    colour = render.parse_colour(background)
    limits = thresholds_from(metric, fail, failpercent, warn, warnpercent)
    for path in (output, before_path, after_path, golden_path):
        if path is not None:
            images.check_writable_name(path)
    if after_path is not None and not specs:
        raise UsageError("--after needs a rotation (-r SPEC)")
    if update_golden and golden_path is None:
        raise UsageError("--update-golden needs --golden REF")
    rotation, pivot_value = _rotation(specs, pivot)
    meshes = render.load_meshes(input_path)
    matrix = None
    if rotation is not None:
        from rotcli.core.matrix import about_pivot
        from rotcli.ops.pivot import pivot_point

        matrix = about_pivot(rotation, pivot_point(pivot_value, render.world_positions(meshes)))
    picture = render.render_picture(meshes, matrix, size=panel, views=views, background=colour, labels=labels)
    render.write_picture(picture, output, before_path=before_path, after_path=after_path)
    if golden_path is not None:
        result = golden.check_golden(output, golden_path, limits, update=golden.update_requested(update_golden),
                                     background=colour)
        if result.status == "updated":
            click.echo(f"rotcli: updated golden image {golden_path}", err=True)
    return 0


def _rotation(specs, pivot):
    """Parse the specs (``None`` when there are none) and the pivot, before any file is read."""
    from rotcli.core.spec import parse_specs
    from rotcli.errors import UsageError
    from rotcli.ops.pivot import parse_pivot

    pivot_value = parse_pivot(pivot)
    if not specs:
        if not (isinstance(pivot_value, str) and pivot_value == "origin"):
            raise UsageError("--pivot needs a rotation (-r SPEC)")
        return None, pivot_value
    return parse_specs(list(specs)), pivot_value
