"""ASCII STL: find, check and rewrite the numbers of ``facet normal`` and ``vertex`` lines.

The rules are those of :mod:`rotcli.formats.stl` (section ASCII): only those
numbers change, everything else stays byte-identical, and a malformed file is
an :class:`~rotcli.errors.InputError` naming the line. :func:`parse` reads a
whole file: :class:`_RegularAscii` when its text between numbers repeats facet
after facet (most exporters' output; no per-line work), else the line-by-line
:class:`_Ascii`, which also words the error messages. :func:`detect_stream`
finds the layout of a regular file on disk, which
:class:`rotcli.formats.stl.AsciiStream` rotates piece by piece.

:mod:`rotcli.formats.stl` imports this module only for ASCII files, so the
binary path never compiles these regular expressions; the pieces both
share (facet transform, header constants) are in :mod:`rotcli.formats.stl_records`.
"""

import io
import itertools
import re

import numpy as np

from rotcli.core.bounds import column_bounds
from rotcli.errors import InputError
from rotcli.formats.stl_records import BOM, HEADER_BYTES, binary_mismatch, transform_facets
from rotcli.formats.textnum import NUMBER, format_grid, format_numbers, parse_joined, parse_numbers

_NUMBER_LINE = re.compile(
    rb"(?mi)^([ \t]*(?:facet[ \t]+normal|vertex)[ \t]+)("
    + NUMBER
    + rb")([ \t]+)("
    + NUMBER
    + rb")([ \t]+)("
    + NUMBER
    + rb")(?=[ \t]*\r?$)"
)
_STRIDE = 7  # text before the match + 6 groups
_FIRST_TOKEN = re.compile(rb"(?m)^[ \t]*(\S*)")
_PLAIN_LINE = re.compile(rb"(?mi)^[ \t]*(?:outer[ \t]+loop|endloop|endfacet)[ \t]*\r?$")
# The first tokens of all lines, lower-cased, each followed by "\n" (blank lines are "").
_FACET = rb"facet\n+outer\n+vertex\n+vertex\n+vertex\n+endloop\n+endfacet\n+"
_GRAMMAR = re.compile(rb"\n*(?:solid\n+(?:" + _FACET + rb")*endsolid\n+)+")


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
        out = transform_facets(self.values.reshape(-1, 4, 3), matrix).reshape(-1, 3)
        parts = list(self.parts)
        for column, k in enumerate((2, 4, 6)):
            parts[k::_STRIDE] = format_numbers(out[:, column])
        return self.prefix + b"".join(parts)


def parse(source, start):
    """The ASCII STL parsed: :class:`_RegularAscii` when its layout allows, else :class:`_Ascii`.

    Parameters
    ----------
    source : rotcli.formats.Source
    start : int
        Where the text starts (after a byte-order mark).

    Returns
    -------
    _RegularAscii or _Ascii
        With ``values`` (shape (4 * facets, 3), float64: per facet the normal,
        then its three vertices), ``facets``, ``solids`` and ``rewrite(matrix)``.

    Raises
    ------
    InputError
        A malformed file, naming the line.
    """
    return _RegularAscii.parse(source, start) or _Ascii(source, start)


