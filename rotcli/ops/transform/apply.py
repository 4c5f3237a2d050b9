"""Rotate one mesh file: read, pick the lossless or the trimesh path, write atomically.

The flow for one file is ``Source → pivot → matrix → RotatedFile → files on
disk``; :func:`plan_outputs` decides the destinations for a batch and
:func:`apply_file` does one file. Neither prints: warnings are
:class:`~rotcli.errors.RotcliWarning`, problems are
:class:`~rotcli.errors.RotcliError` subclasses.
"""

from __future__ import annotations

import hashlib
import io
import os
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from rotcli.atomic import Staged
from rotcli.core.matrix import about_pivot
from rotcli.errors import CheckFailed, InputError, OutputError, RotcliWarning, UsageError
from rotcli.formats import format_from_name, native_module, read_source
from rotcli.ops.scene.pivot import needs_positions, pivot_point

if TYPE_CHECKING:
    from typing import BinaryIO

    import numpy as np
    from numpy.typing import NDArray

    from rotcli.records import ApplyRecord

#: Formats that carry a scene graph, where ``--mode node`` is the default.
SCENE_FORMATS = ("gltf", "glb")
#: Format families whose native module rotates between the members losslessly.
FAMILIES = {"gltf": "gltf", "glb": "gltf"}


@dataclass
class Job:
    """One input and where its result goes.

    Attributes
    ----------
    input : str
        A path, or ``-`` for standard input.
    output : str or None
        A path, ``-`` for standard output, or ``None`` (dry run without a destination).
    input_format, output_format : str
        Format names (see :data:`rotcli.formats.EXTENSION_FORMATS`).
    mode : str
        ``node`` or ``bake``.
    in_place : bool
        The output replaces the input (allowed to overwrite it and its companions).
    """

    input: str
    output: str | None
    input_format: str
    output_format: str
    mode: str
    in_place: bool = False
    options: dict = field(default_factory=dict)


def plan_outputs(
    inputs: list[str],
    *,
    output: str | None = None,
    out_dir: str | None = None,
    in_place: bool = False,
    input_format: str | None = None,
    output_format: str | None = None,
    mode: str | None = None,
) -> list[Job]:
    """Turn the command line's inputs and destination into one :class:`Job` per input.

    Parameters
    ----------
    inputs : list of str
        Paths, or ``["-"]`` for standard input.
    output : str, optional
        ``-o``: one output file, or ``-`` for standard output.
    out_dir : str, optional
        ``--out-dir``: outputs keep their file names in this folder.
    in_place : bool
        ``--in-place``: each output replaces its input.
    input_format, output_format : str, optional
        ``--from`` / ``--to``; otherwise taken from the file names (standard
        output defaults to the input's format).
    mode : str, optional
        ``node`` or ``bake``; default ``node`` for glTF/GLB outputs, ``bake`` otherwise.

    Raises
    ------
    UsageError
        For destinations that contradict each other or the inputs.
    """
    chosen = [name for name, value in (("-o", output), ("--out-dir", out_dir), ("--in-place", in_place)) if value]
    if len(chosen) > 1:
        raise UsageError(f"give only one of -o, --out-dir and --in-place (got {' and '.join(chosen)})")
    if "-" in inputs and len(inputs) > 1:
        raise UsageError("'-' (standard input) must be the only input")
    if output is not None and len(inputs) > 1:
        raise UsageError(f"-o names one output but there are {len(inputs)} inputs; use --out-dir DIR")
    if output not in (None, "-") and (os.path.isdir(output) or output.endswith(("/", os.sep))):
        raise UsageError(f"-o {output}: is a folder, not an output file; to write into it, use --out-dir {output}")
    if in_place and "-" in inputs:
        raise UsageError("--in-place needs a file input, not '-'")
    if out_dir is not None and "-" in inputs:
        raise UsageError("--out-dir needs file inputs (standard input has no file name); use -o")
    seen: dict[str, str] = {}
    jobs = []
    for name in inputs:
        if name == "-" and not input_format:
            raise UsageError("the format of standard input must be given: --from FORMAT")
        fmt_in = _named_format(input_format, "--from") if input_format else format_from_name(name)
        dest: str | None
        if in_place:
            dest = name
        elif out_dir is not None:
            dest = os.path.join(out_dir, os.path.basename(name))
        else:
            dest = output
        fmt_out = _output_format(dest, output_format, fmt_in)
        if dest not in (None, "-"):
            key = os.path.realpath(dest)
            if key in seen:
                raise UsageError(f"{seen[key]} and {name} would both be written to {dest}")
            seen[key] = name
            if not in_place and name != "-" and _same_file(dest, name):
                raise UsageError(f"{dest}: the output would overwrite the input; use --in-place to mean that")
        job_mode = mode or ("node" if fmt_out in SCENE_FORMATS else "bake")
        jobs.append(Job(name, dest, fmt_in, fmt_out, job_mode, in_place))
    return jobs


