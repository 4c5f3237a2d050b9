"""The labelled EXPECTED | ACTUAL | DIFF image written beside a failing picture.

Three same-size panels side by side, each with its name in the 5x7 bitmap
font (:mod:`rotcli.ops.bitmap_font`), over a caption strip that carries the
comparison's numbers, so the image alone says what failed and by how much.
Pure numpy; pixels are ``(h, w, 3)`` floats in [0, 1].
"""

import numpy as np

from rotcli.ops.bitmap_font import text_mask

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
    return (f"{report.verdict} {report.percent_over_fail:.3g}% over {t.fail:g}  "
            f"max {report.max_error:.3g} at {x} {y}  psnr {psnr}")


def compose_triptych(expected, actual, difference, report):
    """EXPECTED | ACTUAL | DIFF with labels and a caption.

    Parameters
    ----------
    expected, actual, difference : ndarray, shape (h, w, 3), float in [0, 1]
        The baseline, the new picture and :func:`rotcli.ops.compare.diff_image`.
    report : rotcli.ops.compare.Report
        The comparison the caption describes.

    Returns
    -------
    ndarray, shape (H, W, 3), float32
    """
    height, width = expected.shape[:2]
    scale = 1 + (height >= 256) + (height >= 768)
    panels = []
    for name, pixels in (("expected", expected), ("actual", actual), ("diff", difference)):
        panel = np.array(pixels, dtype=np.float32, copy=True)
        _label(panel, name, scale)
        panels.append(panel)
    gap = np.full((height, GAP, 3), _GAP_GREY, dtype=np.float32)
    row = np.concatenate([panels[0], gap, panels[1], gap, panels[2]], axis=1)
    mask = text_mask(caption(report), scale)
    strip_height = mask.shape[0] + 2 * GAP * scale
    strip = np.full((strip_height, row.shape[1], 3), _PAPER, dtype=np.float32)
    visible = mask[:, : max(0, row.shape[1] - 2 * GAP)]
    strip[GAP * scale : GAP * scale + visible.shape[0], GAP : GAP + visible.shape[1]][visible] = _INK
    return np.concatenate([row, strip], axis=0)


def _label(panel, text, scale):
    """Dark text on a light box in the panel's top-left corner (readable on any picture)."""
    mask = text_mask(text, scale)
    pad = 2 * scale
    h, w = mask.shape[0] + 2 * pad, mask.shape[1] + 2 * pad
    if h > panel.shape[0] or w > panel.shape[1]:
        return
    panel[:h, :w] = _PAPER
    panel[pad : pad + mask.shape[0], pad : pad + mask.shape[1]][mask] = _INK
