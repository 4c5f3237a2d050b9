"""The labelled EXPECTED | ACTUAL | DIFF image written beside a failing picture.

Three same-size panels side by side, each with its name in the 5x7 bitmap
font (:mod:`rotcli.ops.render.bitmap_font`), over a caption strip that carries the
comparison's numbers, so the image alone says what failed and by how much.
Pure numpy; pixels are ``(h, w, 3)`` floats in [0, 1].
"""

import numpy as np

from rotcli.ops.render.bitmap_font import text_mask

#: Pixels between panels and around the caption.
GAP = 4
_PAPER = 1.0
_INK = 0.16
_GAP_GREY = 0.82


def caption(report):
    """The caption line of a comparison, e.g. ``FAIL 1.23% OVER 0.25  MAX 1.00 AT 12 40  PSNR 23.1``."""
    if report.mean_error is None:
        return f"{report.verdict} size mismatch"
    t = report.thresholds
    psnr = "INF" if report.psnr is None else f"{report.psnr:.1f}"
    x, y = report.max_error_at
    return (
        f"{report.verdict} {report.percent_over_fail:.3g}% over {t.fail:g}  "
        f"max {report.max_error:.3g} at {x} {y}  psnr {psnr}"
    )


def label_scale(height):
    """Font scale for panels ``height`` pixels high (as the picture labels: 1, 2 from 256 px, 3 from 768 px)."""
    return 1 + (height >= 256) + (height >= 768)


def strip_height(height):
    """Height of the title strip above the panels and of the caption strip below them."""
    return 7 * label_scale(height) + 2 * GAP * label_scale(height)


def compose_triptych(expected, actual, difference, report):
    """EXPECTED | ACTUAL | DIFF under a strip of titles, over a caption with the numbers.

    The panels are the images as they are (nothing drawn over them), each
    starting ``strip_height(h)`` pixels from the top and separated by
    :data:`GAP` pixels.

    Parameters
    ----------
    expected, actual, difference : ndarray, shape (h, w, 3), float in [0, 1]
        The baseline, the new picture and :func:`rotcli.ops.golden.compare.diff_image`.
    report : rotcli.ops.golden.compare.Report
        The comparison the caption describes.

    Returns
    -------
    ndarray, shape (h + 2 * strip_height(h), 3 * w + 2 * GAP, 3), float32
    """
    height, width = expected.shape[:2]
    scale = label_scale(height)
    gap = np.full((height, GAP, 3), _GAP_GREY, dtype=np.float32)
    panels = [np.asarray(a, dtype=np.float32) for a in (expected, actual, difference)]
    row = np.concatenate([panels[0], gap, panels[1], gap, panels[2]], axis=1)
    titles = _strip(row.shape[1], height)
    for i, name in enumerate(("expected", "actual", "diff")):
        _write(titles, name, scale, left=i * (width + GAP) + GAP, limit=width - GAP)
    notes = _strip(row.shape[1], height)
    _write(notes, caption(report), scale, left=GAP, limit=row.shape[1] - 2 * GAP)
    return np.concatenate([titles, row, notes], axis=0)


def _strip(width, height):
    return np.full((strip_height(height), width, 3), _PAPER, dtype=np.float32)


def _write(strip, text, scale, *, left, limit):
    """Dark ``text`` into ``strip`` from column ``left``, cut at ``limit`` pixels wide."""
    mask = text_mask(text, scale)[:, : max(0, limit)]
    top = GAP * scale
    strip[top : top + mask.shape[0], left : left + mask.shape[1]][mask] = _INK
