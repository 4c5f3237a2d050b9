"""``index.html`` of a render batch: one static, self-contained page.

The page needs no script and no network: styles are inline and every image it
shows is copied (PNG, JPEG) or converted to PNG (EXR, TIFF) into
``DIR/images/``, linked relatively, so the folder can be uploaded as a CI
artifact and opened anywhere. Layout: a summary (counts per status,
thresholds, GL renderer, rotcli version), then every picture that did not pass,
worst first (errors, then failures by the share of pixels over the threshold,
then missing baselines), each as EXPECTED | ACTUAL | DIFF at full size with
its numbers; then warnings (each asset with its warning lines); then the
passes, collapsed in a ``<details>`` as a grid of thumbnails at most
:data:`THUMBNAIL` pixels on a side, each a link to the picture at full size, so
a page of 1000 assets stays short and light.
"""

import html
import os
import shutil
from pathlib import Path

from rotcli.atomic import copy_atomic, write_atomic
from rotcli.ops.golden.render_report import STATUSES

IMAGES = "images"
#: Longest side of a pass's thumbnail, in pixels.
THUMBNAIL = 128
_BROWSER_FORMATS = (".png", ".jpg", ".jpeg")

_STYLE = (
    """
body{font:14px/1.4 system-ui,sans-serif;margin:24px;color:#1d1d1f;background:#fff}
h1{font-size:22px;margin:0 0 12px}h2{font-size:18px;margin:28px 0 8px}h3{font-size:15px;margin:18px 0 6px}
table.summary td,table.summary th{padding:2px 12px 2px 0;text-align:left}
table.numbers{border-collapse:collapse;margin:6px 0}table.numbers td{padding:1px 10px 1px 0}
.status{display:inline-block;padding:0 6px;border-radius:3px;color:#fff;font-weight:600;font-size:12px}
.status.error,.status.fail{background:#c62828}.status.missing,.status.ci-write{background:#ef6c00}
.status.warn{background:#b08900}ul.warnings{margin:4px 0;color:#7a5c00}
.status.pass,.status.rendered,.status.updated,.status.created{background:#2e7d32}
.trio{display:flex;gap:8px;flex-wrap:wrap;align-items:flex-start}
figure{margin:0}figcaption{font-size:12px;font-weight:600;letter-spacing:.05em;color:#555}
img{display:block;border:1px solid #ccc;image-rendering:pixelated}
.case{border-top:1px solid #ddd;padding-top:4px}
code{font-size:12px}details summary{cursor:pointer;font-weight:600}
.thumbs{display:flex;flex-wrap:wrap;gap:10px;margin-top:8px}
.thumb{width:"""
    f"{THUMBNAIL + 2}"
    """px;font-size:11px;overflow-wrap:anywhere}.thumb img{image-rendering:auto}
"""
)


def write_html_report(report_dir, document):
    """Write ``index.html`` and the images it shows into ``report_dir``.

    Parameters
    ----------
    report_dir : str or os.PathLike
        Created if missing; ``images/`` in it is replaced.
    document : dict
        The ``report.json`` document (:func:`rotcli.ops.golden.render_report.build_report`).

    Returns
    -------
    pathlib.Path
        The page.
    """
    report_dir = Path(report_dir)
    image_dir = report_dir / IMAGES
    if image_dir.is_dir():
        shutil.rmtree(image_dir)
    image_dir.mkdir(parents=True, exist_ok=True)
    records = list(enumerate(document["records"], start=1))
    failing = sorted(
        (item for item in records if item[1]["status"] in ("error", "fail", "missing", "ci-write")), key=_severity
    )
    warned = [
        item for item in records if item[1]["passed"] and (item[1]["status"] == "warn" or item[1].get("warnings"))
    ]
    warned_at = {index for index, _record in warned}
    passed = [item for item in records if item[1]["passed"] and item[0] not in warned_at]
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width,initial-scale=1">',
        f"<title>rotcli render report: {_title(document)}</title>",
        f"<style>{_STYLE}</style></head><body>",
        "<h1>rotcli render report</h1>",
        _summary(document),
    ]
    if failing:
        parts.append(f'<h2 id="failures">Failures ({len(failing)})</h2>')
        parts += [_case(index, record, image_dir) for index, record in failing]
    else:
        parts.append('<h2 id="failures">Failures (0)</h2><p>Every picture passed.</p>')
    if warned:
        parts.append(f'<h2 id="warnings">Warnings ({len(warned)})</h2>')
        parts += [_case(index, record, image_dir) for index, record in warned]
    parts.append(f'<h2 id="passes">Passes ({len(passed)})</h2>')
    parts.append(f'<details><summary>Show {len(passed)} passing pictures</summary><div class="thumbs">')
    parts += [_thumbnail(index, record, image_dir) for index, record in passed]
    parts.append("</div></details></body></html>\n")
    page = report_dir / "index.html"
    write_atomic(page, "\n".join(parts).encode("utf-8"))
    return page


