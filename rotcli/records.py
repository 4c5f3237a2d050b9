"""The records the public API returns, as :class:`typing.TypedDict` classes (for type checkers and readers).

At run time each is a plain ``dict`` (JSON-ready, picklable): the objects the
commands print with ``--json``. Reachable as ``rotcli.ApplyRecord`` and so on.
"""

from typing import Any, TypedDict

__all__ = ["ApplyRecord", "CompareReport", "RenderRecord"]


class ApplyRecord(TypedDict, total=False):
    """What :func:`apply_file` returns: the record ``rotcli apply --json`` prints for one file.

    Keys
    ----
    input, output : str
        The source and the destination (``output`` is ``None`` for a dry run without one).
    format, output_format : str
        Format names (``stl``, ``obj``, ``gltf``, ``glb``, ``ply``, ...).
    mode : str
        ``node`` or ``bake``.
    path : str
        ``native`` (lossless, same format family) or ``trimesh`` (a conversion).
    matrix : list of 4 lists of 4 float
        The matrix applied, pivot included, row-major.
    counts : dict of str -> int
        Vertices, faces, ... as the format counts them.
    losses : list of str
        What a cross-format run could not carry over (empty for lossless runs).
    written : list of str
        Every file written, companions (``.mtl``, textures, ``.bin``) first.
    seconds : float
        Wall time of the file.
    check : dict
        Only with ``check=True``: the verification report (:mod:`rotcli.ops.transform.check`).
    """

    input: str
    output: str | None
    format: str
    output_format: str
    mode: str
    path: str
    matrix: list[list[float]]
    counts: dict[str, int]
    losses: list[str]
    written: list[str]
    seconds: float
    check: dict[str, Any]


class CompareReport(TypedDict):
    """What :func:`compare_images` returns: the ``rotcli compare --json`` report.

    ``verdict`` is ``pass``, ``warn`` or ``fail``; ``message`` says why in one
    line. The statistics (``mean_error``, ``rms_error``, ``psnr`` in dB,
    ``max_error`` at ``max_error_at`` = ``[x, y]`` with y down) are ``None``
    when the sizes differ; ``percent_over_fail`` is compared with
    ``fail_percent_allowed`` (likewise for warn).
    """

    verdict: str
    message: str
    reference: str
    actual: str
    reference_size: list[int]
    actual_size: list[int]
    metric: str
    mean_error: float | None
    rms_error: float | None
    psnr: float | None
    max_error: float | None
    max_error_at: list[int] | None
    pixels: int
    fail_threshold: float
    fail_percent_allowed: float
    pixels_over_fail: int
    percent_over_fail: float
    warn_threshold: float
    warn_percent_allowed: float
    pixels_over_warn: int
    percent_over_warn: float


class RenderRecord(TypedDict):
    """What :func:`rotcli.api.render_file` returns: the picture's record of ``render --report``'s ``report.json``.

    Keys
    ----
    input : str
        The mesh file.
    view : str
        The views of the picture, comma-separated (one grid row each).
    image : str
        The picture written.
    golden : str or None
        Its baseline, or ``None`` without a golden check.
    status : str
        ``rendered`` (no check), ``pass``, ``warn``, ``updated`` or ``created``
        (failures raise instead).
    passed : bool
    message : str
        One line (the golden check's verdict, or empty).
    exit_code : int
        0.
    error, diff, triptych : None
        Set only on records of failures.
    compare : dict or None
        ``rotcli compare --json`` of baseline vs picture (:class:`CompareReport`).
    seconds : float
    warnings : list of str
        Also issued as :class:`~rotcli.errors.RotcliWarning`.
    """

    input: str
    view: str
    image: str
    golden: str | None
    status: str
    passed: bool
    message: str
    exit_code: int
    error: str | None
    diff: str | None
    triptych: str | None
    compare: CompareReport | None
    seconds: float
    warnings: list[str]
