"""Golden-image checks: compare a written picture with a stored baseline.

Used by ``rotcli render --golden REF`` / ``--golden-dir DIR``. The rules for
one picture and its baseline (:func:`judge`):

- the baseline exists and matches (:mod:`rotcli.ops.golden.compare` thresholds) →
  ``pass`` (``warn`` for a warning verdict: still a pass);
- it exists and does not match → ``fail``, with ``NAME.diff.png`` and a
  labelled EXPECTED | ACTUAL | DIFF ``NAME.triptych.png`` written beside the
  picture (:func:`diff_path`, :func:`triptych_path`; not for a size mismatch);
- it is missing → ``missing`` (a failure): the baseline is written from the
  picture for review, except when ``CI`` is set (:func:`in_ci`), where it is
  never created silently and the message says how to create it;
- an update scope (``--update-golden[=missing|failed|all]`` or
  ``ROTCLI_UPDATE_GOLDEN``, :func:`update_scope`) rewrites baselines:
  ``missing`` creates absent ones, ``failed`` (the default) also rewrites
  failing ones, ``all`` rewrites every one. A rewritten baseline is
  ``created`` or ``updated`` and passes; ``failed`` never touches a passing one.

Whenever a picture passes (or its baseline is rewritten), diff and triptych
images left beside it by an earlier failed run are removed, so what lies in
the output folder always describes the last run.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path

from rotcli.atomic import copy_atomic
from rotcli.errors import CheckFailed, RotcliWarning, UsageError

#: Environment variable that turns every golden check into an update (a scope name, or 1/true for ``failed``).
UPDATE_ENV = "ROTCLI_UPDATE_GOLDEN"
#: Update scopes, narrowest first.
SCOPES = ("missing", "failed", "all")
DEFAULT_SCOPE = "failed"
#: Statuses that pass.
PASSING = ("pass", "warn", "updated", "created")
_FALSE = ("", "0", "false", "no", "off")


@dataclass
class GoldenResult:
    """Outcome of one golden check.

    Attributes
    ----------
    status : str
        ``pass``, ``warn``, ``fail``, ``missing``, ``updated`` or ``created``.
    message : str
        One line saying why.
    report : rotcli.ops.golden.compare.Report or None
        The comparison, when there was a baseline to compare with.
    diff, triptych : pathlib.Path or None
        Images written beside the picture for a failure.
    reference_written : bool
        Whether the baseline was written by this check.
    """

    status: str
    message: str
    report: object = None
    diff: Path | None = None
    triptych: Path | None = None
    reference_written: bool = False

    @property
    def passed(self):
        """True for ``pass``, ``warn``, ``updated`` and ``created``."""
        return self.status in PASSING


def update_scope(flag: bool | str | None = None) -> str | None:
    """The update scope asked for: ``flag`` if given, else ``ROTCLI_UPDATE_GOLDEN``, else ``None``.

    Parameters
    ----------
    flag : str, bool or None
        A scope name, ``True`` (the default scope) or ``None``/``False``.

    Raises
    ------
    UsageError
        An unknown scope name.
    """
    if flag is True:
        return DEFAULT_SCOPE
    if flag:
        return _scope_name(flag, "--update-golden")
    value = os.environ.get(UPDATE_ENV, "").strip().lower()
    if value in _FALSE:
        return None
    if value in ("1", "true", "yes", "on"):
        return DEFAULT_SCOPE
    return _scope_name(value, UPDATE_ENV)


def update_requested(flag=False):
    """True when ``flag`` is set or ``ROTCLI_UPDATE_GOLDEN`` asks for an update."""
    return update_scope(flag or None) is not None


def in_ci() -> bool:
    """Whether ``CI`` is set to something true (GitHub Actions, GitLab CI, Jenkins and others set ``CI=true``)."""
    return os.environ.get("CI", "").strip().lower() not in _FALSE


def diff_path(image_path):
    """Where a mismatch's diff image goes: beside the picture, ``NAME.diff.png``."""
    image_path = Path(image_path)
    return image_path.with_name(image_path.stem + ".diff.png")


def triptych_path(image_path):
    """Where a mismatch's labelled EXPECTED | ACTUAL | DIFF image goes: ``NAME.triptych.png``."""
    image_path = Path(image_path)
    return image_path.with_name(image_path.stem + ".triptych.png")


