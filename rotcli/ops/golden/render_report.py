"""The records of a render batch and ``report.json``.

Every picture of a batch gives one record (a JSON object); ``report.json`` is

.. code-block:: text

    {
      "schema": "rotcli-render-report/1",
      "rotcli_version": "0.4.0",
      "gl_renderer": "llvmpipe (LLVM 15.0.6, 256 bits)",      # null when nothing was drawn
      "thresholds": {"metric", "fail_threshold", "fail_percent_allowed",
                     "warn_threshold", "warn_percent_allowed"},  # null without golden checks
      "exit_code": 1,
      "totals": {"pictures", "files", "passed", "warned", "failed", "missing",
                 "ci_writes", "updated", "created", "rendered", "errors"},
      "records": [RECORD, ...]                                  # in input order, then view order
    }

and a RECORD is

.. code-block:: text

    {
      "input": "models/chair.glb",    # as given on the command line
      "view": "iso",                  # the views of the picture, comma-separated
      "image": "out/chair.png",       # the picture (null when the input could not be read)
      "golden": "golden/chair.png",   # its baseline, or null without --golden-dir
      "status": "fail",               # pass | warn | fail | missing | ci-write | updated | created | rendered
                                      # | error (ci-write: a baseline written with CI set, never a pass)
      "passed": false,                # status is pass, warn, updated, created or rendered
      "message": "...",               # one line, as printed on stderr for failures
      "exit_code": 1,                 # 0 passed, 1 fail/missing, 2-4 the error's exit code
      "error": null,                  # for status error: the error class (InputError, OutputError, ...)
      "diff": "out/chair.diff.png",   # for fail: the diff image beside the picture, else null
      "triptych": "out/chair.triptych.png",
      "compare": {...},               # rotcli compare --json of baseline vs picture, or null
      "golden_write": null,           # for ci-write: created | updated
      "removed": [],                  # for error: pictures of an earlier run deleted so none is stale
      "renderer_change": null,        # {"baseline", "current", "message"}: the baseline's GL renderer differs
      "hash": null,                   # --hash-library: {"library", "key", "sha256", "expected",
                                      # "state": match | differs | absent, "stored", "baseline_read"}
      "seconds": 0.21,                # wall time of this picture (the file's time shared out)
      "warnings": []                  # rotcli: warning lines for this input
    }

``compare`` holds exactly what ``rotcli compare BASELINE PICTURE --json``
prints for the same pair and thresholds. Keys are only ever added to this
schema; a change of meaning would change the ``schema`` string.
"""

import json
from pathlib import Path

from rotcli.atomic import write_atomic

SCHEMA = "rotcli-render-report/1"
#: Keys of a record, in order (``seconds`` and ``warnings`` are added by the batch runner).
RECORD_KEYS = (
    "input",
    "view",
    "image",
    "golden",
    "status",
    "passed",
    "message",
    "exit_code",
    "error",
    "diff",
    "triptych",
    "compare",
    "golden_write",
    "removed",
    "renderer_change",
    "hash",
    "seconds",
    "warnings",
)
#: Keys of the document.
REPORT_KEYS = ("schema", "rotcli_version", "gl_renderer", "thresholds", "exit_code", "totals", "records")
#: Record statuses, worst first (the order the HTML page sorts failures in).
STATUSES = ("error", "fail", "missing", "ci-write", "warn", "updated", "created", "pass", "rendered")
PASSING = ("pass", "warn", "updated", "created", "rendered")
#: Totals key of each status.
TOTAL_KEYS = {
    "pass": "passed",
    "warn": "warned",
    "fail": "failed",
    "missing": "missing",
    "ci-write": "ci_writes",
    "updated": "updated",
    "created": "created",
    "rendered": "rendered",
    "error": "errors",
}


def picture_record(input_path, picture, status, message, result=None):
    """The record of a picture that was drawn (``result``: its :class:`~rotcli.ops.golden.golden.GoldenResult`)."""
    report = None if result is None else result.report
    return {
        "input": str(input_path),
        "view": ",".join(picture.views),
        "image": str(picture.output),
        "golden": picture.golden,
        "status": status,
        "passed": status in PASSING,
        "message": message,
        "exit_code": 0 if status in PASSING else 1,
        "error": None,
        "diff": None if result is None or result.diff is None else str(result.diff),
        "triptych": None if result is None or result.triptych is None else str(result.triptych),
        "compare": None if report is None else report.to_dict(),
        "golden_write": None,
        "removed": [],
        "renderer_change": None,
        "hash": None,
    }


