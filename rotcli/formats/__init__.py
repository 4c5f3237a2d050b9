"""File formats: one module per format family, each with the same small interface.

A native format module (``stl``, ``obj``, ``gltf``) rotates a file of its own
format losslessly, changing only what the rotation changes (DESIGN §4). Every
other input format and every cross-format run goes through trimesh
(:mod:`rotcli.formats.convert`).

Interface of a native format module
-----------------------------------
``NAMES``
    The format names it handles (``("stl",)``, ``("gltf", "glb")``).
``world_positions(source) -> ndarray, shape (n, 3), float64``
    World-space vertex positions of the file as it is (node transforms
    applied for glTF), for pivots (``center``, ``centroid``) and checks;
    ``source`` is a :class:`Source`. Each module's docstring says which
    positions it gives (and any errors beyond ``InputError`` for malformed input).
``rotate(source, matrix, *, mode, output_name) -> RotatedFile``
    ``matrix`` is the 4x4 float64 rigid transform to apply (column vectors,
    ``p' = M @ p``); ``mode`` is ``"node"`` or ``"bake"`` (formats without a
    scene graph accept only ``"bake"``); ``output_name`` is the file name of
    the main output (``"-"`` for stdout), used to name new companion files.

Optional, for formats that can be rotated without holding the file in memory
(STL, OBJ):

``open_stream(path) -> stream or None``
    Look at a file on disk (its size and a few kilobytes) and return a stream
    when it can be rotated piece by piece, else ``None`` (the caller then takes
    the in-memory path, which also reports malformed input). A stream has
    ``extreme_positions()`` (an ``(k, 3)`` float64 array whose bounding box is
    that of all world positions, for ``--pivot center``),
    ``write_rotated(handle, matrix)`` (write the rotated file to a seekable
    binary handle, or only check it when ``handle`` is ``None``), producing
    the same bytes and errors as ``rotate``, and ``counts`` (as
    ``RotatedFile.counts``, valid after ``write_rotated``). A stream may also
    have ``distinct_positions()`` (the distinct world positions, for
    ``--pivot centroid``) and ``copies`` (as ``RotatedFile.copies``, valid
    after ``write_rotated``).
``STREAMS_STDIN = True``
    ``open_stream("-")`` streams standard input (OBJ).

Optional, for scene formats whose node mode need not hold the file (GLB):

``open_node_stream(path, fmt) -> stream or None``
    The same kind of stream for ``--mode node`` from a ``fmt`` file into a
    ``fmt`` file: every check is made when it is opened (``None`` sends the
    caller to the in-memory path, which words the errors), and
    ``write_rotated`` copies the data it does not change file to file
    (:func:`rotcli.atomic.copy_range`).

Library code here never prints: problems are :class:`rotcli.errors.InputError`
(malformed/unsupported input, exit 3), notes and losses are
``warnings.warn(..., RotcliWarning)`` or ``RotatedFile.losses``.
"""

import os
from dataclasses import dataclass
from pathlib import Path

from rotcli.errors import InputError, UsageError

#: Format name for each file extension rotcli knows natively or through trimesh.
EXTENSION_FORMATS = {
    ".stl": "stl",
    ".obj": "obj",
    ".gltf": "gltf",
    ".glb": "glb",
    ".ply": "ply",
    ".off": "off",
    ".3mf": "3mf",
    ".dae": "dae",
}

#: Format name -> module (under rotcli.formats) with the native lossless path.
NATIVE_MODULES = {"stl": "stl", "obj": "obj", "gltf": "gltf", "glb": "gltf"}


@dataclass
class Source:
    """One input file's bytes and where it came from.

    Attributes
    ----------
    data : bytes
        The whole file.
    path : pathlib.Path or None
        The file's path, or ``None`` for standard input.
    format : str
        Format name, a value of :data:`EXTENSION_FORMATS`.
    """

    data: bytes
    path: Path | None
    format: str

    @property
    def name(self):
        """The name to use in messages: the path, or ``<stdin>``."""
        return str(self.path) if self.path is not None else "<stdin>"

    @property
    def base_dir(self):
        """Folder against which relative references (``.bin``, ``.mtl``, textures) resolve."""
        return self.path.parent if self.path is not None else Path.cwd()


