"""OBJ text as lines: find the ``v``/``vn`` lines, read their numbers, write them back rotated.

:class:`Layout` reads a whole file (or one piece of whole lines of it, for
:mod:`rotcli.formats.obj_stream`) with the rules of :mod:`rotcli.formats.obj`:
only the first three numbers of ``v`` and ``vn`` lines change, and
:func:`reversed_faces` turns the winding of ``f`` lines for a mirroring matrix.

The hot path does no per-line Python work: lines are located and classified
with numpy, and when all ``v``/``vn`` lines are written ``KW x y z`` with
single spaces (the common case) each run of consecutive such lines is read as
one block (numbers parsed in C by orjson when installed, else with one
``bytes.split``) and written back as one block, every other byte of the file
copied as it is. Other layouts are read line by line with one
regular-expression split that keeps every separator.
"""

import re

import numpy as np

from rotcli.core.matrix import is_mirror, linear_scale
from rotcli.formats.obj_text import (
    MALFORMED,
    NO_VERTICES,
    NUL,
    RANGE,
    encoded_text,
    no_vertices_message,
    nul_message,
    ranked_error,
    text_encoding,
    utf8_text,
)
from rotcli.formats.textnum import NUMBER, format_numbers, format_table, parse_joined, parse_numbers

# One v/vn line (the text is known to hold only such lines): groups are the
# prefix, x, separator, y, separator, z; what follows z stays outside the match.
_VERTEX_LINE = re.compile(
    rb"(?m)^([ \t]*vn?[ \t]+)(" + NUMBER + rb")([ \t]+)(" + NUMBER + rb")([ \t]+)(" + NUMBER + rb")(?=[ \t\r#]|$)"
)
_GROUPS = 6

_BLANK = (ord(" "), ord("\t"))
#: Bytes that may follow a keyword (what ends a token).
_TOKEN_END = (ord(" "), ord("\t"), ord("\r"), ord("\n"))


def _line_keywords(data, starts, ends):
    """First-token codes of every line, found with numpy on the line starts.

    Parameters
    ----------
    data : bytes
    starts, ends : ndarray of int
        Line ``i`` is ``data[starts[i]:ends[i]]`` (without its ``\\n``).

    Returns
    -------
    is_v, is_vn, is_f : ndarray of bool, shape (len(starts),)
    other : list of int
        Lines starting with ``m`` or with blanks, whose keyword may be ``mtllib``
        (checked by the caller).
    """
    raw = np.frombuffer(data, dtype=np.uint8)

    def at(offset):  # the byte ``offset`` into each line, "\n" past the end of the data
        index = starts + offset
        inside = index < len(raw)
        out = np.full(len(starts), ord("\n"), dtype=np.uint8)
        out[inside] = raw[index[inside]]
        return out

    b0, b1, b2 = at(0), at(1), at(2)
    is_v = (b0 == ord("v")) & np.isin(b1, _TOKEN_END)
    is_vn = (b0 == ord("v")) & (b1 == ord("n")) & np.isin(b2, _TOKEN_END)
    is_f = (b0 == ord("f")) & np.isin(b1, _TOKEN_END)
    indented = np.flatnonzero(np.isin(b0, _BLANK))
    for i in indented.tolist():  # rare: only lines that start with blanks
        word = data[starts[i] : ends[i]].split(None, 1)[:1]
        is_v[i] = word == [b"v"]
        is_vn[i] = word == [b"vn"]
        is_f[i] = word == [b"f"]
    other = np.union1d(np.flatnonzero(b0 == ord("m")), indented).tolist()
    return is_v, is_vn, is_f, other


def _line_bounds(data):
    """``(starts, ends)`` of the lines of ``data`` split at ``\\n``, as int64 arrays."""
    newlines = np.flatnonzero(np.frombuffer(data, dtype=np.uint8) == ord("\n"))
    starts = np.concatenate(([0], newlines + 1))
    ends = np.concatenate((newlines, [len(data)]))
    return starts, ends


