"""The Draco 2.2 mesh bitstream parsed for what DracoPy does not report: each attribute's quantisation.

:func:`read_quantization` parses a whole 2.2 mesh stream, in pure Python and
without decoding its values, for what DracoPy does not report: each
attribute's quantisation (bits, and the generic transform's minimum and
range), which sits after every attribute's entropy-coded values. It reads
sequential and edgebreaker (standard and valence traversal) connectivity,
every prediction scheme of the 2.2 bitstream but the deprecated texture
coordinate one, and both symbol codings; every length is checked against
the stream's size and every loop is bounded by it. Refused, as
:class:`rotcli.errors.InputError`: other bitstream versions, point clouds,
and the rare stream whose length the parse cannot find without decoding the
connectivity (raw or uncompressed values on an attribute's own seams, or
tagged values whose bit lengths are all one non-zero value there).

The header constants and the size bound come from :mod:`rotcli.formats.draco_stream`,
which checks a stream's declared counts before DracoPy decodes it.
"""

from typing import NamedTuple

from rotcli.errors import InputError
from rotcli.formats.draco_stream import EDGEBREAKER, MAGIC, MESH, METADATA_FLAG, SEQUENTIAL, output_bound

_DELTA, _TEX_COORDS_DEPRECATED, _CONSTRAINED, _TEX_COORDS_PORTABLE, _GEOMETRIC_NORMAL = 0, 3, 4, 5, 6
_TAGGED, _RAW = 0, 1
_BIT_BASE = 4096  # DRACO_ANS_L_BASE of the binary (rABS) coder
_METADATA_DEPTH = 1000
_FLOAT32 = 9
#: Bytes per value of Draco's DataType codes (DT_INT8 = 1 .. DT_BOOL = 11).
_TYPE_BYTES = {1: 1, 2: 1, 3: 2, 4: 2, 5: 4, 6: 4, 7: 8, 8: 8, 9: 4, 10: 8, 11: 1}
_ATTRIBUTE_TYPES = 9  # POSITION .. WEIGHTS (GeometryAttribute::Type)
_GENERIC, _INTEGER, _QUANTIZATION, _NORMALS = 0, 1, 2, 3  # sequential attribute decoder types
_STANDARD, _VALENCE = 0, 2  # edgebreaker traversal decoders
_WRAP, _OCTAHEDRON, _CANONICALIZED = 1, 2, 3  # prediction transforms


class Quantization(NamedTuple):
    """One attribute's quantisation transform as its Draco stream states it.

    ``transform`` is ``"quantization"`` (generic: ``bits`` per component over
    ``range`` from ``minimum``) or ``"octahedron"`` (normals: ``bits`` per
    octahedral coordinate; ``minimum`` and ``range`` are ``None``).
    """

    transform: str
    bits: int
    minimum: tuple | None
    range: float | None


class Attribute(NamedTuple):
    """An attribute of a Draco stream: its ``unique_id``, Draco ``attribute_type``
    (0 POSITION, 1 NORMAL, 2 COLOR, 3 TEX_COORD, 4 GENERIC, ...), ``components``
    and :class:`Quantization` (``None`` where it is stored unquantised)."""

    unique_id: int
    attribute_type: int
    components: int
    quantization: Quantization | None