def _named_format(name, option):
    """A format named on the command line; an unknown one is a usage error (exit 2)."""
    try:
        return format_from_name(name)
    except InputError as exc:
        raise UsageError(f"{option}: {exc}") from None


def _output_format(dest, output_format, input_format):
    """The output's format: ``--to``, else the destination's extension, else the input's (stdout, dry run)."""
    if dest in (None, "-"):
        return _named_format(output_format, "--to") if output_format else input_format
    fmt = _named_format(dest, "-o")
    if output_format and _named_format(output_format, "--to") != fmt:
        raise UsageError(f"--to {output_format} does not match the output's extension: {dest}")
    return fmt


def apply_task(task):
    """Run :func:`apply_file` for one ``(job, matrix, options)`` task of a batch (:mod:`rotcli.ops.run.batch`).

    ``options`` holds :func:`apply_file`'s keyword arguments. Top-level so that
    process pools and remote executors can pickle it.

    Returns
    -------
    rotcli.ops.run.batch.Outcome
        ``value`` is ``(record, data)``; after a failed check ``error`` is the
        :class:`~rotcli.errors.CheckFailed` and ``value`` ``(record, None)``
        with ``record["check"]`` the check's report.
    """
    from rotcli.ops.run.batch import capture

    job, matrix, options = task
    outcome = capture(apply_file, job, matrix, **options)
    if isinstance(outcome.error, CheckFailed) and hasattr(outcome.error, "record"):
        outcome.value = (outcome.error.record, None)
    return outcome


