"""Golden-image checks: compare a written picture with a stored reference.

Used by ``rotcli render --golden REF`` (and ``apply --render`` callers). The
rules:

- REF exists and matches (:mod:`rotcli.ops.compare` thresholds) → pass; a
  *warn* verdict passes with a :class:`~rotcli.errors.RotcliWarning`.
- REF exists and does not match → :class:`~rotcli.errors.CheckFailed` (exit 1)
  and a diff image written beside the picture (:func:`diff_path`).
- REF is missing → REF is written from the picture and
  :class:`~rotcli.errors.CheckFailed` is raised: a missing baseline is not a
  pass (check the new file and commit it).
- update requested (``--update-golden`` or ``ROTCLI_UPDATE_GOLDEN=1``) → REF
  is rewritten from the picture and the check passes.
"""

import os
import warnings
from dataclasses import dataclass
from pathlib import Path

from rotcli.atomic import copy_atomic
from rotcli.errors import CheckFailed, RotcliWarning

#: Environment variable that turns every golden check into an update.
UPDATE_ENV = "ROTCLI_UPDATE_GOLDEN"


@dataclass
class GoldenResult:
    """Outcome of a golden check that did not fail.

    Attributes
    ----------
    status : str
        ``"match"`` (compared and passed) or ``"updated"`` (REF rewritten).
    report : rotcli.ops.compare.Report or None
        The comparison (``None`` for ``"updated"``).
    """

    status: str
    report: object = None


def update_requested(flag=False):
    """True when ``flag`` is set or ``ROTCLI_UPDATE_GOLDEN`` is set to something other than 0/false/no/empty."""
    value = os.environ.get(UPDATE_ENV, "").strip().lower()
    return bool(flag) or value not in ("", "0", "false", "no", "off")


def diff_path(image_path):
    """Where a mismatch's diff image goes: beside the picture, ``NAME.diff.png``."""
    image_path = Path(image_path)
    return image_path.with_name(image_path.stem + ".diff.png")


def check_golden(image_path, reference_path, limits, *, update=False, background=(0.0, 0.0, 0.0)):
    """Compare the picture at ``image_path`` with the golden ``reference_path``.

    Parameters
    ----------
    image_path : str or os.PathLike
        The picture just written.
    reference_path : str or os.PathLike
        The golden reference image.
    limits : rotcli.ops.compare.Thresholds
    update : bool
        Rewrite the reference instead of comparing (see :func:`update_requested`).
    background : sequence of 3 float
        Colour under any transparent pixels of either image.

    Returns
    -------
    GoldenResult

    Raises
    ------
    CheckFailed
        Mismatch (its ``report`` attribute holds the comparison, ``diff`` the
        diff image path or ``None``), or a missing reference (written now).
    InputError, OutputError
        An image cannot be read or written.
    """
    from rotcli.ops import compare

    image_path, reference_path = Path(image_path), Path(reference_path)
    if update:
        _store(image_path, reference_path)
        return GoldenResult("updated")
    if not reference_path.exists():
        _store(image_path, reference_path)
        error = CheckFailed(
            f"golden image {reference_path} did not exist; wrote it from {image_path}: "
            f"check it and keep it (a missing baseline is not a pass)"
        )
        error.report, error.diff = None, None
        raise error
    report = compare.compare_files(reference_path, image_path, limits, background=background)
    if report.verdict == "fail":
        diff = None
        if report.mean_error is not None:
            diff = diff_path(image_path)
            compare.write_diff(diff, reference_path, image_path, limits, background=background)
        suffix = f"; diff image {diff}" if diff is not None else ""
        error = CheckFailed(f"golden check failed: {report.message}{suffix}")
        error.report, error.diff = report, diff
        raise error
    if report.verdict == "warn":
        warnings.warn(f"golden check: {report.message}", RotcliWarning)
    return GoldenResult("match", report)


def _store(image_path, reference_path):
    """Make ``reference_path`` hold the picture: a byte copy, or a re-encoding for another format."""
    if image_path.suffix.lower() == reference_path.suffix.lower():
        copy_atomic(image_path, reference_path)
        return
    from rotcli.ops import images

    images.write_rgb(reference_path, images.read_rgb(image_path))