class Irregular(Exception):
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
    file or piece that is not regular raises :class:`Irregular` inside, and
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

    #: Set by :meth:`parse` (a whole file in memory): the numbers of every piece, and each piece's facet count.
    values: np.ndarray
    _piece_facets: list[int]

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
        finals = list(_NUMBER_LINE.finditer(last, tail_from))
        final = finals[-1] if finals else None
        if len(matches) < 5 or final is None or any(m[3] != b" " or m[5] != b" " for m in matches + [final]):
            return None
        seps = tuple(first[a.end(6) : b.start(2)] for a, b in itertools.pairwise(matches))
        self = cls(prefix, first[: matches[0].start(2)], seps, last[final.end(6) :])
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
        self = cls.detect(data[:start], data[start : start + cls.PROBE], data[start + last_from :], last_from)
        if self is None:
            return None
        handle = io.BytesIO(data)
        handle.seek(start + len(self.head))
        pieces = []
        try:
            for body in self.pieces(handle, length):
                pieces.append(self._parse(body))
        except Irregular:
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
        Irregular
            The file is shorter than ``length``, does not end in the tail, or
            runs :data:`PIECE` × 4 bytes without an S3.
        """
        remaining = length - len(self.head) - len(self.tail)
        s3 = self.seps[3]
        carry = b""
        while remaining > 0:
            block = handle.read(min(self.PIECE, remaining))
            if not block:
                raise Irregular
            remaining -= len(block)
            text = carry + block if carry else block
            if not remaining:
                carry = text
                break
            cut = text.rfind(s3)
            if cut < 0:
                if len(text) > 4 * self.PIECE:
                    raise Irregular
                carry = text
                continue
            yield text[:cut]
            carry = text[cut + len(s3) :]
        if remaining < 0 or handle.read(len(self.tail) + 1) != self.tail:
            raise Irregular
        yield carry

    def _parse(self, body):
        """The numbers of one piece, shape (4 * facets, 3); raises :class:`Irregular`."""
        if any(mark in body for mark in _MARKS):
            raise Irregular
        for sep in sorted(self._marks, key=len, reverse=True):
            body = body.replace(sep, self._marks[sep])
        # what is left without the number characters: the spaces and marks, in facet order
        layout = body.translate(None, b"0123456789.+-eE")
        facets = (len(layout) + 1) // 12
        if facets < 1 or layout != (self._pattern * facets)[:-1]:
            raise Irregular
        values = parse_joined(body.translate(_TO_COMMAS))
        if values is None or values.size != 12 * facets or not np.isfinite(values).all():
            raise Irregular
        return values.reshape(-1, 3)

    def _text(self, values, matrix):
        """The text of one piece with its numbers rotated (``values`` as :meth:`_parse` returns them)."""
        out = transform_facets(values.reshape(-1, 4, 3), matrix).reshape(-1, 12)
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
            out.append(self._text(self.values[4 * first : 4 * (first + facets)], matrix))
            first += facets
        return b"".join((self.prefix, self.head, self.seps[3].join(out), self.tail))

    def stream(self, handle, length, out, matrix):
        """Rotate the file from ``handle`` (just after the head) into ``out`` piece by piece.

        ``out`` is a binary file object or ``None`` (only check). The identity
        writes the input text unchanged. Sets :attr:`facets`.

        Raises
        ------
        Irregular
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
        rows: list[np.ndarray] = []
        for body in self.pieces(handle, length):
            vertices = self._parse(body).reshape(-1, 4, 3)[:, 1:, :].reshape(-1, 3)
            rows += column_bounds(vertices)
        return np.array(rows, dtype=np.float64).reshape(-1, 3)


#: Bytes that stand for separators while a piece is parsed or written.
_MARKS = (b"\x01", b"\x02", b"\x03", b"\x04")


#: Spaces and separator marks to commas, for :func:`rotcli.formats.textnum.parse_joined`.
_TO_COMMAS = bytes.maketrans(b" \x01\x02\x03\x04", b",,,,,")


def _ascii_problem(name, text, data):
    """The one-line message for the first problem of a malformed ASCII STL."""
    problem = _first_ascii_problem(name, text)
    if len(data) >= HEADER_BYTES + 4 and b"\x00" in data[:4096]:
        # binary-looking data: the size mismatch is the likelier cause
        return f"{name}: {binary_mismatch(data)} and not ASCII STL ({problem[len(name) + 2 :]})"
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


def detect_stream(handle, head, size):
    """The regular layout of an ASCII STL on disk from its first and last bytes, else ``None``.

    Parameters
    ----------
    handle : binary file object
        The open file, just after ``head``.
    head : bytes
        The file's first bytes (the 84 :func:`rotcli.formats.stl.open_stream` read).
    size : int
        The file's size.

    Returns
    -------
    (_RegularAscii, int, int) or None
        The layout, where the text starts (after a byte-order mark) and its
        length, for :class:`rotcli.formats.stl.AsciiStream`.

    Raises
    ------
    OSError
        When the file cannot be read.
    """
    head += handle.read(_RegularAscii.PROBE + len(BOM) - len(head))
    start = len(BOM) if head.startswith(BOM) else 0
    if head[start:].lstrip()[:5].lower() != b"solid":
        return None
    length = size - start
    last_from = max(0, length - _RegularAscii.PROBE)
    handle.seek(start + last_from)
    last = handle.read()
    layout = _RegularAscii.detect(head[:start], head[start : start + _RegularAscii.PROBE], last, last_from)
    return (layout, start, length) if layout is not None else None