def ci_write_record(input_path, picture, result, *, allowed=False, what=None):
    """The record of a baseline written while ``CI`` is set (``result.status`` ``created`` or ``updated``).

    It never passes: its status is ``ci-write`` and its exit code 1, or 0 when
    ``allowed`` (``--allow-update-in-ci``). ``what`` names what was written
    (default: the golden image).
    """
    import os

    hint = (
        "allowed by --allow-update-in-ci"
        if allowed
        else "not a pass: review it and commit it, or run with --allow-update-in-ci"
    )
    message = (
        f"{result.status} {what or f'golden image {picture.golden}'} on CI (CI={os.environ.get('CI', '')}); "
        f"a baseline written on CI is {hint}"
    )
    record = picture_record(input_path, picture, "ci-write", message, result)
    record["exit_code"] = 0 if allowed else 1
    record["golden_write"] = result.status
    return record


def error_record(input_path, picture, exc):
    """The record of a picture that could not be drawn or checked because of ``exc`` (a RotcliError).

    ``exit_code`` is left at 1 here; the CLI sets the documented code of the
    error class (only it maps errors to exit codes).
    """
    return {
        "input": str(input_path),
        "view": ",".join(picture.views),
        "image": None,
        "golden": picture.golden,
        "status": "error",
        "passed": False,
        "message": " ".join(str(exc).split()),
        "exit_code": 1,
        "error": type(exc).__name__,
        "diff": None,
        "triptych": None,
        "compare": None,
        "golden_write": None,
        "removed": [],
        "renderer_change": None,
        "hash": None,
    }


#: How the message of a picture failed by ``render --strict`` begins.
STRICT = "--strict: "


def strict_record(record, warnings):
    """``record`` as ``render --strict`` judges it: a picture that passed with a warning fails.

    Parameters
    ----------
    record : dict
        A picture's record.
    warnings : list of str
        The warnings about its input (its own ``warnings`` may hold them only for the first picture).

    Returns
    -------
    dict
        ``record`` itself when it did not pass or had nothing to warn about, else a copy with status
        ``fail``, exit code 1 and the message ``--strict: REASON`` (a golden check's warning verdict
        first, then the first warning; ``(and N more)`` for the others).
    """
    reasons = [f"golden check: {record['message']}"] if record["status"] == "warn" else []
    reasons += warnings
    if not record["passed"] or not reasons:
        return record
    more = f" (and {len(reasons) - 1} more)" if len(reasons) > 1 else ""
    return {**record, "status": "fail", "passed": False, "exit_code": 1, "message": STRICT + reasons[0] + more}


def totals(records):
    """Counts per status (:data:`TOTAL_KEYS`), plus ``pictures`` and ``files``."""
    counts = {"pictures": len(records), "files": len({r["input"] for r in records})}
    counts.update(dict.fromkeys(TOTAL_KEYS.values(), 0))
    for record in records:
        counts[TOTAL_KEYS[record["status"]]] += 1
    return counts


#: Exit codes of records, the one that decides the batch's code first: an environment or output problem (4)
#: over an unreadable input (3) over a usage problem of one input (2) over a failed check (1).
EXIT_PRECEDENCE = (4, 3, 2, 1)


def batch_exit_code(records):
    """The batch's exit code, the same for any input order: the first of :data:`EXIT_PRECEDENCE` any record has.

    0 when every record passed.
    """
    codes = {r["exit_code"] for r in records}
    return next((code for code in EXIT_PRECEDENCE if code in codes), max(codes - {0}, default=0))


def thresholds_dict(limits):
    """The thresholds block of the report (``None`` without golden checks)."""
    if limits is None:
        return None
    return {
        "metric": limits.metric,
        "fail_threshold": limits.fail,
        "fail_percent_allowed": limits.failpercent,
        "warn_threshold": limits.warn,
        "warn_percent_allowed": limits.warnpercent,
    }


def build_report(records, *, limits=None, gl_renderer=None, exit_code=None):
    """The ``report.json`` document (see the module docstring)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        rotcli_version = version("rotcli")
    except PackageNotFoundError:
        rotcli_version = None
    return {
        "schema": SCHEMA,
        "rotcli_version": rotcli_version,
        "gl_renderer": gl_renderer,
        "thresholds": thresholds_dict(limits),
        "exit_code": batch_exit_code(records) if exit_code is None else exit_code,
        "totals": totals(records),
        "records": records,
    }


def write_json(path, document):
    """Write ``report.json`` atomically (UTF-8, indented, stable key order)."""
    text = json.dumps(document, indent=2, ensure_ascii=False, allow_nan=False) + "\n"
    write_atomic(Path(path), text.encode("utf-8"))
