"""STL, binary and ASCII: rotate facet normals and vertices, keep every other byte.

Binary or ASCII
    A file is binary when its size is ``84 + 50·n`` for the facet count ``n``
    stored at byte 80, or up to 49 bytes more (a partial record some exporters
    leave; kept as it is). This holds even when the 80-byte header starts with
    ``solid``. Otherwise a file starting with ``solid`` (after an optional BOM
    and whitespace) is ASCII; anything else is an
    :class:`~rotcli.errors.InputError`. Sizes are checked before anything is
    allocated, so a bogus count costs nothing.

Binary
    The header, the facet count, every 2-byte attribute word and any trailing
    bytes stay byte-identical. Normals get the 3x3 part of the matrix, vertices
    the full 4x4; both are computed in float64 from the float32 data and
    rounded to float32 once, so right-angle turns are exact.

ASCII
    Only the three numbers on ``facet normal`` and ``vertex`` lines change;
    keywords (any case), solid names, indentation, separators, blank lines and
    line endings stay byte-identical, several solids included. Numbers are read
    as float64 and written in the shortest form that round-trips the float64
    result (see :func:`rotcli.formats.textnum.format_numbers`): ASCII STL text can
    carry more than float32, and rounding to float32 would lose what the file
    holds. The structure (``solid``/``facet``/``outer loop``/3 ``vertex``/
    ``endloop``/``endfacet``/``endsolid``) is checked; a malformed file is an
    InputError naming the line. The text is handled by
    :mod:`rotcli.formats.stl_ascii`.

Streaming
    :func:`open_stream` rotates a file on disk into another file without
    holding it in memory: :class:`BinaryStream` :data:`STREAM_RECORDS` facets
    at a time, :class:`AsciiStream` (a regular ASCII layout, most exporters'
    output) about a megabyte of text at a time. Memory stays flat whatever
    the file size; the bytes and the checks are those of :func:`rotate`.
    Exact right-angle turns of binary records take a float32 permutation
    that gives the same bytes as the float64 product
    (:func:`rotcli.formats.stl_records.rotate_records`).

The binary record layout and the facet transform, which the ASCII code uses
too, are in :mod:`rotcli.formats.stl_records`.
"""

import os

import numpy as np

from rotcli.core.bounds import column_bounds
from rotcli.errors import InputError
from rotcli.formats import read_into, require_bake
from rotcli.formats.stl_records import (
    BOM,
    HEADER_BYTES,
    RECORD_BYTES,
    binary_count,
    binary_mismatch,
    record_floats,
    require_finite_vertices,
    rotate_records,
)

NAMES = ("stl",)


def _ascii(source, start):
    """The ASCII STL parsed (see :func:`rotcli.formats.stl_ascii.parse`); imported only for ASCII files."""
    from rotcli.formats import stl_ascii

    return stl_ascii.parse(source, start)


def _kind(source):
    """``("binary", count)`` or ``("ascii", start)`` where ``start`` skips a BOM."""
    data = source.data
    count = binary_count(data)
    if count is not None:
        return "binary", count
    start = len(BOM) if data.startswith(BOM) else 0
    if data[start:].lstrip()[:5].lower() == b"solid":
        return "ascii", start
    if not data:
        raise InputError(f"{source.name}: empty file, not an STL")
    if len(data) < HEADER_BYTES + 4:
        raise InputError(
            f"{source.name}: {len(data)} bytes is too short for a binary STL and it is not ASCII STL"
            " (does not start with 'solid')"
        )
    raise InputError(f"{source.name}: {binary_mismatch(data)} and not ASCII STL (does not start with 'solid')")


def read_facets(source):
    """The facets of an STL, for the trimesh path (cross-format runs).

    Parameters
    ----------
    source : rotcli.formats.Source

    Returns
    -------
    triangles : ndarray, shape (facets, 3, 3), float64
        Vertices, in file order.
    attributes : ndarray, shape (facets,), uint16
        The attribute words (zeros for ASCII).
    solids : int
        How many solids the file holds (1 for binary).
    """
    kind, value = _kind(source)
    if kind == "binary":
        records = record_floats(source.data, value)
        raw = np.frombuffer(source.data, dtype=np.uint8, count=RECORD_BYTES * value, offset=HEADER_BYTES + 4)
        attributes = raw.reshape(value, RECORD_BYTES)[:, 48:].copy().view("<u2").ravel()
        return records[:, 3:].astype(np.float64).reshape(-1, 3, 3), attributes, 1
    ascii_file = _ascii(source, value)
    triangles = ascii_file.values.reshape(-1, 4, 3)[:, 1:, :]
    return triangles, np.zeros(len(triangles), dtype=np.uint16), ascii_file.solids


