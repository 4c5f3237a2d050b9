"""``rotcli explain``: one rotation shown every way."""

import click

from rotcli.cli.output import echo_json, format_readable as num


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("specs", nargs=-1, required=True, metavar="SPEC...")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object (full float64 precision).")
def command(specs, as_json):
    """Show a transform every way: matrix, determinant, its decomposition
    M = T(t) s R F (translation, uniform scale, mirror F = mirror:z or none)
    and its rotation part R as quaternion (both orders), axis-angle, rotation
    vector, Euler angles in all 24 conventions with gimbal-lock flags, and the
    axis-alignment angles of R = Rz(-a) Rx(-b) Rz(t) Rx(b) Rz(a).

    Several specs compose with the first applied first.

    Example:

    \b
        $ rotcli explain axis:0,1,0:90
        $ rotcli explain euler:ZYX:30,90,10 --json
        $ rotcli explain mirror:x scale:0.01
    """
    from rotcli.api import explain

    data = explain(*specs)
    if as_json:
        echo_json(data)
        return
    for line in _text_lines(specs, data):
        click.echo(line)


def _row(values):
    return " ".join(f"{num(v):>13}" for v in values)


def _text_lines(specs, d):
    rigid = d["scale"] == 1.0 and not d["mirrors"] and not any(d["translation"])
    yield f"{'rotation' if rigid else 'transform':<18}{' '.join(specs)}"
    for label, row in zip(("matrix", "", "", ""), d["matrix"], strict=True):
        yield f"{label:<12}" + _row(row)
    yield f"determinant       {num(d['determinant'])}  (orthonormality error of R {num(d['orthonormality_error'])})"
    mirror = "yes, F = mirror:z (z -> -z)" if d["mirrors"] else "no"
    yield (
        f"decomposition     M = T(t) s R F: translation {' '.join(num(v) for v in d['translation'])}, "
        f"scale {num(d['scale'])}, mirror {mirror}"
    )
    if d["rotation_matrix"] != d["matrix"]:
        for label, row in zip(("rotation R", "", "", ""), d["rotation_matrix"], strict=True):
            yield f"{label:<12}" + _row(row)
    yield f"quaternion wxyz   {' '.join(num(v) for v in d['quaternion_wxyz'])}   (quat:…, canonical w >= 0)"
    yield f"quaternion xyzw   {' '.join(num(v) for v in d['quaternion_xyzw'])}   (quat-xyzw:…, glTF/ROS/scipy order)"
    yield (
        f"axis-angle        axis {' '.join(num(v) for v in d['axis'])}, "
        f"angle {num(d['angle_deg'])} deg ({num(d['angle_rad'])} rad)"
    )
    yield f"rotation vector   {' '.join(num(v) for v in d['rotation_vector'])} (rad)"
    a = d["axis_alignment"]
    yield (
        f"axis alignment    M = Rz(-a) Rx(-b) Rz(t) Rx(b) Rz(a) with a = {num(a['alpha_deg'])}, "
        f"b = {num(a['beta_deg'])}, t = {num(a['theta_deg'])} deg (recomposed within {num(a['max_error'])})"
    )
    if a["note"]:
        yield f"                  note: {a['note']}"
    yield "euler angles      degrees; upper case = intrinsic (rotating axes), lower case = extrinsic (fixed axes)"
    for seq, e in d["euler"].items():
        flag = "   gimbal lock: only a1 +/- a3 is determined; a3 set to 0" if e["gimbal_lock"] else ""
        yield f"  {seq}  " + "".join(f"{num(v):>19}" for v in e["angles_deg"]) + flag
