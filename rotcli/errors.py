"""The exceptions library code raises; only :mod:`rotcli.cli` maps them to exit codes.

==========================  =========  =====================================================
class                       exit code  meaning
==========================  =========  =====================================================
:class:`CheckFailed`        1          a check failed (``compare`` mismatch, ``--check``, ``--golden``)
:class:`UsageError`         2          bad arguments
:class:`SpecError`          2          bad rotation spec
:class:`InputError`         3          input missing, unreadable, malformed or unsupported
:class:`OutputError`        4          cannot write the output
:class:`RenderEnvironmentError` 4      no OpenGL context (or another missing system piece)
==========================  =========  =====================================================
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pathlib import Path
    from typing import Any

    from rotcli.records import ApplyRecord, RenderRecord


class RotcliError(Exception):
    """Base class of every error rotcli reports as one ``rotcli: error: …`` line."""


class CheckFailed(RotcliError):
    """A verification did not pass (image mismatch, ``--check``, ``--golden``)."""

    # Attributes set only on the failures that have them (absent otherwise):
    #: the run's record: ``apply --check``'s, or a golden picture's
    record: ApplyRecord | RenderRecord
    #: the check's report: ``--check``'s dict, or a golden check's comparison (``None`` without a baseline)
    report: Any
    #: a golden check's diff image beside the picture, or ``None``
    diff: Path | None


class UsageError(RotcliError):
    """The command line asks for something impossible or inconsistent."""


class SpecError(UsageError):
    """A rotation spec does not parse or does not describe a rotation.

    Parameters
    ----------
    spec : str
        The spec as the user typed it.
    problem : str
        What is wrong, naming the bad part.
    expected : str, optional
        The expected form, e.g. ``"axis:X,Y,Z:ANGLE"``.
    """

    def __init__(self, spec: str, problem: str, expected: str | None = None) -> None:
        self.spec = spec
        self.problem = problem
        self.expected = expected
        message = f"bad spec {spec!r}: {problem}"
        if expected:
            message += f" (expected {expected})"
        super().__init__(message)


class InputError(RotcliError):
    """An input file is missing, unreadable, malformed or unsupported."""

    #: Set only on the OBJ readers' problems: where a whole-file reading meets it (the earliest is reported).
    rank: int


class OutputError(RotcliError):
    """An output cannot be written."""


class RenderEnvironmentError(OutputError):
    """The machine lacks what rendering needs (an EGL/OpenGL context)."""


class RotcliWarning(UserWarning):
    """Something worth telling the user that does not stop the command.

    Library code calls ``warnings.warn(message, RotcliWarning)``; the CLI prints
    each as one ``rotcli: warning: …`` line on stderr.
    """