def _runs(index, is_vn):
    """Runs of consecutive lines of one keyword: (first, last) positions into ``index``."""
    breaks = np.flatnonzero((np.diff(index) != 1) | (is_vn[1:] != is_vn[:-1])) + 1
    firsts = np.concatenate(([0], breaks))
    lasts = np.concatenate((breaks - 1, [len(index) - 1]))
    return list(zip(firsts.tolist(), lasts.tolist(), strict=True))


def _json_values(block, count):
    """The numbers of ``KW x y z`` lines that all have one keyword, parsed in C, or ``None``.

    After a check that every line has exactly three spaces, the keywords, line
    ends and ``\\r`` are deleted and the spaces become commas: a JSON list for
    orjson (:func:`rotcli.formats.textnum.parse_joined`), which refuses any
    token that is not a number. Numbers written ``+1``, ``.5`` or ``2.``
    (valid OBJ, not JSON) give ``None`` and the token path.
    """
    keyword = b"vn" if block.startswith(b"vn") else b"v"
    if block.count(b"v") != count or block.count(b"n") != (count if keyword == b"vn" else 0):
        return None  # a "v" or "n" anywhere but in the keywords
    raw = np.frombuffer(block, dtype=np.uint8)
    layout = raw[(raw == ord(" ")) | (raw == ord("\n"))]
    if not np.array_equal(layout, np.tile(_LINE_LAYOUT, count)[:-1]):
        return None
    text = block.translate(_SPACE_TO_COMMA, b"vn\r\n")
    if not text.startswith(b","):
        return None
    values = parse_joined(text[1:])
    return values.reshape(count, 3) if values is not None and values.size == 3 * count else None


#: The spaces and line end of one ``KW x y z`` line.
_LINE_LAYOUT = np.frombuffer(b"   \n", dtype=np.uint8)
#: Spaces to commas, for :func:`_json_values`.
_SPACE_TO_COMMA = bytes.maketrans(b" ", b",")


def _simple_values(block, count):
    """Numbers of ``count`` joined ``v``/``vn`` lines when all are written ``KW x y z``.

    The common layout (one space between fields, nothing after ``z`` but an
    optional ``\r`` on every line) is read with one ``bytes.split`` instead of
    a regular expression; any other layout returns ``None`` and takes the
    general path, which keeps every separator and trailing field.

    Parameters
    ----------
    block : bytes
        The lines joined with ``\n``; each starts with ``v`` or ``vn``.
    count : int
        How many lines ``block`` holds.

    Returns
    -------
    (ndarray, shape (count, 3), float64; bool) or None
        The numbers and whether every line ends with ``\r``.
    """
    # only keyword letters, digits, signs, points, exponents, spaces and line ends
    # (numpy would also read "nan", "inf" and "1_0", which the general path rejects)
    if block.translate(None, b"0123456789+-.eEvn \r\n") or block.count(b" ") != 3 * count:
        return None
    returns = block.count(b"\r")
    crlf = returns == count and block.count(b"\r\n") == count - 1 and block.endswith(b"\r")
    if returns and not crlf:
        return None
    values = _json_values(block, count)
    if values is not None:
        return values, crlf
    tokens = block.split()
    # With 3 spaces per line on average and 4 tokens per line on average, every
    # line has exactly 4 tokens once the keywords sit at every fourth token and
    # the other tokens are numbers (a keyword is never a number).
    if len(tokens) != 4 * count or not set(tokens[0::4]) <= {b"v", b"vn"}:
        return None
    try:
        values = np.stack([np.array(tokens[k::4], dtype=np.float64) for k in (1, 2, 3)], axis=1)
    except ValueError:
        return None
    return values, crlf


def _simple_lines(keyword, values, crlf):
    """``KW x y z`` lines for rows of values, the numbers as :func:`rotcli.formats.textnum.format_numbers` writes them.

    Parameters
    ----------
    keyword : bytes
        ``b"v"`` or ``b"vn"``.
    values : ndarray, shape (m, 3), float64
        Finite values, ``m >= 1``.
    crlf : bool
        End every line with ``\r``.

    Returns
    -------
    list of bytes
        One line per row, without ``\n``.
    """
    return (_simple_text(keyword, values, crlf) + b"\n").split(b"\n")[:-1]


