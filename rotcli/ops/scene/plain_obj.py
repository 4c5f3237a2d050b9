"""A streamed reader of *plain* OBJ files, for ``info`` and ``apply --check`` on big scans.

trimesh reads an OBJ as one string and several lists of it (a 109 MB file
peaks near 1 GiB, a 2 GB scan would need tens of GiB). This reader takes the
file one piece of whole lines at a time and keeps only what the checks use:
float64 positions (24 bytes per vertex) and int32 triangles (12 bytes per
face).

It reads only files of the plain form that scanners and exporters write:
every line is empty, a ``#`` comment, ``s …``, ``v X Y Z`` (exactly three
finite numbers), ``vn X Y Z``, ``vt`` with the same number (1–3) of numbers
on every line, or ``f`` with three corners, every ``f`` line written the same
way (``i``, ``i/j``, ``i//k`` or ``i/j/k``, unsigned indices within range)
and each vertex always paired with the same ``vt``/``vn`` index. On such a
file it gives exactly what :func:`rotcli.ops.scene.meshes.load` gets from trimesh:
one mesh named after the file, the referenced vertices in file order and the
faces in file order re-indexed into them (trimesh splits a vertex only when
it is paired with different ``vt``/``vn`` indices, which plain files rule
out). Anything else (objects, groups, materials, other keywords, leading
blanks, any byte outside ASCII such as a byte-order mark, UTF-16 or a
Latin-1 comment, quads, relative indices, w or colour columns,
anything malformed) makes it return ``None``, and the caller reads the file
the general way, with its exact errors: input is never judged here.
"""

import os
import re
import warnings
from pathlib import Path

import numpy as np

from rotcli.ops.scene.weld import StreamWelder, WeldCollision

#: Bytes read per piece (whole lines; a longer line is read whole): 4 MiB keeps the
#: per-piece temporaries (masks, copies, parsed numbers) near 60 MiB.
PIECE_BYTES = 1 << 22

_SPACE, _TAB, _CR, _LF = b" \t\r\n"
_ZERO, _DOT, _MINUS = (ord(c) for c in "0.-")
_V, _F, _S, _HASH, _N, _T = (ord(c) for c in "vfs#nt")
#: The corner forms of a plain f line (digit runs squeezed to one '0'), and the indices in each.
_CORNER_REFS = {b"0": 1, b"0/0": 2, b"0//0": 2, b"0/0/0": 3}
#: Blanks out what separates the numbers of an f line (its keyword and slashes), for numpy's parser.
_FACE_SEPARATORS = bytes.maketrans(b"f/", b"  ")
_KIND_OTHER, _KIND_BLANK, _KIND_V, _KIND_VN, _KIND_VT, _KIND_F = range(6)


class _NotPlain(Exception):
    """The file is not of the plain form; read it the general way."""


def read_plain_obj(path, *, welded=False):
    """Positions and triangles of a plain OBJ file, read in pieces, or ``None``.

    Parameters
    ----------
    path : str or os.PathLike
        A regular file.
    welded : bool, optional
        Merge exactly coincident positions as they are read
        (:class:`rotcli.ops.scene.weld.StreamWelder`), so that what is held is
        the distinct points and the triangles: a file of coincident copies
        (or a mesh split along seams) costs one copy of its positions.

    Returns
    -------
    tuple (vertices, faces) or (points, numbers, faces) or None
        ``vertices`` ndarray (n, 3) float64, the referenced ``v`` positions in
        file order; ``faces`` ndarray (m, 3) int32 (int64 past 2³¹ vertices),
        zero-based, in file order. With ``welded``, ``points`` (k, 3) are the
        distinct positions and ``numbers`` (n,) of the faces' index type
        says which one each vertex is (``vertices == points[numbers]``):
        ``points`` and ``numbers[faces]`` are exactly what
        :func:`rotcli.ops.scene.weld.weld` of ``vertices, faces`` gives.
        ``numbers`` is ``None`` (and ``points`` the vertices as stored) in
        the one case the streamed weld cannot number (two positions sharing a
        64-bit hash). ``None`` when the file is not plain (see the module
        docstring) or cannot be opened: the caller's general reader then
        reports what is wrong.
    """
    try:
        if welded:
            try:
                return _read(path, StreamWelder())
            except WeldCollision:
                vertices, faces = _read(path, None)
                return vertices, None, faces  # read as stored; the caller's analysis welds it
        return _read(path, None)
    except (_NotPlain, OSError):
        return None