class RotatedFile:
    """What a format module produced for one input.

    Parameters
    ----------
    data : bytes-like or list of bytes-like
        The main output file, or its pieces in order (a GLB's header, JSON
        and BIN chunk, so that a large BIN chunk is written without being
        joined into one more copy).

    Attributes
    ----------
    pieces : list of bytes-like
        The main output file's content, in order (see :func:`rotcli.atomic.write_atomic`).
    data : bytes-like
        The same as one object (joined on first access).
    files : dict of str to bytes-like
        New companion files to write beside the output, by relative POSIX path
        (e.g. a baked ``.bin`` of a ``.gltf``).
    copies : dict of str to pathlib.Path
        Unchanged companions (``.mtl``, textures, ``.bin``) that must sit beside
        the output at the given relative path; copied only when the output is in
        another folder than the input.
    counts : dict of str to int
        ``vertices``, ``faces`` and whatever else the format counts.
    losses : list of str
        What could not be carried over (cross-format runs); ``--strict`` makes
        any loss an error.
    """

    def __init__(self, data, *, files=None, copies=None, counts=None, losses=None):
        self.pieces = list(data) if isinstance(data, list) else [data]
        self.files = files if files is not None else {}
        self.copies = copies if copies is not None else {}
        self.counts = counts if counts is not None else {}
        self.losses = losses if losses is not None else []

    @property
    def data(self):
        """The main output as one bytes-like object (the pieces joined, once)."""
        if len(self.pieces) != 1:
            self.pieces = [b"".join(self.pieces)]
        return self.pieces[0]


def format_from_name(name):
    """Format name for a file name or a ``--from``/``--to`` value.

    Parameters
    ----------
    name : str
        ``"x.stl"``, ``".stl"`` or ``"stl"`` (case-insensitive).

    Raises
    ------
    InputError
        For an extension rotcli does not know.
    """
    text = str(name).lower()
    bare = "/" not in text and "." not in text.lstrip(".")
    ext = "." + text.lstrip(".") if bare else os.path.splitext(text)[1]
    if ext in EXTENSION_FORMATS:
        return EXTENSION_FORMATS[ext]
    known = ", ".join(sorted(set(EXTENSION_FORMATS.values())))
    if not ext:
        raise InputError(f"{name}: no file extension to tell the format; name it with --from/--to (known: {known})")
    raise InputError(f"{name}: unsupported format {ext!r} (known: {known})")


def read_source(path, fmt=None, *, writable=False):
    """Read an input file (or ``-`` for stdin) into a :class:`Source`.

    Parameters
    ----------
    path : str or os.PathLike
        A file, or ``-`` for standard input.
    fmt : str, optional
        Format name or extension; by default from the file name.
    writable : bool
        Read a file into a ``bytearray``, which its consumer may then rewrite
        in place (a GLB bake rotates the BIN chunk where it lies); standard
        input is always ``bytes``.

    Raises
    ------
    InputError
        Missing, unreadable or a folder.
    """
    import sys

    if str(path) == "-":
        if fmt is None:
            raise InputError("<stdin>: the format of standard input must be given (--from FORMAT)")
        return Source(sys.stdin.buffer.read(), None, format_from_name(fmt))
    path = Path(path)
    fmt = format_from_name(fmt if fmt is not None else path.name)
    if path.is_dir():
        raise InputError(f"{path}: is a folder, not a mesh file")
    try:
        data = _read_writable(path) if writable else path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read: {exc.strerror or exc}") from None
    return Source(data, path, fmt)


def _read_writable(path):
    """The file's bytes in a ``bytearray`` read in one go (what ``read_bytes`` does, but mutable)."""
    with open(path, "rb", buffering=0) as handle:
        data = bytearray(os.fstat(handle.fileno()).st_size)
        done = read_into(handle, data)
        rest = handle.read()
    if done < len(data):  # the file got shorter since fstat
        del data[done:]
    return data + rest if rest else data


def read_into(handle, buffer):
    """Fill the writable bytes-like ``buffer`` (e.g. a uint8 array) from ``handle``; return how many bytes were read.

    Fewer than ``len(buffer)`` bytes only at the end of the file.
    """
    view = memoryview(buffer).cast("B")
    done = 0
    while done < len(view):
        got = handle.readinto(view[done:])
        if not got:
            break
        done += got
    return done


def native_module(fmt):
    """The native format module for ``fmt``, or ``None`` when trimesh must be used."""
    import importlib

    name = NATIVE_MODULES.get(fmt)
    return importlib.import_module(f"rotcli.formats.{name}") if name else None


def require_bake(mode, source):
    """Refuse ``--mode node`` for formats that have no scene graph.

    Raises
    ------
    UsageError
        Unless ``mode`` is ``"bake"``.
    """
    if mode != "bake":
        raise UsageError(f"{source.name}: --mode {mode} needs a glTF output; STL/OBJ are always baked")