def _simple_text(keyword, values, crlf):
    """The lines of :func:`_simple_lines` joined with ``\\n`` (no ``\\n`` after the last)."""
    rows = format_table(values, b" ", b"\n")
    end = b"\r\n" if crlf else b"\n"
    return keyword + b" " + rows.replace(b"\n", end + keyword + b" ") + end[:-1]


def _weights(rests, is_vn):
    """The ``w`` of each ``v`` line (1 unless the line is ``v x y z w``).

    Parameters
    ----------
    rests : list of bytes
        For each line, the text after its ``z`` (up to and with the next ``\\n``).
    is_vn : ndarray of bool

    Returns
    -------
    ndarray, shape (len(rests),), float64
        Exactly one number after ``z`` (before any ``#`` comment) is a weight;
        three or more are vertex colours and leave the weight at 1.
    """
    weights = np.ones(len(rests))
    lengths = np.fromiter(map(len, rests), dtype=np.int64, count=len(rests))
    if len(rests):
        lengths[-1] += 1  # the last line's text has no "\n" after it
    for i in np.flatnonzero((lengths > 2) & ~is_vn).tolist():  # only lines with trailing fields
        fields = rests[i].split(b"\n", 1)[0].split(b"#", 1)[0].split()
        if len(fields) == 1 and re.fullmatch(NUMBER, fields[0]):
            weights[i] = float(fields[0])
    return weights


