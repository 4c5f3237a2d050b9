"""idiff-style image comparison on OpenImageIO (``ImageBufAlgo.compare`` / ``FLIP_diff``).

Images are compared as opaque sRGB in [0, 1] (:func:`rotcli.ops.render.images.read_rgb`:
alpha composited, EXR converted from linear). A pixel's error is

- ``abs`` (default): the largest absolute difference over its R, G, B channels;
- ``flip``: NVIDIA's FLIP perceptual difference (0 = same, 1 = most different),
  LDR mode.

A pixel is *over fail* when its error exceeds the fail threshold (likewise
*over warn*). The verdict is ``fail`` when the percentage of pixels over fail
exceeds ``failpercent``; else ``warn`` when the percentage over warn exceeds
``warnpercent``; else ``pass``. Images of different sizes always fail.

The defaults (:data:`DEFAULTS`) come from measurements with this project's
renders (``python benchmarks/bench_render.py --thresholds`` prints the table):
identical renders and renderer noise (±2/255 on a few pixels, anti-aliasing
differences) pass; a rotation off by 2° fails. They target geometry: a pixel
must be far off (a moved edge) to count. A global colour or lighting change
below 0.25 shows as a warning only; pass ``--fail 0.05 --failpercent 1`` to
make such changes fail.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from rotcli.errors import UsageError

if TYPE_CHECKING:
    import os

    from rotcli.records import CompareReport

METRICS = ("abs", "flip")


@dataclass(frozen=True)
class Thresholds:
    """Pass/warn/fail levels of one comparison.

    Attributes
    ----------
    fail, warn : float
        Per-pixel error above which a pixel counts as failing / warning.
    failpercent, warnpercent : float
        Percentage of pixels (0-100) allowed over ``fail`` / ``warn``.
    metric : str
        ``"abs"`` or ``"flip"``.
    """

    fail: float
    failpercent: float
    warn: float
    warnpercent: float
    metric: str = "abs"


#: Default thresholds per metric, chosen from measured renders (before|after pictures of
#: an L bracket, a cylinder STL, a textured box and Suzanne at 128/256/512 px): at 256 and
#: 512 px, anti-aliasing differences (4x MSAA vs 2x2 supersampling) put at most 0.014% of
#: pixels over 0.25 (abs) and 0.063% over 0.2 (FLIP); a rotation 2 degrees off puts at
#: least 0.128% (abs) and 0.419% (FLIP) there; noise of +-2/255 puts none. The warn
#: levels flag colour-level changes that the fail levels let through.
DEFAULTS = {
    "abs": Thresholds(fail=0.25, failpercent=0.05, warn=0.05, warnpercent=1.0, metric="abs"),
    "flip": Thresholds(fail=0.2, failpercent=0.15, warn=0.1, warnpercent=1.0, metric="flip"),
}


def thresholds(
    metric: str = "abs",
    fail: float | None = None,
    failpercent: float | None = None,
    warn: float | None = None,
    warnpercent: float | None = None,
) -> Thresholds:
    """The defaults for ``metric`` with the given values replacing them.

    Raises
    ------
    UsageError
        Unknown metric, negative threshold, or a percentage outside 0-100.
    """
    if metric not in DEFAULTS:
        raise UsageError(f"bad metric {metric!r}: expected one of {', '.join(METRICS)}")
    given = {"fail": fail, "failpercent": failpercent, "warn": warn, "warnpercent": warnpercent}
    changes: dict[str, Any] = {k: float(v) for k, v in given.items() if v is not None}
    chosen = replace(DEFAULTS[metric], **changes)
    for name in ("fail", "warn"):
        value = getattr(chosen, name)
        if not (math.isfinite(value) and value >= 0.0):
            raise UsageError(f"bad --{name} {value}: expected a per-pixel error >= 0")
    for name in ("failpercent", "warnpercent"):
        value = getattr(chosen, name)
        if not (0.0 <= value <= 100.0):
            raise UsageError(f"bad --{name} {value}: expected a percentage between 0 and 100")
    return chosen


@dataclass
class Report:
    """The outcome of one comparison; :meth:`to_dict` is the ``--json`` report.

    Attributes
    ----------
    reference, actual : str
        The two images' names.
    reference_size, actual_size : (int, int)
        Width and height of each.
    thresholds : Thresholds
    verdict : str
        ``"pass"``, ``"warn"`` or ``"fail"``.
    message : str
        One line saying why.
    mean_error, rms_error, max_error : float or None
        Of the metric's error (``abs``: over all channel values; ``flip``: over
        pixels). ``None`` when the sizes differ.
    max_error_at : (int, int) or None
        Pixel (x, y) of the largest error, x to the right, y down from the top.
    psnr : float or None
        Peak signal-to-noise ratio of the colour values in dB (``None`` when
        identical or when the sizes differ).
    pixels, pixels_over_fail, pixels_over_warn : int
    percent_over_fail, percent_over_warn : float
    """

    reference: str
    actual: str
    reference_size: tuple
    actual_size: tuple
    thresholds: Thresholds
    verdict: str
    message: str
    mean_error: float | None = None
    rms_error: float | None = None
    psnr: float | None = None
    max_error: float | None = None
    max_error_at: tuple | None = None
    pixels: int = 0
    pixels_over_fail: int = 0
    percent_over_fail: float = 0.0
    pixels_over_warn: int = 0
    percent_over_warn: float = 0.0

    @property
    def passed(self):
        """True unless the verdict is ``fail``."""
        return self.verdict != "fail"

    def to_dict(self) -> CompareReport:
        """The JSON report: stable keys, documented in ``rotcli compare --help``."""
        data = asdict(self)
        limits = data.pop("thresholds")
        data["metric"] = limits.pop("metric")
        data["fail_threshold"] = limits["fail"]
        data["fail_percent_allowed"] = limits["failpercent"]
        data["warn_threshold"] = limits["warn"]
        data["warn_percent_allowed"] = limits["warnpercent"]
        for key in ("reference_size", "actual_size", "max_error_at"):
            if data[key] is not None:
                data[key] = list(data[key])
        # REPORT_KEYS are CompareReport's keys in its order (tests/test_compare.py)
        return cast("CompareReport", {key: data[key] for key in REPORT_KEYS})


#: Keys of :meth:`Report.to_dict`, in output order.
REPORT_KEYS = (
    "verdict",
    "message",
    "reference",
    "actual",
    "reference_size",
    "actual_size",
    "metric",
    "mean_error",
    "rms_error",
    "psnr",
    "max_error",
    "max_error_at",
    "pixels",
    "fail_threshold",
    "fail_percent_allowed",
    "pixels_over_fail",
    "percent_over_fail",
    "warn_threshold",
    "warn_percent_allowed",
    "pixels_over_warn",
    "percent_over_warn",
)


def compare_arrays(reference, actual, limits, *, names=("reference", "actual")):
    """Compare two opaque RGB images.

    Parameters
    ----------
    reference, actual : ndarray, shape (h, w, 3), float32 in [0, 1]
        sRGB pixels (:func:`rotcli.ops.render.images.read_rgb`).
    limits : Thresholds
    names : (str, str)
        How the report names the images.

    Returns
    -------
    Report
    """
    ref_size = (int(reference.shape[1]), int(reference.shape[0]))
    act_size = (int(actual.shape[1]), int(actual.shape[0]))
    if ref_size != act_size:
        message = (
            f"{names[1]} is {act_size[0]}x{act_size[1]} but {names[0]} is {ref_size[0]}x{ref_size[1]}: "
            "images of different sizes cannot match"
        )
        return Report(names[0], names[1], ref_size, act_size, limits, "fail", message)
    import OpenImageIO as oiio
    from OpenImageIO import ImageBufAlgo

    ref_buf = oiio.ImageBuf(np.ascontiguousarray(reference, dtype=np.float32))
    act_buf = oiio.ImageBuf(np.ascontiguousarray(actual, dtype=np.float32))
    colour = ImageBufAlgo.compare(ref_buf, act_buf, limits.fail, limits.warn)
    psnr = colour.PSNR if math.isfinite(colour.PSNR) else None
    pixels = ref_size[0] * ref_size[1]
    if limits.metric == "flip":
        flip = flip_map(ref_buf, act_buf)
        error = flip
        mean, rms = float(flip.mean()), float(np.sqrt(np.mean(flip.astype(np.float64) ** 2)))
        y, x = np.unravel_index(int(np.argmax(flip)), flip.shape)
        peak, where = float(flip[y, x]), (int(x), int(y))
        over_fail, over_warn = int((error > limits.fail).sum()), int((error > limits.warn).sum())
    else:
        mean, rms, peak = float(colour.meanerror), float(colour.rms_error), float(colour.maxerror)
        where = (int(colour.maxx), int(colour.maxy))
        over_fail, over_warn = int(colour.nfail), int(colour.nwarn)
    report = Report(
        names[0],
        names[1],
        ref_size,
        act_size,
        limits,
        "pass",
        "",
        mean_error=mean,
        rms_error=rms,
        psnr=psnr,
        max_error=peak,
        max_error_at=where,
        pixels=pixels,
        pixels_over_fail=over_fail,
        percent_over_fail=100.0 * over_fail / pixels,
        pixels_over_warn=over_warn,
        percent_over_warn=100.0 * over_warn / pixels,
    )
    report.verdict, report.message = _verdict(report)
    return report


def compare_files(
    reference_path: str | os.PathLike[str],
    actual_path: str | os.PathLike[str],
    limits: Thresholds,
    *,
    background: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> Report:
    """Read two image files (:func:`rotcli.ops.render.images.read_rgb`) and :func:`compare_arrays` them.

    Raises
    ------
    InputError
        A file is missing or unreadable.
    """
    from rotcli.ops.render import images

    reference = images.read_rgb(reference_path, background)
    actual = images.read_rgb(actual_path, background)
    return compare_arrays(reference, actual, limits, names=(str(reference_path), str(actual_path)))


def flip_map(reference, actual):
    """Per-pixel FLIP error (LDR) of two OpenImageIO buffers, ``ndarray (h, w)`` float32 in [0, 1]."""
    import OpenImageIO as oiio
    from OpenImageIO import ImageBufAlgo

    result = ImageBufAlgo.FLIP_diff(reference, actual, hdr=0)
    return np.asarray(result.get_pixels(oiio.FLOAT), dtype=np.float32)[..., 0]


def diff_image(reference, actual, limits):
    """A picture of where two same-size images differ.

    ``abs``: ``|reference - actual|`` per channel divided by the fail
    threshold and clipped to 1, so a pixel at or over the threshold is at full
    intensity and renderer noise shows faintly. ``flip``: the FLIP error as a
    magma heat map (black = same, yellow = most different).

    Parameters
    ----------
    reference, actual : ndarray, shape (h, w, 3), float32
    limits : Thresholds

    Returns
    -------
    ndarray, shape (h, w, 3), float32 in [0, 1]
    """
    import OpenImageIO as oiio
    from OpenImageIO import ImageBufAlgo

    if limits.metric == "flip":
        flip = flip_map(
            oiio.ImageBuf(np.ascontiguousarray(reference, np.float32)),
            oiio.ImageBuf(np.ascontiguousarray(actual, np.float32)),
        )
        heat = ImageBufAlgo.color_map(oiio.ImageBuf(np.ascontiguousarray(flip[..., None])), 0, "magma")
        return np.clip(np.asarray(heat.get_pixels(oiio.FLOAT), dtype=np.float32), 0.0, 1.0)
    scale = 1.0 / limits.fail if limits.fail > 0 else 1.0 / 255.0
    difference = np.abs(reference.astype(np.float32) - actual.astype(np.float32))
    return np.clip(difference * scale, 0.0, 1.0)


def write_diff(
    path: str | os.PathLike[str],
    reference_path: str | os.PathLike[str],
    actual_path: str | os.PathLike[str],
    limits: Thresholds,
    *,
    background: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> bool:
    """Write :func:`diff_image` of two image files to ``path`` (format by extension).

    Returns ``False`` (and writes nothing) when the sizes differ.
    """
    from rotcli.ops.render import images

    reference = images.read_rgb(reference_path, background)
    actual = images.read_rgb(actual_path, background)
    if reference.shape != actual.shape:
        return False
    images.write_rgb(Path(path), diff_image(reference, actual, limits))
    return True


def _verdict(report):
    t = report.thresholds
    if report.percent_over_fail > t.failpercent:
        return "fail", (
            f"{report.actual} differs from {report.reference}: {report.percent_over_fail:.3g}% of pixels "
            f"over {t.fail:g} ({t.metric}), {t.failpercent:g}% allowed"
        )
    if report.percent_over_warn > t.warnpercent:
        return "warn", (
            f"{report.actual} is close to {report.reference} but {report.percent_over_warn:.3g}% of pixels "
            f"are over {t.warn:g} ({t.metric}), {t.warnpercent:g}% expected at most"
        )
    share = f"{report.percent_over_fail:.3g}% of pixels over {t.fail:g}"
    return "pass", f"{report.actual} matches {report.reference} ({share})"
