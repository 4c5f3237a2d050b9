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
    InputError naming the line.

Streaming
    :func:`open_stream` rotates a file on disk into another file without
    holding it in memory: :class:`BinaryStream` :data:`STREAM_RECORDS` facets
    at a time, :class:`AsciiStream` (a regular ASCII layout, most exporters'
    output) about a megabyte of text at a time. Memory stays flat whatever the
    file size; the bytes and the checks are those of :func:`rotate`. Exact
    right-angle turns of binary records take a float32 permutation that gives
    the same bytes as the float64 product (see :func:`_rotate_records`).
"""

import io
import os
import re

import numpy as np

from rotcli.core.bounds import column_bounds
from rotcli.core.matrix import signed_permutation
from rotcli.errors import InputError
from rotcli.formats import require_bake
from rotcli.formats.textnum import NUMBER, format_grid, format_numbers, parse_joined, parse_numbers

NAMES = ("stl",)

HEADER_BYTES = 80
RECORD_BYTES = 50
_BOM = b"\xef\xbb\xbf"

_NUMBER_LINE = re.compile(
    rb"(?mi)^([ \t]*(?:facet[ \t]+normal|vertex)[ \t]+)(" + NUMBER + rb")([ \t]+)("
    + NUMBER + rb")([ \t]+)(" + NUMBER + rb")(?=[ \t]*\r?$)"
)
_STRIDE = 7  # text before the match + 6 groups
_FIRST_TOKEN = re.compile(rb"(?m)^[ \t]*(\S*)")
_PLAIN_LINE = re.compile(rb"(?mi)^[ \t]*(?:outer[ \t]+loop|endloop|endfacet)[ \t]*\r?$")
# The first tokens of all lines, lower-cased, each followed by "\n" (blank lines are "").
_FACET = rb"facet\n+outer\n+vertex\n+vertex\n+vertex\n+endloop\n+endfacet\n+"
_GRAMMAR = re.compile(rb"\n*(?:solid\n+(?:" + _FACET + rb")*endsolid\n+)+")


def binary_count(data):
    """The facet count when ``data`` is a binary STL by its size, else ``None``.

    Parameters
    ----------
    data : bytes

    Returns
    -------
    int or None
    """
    if len(data) < HEADER_BYTES + 4:
        return None
    count = int.from_bytes(data[HEADER_BYTES:HEADER_BYTES + 4], "little")
    extra = len(data) - (HEADER_BYTES + 4 + RECORD_BYTES * count)
    return count if 0 <= extra < RECORD_BYTES else None


def _records(buffer, count):
    """The 12 float32 of each record (normal, 3 vertices) as a strided view.

    Returns
    -------
    ndarray, shape (count, 12), ``<f4``
        A view into ``buffer`` (writeable when ``buffer`` is a bytearray).
    """
    raw = np.frombuffer(buffer, dtype=np.uint8, count=RECORD_BYTES * count, offset=HEADER_BYTES + 4)
    return raw.reshape(count, RECORD_BYTES)[:, :48].view("<f4")


def _kind(source):
    """``("binary", count)`` or ``("ascii", start)`` where ``start`` skips a BOM."""
    data = source.data
    count = binary_count(data)
    if count is not None:
        return "binary", count
    start = len(_BOM) if data.startswith(_BOM) else 0
    if data[start:].lstrip()[:5].lower() == b"solid":
        return "ascii", start
    if not data:
        raise InputError(f"{source.name}: empty file, not an STL")
    if len(data) < HEADER_BYTES + 4:
        raise InputError(
            f"{source.name}: {len(data)} bytes is too short for a binary STL and it is not ASCII STL"
            " (does not start with 'solid')"
        )
    raise InputError(f"{source.name}: {_binary_mismatch(data)} and not ASCII STL (does not start with 'solid')")


def _binary_mismatch(data):
    count = int.from_bytes(data[HEADER_BYTES:HEADER_BYTES + 4], "little")
    return f"not a binary STL (size {len(data)} does not match 84 + 50 × count {count})"


class _Ascii:
    """An ASCII STL with its number fields located.

    Attributes
    ----------
    prefix : bytes
        A byte-order mark, kept as it is.
    parts : list of bytes
        ``re.split`` of the text by :data:`_NUMBER_LINE`; the numbers sit at
        2, 4, 6 mod 7, one match per ``facet normal``/``vertex`` line.
    values : ndarray, shape (4 * facets, 3), float64
        Per facet: the normal, then its three vertices.
    """

    def __init__(self, source, start):
        data = source.data
        self.prefix, text = data[:start], data[start:]
        tokens = b"\n".join(_FIRST_TOKEN.findall(text)).lower() + b"\n"
        facets = (b"\n" + tokens).count(b"\nfacet\n")
        if not _GRAMMAR.fullmatch(tokens) or len(_PLAIN_LINE.findall(text)) != 3 * facets:
            raise InputError(_ascii_problem(source.name, text, data))
        self.parts = _NUMBER_LINE.split(text)
        if len(self.parts) // _STRIDE != 4 * facets:
            raise InputError(_ascii_problem(source.name, text, data))
        self.values = np.stack([parse_numbers(self.parts[k::_STRIDE]) for k in (2, 4, 6)], axis=1)
        if not np.isfinite(self.values).all():
            raise InputError(_ascii_problem(source.name, text, data))
        self.facets = facets
        self.solids = (b"\n" + tokens).count(b"\nsolid\n")

    def rewrite(self, matrix):
        """The file with every normal and vertex rotated (bytes)."""
        out = _transform(self.values.reshape(-1, 4, 3), matrix).reshape(-1, 3)
        parts = list(self.parts)
        for column, k in enumerate((2, 4, 6)):
            parts[k::_STRIDE] = format_numbers(out[:, column])
        return self.prefix + b"".join(parts)


def _ascii(source, start):
    """The ASCII STL parsed: :class:`_RegularAscii` when its layout allows, else :class:`_Ascii`."""
    return _RegularAscii.parse(source, start) or _Ascii(source, start)


class _Irregular(Exception):
    """A piece of an ASCII STL that does not follow the layout of its first facets."""


class _RegularAscii:
    """An ASCII STL whose text between numbers repeats facet after facet (most exporters' output).

    Such a file is ``head, n, S1, v, S2, v, S2', v, (S3, n, S1, v, S2, v, S2', v)…, tail``
    where each ``n``/``v`` is three numbers separated by single spaces and the
    separators ``S…`` (keywords, indentation, line ends) are byte-identical in
    every facet. The layout (head, separators, tail) is found in the first and
    the last :data:`PROBE` bytes; the facets between them are read, checked,
    rotated and written in pieces of about :data:`PIECE` bytes, without
    per-line work: each piece must hold the separators in exactly that order
    (with exactly two spaces per number line), and its numbers are parsed in C
    (:func:`rotcli.formats.textnum.parse_joined`). The checks of :class:`_Ascii`
    hold for the whole file because they hold for the same layout with 2 and
    with 3 facets (every count they make grows linearly with the facets). A
    file or piece that is not regular raises :class:`_Irregular` inside, and
    the caller takes the general path (and its error messages).

    Attributes
    ----------
    prefix : bytes
        A byte-order mark, kept as it is.
    head, tail : bytes
        The text before the first number and after the last one.
    seps : tuple of 4 bytes
        ``S1, S2, S2', S3``.
    solids : int
    values : ndarray, shape (4 * facets, 3), float64
        Only after :meth:`parse` (the in-memory path).
    facets : int
        After :meth:`parse` or a streamed pass.
    """

    #: Bytes searched for the first facets and for the last one.
    PROBE = 1 << 16
    #: Text handled at a time: small enough to stay in the CPU caches and to
    #: keep memory flat (whole-text passes over a 392 MB file spent more time
    #: in page faults than in parsing).
    PIECE = 1 << 20

    def __init__(self, prefix, head, seps, tail):
        self.prefix, self.head, self.seps, self.tail = prefix, head, seps, tail
        s1, s2, s2b, s3 = seps
        self._marks = {s3: b"\x04", s1: b"\x01", s2: b"\x02", s2b: b"\x03" if s2b != s2 else b"\x02"}
        self._pattern = b"  \x01  \x02  " + self._marks[s2b] + b"  \x04"
        self._after = [b" ", b" ", b"\x01", b" ", b" ", b"\x02", b" ", b" ", self._marks[s2b], b" ", b" ", b"\x04"]
        self.solids = self.facets = 0

    @classmethod
    def detect(cls, prefix, first, last, last_from):
        """The layout of an ASCII STL's text from its first and last bytes, or ``None``.

        Parameters
        ----------
        prefix : bytes
            The byte-order mark before the text, or ``b""``.
        first : bytes
            The text's first :data:`PROBE` bytes (or all of it).
        last : bytes
            The text from ``last_from`` to its end (at most :data:`PROBE` bytes).
        last_from : int
            Where ``last`` starts in the text.
        """
        matches = []
        for match in _NUMBER_LINE.finditer(first):
            matches.append(match)
            if len(matches) == 5:
                break
        tail_from = last.find(b"\n") + 1 if last_from else 0
        final = None
        for final in _NUMBER_LINE.finditer(last, tail_from):
            pass
        if len(matches) < 5 or final is None or any(m[3] != b" " or m[5] != b" " for m in matches + [final]):
            return None
        seps = tuple(first[a.end(6):b.start(2)] for a, b in zip(matches, matches[1:]))
        self = cls(prefix, first[:matches[0].start(2)], seps, last[final.end(6):])
        if len(self._marks) != 4 - (seps[2] == seps[1]) or any(m in s for s in seps for m in _MARKS):
            return None
        # the general checks, on the same layout with 2 and with 3 facets
        from rotcli.formats import Source

        counts = []
        for n in (2, 3):
            try:
                skeleton = _Ascii(Source(prefix + self._skeleton(n), None, "stl"), len(prefix))
            except InputError:
                return None
            counts.append((skeleton.facets, skeleton.solids))
        if counts != [(2, counts[0][1]), (3, counts[0][1])]:
            return None
        self.solids = counts[0][1]
        return self

    @classmethod
    def parse(cls, source, start):
        """The whole file read from memory, or ``None`` when it is not regular."""
        data = source.data
        length = len(data) - start
        last_from = max(0, length - cls.PROBE)
        self = cls.detect(data[:start], data[start:start + cls.PROBE], data[start + last_from:], last_from)
        if self is None:
            return None
        handle = io.BytesIO(data)
        handle.seek(start + len(self.head))
        pieces = []
        try:
            for body in self.pieces(handle, length):
                pieces.append(self._parse(body))
        except _Irregular:
            return None
        self.values = np.concatenate(pieces)
        self._piece_facets = [len(p) // 4 for p in pieces]
        self.facets = sum(self._piece_facets)
        return self

    def pieces(self, handle, length):
        """Yield the text of the facets in pieces of whole facets, without the S3 between pieces.

        Parameters
        ----------
        handle : binary file object
            Positioned just after the head.
        length : int
            Length of the text (head to tail included).

        Raises
        ------
        _Irregular
            The file is shorter than ``length``, does not end in the tail, or
            runs :data:`PIECE` × 4 bytes without an S3.
        """
        remaining = length - len(self.head) - len(self.tail)
        s3 = self.seps[3]
        carry = b""
        while remaining > 0:
            block = handle.read(min(self.PIECE, remaining))
            if not block:
                raise _Irregular
            remaining -= len(block)
            text = carry + block if carry else block
            if not remaining:
                carry = text
                break
            cut = text.rfind(s3)
            if cut < 0:
                if len(text) > 4 * self.PIECE:
                    raise _Irregular
                carry = text
                continue
            yield text[:cut]
            carry = text[cut + len(s3):]
        if remaining < 0 or handle.read(len(self.tail) + 1) != self.tail:
            raise _Irregular
        yield carry

    def _parse(self, body):
        """The numbers of one piece, shape (4 * facets, 3); raises :class:`_Irregular`."""
        if any(mark in body for mark in _MARKS):
            raise _Irregular
        for sep in sorted(self._marks, key=len, reverse=True):
            body = body.replace(sep, self._marks[sep])
        # what is left without the number characters: the spaces and marks, in facet order
        layout = body.translate(None, b"0123456789.+-eE")
        facets = (len(layout) + 1) // 12
        if facets < 1 or layout != (self._pattern * facets)[:-1]:
            raise _Irregular
        values = parse_joined(body.translate(_TO_COMMAS))
        if values is None or values.size != 12 * facets or not np.isfinite(values).all():
            raise _Irregular
        return values.reshape(-1, 3)

    def _text(self, values, matrix):
        """The text of one piece with its numbers rotated (``values`` as :meth:`_parse` returns them)."""
        out = _transform(values.reshape(-1, 4, 3), matrix).reshape(-1, 12)
        body = format_grid(out, self._after)
        s1, s2, s2b, s3 = self.seps
        for mark, sep in ((b"\x01", s1), (b"\x02", s2), (b"\x03", s2b), (b"\x04", s3)):
            if mark in self._after:
                body = body.replace(mark, sep)
        return body

    def _skeleton(self, facets):
        s1, s2, s2b, s3 = self.seps
        one = b"0 0 0" + s1 + b"0 0 0" + s2 + b"0 0 0" + s2b + b"0 0 0"
        return self.head + s3.join([one] * facets) + self.tail

    def rewrite(self, matrix):
        """The file (read by :meth:`parse`) with every normal and vertex rotated (bytes)."""
        out, first = [], 0
        for facets in self._piece_facets:
            out.append(self._text(self.values[4 * first:4 * (first + facets)], matrix))
            first += facets
        return b"".join((self.prefix, self.head, self.seps[3].join(out), self.tail))

    def stream(self, handle, length, out, matrix):
        """Rotate the file from ``handle`` (just after the head) into ``out`` piece by piece.

        ``out`` is a binary file object or ``None`` (only check). The identity
        writes the input text unchanged. Sets :attr:`facets`.

        Raises
        ------
        _Irregular
            Bytes already written to ``out`` are then garbage.
        """
        identity = np.array_equal(matrix, np.eye(4))
        facets = 0
        if out is not None:
            out.write(self.prefix + self.head)
        for k, body in enumerate(self.pieces(handle, length)):
            values = self._parse(body)
            facets += len(values) // 4
            if out is not None:
                if k:
                    out.write(self.seps[3])
                out.write(body if identity else self._text(values, matrix))
        if out is not None:
            out.write(self.tail)
        self.facets = facets

    def extremes(self, handle, length):
        """Per-axis minima and maxima of the vertices of each piece, shape (2 * pieces, 3)."""
        rows = []
        for body in self.pieces(handle, length):
            vertices = self._parse(body).reshape(-1, 4, 3)[:, 1:, :].reshape(-1, 3)
            rows += column_bounds(vertices)
        return np.array(rows, dtype=np.float64).reshape(-1, 3)


#: Bytes that stand for separators while a piece is parsed or written.
_MARKS = (b"\x01", b"\x02", b"\x03", b"\x04")


#: Spaces and separator marks to commas, for :func:`rotcli.formats.textnum.parse_joined`.
_TO_COMMAS = bytes.maketrans(b" \x01\x02\x03\x04", b",,,,,")


def _transform(records, matrix):
    """Rotate normals (3x3 part) and vertices (full matrix) of facet records.

    Parameters
    ----------
    records : ndarray, shape (n, 4, 3)
        Per facet the normal then three vertices, any float dtype.
    matrix : ndarray, shape (4, 4), float64

    Returns
    -------
    ndarray, shape (n, 4, 3), float64
    """
    matrix = np.asarray(matrix, dtype=np.float64)
    flat = np.asarray(records, dtype=np.float64).reshape(-1, 3)
    # one contiguous (4n, 3) product is much faster than a batched one. einsum,
    # not BLAS: its loop gives the same bits on every CPU (BLAS kernels differ in
    # FMA use) and never stalls on busy cores (multithreaded dgemm with k = 3 did)
    out = np.einsum("ij,kj->ik", flat, matrix[:3, :3], order="C")
    out.reshape(-1, 12)[:, 3:] += np.tile(matrix[:3, 3], 3)  # 2x faster than adding to out[:, 1:, :]
    return out.reshape(-1, 4, 3)


def _rotate_records(named, floats, matrix):
    """Rotate binary STL records in place, as :func:`_transform` then a float32 cast would.

    Parameters
    ----------
    named : object with ``name``
        Names the file in messages.
    floats : ndarray, shape (m, 12), ``<f4``
        Writeable view of the records' normal and three vertices.
    matrix : ndarray, shape (4, 4), float64

    Raises
    ------
    InputError
        Non-finite rotated vertices (before anything of ``floats`` changes).

    Notes
    -----
    For exact right-angle turns (:func:`rotcli.core.matrix.signed_permutation`) the float64
    products are exact, so a float32 permutation gives the same values. Two
    things differ: a zero result, which the float64 sum always gives as
    ``+0`` (adding ``+0.0`` to the permutation's possible ``-0`` makes it so
    and changes nothing else), and non-finite inputs (``inf · 0`` is NaN):
    rows holding those are recomputed the general way.
    """
    records = floats.reshape(-1, 4, 3)
    matrix = np.asarray(matrix, dtype=np.float64)
    turn = None if matrix[:3, 3].any() else signed_permutation(matrix[:3, :3])
    if turn is None:
        rotated = _transform(records, matrix)
        _require_finite_vertices(named, rotated)
        floats[...] = rotated.reshape(-1, 12)
        return
    columns, signs = turn
    out = floats[:, (np.arange(0, 12, 3)[:, None] + columns).ravel()]
    out *= np.tile(signs, 4)
    out += np.float32(0.0)
    finite = np.isfinite(out)
    if not finite.all():
        out3 = out.reshape(-1, 4, 3)
        # a row is finite exactly when its input row is (a permutation), as for the rotated float64 values
        _require_finite_vertices(named, out3)
        special = ~finite.reshape(-1, 4, 3).all(axis=2)
        redo = np.einsum("ij,kj->ik", records[special].astype(np.float64), matrix[:3, :3])
        vertex = np.broadcast_to(np.arange(4) > 0, special.shape)[special]
        redo[vertex] += matrix[:3, 3]
        out3[special] = redo
    floats[...] = out


def _ascii_problem(name, text, data):
    """The one-line message for the first problem of a malformed ASCII STL."""
    problem = _first_ascii_problem(name, text)
    if len(data) >= HEADER_BYTES + 4 and b"\x00" in data[:4096]:
        # binary-looking data: the size mismatch is the likelier cause
        return f"{name}: {_binary_mismatch(data)} and not ASCII STL ({problem[len(name) + 2:]})"
    return problem


def _first_ascii_problem(name, text):
    """Walk the lines of an ASCII STL and describe the first thing wrong.

    Only called once the fast checks failed, so a per-line loop is fine here.
    """
    number_line = re.compile(_NUMBER_LINE.pattern.replace(b"(?mi)^", b"(?i)") + rb"[ \t]*\r?")
    expect = ["solid"]
    solid_line = facet_line = None
    vertices = 0
    line_no = 0
    for line_no, line in enumerate(text.split(b"\n"), start=1):
        words = line.split()
        if not words:
            continue
        word = words[0].lower().decode("latin-1")
        shown = line.rstrip(b"\r").decode("latin-1").strip()[:60]
        if word not in expect:
            wanted = " or ".join(repr(w) for w in expect)
            return f"{name}: line {line_no}: expected {wanted}, got {shown!r}"
        if word in ("facet", "vertex"):
            match = number_line.fullmatch(line)
            if not match:
                what = "'facet normal'" if word == "facet" else "'vertex'"
                return f"{name}: line {line_no}: expected 3 numbers after {what}, got {shown!r}"
            if not all(np.isfinite(float(match[k])) for k in (2, 4, 6)):
                return f"{name}: line {line_no}: number out of float64 range in {shown!r}"
        if word in ("outer", "endloop", "endfacet") and not _PLAIN_LINE.fullmatch(line):
            return f"{name}: line {line_no}: unexpected text in {shown!r}"
        if word == "solid":
            solid_line, expect = line_no, ["facet", "endsolid"]
        elif word == "facet":
            facet_line, expect = line_no, ["outer"]
        elif word == "outer":
            vertices, expect = 0, ["vertex"]
        elif word == "vertex":
            vertices += 1
            expect = ["vertex"] if vertices < 3 else ["endloop"]
        elif word == "endloop":
            expect = ["endfacet"]
        elif word == "endfacet":
            facet_line, expect = None, ["facet", "endsolid"]
        elif word == "endsolid":
            solid_line, expect = None, ["solid"]
    if facet_line is not None:
        return f"{name}: the file ends inside the facet opened on line {facet_line} (no 'endfacet')"
    if solid_line is not None:
        return f"{name}: the file ends inside the solid opened on line {solid_line} (no 'endsolid')"
    return f"{name}: malformed ASCII STL"  # not reached: the fast checks and this walk agree


def _require_finite_vertices(source, records):
    """Refuse NaN/infinite vertices (NaN normals, which some exporters write for degenerate facets, pass)."""
    if not np.isfinite(records[:, 1:, :]).all():
        raise InputError(f"{source.name}: vertex coordinates are not all finite (NaN or infinity)")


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
        records = _records(source.data, value)
        raw = np.frombuffer(source.data, dtype=np.uint8, count=RECORD_BYTES * value, offset=HEADER_BYTES + 4)
        attributes = raw.reshape(value, RECORD_BYTES)[:, 48:].copy().view("<u2").ravel()
        return records[:, 3:].astype(np.float64).reshape(-1, 3, 3), attributes, 1
    ascii_file = _ascii(source, value)
    triangles = ascii_file.values.reshape(-1, 4, 3)[:, 1:, :]
    return triangles, np.zeros(len(triangles), dtype=np.uint16), ascii_file.solids


def world_positions(source):
    """Vertex positions of an STL, three per facet in file order.

    Parameters
    ----------
    source : rotcli.formats.Source

    Returns
    -------
    ndarray, shape (3 * facets, 3), float64
    """
    kind, value = _kind(source)
    if kind == "binary":
        return _records(source.data, value)[:, 3:].astype(np.float64).reshape(-1, 3)
    return _ascii(source, value).values.reshape(-1, 4, 3)[:, 1:, :].reshape(-1, 3)


def rotate(source, matrix, *, mode, output_name):
    """Rotate an STL file, changing only its normals and vertices.

    Parameters
    ----------
    source : rotcli.formats.Source
    matrix : ndarray, shape (4, 4), float64
        Rigid transform, column vectors (``p' = M @ p``).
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
        _require_finite_vertices(source, _records(source.data, value).reshape(-1, 4, 3))
        data, facets = source.data, value
    elif kind == "binary":
        out = bytearray(source.data)
        records = _records(out, value)
        for first in range(0, value, STREAM_RECORDS):
            _rotate_records(source, records[first:first + STREAM_RECORDS], matrix)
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
    first and last :data:`_RegularAscii.PROBE` bytes, which must show a
    regular layout. ``None`` means the file must go the in-memory way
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
            head += handle.read(_RegularAscii.PROBE + len(_BOM) - len(head))
            start = len(_BOM) if head.startswith(_BOM) else 0
            if head[start:].lstrip()[:5].lower() != b"solid":
                return None
            length = size - start
            last_from = max(0, length - _RegularAscii.PROBE)
            handle.seek(start + last_from)
            last = handle.read()
    except OSError:
        return None
    first = head[start:start + _RegularAscii.PROBE]
    layout = _RegularAscii.detect(head[:start], first, last, last_from)
    return AsciiStream(path, layout, start, length) if layout is not None else None


class AsciiStream:
    """A regular ASCII STL file (see :class:`_RegularAscii`) rotated piece by piece.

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

    def _open(self):
        handle = open(self.path, "rb")
        handle.seek(self._start + len(self._layout.head))
        return handle

    def _source(self):
        from rotcli.formats import read_source

        return read_source(self.path, "stl")

    def extreme_positions(self):
        """Per-axis minima and maxima of the vertices of each piece, shape (2 * pieces, 3), float64."""
        try:
            with self._open() as handle:
                return self._layout.extremes(handle, self._length)
        except _Irregular:
            return world_positions(self._source())

    def write_rotated(self, out, matrix):
        """Rotate the file into ``out`` (a binary file object, or ``None`` to only check).

        Raises
        ------
        InputError
            As :func:`rotate`. Bytes already written to ``out`` are then
            garbage; the caller discards them (atomic writes).
        """
        try:
            with self._open() as handle:
                self._layout.stream(handle, self._length, out, matrix)
            facets = self._layout.facets
        except _Irregular:
            rotated = rotate(self._source(), matrix, mode="bake", output_name="")
            if out is not None:
                out.seek(0)
                out.truncate()
                out.write(rotated.data)
            facets = rotated.counts["faces"]
        self.counts = {"vertices": 3 * facets, "faces": facets}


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
            raw = buffer[:RECORD_BYTES * m]
            if _read_exactly(handle, raw) != raw.size:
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
        rows = []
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
            Rigid transform, column vectors (``p' = M @ p``).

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
                    _require_finite_vertices(self, floats.reshape(-1, 4, 3))
                else:
                    _rotate_records(self, floats, matrix)
                if out is not None:
                    out.write(raw)
            tail = handle.read(RECORD_BYTES)
            if len(tail) != self.size - (HEADER_BYTES + 4 + RECORD_BYTES * self.count) or handle.read(1):
                raise InputError(f"{self.name}: the file changed size while it was read")
            if out is not None:
                out.write(tail)


def _read_exactly(handle, array):
    """Fill the uint8 ``array`` from ``handle``; return how many bytes were read."""
    view = memoryview(array).cast("B")
    done = 0
    while done < len(view):
        got = handle.readinto(view[done:])
        if not got:
            break
        done += got
    return done
