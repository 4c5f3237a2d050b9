"""A streamed reader of *plain* ASCII STL files, for ``info`` and ``apply --check`` on big ones.

trimesh reads an ASCII STL as one string, its lower-cased copy and a list of
its lines (a 392 MB file peaked near 3 GiB). This reader takes the file one
piece of whole facets at a time, checks each piece against the facet grammar
with regular expressions (one splits the facets' lines, one checks the numbers
of each normal line and of each distinct vertex line), parses the distinct
vertex lines' numbers with numpy (text mode of ``np.fromstring``, trimesh's own
parser), and welds each piece's corners as it goes
(:func:`rotcli.ops.scene.weld.weld`), so that what it holds is one piece of
text and the piece-wise distinct points (about 24 bytes per vertex, not 72 per
facet) with their triangles; welding those again gives exactly the mesh that
welding all corners at once gives.

It reads only files of the plain form exporters write: keywords in any case,
``solid [NAME]`` first (no byte-order mark, nothing before it), then facets
of seven lines each (``facet normal N N N``, ``outer loop``, three ``vertex X
Y Z``, ``endloop``, ``endfacet``; blanks and tabs anywhere between words, a
``\\r`` before each newline allowed), ``endsolid [NAME]``, more solids, and
nothing but white space after the last (blank lines are allowed after a solid's
line and before its ``endsolid``, not between facets). Names are printable ASCII without the
words trimesh's parser splits on (``solid``, ``vertex``, ``normal``,
``facet``, ``loop``). Every number must be finite. On such a file it gives
what :func:`rotcli.ops.scene.meshes.load` gets from trimesh (solid names as
trimesh names them, the corners in file order); anything else (blank lines,
comments, a duplicate solid name, any other byte) makes it return ``None``,
and the caller reads the file the general way, with its exact errors: input
is never judged here.
"""

import functools
import re
import sys
import warnings

import numpy as np

from rotcli.ops.scene.weld import PieceWelder

#: Bytes read per piece (whole facets are parsed; the rest waits for the next piece).
PIECE_BYTES = 1 << 22

# Possessive quantifiers (Python >= 3.11) never give back what they took; here giving back
# never leads to a match (every token ends where the next character cannot continue it), so
# the language is the same without them (Python 3.10), only the failed tries are saved.
_ONCE = "+" if sys.version_info >= (3, 11) else ""


def _facet_patterns(once):
    """The facet grammar, in two parts: ``(facet, numbers)``.

    ``facet`` matches a facet's seven lines with the rest of its normal and
    vertex lines (after the keyword) as its four groups; each of those must be
    one ``numbers`` line: three numbers and the line's end (text lower-cased).
    """
    number = rf"[+-]?{once}(?:\d+{once}\.?{once}\d*{once}|\.\d+{once})(?:e[+-]?{once}\d+{once})?{once}"
    numbers = rf"[ \t]+{once}{number}" * 3 + rf"[ \t]*{once}\r?{once}\n"
    end = rf"[ \t]*{once}\r?{once}\n"
    facet = (
        rf"[ \t]*{once}facet[ \t]+{once}normal([^\n]*{once})\n[ \t]*{once}outer[ \t]+{once}loop{end}"
        + rf"[ \t]*{once}vertex([^\n]*{once})\n" * 3
        + rf"[ \t]*{once}endloop{end}[ \t]*{once}endfacet{end}"
    )
    return re.compile(facet.encode()), re.compile(numbers.encode())


_FACET, _NUMBERS = _facet_patterns(_ONCE)
_SOLID = re.compile(rb"solid(?:[ \t]+([!-~](?:[ -~]*[!-~])?))?[ \t]*\r?\n")
_ENDSOLID = re.compile(rb"[ \t]*endsolid(?:[ \t]+[ -~]*)?\r?\n")
_TRAILER = re.compile(rb"[ \t\r\n]*")
_INK = re.compile(rb"[^ \t\r\n]")
_WORDS = (b"solid", b"vertex", b"normal", b"facet", b"loop")
#: A normal line's numbers without an exponent, in at most this many characters, are finite
#: (below 1e300); only other normals are parsed, to see.
_SHORT = 300


class _NotPlain(Exception):
    """The file is not of the plain form; read it the general way."""


def read_plain_ascii_stl(path):
    """The solids of a plain ASCII STL file, read in pieces, or ``None``.

    Parameters
    ----------
    path : str or os.PathLike
        A regular file that is not a binary STL by the size rule.

    Returns
    -------
    list of (str, ndarray (n, 3) float64, ndarray (k, 3) int32 or int64) or None
        Per solid with facets, in file order: its name as trimesh gives it
        (``geometry_1`` … for an unnamed one), points and triangles whose
        corners, ``points[triangles]``, are the facets' corners in file order
        (each piece's corners welded: points repeat only across pieces).
        ``None`` when the file is not plain (see the module docstring) or
        cannot be read.
    """
    try:
        with open(path, "rb") as handle:
            if handle.read(5).lower() != b"solid":
                return None
            handle.seek(0)
            reader = _Reader()
            for block in iter(functools.partial(handle.read, PIECE_BYTES), b""):
                reader.feed(block)
            return reader.finish()
    except (_NotPlain, OSError):
        return None