def world_positions(source):
    """World positions of an STL (:mod:`rotcli.formats` interface): three per facet (n = 3 · facets), in file order."""
    kind, value = _kind(source)
    if kind == "binary":
        return record_floats(source.data, value)[:, 3:].astype(np.float64).reshape(-1, 3)
    return _ascii(source, value).values.reshape(-1, 4, 3)[:, 1:, :].reshape(-1, 3)


def rotate(source, matrix, *, mode, output_name):
    """Rotate an STL file, changing only its normals and vertices.

    Parameters
    ----------
    source : rotcli.formats.Source
    matrix : ndarray, shape (4, 4), float64
        Similarity transform (rotation, uniform scale, mirror, translation), column vectors (``p' = M @ p``).
    mode : str
        Must be ``"bake"``.
    output_name : str
        Unused: an STL has no companion files.

    Returns
    -------
    rotcli.formats.RotatedFile
        ``counts``: ``vertices`` (3 per facet) and ``faces``; ``encoding``
        (``binary``/``ascii``) is not a count and is left out.

    Raises
    ------
    UsageError
        ``mode`` other than ``"bake"``.
    InputError
        Neither a binary STL by size nor a well-formed ASCII STL.

    Notes
    -----
    The identity matrix returns the input bytes unchanged (after validation),
    so a no-op rotation never reformats numbers or clears ``-0`` signs.
    """
    from rotcli.formats import RotatedFile

    require_bake(mode, source)
    kind, value = _kind(source)
    identity = np.array_equal(matrix, np.eye(4))
    if kind == "binary" and identity:
        require_finite_vertices(source, record_floats(source.data, value).reshape(-1, 4, 3))
        data, facets = source.data, value
    elif kind == "binary":
        out = bytearray(source.data)
        records = record_floats(out, value)
        for first in range(0, value, STREAM_RECORDS):
            rotate_records(source, records[first : first + STREAM_RECORDS], matrix)
        data, facets = bytes(out), value
    else:
        ascii_file = _ascii(source, value)
        data = source.data if identity else ascii_file.rewrite(matrix)
        facets = ascii_file.facets
    return RotatedFile(data=data, counts={"vertices": 3 * facets, "faces": facets})


# ---------------------------------------------------------------- streaming (files on disk)

#: Facet records read, rotated and written at a time by :class:`BinaryStream`:
#: 6.5 MB of file and about 40 MB of float64 working arrays, so peak memory
#: stays flat whatever the file size.
STREAM_RECORDS = 1 << 17


def open_stream(path):
    """A file on disk that can be rotated piece by piece, or ``None``.

    Binary STL: only the size and the 84-byte header are read. ASCII STL: the
    first and last 64 KiB (:func:`rotcli.formats.stl_ascii.detect_stream`),
    which must show a regular layout. ``None`` means the file must go the in-memory way
    (:func:`rotate`), which also reports why a file is not an STL: a size that
    does not match the facet count, a malformed ASCII STL, or a file that
    cannot be opened.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    BinaryStream or AsciiStream or None
    """
    try:
        with open(path, "rb") as handle:
            size = os.fstat(handle.fileno()).st_size
            head = handle.read(HEADER_BYTES + 4)
            if len(head) == HEADER_BYTES + 4:
                count = int.from_bytes(head[HEADER_BYTES:], "little")
                if 0 <= size - (HEADER_BYTES + 4 + RECORD_BYTES * count) < RECORD_BYTES:
                    return BinaryStream(path, count, size)
            from rotcli.formats import stl_ascii

            found = stl_ascii.detect_stream(handle, head, size)
            return AsciiStream(path, *found) if found is not None else None
    except OSError:
        return None