def judge(image_path, reference_path, limits, *, scope=None, ci=False, background=(0.0, 0.0, 0.0)):
    """Check the picture at ``image_path`` against the baseline ``reference_path`` (never raises for a mismatch).

    Parameters
    ----------
    image_path : str or os.PathLike
        The picture just written.
    reference_path : str or os.PathLike
        The baseline.
    limits : rotcli.ops.golden.compare.Thresholds
    scope : str or None
        Update scope (:data:`SCOPES`) or ``None`` to only compare.
    ci : bool
        Running in CI (:func:`in_ci`): a missing baseline is not written unless ``scope`` asks for it.
    background : sequence of 3 float
        Colour under any transparent pixels of either image.

    Returns
    -------
    GoldenResult

    Raises
    ------
    InputError, OutputError
        An image cannot be read or written.
    """
    from rotcli.ops.golden import compare

    image_path, reference_path = Path(image_path), Path(reference_path)
    if scope is not None and scope not in SCOPES:
        raise UsageError(f"bad update scope {scope!r}: expected one of {', '.join(SCOPES)}")
    if not reference_path.exists():
        if scope is not None:
            _store(image_path, reference_path)
            _remove_stale(image_path)
            return GoldenResult(
                "created", f"created golden image {reference_path} from {image_path}", reference_written=True
            )
        if ci:
            return GoldenResult(
                "missing",
                (
                    f"golden image {reference_path} is missing and CI is set, so it was not created; "
                    f"run the same command with --update-golden=missing outside CI, check the new image "
                    f"and commit it"
                ),
            )
        _store(image_path, reference_path)
        return GoldenResult(
            "missing",
            (
                f"golden image {reference_path} did not exist; wrote it from {image_path}: "
                f"check it and keep it (a missing baseline is not a pass)"
            ),
            reference_written=True,
        )
    report = compare.compare_files(reference_path, image_path, limits, background=background)
    if scope == "all" or (scope == "failed" and report.verdict == "fail"):
        _store(image_path, reference_path)
        _remove_stale(image_path)
        return GoldenResult(
            "updated", f"updated golden image {reference_path} ({report.message})", report, reference_written=True
        )
    if report.verdict != "fail":
        _remove_stale(image_path)
        return GoldenResult(report.verdict, report.message, report)
    diff = triptych = None
    if report.mean_error is not None:
        diff, triptych = diff_path(image_path), triptych_path(image_path)
        _write_failure_images(reference_path, image_path, report, limits, background, diff, triptych)
    else:
        _remove_stale(image_path)
    suffix = f"; diff image {diff}" if diff is not None else ""
    return GoldenResult("fail", f"golden check failed: {report.message}{suffix}", report, diff, triptych)


def check_golden(image_path, reference_path, limits, *, update=False, background=(0.0, 0.0, 0.0)):
    """:func:`judge` for one picture, raising :class:`CheckFailed` unless it passes.

    Parameters
    ----------
    update : bool or str
        ``True`` rewrites the baseline whatever it holds (scope ``all``); a
        scope name of :data:`SCOPES` limits that; ``False`` only compares.

    Returns
    -------
    GoldenResult
        A passing result; a ``warn`` verdict also warns (:class:`RotcliWarning`).

    Raises
    ------
    CheckFailed
        Mismatch or missing baseline; its ``report`` attribute holds the
        comparison (or ``None``), ``diff`` the diff image path (or ``None``).
    """
    scope = "all" if update is True else (update or None)
    result = judge(image_path, reference_path, limits, scope=scope, ci=in_ci(), background=background)
    if not result.passed:
        error = CheckFailed(result.message)
        error.report, error.diff = result.report, result.diff
        raise error
    if result.status == "warn":
        warnings.warn(f"golden check: {result.message}", RotcliWarning, stacklevel=2)
    return result


def _scope_name(value, where):
    word = str(value).strip().lower()
    if word not in SCOPES:
        raise UsageError(f"bad {where} {value!r}: expected one of {', '.join(SCOPES)}")
    return word


def _write_failure_images(reference_path, image_path, report, limits, background, diff, triptych):
    from rotcli.ops.golden import compare
    from rotcli.ops.golden.triptych import compose_triptych
    from rotcli.ops.render import images

    expected = images.read_rgb(reference_path, background)
    actual = images.read_rgb(image_path, background)
    difference = compare.diff_image(expected, actual, limits)
    images.write_rgb(diff, difference)
    images.write_rgb(triptych, compose_triptych(expected, actual, difference, report))


def _remove_stale(image_path):
    """Remove the diff and triptych images an earlier failed run left beside ``image_path``."""
    for path in (diff_path(image_path), triptych_path(image_path)):
        try:
            path.unlink()
        except FileNotFoundError:
            pass


def _store(image_path, reference_path):
    """Make ``reference_path`` hold the picture: a byte copy, or a re-encoding for another format."""
    if image_path.suffix.lower() == reference_path.suffix.lower():
        copy_atomic(image_path, reference_path)
        return
    from rotcli.ops.render import images

    images.write_rgb(reference_path, images.read_rgb(image_path), images.read_metadata(image_path))