def _severity(item):
    """Sort key: errors, then failures with the most pixels over the threshold, then missing baselines."""
    _index, record = item
    rank = {"error": 0, "fail": 1, "missing": 2, "ci-write": 3}[record["status"]]
    data = record.get("compare") or {}
    share = data.get("percent_over_fail")
    return rank, -(share if share is not None else float("inf")), _index


def _title(document):
    totals = document["totals"]
    bad = totals["failed"] + totals["missing"] + totals["errors"] + totals["ci_writes"]
    return f"{bad} of {totals['pictures']} pictures failed" if bad else f"all {totals['pictures']} pictures passed"


def _summary(document):
    totals = document["totals"]
    rows = [("Pictures", f"{totals['pictures']} from {totals['files']} files")]
    for status in STATUSES:
        key = {"pass": "passed", "warn": "warned", "fail": "failed", "error": "errors", "ci-write": "ci_writes"}.get(
            status, status
        )
        if totals.get(key):
            rows.append((f'<span class="status {status}">{status}</span>', str(totals[key])))
    limits = document.get("thresholds")
    if limits:
        rows.append(
            (
                "Thresholds",
                _e(
                    f"{limits['metric']}: fail above {limits['fail_threshold']:g} on more than "
                    f"{limits['fail_percent_allowed']:g}% of pixels; warn above {limits['warn_threshold']:g} "
                    f"on more than {limits['warn_percent_allowed']:g}%"
                ),
            )
        )
    rows.append(("GL renderer", _e(document.get("gl_renderer") or "(nothing drawn)")))
    rows.append(("rotcli", _e(document.get("rotcli_version") or "(unknown version)")))
    rows.append(("Exit code", str(document.get("exit_code"))))
    body = "".join(f"<tr><th>{name}</th><td>{value}</td></tr>" for name, value in rows)
    return f'<table class="summary" id="summary">{body}</table>'


def _case(index, record, image_dir):
    """A picture that did not pass, or passed with warnings: its message, warnings, numbers and images full size."""
    status = record["status"]
    title = f"{record['input']} [{record['view']}]"
    lines = [
        f'<div class="case" id="case-{index}" data-status="{status}">',
        f'<h3><span class="status {status}">{status}</span> {_e(title)}</h3>',
        f"<p>{_e(record['message'])}</p>" if record["message"] else "",
    ]
    if record.get("warnings"):
        items = "".join(f"<li>{_e(message)}</li>" for message in record["warnings"])
        lines.append(f'<ul class="warnings">{items}</ul>')
    if record.get("renderer_change") and record["status"] in ("pass", "warn", "updated", "created"):
        lines.append(f'<p class="renderer-change">{_e(record["renderer_change"]["message"])}</p>')
    lines.append(_hash_line(record))
    lines.append(_numbers(record))
    figures = []
    if record["status"] != "missing" and record.get("golden") and Path(record["golden"]).is_file():
        figures.append(("expected", record["golden"]))
    if record.get("image") and Path(record["image"]).is_file():
        figures.append(("actual", record["image"]))
    if record.get("diff") and Path(record["diff"]).is_file():
        figures.append(("diff", record["diff"]))
    if figures:
        lines.append('<div class="trio">')
        for label, source in figures:
            name = _copy_image(source, image_dir, f"{index:04d}-{label}")
            lines.append(
                f"<figure><figcaption>{label.upper()}</figcaption>"
                f'<img src="{IMAGES}/{_e(name)}" alt="{label} {_e(title)}"></figure>'
            )
        lines.append("</div>")
    lines.append("</div>")
    return "\n".join(line for line in lines if line)