def _read(path, welder):
    # The two passes over the file; raises _NotPlain or OSError.
    with open(path, "rb") as handle:
        # A first pass counts the v and f lines so that the arrays are allocated once at their
        # final size, never grown or joined.
        counts = [0, 0]
        for piece in _pieces(handle):
            buf = np.frombuffer(piece, dtype=np.uint8)
            starts = np.flatnonzero(buf[:-1] == _LF) + 1  # a piece ends with its last line's newline
            starts = np.concatenate(([0], starts))
            gap = buf[np.minimum(starts + 1, len(buf) - 1)] == _SPACE  # (an empty last line has no second byte)
            first = buf[starts]
            counts[0] += int(np.count_nonzero((first == _V) & gap))
            counts[1] += int(np.count_nonzero((first == _F) & gap))
        handle.seek(0)
        reader = _Reader(counts[0], counts[1], welder)
        for piece in _pieces(handle):
            reader.piece(piece)
        return reader.finish()


def _pieces(handle):
    """The file's bytes in pieces of whole lines (the last one given a newline if it lacks one).

    Each piece is a memoryview of its own buffer, read into once: whole lines
    and the newline that ends them.
    """
    carry = b""
    while True:
        buffer = bytearray(len(carry) + PIECE_BYTES)
        buffer[: len(carry)] = carry
        size = len(carry) + handle.readinto(memoryview(buffer)[len(carry) :])
        if size == len(carry):
            break
        cut = buffer.rfind(b"\n", 0, size) + 1
        carry = bytes(buffer[cut:size])
        if cut:
            yield memoryview(buffer)[:cut]
    if carry:
        yield carry + b"\n"