class BinaryStream:
    """A binary STL file rotated in chunks of :data:`STREAM_RECORDS` facets.

    Produces the same bytes as :func:`rotate` on the whole file (the same
    float64 arithmetic per record) and makes the same checks, without holding
    the file in memory.

    Attributes
    ----------
    path : pathlib.Path
    name : str
        The name used in messages.
    count : int
        Facets, from the header (the file size matches it).
    size : int
        File size in bytes.
    """

    def __init__(self, path, count, size):
        from pathlib import Path

        self.path = Path(path)
        self.name = str(self.path)
        self.count = count
        self.size = size

    @property
    def counts(self):
        """``vertices`` (3 per facet) and ``faces``, as :func:`rotate` reports them."""
        return {"vertices": 3 * self.count, "faces": self.count}

    def _chunks(self, handle):
        """Yield (records, raw) per chunk: a (m, 50) uint8 view and its bytes to write."""
        buffer = np.empty(RECORD_BYTES * min(self.count, STREAM_RECORDS), dtype=np.uint8)
        remaining = self.count
        while remaining:
            m = min(remaining, STREAM_RECORDS)
            raw = buffer[: RECORD_BYTES * m]
            if read_into(handle, raw) != raw.size:
                raise InputError(f"{self.name}: the file got shorter while it was read")
            yield raw.reshape(m, RECORD_BYTES), raw
            remaining -= m

    def extreme_positions(self):
        """Per-axis minima and maxima of the vertices of each chunk.

        Returns
        -------
        ndarray, shape (2 * chunks, 3), float64
            Enough for ``--pivot center``: their bounding box is that of all
            vertices (NaN and infinities carry over, so the pivot's checks see
            them).
        """
        rows: list[np.ndarray] = []
        with open(self.path, "rb") as handle:
            handle.seek(HEADER_BYTES + 4)
            for records, _ in self._chunks(handle):
                vertices = records[:, 12:48].view("<f4").reshape(-1, 3)
                rows += column_bounds(vertices)
        return np.array(rows, dtype=np.float64).reshape(-1, 3)

    def write_rotated(self, out, matrix):
        """Rotate the file into ``out`` chunk by chunk.

        Parameters
        ----------
        out : binary file object or None
            Where the rotated file goes; ``None`` only checks (dry run).
        matrix : ndarray, shape (4, 4), float64
            Similarity transform (rotation, uniform scale, mirror, translation), column vectors (``p' = M @ p``).

        Raises
        ------
        InputError
            Non-finite vertices (as :func:`rotate`), or a file that changed
            size while it was read. Bytes already written to ``out`` are then
            garbage; the caller discards them (atomic writes).
        """
        identity = np.array_equal(matrix, np.eye(4))
        with open(self.path, "rb") as handle:
            head = handle.read(HEADER_BYTES + 4)
            if out is not None:
                out.write(head)
            for records, raw in self._chunks(handle):
                floats = records[:, :48].view("<f4")
                if identity:
                    require_finite_vertices(self, floats.reshape(-1, 4, 3))
                else:
                    rotate_records(self, floats, matrix)
                if out is not None:
                    out.write(raw)
            tail = handle.read(RECORD_BYTES)
            if len(tail) != self.size - (HEADER_BYTES + 4 + RECORD_BYTES * self.count) or handle.read(1):
                raise InputError(f"{self.name}: the file changed size while it was read")
            if out is not None:
                out.write(tail)


class AsciiStream:
    """A regular ASCII STL file (:func:`rotcli.formats.stl_ascii.detect_stream`) rotated piece by piece.

    Produces the same bytes and errors as :func:`rotate` on the whole file: a
    piece that is not regular (or a file that changed since
    :func:`open_stream`) makes it start over on the in-memory path.

    Attributes
    ----------
    path : pathlib.Path
    name : str
    counts : dict
        ``vertices`` (3 per facet) and ``faces``, known after a pass
        (:meth:`write_rotated` or :meth:`extreme_positions`).
    """

    def __init__(self, path, layout, start, length):
        from pathlib import Path

        self.path = Path(path)
        self.name = str(self.path)
        self._layout, self._start, self._length = layout, start, length
        self.counts = {}

    #: write_rotated may start its output over (seek(0) and truncate) when a piece is not regular
    REWINDS = True

    def _open(self):
        handle = open(self.path, "rb")  # noqa: SIM115 - the caller closes it (with self._open() as handle)
        handle.seek(self._start + len(self._layout.head))
        return handle

    def _source(self):
        from rotcli.formats import read_source

        return read_source(self.path, "stl")

    def extreme_positions(self):
        """Per-axis minima and maxima of the vertices of each piece, shape (2 * pieces, 3), float64."""
        from rotcli.formats import stl_ascii

        try:
            with self._open() as handle:
                return self._layout.extremes(handle, self._length)
        except stl_ascii.Irregular:
            return world_positions(self._source())

    def write_rotated(self, out, matrix):
        """Rotate the file into ``out`` (a binary file object, or ``None`` to only check).

        Raises
        ------
        InputError
            As :func:`rotate`. Bytes already written to ``out`` are then
            garbage; the caller discards them (atomic writes).
        """
        from rotcli.formats import stl_ascii

        try:
            with self._open() as handle:
                self._layout.stream(handle, self._length, out, matrix)
            facets = self._layout.facets
        except stl_ascii.Irregular:
            rotated = rotate(self._source(), matrix, mode="bake", output_name="")
            if out is not None:
                out.seek(0)
                out.truncate()
                out.write(rotated.data)
            facets = rotated.counts["faces"]
        self.counts = {"vertices": 3 * facets, "faces": facets}
