"""``rotcli doctor``: the versions and the OpenGL this machine gives rotcli, for bug reports."""

import click

from rotcli.cli.output import echo_json


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object instead of text.")
@click.option(
    "--timeout",
    type=click.FloatRange(min=0, min_open=True),
    default=30.0,
    show_default=True,
    metavar="SECONDS",
    help="Give up on an OpenGL platform whose probe takes longer than this.",
)
def command(as_json, timeout):
    """Report the versions and the OpenGL rotcli runs with.

    Prints what 'rotcli --version' prints (rotcli, Python, numpy, trimesh,
    manifold3d, OpenImageIO, pyrender, PyOpenGL, click, ...), then for each
    offscreen OpenGL platform (EGL, OSMesa) the renderer, vendor and version
    of a context created in a child process, or why none could be created,
    and whether the Khronos glTF-Validator (node + npm package) and a Draco
    decoder (DracoPy) are available. Paste it into bug reports.

    Exit status: 0 when 'rotcli render' can create its context
    (PYOPENGL_PLATFORM, default egl), 1 when it cannot (the report says
    why and what to try). The validator and Draco are optional.

    Example:

    \\b
        $ rotcli doctor
        $ rotcli doctor --json > doctor.json
        $ PYOPENGL_PLATFORM=osmesa rotcli doctor
    """
    from rotcli.api import doctor
    from rotcli.errors import CheckFailed
    from rotcli.ops.doctor.environment import report_lines

    found = doctor(timeout=timeout)
    if as_json:
        echo_json(found)
    else:
        click.echo("\n".join(report_lines(found)))
    rendering = found["rendering"]
    if not found["ok"]:
        probe = next((p for p in rendering["platforms"] if p["platform"] == rendering["platform"]), None)
        reason = probe["error"] if probe else "no context"
        raise CheckFailed(
            f"rotcli render cannot create an OpenGL context here (PYOPENGL_PLATFORM="
            f"{rendering['platform']}: {reason}); {rendering['hint']}"
        )