class _Reader:
    """Little-endian reads of a Draco stream; every read is checked against its end."""

    def __init__(self, stream):
        self.data = memoryview(stream).cast("B")
        self.pos = 0

    def take(self, n, what):
        if n < 0 or n > len(self.data) - self.pos:
            raise InputError(f"the Draco stream is truncated in its {what}")
        start = self.pos
        self.pos += n
        return self.data[start : self.pos]

    def u8(self, what):
        return self.take(1, what)[0]

    def i8(self, what):
        value = self.u8(what)
        return value - 256 if value > 127 else value

    def i32(self, what):
        return int.from_bytes(self.take(4, what), "little", signed=True)

    def f32(self, what):
        return float(self.take(4, what).cast("f")[0])

    def varint(self, what, max_bytes=5):
        value = shift = 0
        for _ in range(max_bytes):
            byte = self.u8(what)
            value |= (byte & 0x7F) << shift
            if not byte & 0x80:
                return value
            shift += 7
        raise InputError(f"a count in the Draco stream's {what} is longer than {max_bytes} bytes")

    def skip_varints(self, n, what):
        """Move past ``n`` varints at once (a sequential stream's uncompressed indices)."""
        import numpy as np

        if n == 0:
            return
        ends = np.flatnonzero(np.frombuffer(self.data[self.pos :], dtype=np.uint8) < 0x80)
        if len(ends) < n:
            raise InputError(f"the Draco stream is truncated in its {what}")
        self.pos += int(ends[n - 1]) + 1


def read_quantization(stream):
    """Each attribute of a Draco 2.2 mesh stream with the quantisation its stream states.

    The stream is parsed, not decoded: header, metadata, connectivity
    (sequential indices, or edgebreaker topology splits, traversal symbols,
    start faces and attribute seams, standard or valence), then every
    attribute decoder's values (their entropy-coded sizes are in the stream;
    only the bit lengths of the tagged scheme are decoded, by rANS), prediction
    data and, last, each attribute's transform data, where the bits are.

    Parameters
    ----------
    stream : bytes
        The bufferView's bytes.

    Returns
    -------
    list of Attribute
        In stream order.

    Raises
    ------
    InputError
        The stream is not one this parser reads (another bitstream version, a
        point cloud, a deprecated prediction scheme, a value count the stream
        does not state) or it is malformed or truncated.
    """
    return _parse(stream)[0]


def _parse(stream):
    """:func:`read_quantization`'s attributes and the offset where the parse ended."""
    if len(stream) < 11 or bytes(stream[:5]) != MAGIC:
        raise InputError("the stream is not Draco (no 'DRACO' header)")
    r = _Reader(stream)
    r.pos = 5
    version = (r.u8("header"), r.u8("header"))
    encoder_type, method = r.u8("header"), r.u8("header")
    flags = int.from_bytes(r.take(2, "header"), "little")
    if encoder_type != MESH:
        raise InputError("the Draco stream is not a triangle mesh (a point cloud or another geometry)")
    if version != (2, 2):
        raise InputError(f"the Draco stream is bitstream version {version[0]}.{version[1]}; only 2.2 is parsed")
    if method not in (SEQUENTIAL, EDGEBREAKER):
        raise InputError(f"the Draco stream uses encoding method {method}, which is neither sequential nor edgebreaker")
    if flags & METADATA_FLAG:
        _skip_metadata(r)
    if method == SEQUENTIAL:
        faces, points = _sequential_connectivity(r)
        return _attributes(r, faces, points, None), r.pos
    faces, vertices, attribute_data = _edgebreaker_connectivity(r)
    return _attributes(r, faces, vertices, attribute_data), r.pos


def _skip_metadata(r):
    for _ in range(r.varint("metadata")):  # attribute metadata, each an id and a metadata tree
        r.varint("metadata")
        _skip_metadata_tree(r)
    _skip_metadata_tree(r)


def _skip_metadata_tree(r):
    pending = [(1, 0)]  # (metadata still to read at this level, level)
    while pending:
        count, level = pending.pop()
        if count > 1:
            pending.append((count - 1, level))
        if level:
            if level > _METADATA_DEPTH:
                raise InputError("the Draco stream's metadata is nested too deep")
            r.take(r.u8("metadata"), "metadata")  # the sub-metadata's name
        for _ in range(r.varint("metadata")):
            r.take(r.u8("metadata"), "metadata")
            size = r.varint("metadata")
            if size == 0:
                raise InputError("the Draco stream's metadata holds an empty entry")
            r.take(size, "metadata")
        subs = r.varint("metadata")
        if subs > len(r.data) - r.pos:
            raise InputError("the Draco stream's metadata declares more entries than it holds")
        if subs:
            pending.append((subs, level + 1))


