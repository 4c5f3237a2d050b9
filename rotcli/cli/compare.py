"""``rotcli compare``: idiff-style golden-image check."""

import click


def threshold_options(function):
    """The ``--fail/--failpercent/--warn/--warnpercent/--metric`` options (shared with ``render``).

    Each defaults to ``None``, meaning the metric's default in
    :data:`rotcli.ops.golden.compare.DEFAULTS` (declared once there; the help shows it).
    """
    from rotcli.ops.golden.compare import DEFAULTS

    def shown(name):
        return ", ".join(f"{metric} {getattr(limits, name):g}" for metric, limits in DEFAULTS.items())

    options = [
        click.option(
            "--metric",
            type=click.Choice(list(DEFAULTS)),
            default="abs",
            show_default=True,
            help="Per-pixel error: largest channel difference (abs) or NVIDIA FLIP (flip).",
        ),
        click.option(
            "--fail", "fail", type=float, metavar="T", help=f"A pixel fails when its error exceeds T [{shown('fail')}]."
        ),
        click.option(
            "--failpercent",
            type=float,
            metavar="P",
            help=f"Fail when more than P% of pixels fail [{shown('failpercent')}].",
        ),
        click.option(
            "--warn", "warn", type=float, metavar="T", help=f"A pixel warns when its error exceeds T [{shown('warn')}]."
        ),
        click.option(
            "--warnpercent",
            type=float,
            metavar="P",
            help=f"Warn when more than P% of pixels warn [{shown('warnpercent')}].",
        ),
    ]
    for option in reversed(options):
        function = option(function)
    return function


def thresholds_from(metric, fail, failpercent, warn, warnpercent):
    """Build :class:`rotcli.ops.golden.compare.Thresholds` from the shared options."""
    from rotcli.ops.golden.compare import thresholds

    return thresholds(metric, fail=fail, failpercent=failpercent, warn=warn, warnpercent=warnpercent)


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("reference", metavar="REFERENCE")
@click.argument("actual", metavar="ACTUAL")
@threshold_options
@click.option(
    "--diff",
    "diff_path",
    metavar="PATH",
    help="Write a difference image: |ref-actual| scaled by 1/--fail (abs) or the FLIP heat map (flip).",
)
@click.option("--json", "as_json", is_flag=True, help="Print the report as one JSON object on stdout.")
def command(reference, actual, metric, fail, failpercent, warn, warnpercent, diff_path, as_json):
    """Compare ACTUAL with the golden REFERENCE image (like OpenImageIO's idiff).

    Both are compared as opaque sRGB (alpha composited over black, EXR
    converted from linear). A pixel fails when its error exceeds --fail;
    the comparison fails when more than --failpercent of the pixels fail,
    and warns (exit 0, a warning on stderr) when more than --warnpercent
    exceed --warn. Images of different sizes fail. The defaults pass
    identical renders and renderer noise and fail a rotation 2 degrees off.

    Exit status: 0 pass (or warn), 1 fail, 3 unreadable image.

    JSON report keys: verdict (pass|warn|fail), message, reference, actual,
    reference_size and actual_size ([w, h]), metric, mean_error, rms_error,
    psnr (dB; null when identical), max_error, max_error_at ([x, y], y down),
    pixels, fail_threshold, fail_percent_allowed, pixels_over_fail,
    percent_over_fail, warn_threshold, warn_percent_allowed, pixels_over_warn,
    percent_over_warn. Statistics are null when the sizes differ.

    Example:

    \b
        rotcli compare golden/part.png out/part.png
        rotcli compare ref.png new.png --fail 0.1 --failpercent 1 --diff diff.png
        rotcli compare ref.exr new.exr --metric flip --json
    """
    import warnings

    from rotcli.api import compare_images
    from rotcli.cli.output import echo_json
    from rotcli.errors import CheckFailed, RotcliWarning

    report = compare_images(
        reference,
        actual,
        metric=metric,
        fail=fail,
        failpercent=failpercent,
        warn=warn,
        warnpercent=warnpercent,
        diff=diff_path,
    )
    if as_json:
        echo_json(report)
    else:
        for line in summary_lines(report):
            click.echo(line)
    if report["verdict"] == "warn":
        warnings.warn(report["message"], RotcliWarning, stacklevel=2)
    if report["verdict"] == "fail":
        raise CheckFailed(report["message"])
    return 0


def summary_lines(report):
    """Human-readable lines for the terminal from a :func:`rotcli.api.compare_images` report."""
    if report["mean_error"] is None:
        return [report["message"], report["verdict"].upper()]
    psnr = "inf" if report["psnr"] is None else f"{report['psnr']:.2f} dB"
    width, height = report["actual_size"]
    x, y = report["max_error_at"]
    return [
        f"{report['actual']} vs {report['reference']} ({width}x{height}, metric {report['metric']})",
        f"  mean error {report['mean_error']:.6g}, RMS {report['rms_error']:.6g}, PSNR {psnr}",
        f"  max error {report['max_error']:.6g} at ({x}, {y})",
        (
            f"  {report['pixels_over_fail']} pixels ({report['percent_over_fail']:.3g}%)"
            f" over {report['fail_threshold']:g} (fail above {report['fail_percent_allowed']:g}%)"
        ),
        (
            f"  {report['pixels_over_warn']} pixels ({report['percent_over_warn']:.3g}%)"
            f" over {report['warn_threshold']:g} (warn above {report['warn_percent_allowed']:g}%)"
        ),
        report["verdict"].upper(),
    ]