class _Reader:
    def __init__(self, vertex_count, face_count, welder):
        if not vertex_count or not face_count:
            raise _NotPlain
        self.index = np.int32 if vertex_count < 2**31 else np.int64
        self.vertex_count = vertex_count
        self.welder = welder
        if welder is None:
            self.vertices = np.empty((vertex_count, 3), dtype=np.float64)
        else:
            self.numbers = np.empty(vertex_count, dtype=self.index)  # v line -> its distinct point
        self.faces = np.empty((face_count, 3), dtype=self.index)
        self.vertex_at = self.face_at = 0
        self.face_form = None  # signature of the first f line
        self.vt_width = None
        self.pairs = None  # per ref column after the first: vertex -> its vt/vn index (-1 unset)

    def piece(self, data):
        buf = np.frombuffer(data, dtype=np.uint8)
        ends = np.flatnonzero(buf == _LF)
        starts = np.concatenate([[0], ends[:-1] + 1])
        kinds = _line_kinds(buf, starts, ends)
        if (kinds == _KIND_OTHER).any() or (buf >= 0x80).any():
            raise _NotPlain  # non-ASCII bytes too: decoding them is the general reader's business
        lengths = ends - starts + 1
        per_byte = np.repeat(kinds, lengths)
        lines = kinds == _KIND_V
        if lines.any():
            values = _numbers(buf, per_byte == _KIND_V, lengths[lines], 1, 3)
            if not np.isfinite(values).all() or self.vertex_at + len(values) > self.vertex_count:
                raise _NotPlain
            values += 0.0  # -0.0 becomes 0.0, as the general path's world transform makes it
            stored = slice(self.vertex_at, self.vertex_at + len(values))
            if self.welder is None:
                self.vertices[stored] = values
            else:
                self.numbers[stored] = self.welder.add(values)
            self.vertex_at += len(values)
        # Normals and texture coordinates are only checked: three numbers on each vn line, and as
        # many (1 to 3) on each vt line as on the file's first one.
        lines = kinds == _KIND_VN
        if lines.any():
            _check_numbers(buf, per_byte == _KIND_VN, lengths[lines], 2, 3)
        lines = kinds == _KIND_VT
        if lines.any():
            self.vt_width = _check_numbers(buf, per_byte == _KIND_VT, lengths[lines], 2, self.vt_width)
            if not 1 <= self.vt_width <= 3:
                raise _NotPlain
        lines = kinds == _KIND_F
        if lines.any():
            self._faces(buf[per_byte == _KIND_F], int(np.count_nonzero(lines)))

    def _faces(self, text, count):
        # ``text`` holds ``count`` f lines. Every line must have the first one's form: its bytes
        # with each run of digits written as one '0' (so that checking the form's bytes checks
        # every line's, and its three corners: an f line has no other tokens).
        if self.face_form is None:
            first = text[: int(np.argmax(text == _LF)) + 1].tobytes()
            self.face_form = re.sub(rb"[0-9]+", b"0", first)
            keyword, *corners = self.face_form.rstrip(b"\r\n").split(b" ")
            if keyword != b"f" or len(corners) != 3 or len(set(corners)) != 1 or corners[0] not in _CORNER_REFS:
                raise _NotPlain  # not three corners of one form: quads, signs (relative indices), tabs, …
            self.refs = _CORNER_REFS[corners[0]]
            form = np.frombuffer(self.face_form, dtype=np.uint8)
            runs = form == _ZERO
            self.form_marks = form[~runs]  # the form's other bytes, and whether digits follow each
            self.form_gaps = np.roll(runs, -1)[~runs]
        # The same test without building each line's form: the non-digit bytes are the form's,
        # and digits lie between two of them exactly where the form has a run.
        marks = np.flatnonzero(np.subtract(text, _ZERO, dtype=np.uint8) >= 10)
        if len(marks) != count * len(self.form_marks) or not (text[marks].reshape(count, -1) == self.form_marks).all():
            raise _NotPlain
        gaps = np.zeros(len(marks), dtype=bool)
        np.greater(marks[1:] - marks[:-1], 1, out=gaps[:-1])
        if not (gaps.reshape(count, -1) == self.form_gaps).all():
            raise _NotPlain
        numbers = _parse(text.tobytes().translate(_FACE_SEPARATORS), np.int64)
        if len(numbers) != count * 3 * self.refs:
            raise _NotPlain
        corners = numbers.reshape(-1, 3, self.refs)
        if (corners < 1).any():
            raise _NotPlain
        vertex = corners[:, :, 0] - 1
        if vertex.max() >= self.vertex_count or self.face_at + len(vertex) > len(self.faces):
            raise _NotPlain
        self.faces[self.face_at : self.face_at + len(vertex)] = vertex
        self.face_at += len(vertex)
        if self.refs > 1:
            self._pair(vertex.ravel(), corners[:, :, 1:].reshape(-1, self.refs - 1) - 1)

    def _pair(self, vertex, others):
        # trimesh splits a vertex used with two different vt/vn indices: not plain.
        if self.pairs is None:
            self.pairs = [np.full(self.vertex_count, -1, dtype=self.index) for _ in range(others.shape[1])]
        if (others >= np.iinfo(self.index).max).any():
            raise _NotPlain
        for column, table in enumerate(self.pairs):
            other = others[:, column]
            unset = table[vertex] < 0
            table[vertex[unset]] = other[unset]
            if not (table[vertex] == other).all():
                raise _NotPlain

    def finish(self):
        if self.vertex_at != self.vertex_count or self.face_at != len(self.faces):
            raise _NotPlain
        self.pairs = None
        faces = self.faces
        del self.faces
        used = np.zeros(self.vertex_count, dtype=bool)
        used[faces.ravel()] = True
        every = bool(used.all())
        if not every:
            # trimesh keeps only referenced vertices, in file order.
            faces = (np.cumsum(used, dtype=self.index) - 1)[faces]
        if self.welder is None:
            vertices = self.vertices
            del self.vertices  # so that vertices[used] below frees the full array
            return (vertices if every else vertices[used]), faces
        numbers, points = self.numbers, self.welder.points()
        del self.numbers
        if not every:
            numbers, points = _referenced(numbers, points, used)
        return points, numbers, faces


def _referenced(numbers, points, used, piece=1 << 20):
    """The referenced lines' numbers and points, renumbered by first *referenced* occurrence.

    What welding only the referenced vertices (trimesh keeps no others) gives:
    an unreferenced ``v`` line neither adds a point nor moves one forward.
    """
    first = np.full(len(points), len(numbers), dtype=np.int64)
    for start in range(0, len(numbers), piece):
        window = slice(start, start + piece)
        lines = np.flatnonzero(used[window])
        np.minimum.at(first, numbers[window][lines], lines + start)
    kept = int(np.count_nonzero(first < len(numbers)))
    order = np.argsort(first, kind="stable")[:kept]
    rank = np.full(len(points), -1, dtype=numbers.dtype)
    rank[order] = np.arange(kept, dtype=numbers.dtype)
    return rank[numbers[used]], points[order]