class Layout:
    """An OBJ (or one piece of whole lines of it) split into its lines, with the ``v``/``vn`` numbers located.

    Parameters
    ----------
    source : rotcli.formats.Source
        The whole file, or with ``piece`` a piece of it already in UTF-8.
    first_line : int
        Lines before the piece, for the line numbers of messages.
    piece : bool
        ``source`` is a piece: no byte-order mark, and no vertices is no error.

    Attributes
    ----------
    prefix : bytes
        A UTF-8 or UTF-16 byte-order mark, kept as it is, or ``b""``.
    codec : str or None
        ``utf-16-le``/``utf-16-be`` for UTF-16 text, else ``None`` (bytes as they are).
    data : bytes
        The rest of the file, in UTF-8 for UTF-16 text.
    starts, ends : ndarray of int
        Line ``i`` (split at ``\\n``, keeping its ``\\r``) is ``data[starts[i]:ends[i]]``.
    runs : list of (int, int) or None
        Runs of consecutive ``v``/``vn`` lines in the simple layout, rewritten
        as whole blocks; ``None`` when the lines are read one by one
        (``lines``, ``line_array`` and, for the general layout, ``parts``).
    index : ndarray of int, shape (k,)
        Line numbers (0-based) of the ``v`` and ``vn`` lines, in file order.
    is_vn : ndarray of bool, shape (k,)
    parts : list of bytes
        ``re.split`` of the joined ``v``/``vn`` lines; numbers at 2, 4, 6 mod 7.
    values : ndarray, shape (k, 3), float64
    counts : dict
    mtllibs : list of (int, bytes)
        Line number (1-based) and argument text of each ``mtllib`` line.
    """

    #: Most runs of ``v``/``vn`` lines rewritten as whole blocks; more go line by line.
    MAX_RUNS = 256

    def __init__(self, source, *, first_line=0, piece=False):
        name = source.name
        if piece:
            self.prefix, self.codec, data = b"", None, source.data
        else:
            self.prefix, self.codec = text_encoding(source.data, name)
            data = utf8_text(source.data[len(self.prefix) :], self.codec, name, len(self.prefix))
        if b"\x00" in data:
            raise ranked_error(NUL, nul_message(name))
        self.data = data
        self.first_line = first_line
        self.starts, self.ends = _line_bounds(data)
        is_v, is_vn, is_f, other = _line_keywords(data, self.starts, self.ends)
        self.index = np.flatnonzero(is_v | is_vn)
        self.has_faces = bool(is_f.any())
        if self.index.size == 0 and not piece:
            raise ranked_error(NO_VERTICES, no_vertices_message(name))
        self.is_vn = is_vn[self.index]
        self.runs = self._simple_runs() if self.index.size else []
        if self.runs is None:
            self._read_lines(name)
        if self.index.size == 0:
            self.values, self.weights, self.simple = np.zeros((0, 3)), np.ones(0), None
        if not np.isfinite(self.values).all():
            row = int(np.flatnonzero(~np.isfinite(self.values).all(axis=1))[0])
            raise ranked_error(RANGE, f"{name}: line {first_line + self.index[row] + 1}: number out of float64 range")
        self.counts = {
            "vertices": int(np.count_nonzero(is_v)),
            "faces": int(np.count_nonzero(is_f)),
            "normals": int(np.count_nonzero(is_vn)),
        }
        self.mtllibs = []
        for i in other:
            words = data[self.starts[i] : self.ends[i]].split(None, 1)
            if words and words[0] == b"mtllib" and len(words) == 2:
                self.mtllibs.append((first_line + i + 1, words[1].strip()))

    def _simple_runs(self):
        """Read the ``v``/``vn`` lines run by run when every run is in the simple layout.

        Returns
        -------
        list of (int, int) or None
            (first, last) positions into :attr:`index` of each run of
            consecutive lines with one keyword; ``None`` (and nothing set) when
            there are too many runs or one is not ``KW x y z`` throughout, as
            :func:`_simple_values` of all lines joined would say.
        """
        runs = _runs(self.index, self.is_vn)
        if len(runs) > self.MAX_RUNS:
            return None
        values, ends = [], set()
        for first, last in runs:
            block = self.data[self.starts[self.index[first]] : self.ends[self.index[last]]]
            simple = _simple_values(block, last - first + 1)
            if simple is None:
                return None
            values.append(simple[0])
            ends.add(simple[1])
        if len(ends) != 1:
            return None
        self.values, self.crlf = np.concatenate(values), ends.pop()
        self.simple = True
        self.weights = np.ones(len(self.index))
        return runs

    def _read_lines(self, name):
        """The general reading, line by line (any layout the format allows)."""
        self.lines = self.data.split(b"\n")
        self.line_array = np.empty(len(self.lines), dtype=object)
        self.line_array[:] = self.lines
        selected = self.line_array[self.index].tolist()
        block = b"\n".join(selected)
        self.simple = _simple_values(block, len(selected))
        if self.simple is not None:
            self.values, self.crlf = self.simple
            self.weights = np.ones(len(selected))
        else:
            self.parts = _VERTEX_LINE.split(block)
            if len(self.parts) // (_GROUPS + 1) != len(selected):
                self._raise_bad_line(name, selected)
            self.values = np.stack([parse_numbers(self.parts[k :: _GROUPS + 1]) for k in (2, 4, 6)], axis=1)
            self.weights = _weights(self.parts[_GROUPS + 1 :: _GROUPS + 1], self.is_vn)

    def _raise_bad_line(self, name, selected):
        for i, line in zip(self.index.tolist(), selected, strict=True):
            if not _VERTEX_LINE.match(line):
                keyword = line.split(None, 1)[0].decode("latin-1")
                shown = line.rstrip(b"\r").decode("latin-1")
                raise ranked_error(
                    MALFORMED,
                    f"{name}: line {self.first_line + i + 1}: expected 3 numbers after {keyword!r}, got {shown!r}",
                )
        raise ranked_error(MALFORMED, f"{name}: malformed 'v'/'vn' lines")  # pragma: no cover - split and match agree

    def positions(self):
        """The ``v`` points (xyz, divided by ``w`` where given), shape (n, 3), float64."""
        v = ~self.is_vn
        return self.values[v] / self.weights[v, None]

    def rewrite(self, matrix):
        """The whole file with the numbers of every ``v``/``vn`` line rotated.

        Parameters
        ----------
        matrix : ndarray, shape (4, 4), float64

        Returns
        -------
        bytes
        """
        matrix = np.asarray(matrix, dtype=np.float64)
        rotation, translation = matrix[:3, :3], matrix[:3, 3]
        vn = self.is_vn
        out = np.einsum("ij,kj->ik", self.values, rotation)  # steadier than BLAS for k = 3
        # a homogeneous v x y z w stands for xyz / w: the translation scales with w
        out[~vn] += self.weights[~vn, None] * translation
        scale = linear_scale(matrix)
        if scale != 1.0:
            out[vn] /= scale  # normals by the normal matrix Q of M = [s Q, t]: unit ones stay unit
        # reversing a face's references keeps every token and separator, only their order
        # changes, so line lengths and the v/vn line bounds stay as they are
        data = reversed_faces(self.data) if self.has_faces and is_mirror(matrix) else self.data
        if self.runs is not None:
            pieces, done = [self.prefix], 0
            for first, last in self.runs:
                start, end = self.starts[self.index[first]], self.ends[self.index[last]]
                keyword = b"vn" if self.is_vn[first] else b"v"
                pieces += [data[done:start], _simple_text(keyword, out[first : last + 1], self.crlf)]
                done = end
            pieces.append(data[done:])
            return self.prefix + encoded_text(b"".join(pieces[1:]), self.codec)
        lines = self.line_array.copy()
        if data is not self.data:
            lines[:] = data.split(b"\n")
        if self.simple is not None:
            for keyword, rows in ((b"v", ~vn), (b"vn", vn)):
                if rows.any():
                    replacement = np.empty(np.count_nonzero(rows), dtype=object)
                    replacement[:] = _simple_lines(keyword, out[rows], self.crlf)
                    lines[self.index[rows]] = replacement
            return self.prefix + encoded_text(b"\n".join(lines.tolist()), self.codec)
        stride = _GROUPS + 1
        parts = list(self.parts)
        for column, k in enumerate((2, 4, 6)):
            parts[k::stride] = format_numbers(out[:, column])
        replacement = np.empty(self.index.size, dtype=object)
        replacement[:] = b"".join(parts).split(b"\n")
        lines[self.index] = replacement
        return self.prefix + encoded_text(b"\n".join(lines.tolist()), self.codec)


