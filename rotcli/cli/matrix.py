"""``rotcli matrix``: print the 4x4 matrix of transform specs."""

import json

import click

from rotcli.cli.output import format_number

FORMATS = ("text", "json", "gltf")


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("specs", nargs=-1, required=True, metavar="SPEC...")
@click.option("--pivot", metavar="X,Y,Z", help="Rotate about this point: T(c) M T(-c).")
@click.option("--inverse", is_flag=True, help="Print the inverse transform.")
@click.option("--passive", is_flag=True, help="Print the passive (frame) matrix, the transpose of the active one.")
@click.option(
    "--format",
    "fmt",
    type=click.Choice(FORMATS),
    default="text",
    show_default=True,
    help="text: 4 lines of 4 numbers; json: nested rows; gltf: 16 column-major numbers of a node.matrix.",
)
@click.option(
    "--precision",
    type=click.IntRange(0, 17),
    metavar="N",
    help="Round to N digits after the decimal point (default: shortest exact form).",
)
def command(specs, pivot, inverse, passive, fmt, precision):
    """Print the 4x4 matrix of one or more transform specs.

    Several specs compose with the first applied first: M = Sn ... S2 S1.
    Active transforms, column vectors (p' = M p), degrees unless suffixed.

    Spec forms: x:A  y:A  z:A  axis:X,Y,Z:A  euler:SEQ:A1,A2,A3
    quat:W,X,Y,Z  quat-xyzw:X,Y,Z,W  rotvec:X,Y,Z  align:X1,Y1,Z1:X2,Y2,Z2
    zup-to-yup  yup-to-zup  scale:S  translate:X,Y,Z  mirror:x|y|z
    mirror:NX,NY,NZ  matrix:9 or 16 numbers (a similarity: rotation or
    mirror times a uniform scale, plus a translation)

    Example:

    \b
        $ rotcli matrix y:90
        0 0 1 0
        0 1 0 0
        -1 0 0 0
        0 0 0 1
        $ rotcli matrix z:90 --pivot 1,0,0 --format gltf
        $ rotcli matrix mirror:z scale:0.01
    """
    from rotcli.api import matrix
    from rotcli.core.matrix import invert

    m = matrix(*specs, pivot=pivot)
    if inverse:
        m = invert(m)
    if passive:
        m = invert(m)
    if fmt == "text":
        for row in m:
            click.echo(" ".join(format_number(v, precision) for v in row))
        return
    values = m.T.reshape(-1) if fmt == "gltf" else m
    click.echo(json.dumps(_rounded(values.tolist(), precision)))


def _rounded(data, precision):
    if isinstance(data, list):
        return [_rounded(item, precision) for item in data]
    value = data if precision is None else round(data, precision)
    return value + 0.0