def apply_file(
    job: Job,
    matrix: NDArray[np.float64],
    *,
    pivot: str | NDArray[np.float64] = "origin",
    strict: bool = False,
    write: bool = True,
    durable: bool = False,
    check: bool = False,
    stdout: BinaryIO | None = None,
) -> tuple[ApplyRecord, bytes | None]:
    """Rotate one file as planned.

    Parameters
    ----------
    job : Job
    matrix : ndarray, shape (4, 4)
        The composed rotation, before the pivot.
    pivot : str or ndarray, shape (3,)
        A value of :func:`rotcli.ops.scene.pivot.parse_pivot`, resolved for this file.
    strict : bool
        Make any loss of a cross-format run an error.
    write : bool
        False for a dry run: compute everything, write nothing.
    durable : bool
        ``fsync`` every file written before renaming it into place
        (:mod:`rotcli.atomic`).
    check : bool
        Verify the written output (:func:`rotcli.ops.transform.check.verify_rotation`)
        before it replaces the destination; a failure leaves every
        destination, companions included, as it was.
    stdout : binary file object, optional
        Where the main output goes when ``job.output`` is ``-``: written as it
        is made (a streamed input piece by piece, otherwise piece after piece
        of the rotated file, never joined), so standard output costs the
        memory a file costs. Without it the bytes come back as ``data``.

    Returns
    -------
    record : dict
        ``input``, ``output``, ``format``, ``output_format``, ``mode``,
        ``path`` (``native`` or ``trimesh``), ``matrix`` (rows, pivot applied),
        ``counts``, ``losses``, ``written`` (paths), ``seconds``, and
        ``check`` (the report) when checked.
    data : bytes or None
        The main output's bytes when it goes to standard output and no
        ``stdout`` was given, else ``None``.

    Raises
    ------
    InputError
        Unreadable or malformed input, or a loss under ``strict``.
    OutputError
        A destination that cannot be written.
    CheckFailed
        The check failed; its ``record`` attribute holds the record (with
        ``check``, the report) and nothing was written.
    """
    start = time.perf_counter()
    stream = _stream_for(job, pivot, to_handle=stdout is not None and write)
    if stream is not None:
        return _apply_streamed(job, stream, matrix, pivot, write, durable, check, start, stdout)
    module, path_kind = _module_for(job)
    # a GLB bake rotates the BIN chunk where it lies, instead of in a copy
    in_place = path_kind == "native" and job.input_format == "glb" and job.mode == "bake"
    source = read_source(job.input, job.input_format, writable=in_place)
    m = _pivoted(matrix, pivot, lambda: module.world_positions(source))
    output_name = os.path.basename(job.output) if job.output not in (None, "-") else "-"
    if path_kind == "native":
        kwargs = {"output_format": job.output_format} if FAMILIES.get(job.input_format) else {}
        rotated = module.rotate(source, m, mode=job.mode, output_name=output_name, **kwargs)
    else:
        rotated = module.convert(source, m, to_format=job.output_format, output_name=output_name)
    if rotated.losses:
        lost = ", ".join(rotated.losses)
        if strict:
            raise InputError(f"{source.name}: --strict: the {job.output_format} output cannot carry {lost}")
        warnings.warn(
            f"{source.name} -> {job.output or '-'}: not carried over to {job.output_format}: {lost}",
            RotcliWarning,
            stacklevel=2,
        )
    record = _record(job, path_kind, m, rotated.counts, rotated.losses)
    data = None
    if write and job.output == "-":
        if rotated.files:
            raise OutputError(
                f"{source.name}: the {job.output_format} output needs companion files "
                f"({', '.join(rotated.files)}), which standard output cannot carry; write to a file"
            )
        _warn_stdout_copies(source.name, rotated.copies)
        if stdout is None:
            data = rotated.data
        else:
            for piece in rotated.pieces:
                stdout.write(piece)
            stdout.flush()
    elif write and job.output is not None:
        with Staged(durable=durable) as stage:
            record["written"] = _stage_outputs(job, source, rotated, stage)
            if check:
                _check_staged(job, record, stage)
    record["seconds"] = time.perf_counter() - start
    return record, data


def _warn_stdout_copies(name, copies):
    if copies:
        warnings.warn(
            f"{name}: the output on standard output refers to {', '.join(sorted(copies))}; "
            "keep those files beside wherever it is saved",
            RotcliWarning,
            stacklevel=3,
        )


def _stream_for(job, pivot, to_handle=False):
    """The format module's stream of a file that can be rotated without holding it, or ``None``.

    Streaming applies to an input rotated into a file (or a dry run) of the
    same format whose module offers ``open_stream`` (STL, OBJ), or for node
    mode ``open_node_stream`` (GLB); standard input where the module says
    ``STREAMS_STDIN`` (OBJ), ``--pivot centroid`` where the stream has
    ``distinct_positions`` (OBJ); standard output and everything else take
    the in-memory path, which also reports every malformed input the stream
    does not take. Standard output streams too when the caller hands over
    its handle (``to_handle``).
    """
    if (job.output == "-" and not to_handle) or job.input_format != job.output_format:
        return None
    module = native_module(job.input_format)
    if job.input == "-" and not getattr(module, "STREAMS_STDIN", False):
        return None
    if job.mode == "node":  # GLB node mode: the BIN chunk is copied file to file (rotcli.formats.gltf)
        opener = getattr(module, "open_node_stream", None)
        stream = opener(job.input, job.input_format) if opener is not None else None
    else:
        opener = getattr(module, "open_stream", None)
        stream = opener(job.input) if opener is not None else None
    if _is_centroid(pivot) and not hasattr(stream, "distinct_positions"):
        return None  # only the OBJ stream collects distinct vertices
    return stream


def _is_centroid(pivot):
    return isinstance(pivot, str) and pivot == "centroid"