def _sequential_connectivity(r):
    faces, points = r.varint("connectivity"), r.varint("connectivity")
    if faces > 0xFFFFFFFF // 3 or faces > (len(r.data) - r.pos) // 3:
        raise InputError(f"the Draco stream declares {faces} triangles, more than it can hold")
    if 4 * points > output_bound(len(r.data)):  # bounds the values parsed one by one (tagged symbols)
        raise InputError(f"the Draco stream declares {points} points, more than its {len(r.data)} bytes can hold")
    coding = r.u8("connectivity")
    if coding == 0:
        _skip_symbols(r, 3 * faces, 1, 3 * faces, "indices")
    elif coding == 1:
        if points < 1 << 8:
            r.take(3 * faces, "indices")
        elif points < 1 << 16:
            r.take(6 * faces, "indices")
        elif points < 1 << 21:
            r.skip_varints(3 * faces, "indices")
        else:
            r.take(12 * faces, "indices")
    else:
        raise InputError(f"the Draco stream's indices use an unknown coding ({coding})")
    return faces, points


def _edgebreaker_connectivity(r):
    traversal = r.u8("connectivity")
    if traversal not in (_STANDARD, _VALENCE):
        raise InputError(f"the Draco stream uses edgebreaker traversal {traversal}, which is not parsed")
    vertices, faces = r.varint("connectivity"), r.varint("connectivity")
    if faces > 0xFFFFFFFF // 3 or vertices > 3 * faces:
        raise InputError(f"the Draco stream declares {vertices} vertices in {faces} triangles")
    if 12 * faces > output_bound(len(r.data)):  # bounds the values parsed one by one (tagged symbols)
        raise InputError(f"the Draco stream declares {faces} triangles, more than its {len(r.data)} bytes can hold")
    attribute_data = r.u8("connectivity")
    symbols = r.varint("connectivity")
    if not symbols <= faces <= symbols + symbols // 3:
        raise InputError(f"the Draco stream declares {faces} triangles from {symbols} edgebreaker symbols")
    if r.varint("connectivity") > symbols:
        raise InputError("the Draco stream declares more split symbols than symbols")
    splits = r.varint("topology splits")
    if splits > faces:
        raise InputError("the Draco stream declares more topology splits than triangles")
    source = 0
    for _ in range(splits):
        source += r.varint("topology splits")
        if r.varint("topology splits") > source:
            raise InputError("a topology split of the Draco stream names a symbol before the first")
    r.take((splits + 7) // 8, "topology splits")  # one bit per split: its edge
    if traversal == _STANDARD:
        r.take(r.varint("edgebreaker symbols", 10), "edgebreaker symbols")
    _skip_bit_coder(r, "start faces")
    for _ in range(attribute_data):
        _skip_bit_coder(r, "attribute seams")
    if traversal == _VALENCE:
        for _ in range(6):  # one context per valence 2..7
            count = r.varint("valence symbols")
            if count > faces:
                raise InputError("the Draco stream declares more valence symbols than triangles")
            if count:
                _skip_symbols(r, count, 1, count, "valence symbols")
    return faces, vertices, attribute_data


def _attributes(r, faces, points, attribute_data):
    """Parse the attributes section.

    ``points`` is the point count (sequential) or the encoded vertex count
    (edgebreaker, ``attribute_data`` not ``None``): the value count of the
    decoder on the position connectivity. A decoder on an attribute's own
    connectivity (its seams split vertices) has a count the stream does not state.
    """
    edgebreaker = attribute_data is not None
    decoders = r.u8("attributes")
    counts = [points] * decoders
    if edgebreaker:
        used = set()
        for i in range(decoders):
            data_id, kind, method = r.i8("attributes"), r.u8("attributes"), r.u8("attributes")
            if data_id >= attribute_data or data_id < -1 or data_id in used or kind > 1 or method > 1:
                raise InputError("the Draco stream's attribute decoders are inconsistent")
            if kind == 1 and (data_id < 0 or method != 0):
                raise InputError("the Draco stream's attribute decoders are inconsistent")
            used.add(data_id)
            if kind == 1:  # per-corner values, on the attribute's own connectivity
                counts[i] = None
    described = []
    for _ in range(decoders):
        count = r.varint("attributes")
        if count == 0 or count > 5 * (len(r.data) - r.pos):
            raise InputError("the Draco stream declares an impossible number of attributes")
        entries = []
        for _ in range(count):
            kind, dtype, components = r.u8("attributes"), r.u8("attributes"), r.u8("attributes")
            r.u8("attributes")  # normalized
            unique_id = r.varint("attributes")
            if kind >= _ATTRIBUTE_TYPES or dtype not in _TYPE_BYTES or components == 0:
                raise InputError("the Draco stream describes an attribute of no known type")
            entries.append([unique_id, kind, dtype, components])
        for entry in entries:
            coder = r.u8("attributes")
            if coder > _NORMALS:
                raise InputError(f"the Draco stream uses an unknown attribute decoder ({coder})")
            if coder == _NORMALS and (entry[3] != 3 or entry[2] != _FLOAT32):
                raise InputError("the Draco stream holds normals that are not three float32 components")
            if coder == _QUANTIZATION and entry[2] != _FLOAT32:
                raise InputError("the Draco stream quantises an attribute that is not float32")
            entry.append(coder)
        described.append(entries)
    result = []
    bound = 3 * faces if edgebreaker else points  # values per attribute: corners bound each decoder's count
    for entries, stated in zip(described, counts, strict=True):
        count = stated
        for _, _, dtype, components, coder in entries:
            count = _skip_values(r, coder, dtype, components, count, bound, faces, edgebreaker)
        for unique_id, kind, _, components, coder in entries:
            quantization = None
            if coder == _QUANTIZATION:
                minimum = tuple(r.f32("quantization") for _ in range(components))
                span = r.f32("quantization")
                bits = r.u8("quantization")
                if not 1 <= bits <= 30:
                    raise InputError(f"the Draco stream states {bits} quantization bits (1 to 30 are valid)")
                quantization = Quantization("quantization", bits, minimum, span)
            elif coder == _NORMALS:
                bits = r.u8("quantization")
                if not 2 <= bits <= 30:
                    raise InputError(f"the Draco stream states {bits} normal quantization bits (2 to 30 are valid)")
                quantization = Quantization("octahedron", bits, None, None)
            result.append(Attribute(unique_id, kind, components, quantization))
    return result


def _skip_values(r, coder, dtype, components, count, bound, faces, edgebreaker):
    """Move past one attribute's values and prediction data; the decoder's value count (``None``: unknown)."""
    if coder == _GENERIC:
        if count is None:
            raise InputError("the Draco stream stores raw values whose count it does not state")
        r.take(count * components * _TYPE_BYTES[dtype], "attribute values")
        return count
    if coder == _INTEGER and dtype in (_FLOAT32, 10):
        raise InputError("the Draco stream codes a float attribute as integers")
    portable = 2 if coder == _NORMALS else components
    method = r.i8("prediction scheme")
    if not -2 <= method <= _GEOMETRIC_NORMAL:
        raise InputError(f"the Draco stream uses an unknown prediction scheme ({method})")
    scheme = None
    if method != -2:
        transform = r.i8("prediction scheme")
        if not -1 <= transform <= _CANONICALIZED:
            raise InputError(f"the Draco stream uses an unknown prediction transform ({transform})")
        if transform in ((_OCTAHEDRON, _CANONICALIZED) if coder == _NORMALS else (_WRAP,)):
            # Draco falls back to delta coding where the mesh scheme cannot apply
            mesh_schemes = (_GEOMETRIC_NORMAL,) if transform != _WRAP else range(1, _GEOMETRIC_NORMAL + 1)
            scheme = (method if edgebreaker and method in mesh_schemes else _DELTA, transform)
    compressed = r.u8("attribute values")
    if compressed:
        values = None if count is None else count * portable
        decoded = _skip_symbols(r, values, portable, bound * portable, "attribute values")
        if count is None and decoded is not None:
            count = decoded // portable
    else:
        size = r.u8("attribute values")
        if count is None:
            raise InputError("the Draco stream stores uncompressed values whose count it does not state")
        if not 1 <= size <= 4:
            raise InputError(f"the Draco stream stores {size}-byte integers")
        r.take(size * count * portable, "attribute values")
    if scheme is not None:
        _skip_prediction_data(r, *scheme, faces)
    return count


def _skip_prediction_data(r, method, transform, faces):
    def transform_data():
        if transform == _WRAP:
            if r.i32("prediction data") > r.i32("prediction data"):
                raise InputError("the Draco stream's wrap transform has its minimum above its maximum")
        else:
            largest = r.i32("prediction data")
            if transform == _CANONICALIZED:
                r.i32("prediction data")  # the centre value, implied by the largest
            if largest <= 0 or largest % 2 == 0:
                raise InputError("the Draco stream's normal transform states an impossible largest value")

    if method == _TEX_COORDS_DEPRECATED:
        raise InputError("the Draco stream uses the deprecated texture coordinate prediction")
    if method == _CONSTRAINED:
        for _ in range(4):  # crease flags, one context per count of parallelograms
            flags = r.varint("prediction data")
            if flags > 3 * faces:
                raise InputError("the Draco stream declares more crease flags than corners")
            if flags:
                _skip_bit_coder(r, "prediction data")
        transform_data()
    elif method == _TEX_COORDS_PORTABLE:
        if r.i32("prediction data") < 0:
            raise InputError("the Draco stream declares a negative number of orientations")
        _skip_bit_coder(r, "prediction data")
        transform_data()
    elif method == _GEOMETRIC_NORMAL:
        transform_data()
        _skip_bit_coder(r, "prediction data")
    else:
        transform_data()


def _skip_bit_coder(r, what):
    """Move past one rANS bit coder (RAnsBitDecoder): its zero probability, size and bytes."""
    r.u8(what)
    data = r.take(r.varint(what), what)
    _ans_start(data, _BIT_BASE, what, four_bytes=False)


def _ans_start(data, base, what, *, four_bytes=True):
    """The rANS decoder's ``(offset, state)`` over ``data``, as Draco's read_init checks it."""
    if not data:
        raise InputError(f"the Draco stream's {what} hold an empty rANS stream")
    size = (data[-1] >> 6) + 1
    if size > len(data) or (size == 4 and not four_bytes):
        raise InputError(f"the Draco stream's {what} hold a malformed rANS stream")
    state = int.from_bytes(data[len(data) - size :], "little") & ((1 << (8 * size - 2)) - 1)
    state += base
    if state >= base * 256:
        raise InputError(f"the Draco stream's {what} hold a malformed rANS stream")
    return len(data) - size, state


def _read_table(r, precision, what):
    """A rANS symbol coder's probability table: ``{symbol: probability}`` of its non-zero entries.

    Checked to sum to ``precision`` (empty for an empty alphabet); zero runs
    are counted, not stored, so the table costs at most ``precision`` entries.
    """
    symbols = r.varint(what)
    if symbols // 64 > len(r.data) - r.pos:
        raise InputError(f"the Draco stream's {what} declare an impossible alphabet")
    table: dict[int, int] = {}
    symbol = total = 0
    while symbol < symbols:
        token = r.u8(what)
        if token & 3 == 3:  # a run of zero probabilities
            symbol += (token >> 2) + 1
            if symbol > symbols:
                raise InputError(f"the Draco stream's {what} hold a malformed probability table")
            continue
        probability = token >> 2
        for b in range(token & 3):
            probability |= r.u8(what) << (8 * (b + 1) - 2)
        total += probability
        if total > precision:
            raise InputError(f"the Draco stream's {what} hold probabilities above their precision")
        if probability:
            table[symbol] = probability
        symbol += 1
    if symbols and total != precision:
        raise InputError(f"the Draco stream's {what} hold a probability table that does not sum to its precision")
    return table


def _skip_symbols(r, values, components, bound, what):
    """Move past entropy-coded symbols (Draco's DecodeSymbols); how many values they hold, if found.

    ``values`` is their count where the stream's structure gives it, ``None``
    where it does not (edgebreaker attribute values): the raw scheme is then
    skipped by its stated size, and the tagged scheme's rANS stream is read to
    its end (only there is every byte read with the state back where the
    encoder started it, unless one tag has every probability), at most
    ``bound`` values.
    """
    if values == 0:  # Draco reads nothing, not even the scheme, for no values
        return 0
    scheme = r.u8(what)
    if scheme == _RAW:
        bits = r.u8(what)
        if not 1 <= bits <= 18:
            raise InputError(f"the Draco stream's {what} use {bits}-bit raw symbols (1 to 18 are valid)")
        precision = 1 << min(max(3 * bits // 2, 12), 20)
        if not _read_table(r, precision, what) and values != 0:
            raise InputError(f"the Draco stream's {what} have an empty alphabet")
        _ans_start(r.take(r.varint(what, 10), what), 4 * precision, what)
        return values
    if scheme != _TAGGED:
        raise InputError(f"the Draco stream's {what} use an unknown symbol coding ({scheme})")
    precision = 1 << 12  # tags are at most 5-bit symbols: 12 bits of rANS precision
    table = _read_table(r, precision, what)
    if not table or max(table) > 32:
        raise InputError(f"the Draco stream's {what} have an empty alphabet or tags longer than 32 bits")
    data = r.take(r.varint(what, 10), what)
    offset, state = _ans_start(data, 4 * precision, what)
    entries = None if values is None else values // components
    certain = [tag for tag, p in table.items() if p == precision]
    if certain:  # one tag has every probability: the rANS state never moves
        if entries is None and certain[0]:
            raise InputError(f"the Draco stream's {what} do not state how many values they hold")
        r.take((certain[0] * (entries or 0) * components + 7) // 8, what)
        return values
    lookup = bytearray()
    cumulative = [0] * 33
    total = 0
    for tag in range(33):
        cumulative[tag] = total
        lookup.extend(bytes([tag]) * table.get(tag, 0))
        total += table.get(tag, 0)
    base, bits, decoded = 4 * precision, 0, 0
    limit = entries if entries is not None else bound // components
    while decoded < limit:
        while state < base and offset > 0:
            offset -= 1
            state = state * 256 + data[offset]
        if state < base:  # never so in an encoder's output: every byte read, and the state below its range
            raise InputError(f"the Draco stream's {what} hold a malformed rANS stream")
        tag = lookup[state & (precision - 1)]
        state = (state >> 12) * table[tag] + (state & (precision - 1)) - cumulative[tag]
        bits += tag
        decoded += 1
        if entries is None:  # the end: every byte read back into the state the encoder started from
            ahead, left = state, offset
            while ahead < base and left > 0:
                left -= 1
                ahead = ahead * 256 + data[left]
            if left == 0 and ahead == base:
                break
    else:
        if entries is None:
            raise InputError(f"the Draco stream's {what} hold more values than the mesh has corners")
    r.take((bits * components + 7) // 8, what)
    return decoded * components
