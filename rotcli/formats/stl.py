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
"""

import re

import numpy as np

from rotcli.errors import InputError
from rotcli.formats import require_bake
from rotcli.formats.textnum import NUMBER, format_numbers, parse_numbers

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
    # one contiguous (4n, 3) product is much faster than a batched one; einsum's
    # single-threaded loop is as fast as BLAS here and does not stall when other
    # processes hold the cores (multithreaded dgemm with k = 3 did, 5-10x)
    out = np.einsum("ij,kj->ik", flat, matrix[:3, :3]).reshape(-1, 4, 3)
    out[:, 1:, :] += matrix[:3, 3]
    return out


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
    ascii_file = _Ascii(source, value)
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
    return _Ascii(source, value).values.reshape(-1, 4, 3)[:, 1:, :].reshape(-1, 3)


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
        data, facets = source.data, value
    elif kind == "binary":
        out = bytearray(source.data)
        records = _records(out, value)
        records[...] = _transform(records.reshape(-1, 4, 3), matrix).reshape(-1, 12)
        data, facets = bytes(out), value
    else:
        ascii_file = _Ascii(source, value)
        data = source.data if identity else ascii_file.rewrite(matrix)
        facets = ascii_file.facets
    return RotatedFile(data=data, counts={"vertices": 3 * facets, "faces": facets})