def _thumbnail(index, record, image_dir):
    """A pass: its picture small, linked to the picture at full size."""
    status = record["status"]
    title = f"{record['input']} [{record['view']}]"
    lines = [f'<div class="case thumb" id="case-{index}" data-status="{status}">']
    if record.get("image") and Path(record["image"]).is_file():
        name = _copy_image(record["image"], image_dir, f"{index:04d}-actual")
        small, width, height = _small_copy(image_dir / name, f"{index:04d}-thumb")
        lines.append(
            f'<a href="{IMAGES}/{_e(name)}"><img src="{IMAGES}/{_e(small)}" width="{width}" '
            f'height="{height}" alt="actual {_e(title)}"></a>'
        )
    lines.append(f'<span class="status {status}">{status}</span> {_e(title)}{_hash_line(record)}</div>')
    return "\n".join(lines)


def _hash_line(record):
    """``--hash-library``: the picture's hash, the library's, and whether the baseline was read."""
    block = record.get("hash")
    if not block:
        return ""
    expected = "none" if block["expected"] is None else block["expected"][:16]
    text = f"hash {block['state']}: {block['sha256'][:16]} (library {expected}, entry {block['key']}"
    text += ", stored)" if block["stored"] else (", baseline read)" if block["baseline_read"] else ")")
    return f'<p class="hash" data-state="{_e(block["state"])}">{_e(text)}</p>'


def _small_copy(source, stem):
    """Write a copy of ``source`` (in the image folder) at most :data:`THUMBNAIL` px on a side: (name, w, h)."""
    import numpy as np

    from rotcli.ops.render import images

    pixels = images.read_rgb(source)
    height, width = pixels.shape[:2]
    step = max(1, -(-max(height, width) // THUMBNAIL))
    if step > 1:  # box filter: the mean of each step x step block (edges cropped to whole blocks)
        rows, cols = height // step, width // step
        pixels = pixels[: rows * step, : cols * step].reshape(rows, step, cols, step, 3).mean(axis=(1, 3))
    name = stem + ".png"
    images.write_rgb(source.parent / name, np.ascontiguousarray(pixels, dtype=np.float32))
    return name, pixels.shape[1], pixels.shape[0]


def _numbers(record):
    data = record.get("compare")
    if not data or data.get("mean_error") is None:
        return ""
    psnr = "inf" if data["psnr"] is None else f"{data['psnr']:.2f} dB"
    rows = [
        (
            "Pixels over fail threshold",
            (
                f"{data['pixels_over_fail']} ({data['percent_over_fail']:.4g}%; "
                f"{data['fail_percent_allowed']:g}% allowed above {data['fail_threshold']:g})"
            ),
        ),
        ("Pixels over warn threshold", f"{data['pixels_over_warn']} ({data['percent_over_warn']:.4g}%)"),
        ("Max error", f"{data['max_error']:.6g} at x={data['max_error_at'][0]}, y={data['max_error_at'][1]}"),
        ("Mean / RMS error", f"{data['mean_error']:.6g} / {data['rms_error']:.6g}"),
        ("PSNR", psnr),
    ]
    body = "".join(f"<tr><td>{name}</td><td>{_e(value)}</td></tr>" for name, value in rows)
    return f'<table class="numbers">{body}</table>'


def _copy_image(source, image_dir, stem):
    """Put ``source`` into the report's image folder as a file a browser shows; return its name."""
    source = Path(source)
    ext = source.suffix.lower()
    if ext in _BROWSER_FORMATS:
        name = stem + ext
        copy_atomic(source, image_dir / name)
        return name
    from rotcli.ops.render import images

    name = stem + ".png"
    images.write_rgb(image_dir / name, images.read_rgb(source))
    return name


def _e(text):
    return html.escape(os.fspath(text) if isinstance(text, Path) else str(text), quote=True)