def _apply_streamed(job, stream, matrix, pivot, write, durable, check, start, stdout=None):
    """:func:`apply_file` for a streamed input: the same record, the output written chunk by chunk."""
    m = _pivoted(matrix, pivot, stream.distinct_positions if _is_centroid(pivot) else stream.extreme_positions)
    if write and job.output == "-":
        forward = Forward(stdout, job.input, rewinds=getattr(stream, "REWINDS", False))
        stream.write_rotated(forward, m)
        forward.finish()
        _warn_stdout_copies(job.input, getattr(stream, "copies", {}))
        record = _record(job, "native", m, stream.counts, [])
    elif write and job.output is not None:
        destination = Path(job.output)
        with Staged(durable=durable) as stage:
            with stage.open(destination) as handle:
                stream.write_rotated(handle, m)
            # the companions are known once the file is read (an OBJ's mtllib lines)
            companions = _stage_companions(job, getattr(stream, "copies", {}), stage)
            record = _record(job, "native", m, stream.counts, [])
            record["written"] = [str(target) for target in companions] + [str(destination)]
            if check:
                _check_staged(job, record, stage)
    else:
        stream.write_rotated(None, m)
        record = _record(job, "native", m, stream.counts, [])
    record["seconds"] = time.perf_counter() - start
    return record, None


class Forward(io.RawIOBase):
    """A binary handle that passes writes on to a stream that cannot seek (standard output).

    A format's stream writes to a seekable handle; what it does with one is
    write forward, ask where it is, go to the end it is at, or (an ASCII STL
    that turns out irregular half way, ``REWINDS``) start over from the first
    byte. The first three pass through. Starting over is answered by checking
    that the new bytes repeat the ones already passed on (a SHA-1 of them,
    kept only for a stream that may rewind) and passing on only what follows;
    new bytes that differ cannot be taken back: :class:`~rotcli.errors.OutputError`.
    ``fileno`` is refused, so that :func:`rotcli.atomic.copy_range` copies
    through :meth:`write` (whose target reports short writes and a closed
    pipe) instead of in the kernel.

    Parameters
    ----------
    target : binary file object
    name : str
        The input, for the message.
    rewinds : bool
        The stream may start over (keep the digest of what was passed on).
    """

    def __init__(self, target, name, rewinds=False):
        super().__init__()
        self.target, self.name, self.position = target, name, 0
        self._sent = hashlib.sha1() if rewinds else None
        self._replay = None  # while starting over: (bytes to match, their digest so far, the digest to match)

    def writable(self):
        return True

    def seekable(self):
        return False

    def write(self, data):
        view = memoryview(data).cast("B")
        size = len(view)
        if self._replay is not None:
            left, digest, expected = self._replay
            digest.update(view[:left])
            view = view[left:]
            left = max(0, left - size)
            self._replay = (left, digest, expected)
            if left:
                return size
            self._replay = None
            if digest.digest() != expected:
                raise self._cannot_rewind()
        if view:
            if self._sent is not None:
                self._sent.update(view)
            self.target.write(view)
            self.position += len(view)
        return size

    def tell(self):
        return self.position if self._replay is None else self.position - self._replay[0]

    def seek(self, offset, whence=io.SEEK_SET):
        here = self.tell()
        wanted = here + offset if whence in (io.SEEK_CUR, io.SEEK_END) else offset
        if wanted == here:
            return here
        if wanted != 0 or self._sent is None:
            raise self._cannot_rewind()
        self._replay = (self.position, hashlib.sha1(), self._sent.digest())
        return 0

    def truncate(self, size=None):
        return self.tell()  # what is passed on stays; seek() has arranged the start over

    def flush(self):
        self.target.flush()

    def finish(self):
        """Flush, once the stream is done; an output that started over and stayed shorter is an error."""
        if self._replay is not None:
            raise self._cannot_rewind()
        self.target.flush()

    def _cannot_rewind(self):
        return OutputError(
            f"{self.name}: the output had to start over after {self.position} bytes went to "
            "standard output, and differs from them; write to a file instead"
        )


def _stage_companions(job, copies, stage):
    """Copy unchanged companions (``copies`` as in ``RotatedFile``) beside an output in another folder.

    They are placed at once (the main file may be checked against them) and
    undone with ``stage``; returns their destinations.
    """
    folder = Path(job.output).parent
    if job.input != "-" and _same_file(folder, Path(job.input).parent):
        return []
    targets = []
    for relative, origin in sorted(copies.items()):
        stage.copy(origin, folder / relative)
        targets.append(folder / relative)
    for target in targets:
        stage.place(target)
    return targets