def _line_kinds(buf, starts, ends):
    """One kind per line from its first bytes (``_KIND_*``)."""
    size = len(buf)
    first = buf[starts]
    second = buf[np.minimum(starts + 1, size - 1)]
    third = buf[np.minimum(starts + 2, size - 1)]
    empty = ends == starts
    kinds = np.full(len(starts), _KIND_OTHER, dtype=np.uint8)
    gap = (second == _SPACE) & ~empty
    kinds[(first == _V) & gap] = _KIND_V
    kinds[(first == _F) & gap] = _KIND_F
    kinds[((first == _S) & gap) | (first == _HASH) | empty | ((first == _CR) & (ends == starts + 1))] = _KIND_BLANK
    kinds[(first == _V) & (second == _N) & (third == _SPACE)] = _KIND_VN
    kinds[(first == _V) & (second == _T) & (third == _SPACE)] = _KIND_VT
    return kinds


def _numbers(buf, mask, lengths, keyword, width):
    """The numbers of the selected lines, shape (lines, width); raise ``_NotPlain`` unless
    every line has ``width`` of them.

    ``mask`` selects the lines' bytes, ``lengths`` gives theirs, and the
    first ``keyword`` bytes of each are the keyword.
    """
    text, _, _, _ = _tokens(buf, mask, lengths, keyword, width)
    return _parsed(text, len(lengths), width)


def _check_numbers(buf, mask, lengths, keyword, width=None):
    """Raise ``_NotPlain`` unless every selected line has ``width`` numbers (by default, as many
    as the first line); return that width.

    Lines whose every token is a plain decimal are checked without being
    parsed (:func:`_plain_decimals`); the others are parsed.
    """
    text, blank, found, width = _tokens(buf, mask, lengths, keyword, width)
    if not _plain_decimals(text, blank, found):
        _parsed(text, len(lengths), width)
    return width


def _tokens(buf, mask, lengths, keyword, width):
    # The selected lines' bytes with their keywords blanked, the blank mask, where each token
    # starts, and the tokens per line; raise _NotPlain unless every line has ``width`` (by
    # default, as many as the first line).
    text = buf[mask]
    ends = np.cumsum(lengths) - 1  # of each selected line in ``text``
    starts = ends - (lengths - 1)
    for offset in range(keyword):
        text[starts + offset] = _SPACE
    # Tokens per line by binary search of the lines' bounds among the token starts (a running
    # count of every byte costs 3x more); a token starts where a non-blank follows a blank.
    blank = (text == _SPACE) | (text == _TAB) | (text == _CR) | (text == _LF)
    token_start = ~blank
    token_start[1:] &= blank[:-1]
    found = np.flatnonzero(token_start)
    tokens = np.searchsorted(found, ends) - np.searchsorted(found, starts)
    width = int(tokens[0]) if width is None else width
    if not (tokens == width).all():
        raise _NotPlain
    return text, blank, found, width


def _parsed(text, lines, width):
    values = _parse(text.tobytes(), np.float64)
    if len(values) != lines * width:
        raise _NotPlain
    return values.reshape(-1, width)


def _plain_decimals(text, blank, found):
    """Whether every token of ``text`` is ``-?D+.D+`` (D a digit), which numpy's parser reads as one
    number, so that the tokens per line are the numbers per line.

    ``text`` (uint8, ending with a newline) has its tokens separated by
    ``blank`` bytes, and ``found`` holds where each token starts. This is what
    exporters write (``%f``); a file with exponents or integers is parsed
    instead.
    """
    digit = np.subtract(text, _ZERO, dtype=np.uint8) < 10
    dot = text == _DOT
    minus = text == _MINUS
    if not (digit | dot | minus | blank).all():
        return False
    dots = np.flatnonzero(dot)
    # One dot per token: the k-th dot lies after the k-th token start and before the next one.
    if len(dots) != len(found) or not ((found < dots).all() and (dots[:-1] < found[1:]).all()):
        return False
    # A digit on each side of the dot (a dot is never a token's first or the text's last byte).
    if not (digit[dots - 1].all() and digit[dots + 1].all()):
        return False
    # A minus only at a token's start (blank before it, or the text's start), a digit after it.
    minuses = np.flatnonzero(minus)
    return bool(blank[minuses - 1].all() and digit[minuses + 1].all())


def _parse(text, dtype):
    # Text mode of fromstring: whitespace-separated numbers. On malformed text numpy 1 warns
    # and stops early (the caller sees the short count), numpy 2 raises.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            return np.fromstring(text, dtype=dtype, sep=" ")
        except ValueError:  # numpy 2 raises where numpy 1 warned
            raise _NotPlain from None


def is_candidate(path, fmt=None):
    """Whether ``path`` names a regular OBJ file this reader may try (not stdin)."""
    if str(path) == "-":
        return False
    name = fmt if fmt is not None else Path(path).name
    return str(name).lower().rsplit(".", 1)[-1] == "obj" and os.path.isfile(path)