class _Reader:
    def __init__(self):
        self.solids = []  # [name, PieceWelder of its facets' corners]
        self.inside = self.done = False
        self.carry = b""

    def feed(self, data):
        """Read the next bytes of the file as far as whole lines go (whole facets of a solid's)."""
        mixed = self.carry + data if self.carry else data
        text = mixed.lower()  # trimesh reads keywords in any case, names as written (islower() costs more than lower())
        lines = text.rfind(b"\n") + 1
        pos = 0
        while pos < lines:
            if self.done:
                if _TRAILER.fullmatch(text, pos, lines) is None:
                    raise _NotPlain
                break
            if not self.inside:
                match = _SOLID.match(text, pos, lines)
                if match is None:
                    if _TRAILER.fullmatch(text, pos, lines) is None or not self.solids:
                        raise _NotPlain
                    self.done = True
                    break
                self._open(mixed[match.start(1) : match.end(1)] if match[1] else b"")
                pos = match.end()
                continue
            end = text.find(b"endsolid", pos, lines)
            if end < 0:
                last = text.rfind(b"endfacet", pos, lines)
                stop = text.find(b"\n", last) + 1 if last >= 0 else pos
                self._facets(text, pos, stop)
                pos = stop
                break
            start = text.rfind(b"\n", pos, end) + 1 if end > pos else pos
            self._facets(text, pos, max(start, pos))
            match = _ENDSOLID.match(text, max(start, pos), lines)
            if match is None or any(word in match[0][match[0].index(b"endsolid") + 8 :].lower() for word in _WORDS):
                raise _NotPlain
            self.inside = False
            pos = match.end()
        self.carry = mixed[pos:]
        if lines - pos > 4 * PIECE_BYTES or len(mixed) - lines > 4 * PIECE_BYTES:
            raise _NotPlain  # no facet or no line ends (a binary file, "\r" alone): not plain

    def _open(self, name):
        if any(word in name.lower() for word in _WORDS):
            raise _NotPlain
        self.solids.append([name.decode("ascii"), PieceWelder()])
        self.inside = True

    def _facets(self, text, start, stop):
        # Blank lines before the first facet and after the last (trimesh writes one before
        # endsolid) are stripped, and a newline added, without copying the text more than once.
        first = _INK.search(text, start, stop)
        if first is None:
            return
        start = first.start()
        end = text.rfind(b"endfacet", start, stop) + len(b"endfacet")
        if end < len(b"endfacet") or _TRAILER.fullmatch(text, end, stop) is None:
            raise _NotPlain
        # [between, normal, vertex, vertex, vertex] per facet: all between must be empty
        parts = _FACET.split(b"".join((memoryview(text)[start:end], b"\n")))
        if any(parts[::5]):
            raise _NotPlain
        normals = parts[1::5]
        del parts[::5]  # [normal, vertex, vertex, vertex]
        del parts[::4]
        # A point is written once per facet around it (six times on a closed mesh): each
        # distinct vertex line is checked and parsed once (the weld merges equal numbers).
        distinct: dict[bytes, int] = {}
        corners = [distinct.setdefault(part, len(distinct)) for part in parts]
        normal_lines, vertex_lines = b"\n".join(normals) + b"\n", b"\n".join(distinct) + b"\n"
        if _NUMBERS.sub(b"", normal_lines) or _NUMBERS.sub(b"", vertex_lines):
            raise _NotPlain
        if b"e" in normal_lines or max(map(len, normals)) > _SHORT:
            _parse(normal_lines, 3 * len(normals))  # only their finiteness matters
        points = _parse(vertex_lines, 3 * len(distinct)).reshape(-1, 3)
        self.solids[-1][1].add(points[corners])

    def finish(self):
        if self.carry and not self.carry.endswith(b"\n"):
            self.feed(b"\n")  # the last line without its newline
        if self.inside or self.carry.strip():
            raise _NotPlain
        named: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        while self.solids:
            written, welder = self.solids.pop(0)
            if not len(welder):
                continue  # trimesh leaves out a solid without facets
            name = written or next(f"geometry_{i}" for i in range(1, len(named) + 2) if f"geometry_{i}" not in named)
            if name in named:
                raise _NotPlain  # trimesh's renaming of duplicates is its own business
            named[name] = welder.result()
        return [(name, points, triangles) for name, (points, triangles) in named.items()]


def _parse(text, count):
    """The numbers of ``text`` (which the grammar has checked) as float64.

    Raises
    ------
    _NotPlain
        Unless they are ``count`` finite numbers.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            values = np.fromstring(text, dtype=np.float64, sep=" ")
        except ValueError:  # numpy 2 raises where numpy 1 warned
            raise _NotPlain from None
    if len(values) != count or not np.isfinite(values).all():
        raise _NotPlain
    return values