def _check_staged(job, record, stage):
    """Verify the main output while it is still a temporary (its companions already in place).

    Messages and the report name the destination, not the temporary.
    """
    from rotcli.ops.transform.check import verify_rotation

    temporary = stage.temporary(Path(job.output))
    try:
        record["check"] = verify_rotation(
            job.input,
            temporary,
            _array(record["matrix"]),
            input_format=job.input_format,
            output_format=job.output_format,
        )
    except CheckFailed as exc:
        report = _naming_destination(getattr(exc, "report", None) or {}, temporary, job.output)
        record["check"] = report
        record["written"] = []
        error = CheckFailed(str(exc).replace(str(temporary), str(job.output)))
        error.report = report
        error.record = record
        raise error from None
    except InputError as exc:
        raise InputError(str(exc).replace(str(temporary), str(job.output))) from None
    _naming_destination(record["check"], temporary, job.output)


def _naming_destination(report, temporary, destination):
    """The check report with the destination's name where the temporary's stood.

    Readers name a mesh without a name of its own after its file (OBJ, STL), so
    the report would otherwise carry the random temporary name.
    """
    report["output"] = destination
    for mesh in report.get("meshes", []):
        if isinstance(mesh.get("name"), str):
            mesh["name"] = mesh["name"].replace(Path(temporary).name, Path(destination).name)
    return report


def _array(rows):
    import numpy as np

    return np.array(rows, dtype=np.float64)


def _pivoted(matrix, pivot, positions):
    """``matrix`` about the pivot; ``positions()`` is read only when the pivot needs geometry."""
    if isinstance(pivot, str) and pivot == "origin":
        return matrix
    return about_pivot(matrix, pivot_point(pivot, positions() if needs_positions(pivot) else None))


def _record(job, path_kind, matrix, counts, losses):
    """The JSON-ready record of one file (``written`` and ``seconds`` are filled in later)."""
    return {
        "input": job.input,
        "output": job.output,
        "format": job.input_format,
        "output_format": job.output_format,
        "mode": job.mode,
        "path": path_kind,
        "matrix": [[float(v) + 0.0 for v in row] for row in matrix],
        "counts": dict(counts),
        "losses": list(losses),
        "written": [],
    }


def _module_for(job):
    """The native module when input and output are one family, else the trimesh converter."""
    family_in = FAMILIES.get(job.input_format, job.input_format)
    family_out = FAMILIES.get(job.output_format, job.output_format)
    module = native_module(job.input_format) if family_in == family_out else None
    if module is not None:
        return module, "native"
    from rotcli.formats import convert

    return convert, "trimesh"


def _stage_outputs(job, source, rotated, stage):
    """Write companions and the main file into ``stage``; place the companions; return the paths.

    The main file stays a temporary until the stage commits, so that it can
    be checked first with its companions beside it.
    """
    destination = Path(job.output)
    folder = destination.parent
    same_folder = source.path is not None and _same_file(folder, source.path.parent)
    protected = {os.path.realpath(p) for p in rotated.copies.values()}
    if source.path is not None:
        protected.add(os.path.realpath(source.path))
    new_files = [(folder / relative, data) for relative, data in sorted(rotated.files.items())]
    for target, _ in new_files:
        if not job.in_place and os.path.realpath(target) in protected:
            raise UsageError(
                f"{target}: writing it would overwrite a file the input uses; "
                "choose another output name or use --in-place"
            )
    companions = []
    for target, data in new_files:
        stage.write(target, data)
        companions.append(target)
    if not same_folder:
        for relative, origin in sorted(rotated.copies.items()):
            target = folder / relative
            stage.copy(origin, target)
            companions.append(target)
    stage.write(destination, rotated.pieces)
    for target in companions:
        stage.place(target)
    return [str(target) for target in companions] + [str(destination)]


def _same_file(a, b):
    """Whether two paths name one file or folder; ``False`` when either is missing or unreachable
    (a missing input is reported when it is read, exit 3; an unwritable path when written, exit 4)."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False