#: A face written ``f a b c`` with single spaces (the common case, swapped by a C template).
_TRIANGLE_FACE = re.compile(rb"(?m)^f ([^ \t\r\n#]+) ([^ \t\r\n#]+) ([^ \t\r\n#]+)(\r?)$")
#: Any other face line: keyword, then the references with their separators.
_OTHER_FACE = re.compile(rb"(?m)^(?!f [^ \t\r\n#]+ [^ \t\r\n#]+ [^ \t\r\n#]+\r?$)([ \t]*f)((?:[ \t]+[^ \t\r\n#]+)+)")
_BLANKS = re.compile(rb"([ \t]+)")


def reversed_faces(text):
    """``text`` with the winding of every ``f`` line reversed: ``f a b c d`` → ``f a d c b``.

    The first reference stays first and the others are reversed, so a polygon
    fans into the same triangles as before, each turned over (``(a, b, c)``
    → ``(a, c, b)``). Each ``v/vt/vn`` token moves as text, separators and
    whatever follows the references (a comment, ``\r``) stay where they are;
    ``l`` and ``p`` lines are not faces and are left alone.

    Parameters
    ----------
    text : bytes
        OBJ text (UTF-8), whole lines.

    Returns
    -------
    bytes
        Of the same length as ``text``.
    """
    text = _TRIANGLE_FACE.sub(rb"f \1 \3 \2\4", text)

    def turn(match):
        parts = _BLANKS.split(match.group(2))  # "", blank, token, blank, token, ...
        tokens = parts[2::2]
        parts[2::2] = tokens[:1] + tokens[:0:-1]
        return match.group(1) + b"".join(parts)

    return _OTHER_FACE.sub(turn, text)
