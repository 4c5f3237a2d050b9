"""The records the public API returns, as :class:`typing.TypedDict` classes (for type checkers and readers).

At run time each is a plain ``dict`` (JSON-ready, picklable): the objects the
commands print with ``--json``. Reachable as ``rotcli.ApplyRecord`` and so on.
"""

from typing import TypedDict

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
        Only with ``check=True``: the verification report (:mod:`rotcli.ops.check`).
    """

    input: str
    output: str | None
    format: str
    output_format: str
    mode: str
    path: str
    matrix: list
    counts: dict
    losses: list
    written: list
    seconds: float
    check: dict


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
    reference_size: list
    actual_size: list
    metric: str
    mean_error: float | None
    rms_error: float | None
    psnr: float | None
    max_error: float | None
    max_error_at: list | None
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
    """What :func:`render_file` returns.

    Keys
    ----
    input, output : str
        The mesh file and the picture written.
    matrix : list of 4 lists of 4 float, or None
        The rotation drawn in the *after* column (pivot included); ``None``
        when the input was drawn alone.
    size : [int, int]
        One panel's width and height in pixels.
    views : list of str
        One grid row each.
    written : list of str
        The picture, then ``before`` / ``after`` columns when asked for.
    golden : str or None
        ``match`` or ``updated`` after a golden check; ``None`` without one.
    """

    input: str
    output: str
    matrix: list | None
    size: list
    views: list
    written: list
    golden: str | None
