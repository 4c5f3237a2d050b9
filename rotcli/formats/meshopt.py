"""The ``EXT_meshopt_compression`` buffer-view decoder, written from the extension's specification.

The bitstream (Appendix A of the specification) has three modes: ``ATTRIBUTES``
(byte-wise zigzag deltas in groups of 16, header ``0xa0``), ``TRIANGLES`` (edge
and vertex FIFOs, header ``0xe1``) and ``INDICES`` (two-baseline varint deltas,
header ``0xd1``); Appendix B's filters (``OCTAHEDRAL``, ``QUATERNION``,
``EXPONENTIAL``) are applied to decoded attributes. Every read is bounds-checked:
a truncated or lying stream raises :class:`rotcli.errors.InputError` and the
output is never larger than ``count · byteStride``, which the caller checks
against the buffer view before decoding.
"""

import numpy as np

from rotcli.errors import InputError

MODES = ("ATTRIBUTES", "TRIANGLES", "INDICES")
FILTERS = ("NONE", "OCTAHEDRAL", "QUATERNION", "EXPONENTIAL")
_TAIL_MIN = 32


def decode(stream, count, stride, mode, filter_="NONE"):
    """Decode one compressed buffer view.

    Parameters
    ----------
    stream : bytes-like
        The compressed bytes (``byteLength`` of them).
    count : int
        Number of elements.
    stride : int
        Bytes per element.
    mode : str
        ``"ATTRIBUTES"``, ``"TRIANGLES"`` or ``"INDICES"``.
    filter_ : str
        ``"NONE"``, ``"OCTAHEDRAL"``, ``"QUATERNION"`` or ``"EXPONENTIAL"``.

    Returns
    -------
    bytes
        ``count · stride`` bytes: the buffer view's contents.

    Raises
    ------
    InputError
        A malformed stream or parameters the specification does not allow
        (the message is a phrase; the caller adds where).
    """
    stream = bytes(stream)
    if mode not in MODES or filter_ not in FILTERS:
        raise InputError(f"unknown mode {mode!r} or filter {filter_!r}")
    if mode == "ATTRIBUTES":
        if stride <= 0 or stride % 4 or stride > 256:
            raise InputError(f"byteStride {stride} is not a multiple of 4 up to 256")
        allowed = {"NONE": True, "OCTAHEDRAL": stride in (4, 8), "QUATERNION": stride == 8, "EXPONENTIAL": True}
        if not allowed[filter_]:
            raise InputError(f"filter {filter_} does not allow byteStride {stride}")
        data = _attributes(stream, count, stride)
        return _FILTER_FUNCTIONS[filter_](data, count, stride)
    if stride not in (2, 4) or filter_ != "NONE":
        raise InputError(f"{mode} needs byteStride 2 or 4 and no filter")
    if mode == "TRIANGLES":
        if count % 3:
            raise InputError(f"TRIANGLES count {count} is not a multiple of 3")
        indices = _triangles(stream, count)
    else:
        indices = _indices(stream, count)
    if stride == 2 and len(indices) and indices.max() > 0xFFFF:
        raise InputError("an index does not fit byteStride 2")
    return indices.astype("<u2" if stride == 2 else "<u4").tobytes()


def least_size(count, stride, mode):
    """Fewest compressed bytes that can hold ``count`` elements of ``stride`` bytes in ``mode`` (Appendix A).

    An attribute stream has its header byte, then per block of ``count`` and per
    byte of the element one 2-bit header per group of 16 (all-zero groups need
    nothing more), then a tail of ``max(stride, 32)`` bytes; a triangle stream one
    code byte per triangle and a 16-byte tail; an index stream at least one varint
    byte per index and a 4-byte tail.
    """
    if mode == "ATTRIBUTES":
        block = max(16, min((8192 // max(stride, 1)) & ~15, 256))
        full, rest = divmod(count, block)
        heads = full * ((block // 16 + 3) // 4) + ((rest + 15) // 16 + 3) // 4
        return 1 + stride * heads + max(stride, _TAIL_MIN)
    if mode == "TRIANGLES":
        return 1 + count // 3 + 16
    if mode == "INDICES":
        return 1 + count + 4
    return 0


def _short():
    return InputError("the compressed stream is truncated")


def _unzigzag8(v):
    v = v.astype(np.uint8)
    return np.where(v & 1, ~(v >> 1), v >> 1).astype(np.uint8)


def _sentinels(width):
    """For each byte value, how many of its ``width``-bit fields hold the all-ones escape code."""
    values = np.arange(256)
    mask = (1 << width) - 1
    fields = np.stack([(values >> shift) & mask for shift in range(0, 8, width)])
    return (fields == mask).sum(axis=0).astype(np.uint8)


_ESCAPES = {1: _sentinels(2), 2: _sentinels(4)}
_PACKED = {1: 4, 2: 8}


def _attributes(stream, count, stride):
    tail = max(stride, _TAIL_MIN)
    if len(stream) < 1 + tail or stream[0] != 0xA0:
        raise InputError("not an attribute stream (header 0xa0 and tail expected)")
    end = len(stream) - tail
    view = np.frombuffer(stream, np.uint8)
    last = view[len(stream) - stride :].copy()
    block_max = min((8192 // stride) & ~15, 256)
    # Pass 1 (sequential, plain integers): where each group of 16 deltas starts and how it is coded;
    # escapes[bits][p] is how many escape codes the packed byte at p holds.
    escapes = {bits: stream.translate(bytes(table)) for bits, table in _ESCAPES.items()}
    kinds, starts = bytearray(), []
    pos = 1
    for first in range(0, count, block_max):
        groups = (min(count - first, block_max) + 15) // 16
        head = (groups + 3) // 4
        for _ in range(stride):
            if pos + head > end:
                raise _short()
            header = stream[pos : pos + head]
            pos += head
            for g in range(groups):
                bits = (header[g >> 2] >> ((g & 3) << 1)) & 3
                kinds.append(bits)
                starts.append(pos)
                if bits == 3:
                    pos += 16
                elif bits:
                    packed = _PACKED[bits]
                    table = escapes[bits]
                    if pos + packed > end:
                        raise _short()
                    pos += packed + sum(table[pos : pos + packed])
                if pos > end:
                    raise _short()
    if pos != end:
        raise InputError(f"the attribute stream has {end - pos} bytes left over")
    # Pass 2 (vectorised): the 16 deltas of every group, in stream order.
    kinds_array = np.frombuffer(bytes(kinds), np.uint8)
    starts_array = np.asarray(starts, dtype=np.int64)
    deltas = np.zeros((len(kinds_array), 16), np.uint8)
    raw = np.flatnonzero(kinds_array == 3)
    deltas[raw] = view[starts_array[raw, None] + np.arange(16)]
    for bits, packed in _PACKED.items():
        rows = np.flatnonzero(kinds_array == bits)
        if not len(rows):
            continue
        width = 2 * bits
        begin = starts_array[rows]
        data = view[begin[:, None] + np.arange(packed)]
        shifts = np.arange(8 // width - 1, -1, -1, dtype=np.uint8) * width  # most significant first
        codes = ((data[:, :, None] >> shifts) & ((1 << width) - 1)).reshape(len(rows), 16)
        escaped = codes == (1 << width) - 1
        rank = np.cumsum(escaped, axis=1) - 1
        extra = view[np.minimum(begin[:, None] + packed + rank, len(view) - 1)]
        deltas[rows] = np.where(escaped, extra, codes)
    # Stream order is block, byte of the element, group: back to element rows and byte columns.
    full, rest = divmod(count, block_max)
    per_block = block_max // 16
    pieces = [
        deltas[: full * stride * per_block]
        .reshape(full, stride, per_block, 16)
        .transpose(0, 2, 3, 1)
        .reshape(full * block_max, stride)
    ]
    if rest:
        tail_groups = (rest + 15) // 16
        pieces.append(
            deltas[full * stride * per_block :]
            .reshape(stride, tail_groups, 16)
            .transpose(1, 2, 0)
            .reshape(-1, stride)[:rest]
        )
    ordered = np.concatenate(pieces) if len(pieces) > 1 else pieces[0]
    values = np.cumsum(_unzigzag8(ordered), axis=0, dtype=np.uint8) + last
    return values.astype(np.uint8).tobytes()


class _Reader:
    def __init__(self, data, start, end):
        self.data, self.pos, self.end = data, start, end

    def byte(self):
        if self.pos >= self.end:
            raise _short()
        self.pos += 1
        return self.data[self.pos - 1]

    def varint(self):
        value = shift = 0
        while True:
            b = self.byte()
            value |= (b & 0x7F) << shift
            if not b & 0x80:
                return value & 0xFFFFFFFF
            shift += 7
            if shift > 28:
                raise InputError("a varint in the compressed stream is longer than 5 bytes")


def _triangles(stream, count):
    if len(stream) < 1 + 16 or stream[0] != 0xE1:
        raise InputError("not a triangle stream (header 0xe1 and tail expected)")
    triangles = count // 3
    if 1 + triangles > len(stream) - 16:
        raise _short()
    codes = stream[1 : 1 + triangles]
    data = _Reader(stream, 1 + triangles, len(stream) - 16)
    codeaux = stream[len(stream) - 16 :]
    # The FIFOs as rings of 16: item k of a FIFO (0 the newest) is ring[(offset - 1 - k) & 15].
    edge_a, edge_b, verts = [0] * 16, [0] * 16, [0] * 16
    eo = vo = 0
    out: list[int] = []
    emit = out.extend
    next_ = last = 0
    for code in codes:
        hi, lo = code >> 4, code & 15
        if hi < 15:
            slot = (eo - 1 - hi) & 15
            a, b = edge_a[slot], edge_b[slot]
            if lo == 0:
                c = next_
                next_ += 1
                verts[vo] = c
                vo = (vo + 1) & 15
            elif lo < 13:
                c = verts[(vo - 1 - lo) & 15]
            else:
                if lo < 15:
                    c = last = (last + (-1 if lo == 13 else 1)) & 0xFFFFFFFF
                else:
                    v = data.varint()
                    c = last = (last + (~(v >> 1) if v & 1 else v >> 1)) & 0xFFFFFFFF
                verts[vo] = c
                vo = (vo + 1) & 15
            edge_a[eo], edge_b[eo] = c, b
            edge_a[(eo + 1) & 15], edge_b[(eo + 1) & 15] = a, c
            eo = (eo + 2) & 15
        else:
            if lo < 14:
                zw = codeaux[lo]
                a = next_
                next_ += 1
            else:
                zw = data.byte()
                if zw == 0:
                    next_ = 0
                if lo == 15:
                    v = data.varint()
                    a = last = (last + (~(v >> 1) if v & 1 else v >> 1)) & 0xFFFFFFFF
                else:
                    a = next_
                    next_ += 1
            found = []
            for sel in (zw >> 4, zw & 15):
                if sel == 0:
                    found.append(next_)
                    found.append(True)
                    next_ += 1
                elif sel < 15 or lo < 14:
                    found.append(verts[(vo - sel) & 15])
                    found.append(False)
                else:
                    v = data.varint()
                    last = (last + (~(v >> 1) if v & 1 else v >> 1)) & 0xFFFFFFFF
                    found.append(last)
                    found.append(True)
            b, fresh_b, c, fresh_c = found
            edge_a[eo], edge_b[eo] = b, a
            edge_a[(eo + 1) & 15], edge_b[(eo + 1) & 15] = c, b
            edge_a[(eo + 2) & 15], edge_b[(eo + 2) & 15] = a, c
            eo = (eo + 3) & 15
            verts[vo] = a
            vo = (vo + 1) & 15
            if fresh_b:
                verts[vo] = b
                vo = (vo + 1) & 15
            if fresh_c:
                verts[vo] = c
                vo = (vo + 1) & 15
        emit((a, b, c))
    if data.pos != data.end:
        raise InputError(f"the triangle stream has {data.end - data.pos} bytes left over")
    return np.array(out, dtype=np.uint64)


def _indices(stream, count):
    if len(stream) < 1 + 4 or stream[0] != 0xD1:
        raise InputError("not an index stream (header 0xd1 and tail expected)")
    data = _Reader(stream, 1, len(stream) - 4)
    last = [0, 0]
    out = np.empty(count, np.uint64)
    for i in range(count):
        v = data.varint()
        base = v & 1
        delta = ~(v >> 2) if v & 2 else v >> 2
        last[base] = (last[base] + delta) & 0xFFFFFFFF
        out[i] = last[base]
    if data.pos != data.end:
        raise InputError(f"the index stream has {data.end - data.pos} bytes left over")
    return out


def _round(values):
    return np.trunc(values + np.copysign(np.float32(0.5), values))


def _octahedral(data, count, stride):
    dtype = np.dtype("<i1" if stride == 4 else "<i2")
    top = np.float32(127.0 if stride == 4 else 32767.0)
    v = np.frombuffer(data, dtype).reshape(count, 4).copy()
    with np.errstate(divide="ignore", invalid="ignore"):
        one = v[:, 2].astype(np.float32)
        x = v[:, 0].astype(np.float32) / one
        y = v[:, 1].astype(np.float32) / one
        z = np.float32(1.0) - np.abs(x) - np.abs(y)
        t = np.minimum(z, np.float32(0.0))
        x = x - np.copysign(t, x)
        y = y - np.copysign(t, y)
        length = np.sqrt(x * x + y * y + z * z)
        xyz = np.stack([x, y, z], axis=1) / length[:, None]
    xyz = np.nan_to_num(xyz, nan=0.0, posinf=0.0, neginf=0.0)
    v[:, :3] = np.clip(_round(xyz * top), -top, top).astype(dtype)
    return v.tobytes()


def _quaternion(data, count, stride):
    v = np.frombuffer(data, "<i2").reshape(count, 4)
    with np.errstate(divide="ignore", invalid="ignore"):
        one = (v[:, 3] | 3).astype(np.float32)
        scale = np.float32(1.0 / np.sqrt(2.0)) / one
        xyz = v[:, :3].astype(np.float32) * scale[:, None]
        w = np.sqrt(np.maximum(np.float32(0.0), np.float32(1.0) - (xyz * xyz).sum(axis=1, dtype=np.float32)))
    comps = np.clip(_round(np.concatenate([xyz, w[:, None]], axis=1) * np.float32(32767.0)), -32767, 32767)
    comps = np.nan_to_num(comps).astype("<i2")
    maxcomp = (v[:, 3] & 3).astype(np.int64)
    out = np.empty((count, 4), "<i2")
    rows = np.arange(count)
    for j in range(3):
        out[rows, (maxcomp + 1 + j) % 4] = comps[:, j]
    out[rows, maxcomp % 4] = comps[:, 3]
    return out.tobytes()


def _exponential(data, count, stride):
    v = np.frombuffer(data, "<i4")
    e = v >> 24
    m = (v << 8) >> 8
    return np.ldexp(m.astype(np.float64), e.astype(np.int64)).astype("<f4").tobytes()


_FILTER_FUNCTIONS = {
    "NONE": lambda data, count, stride: data,
    "OCTAHEDRAL": _octahedral,
    "QUATERNION": _quaternion,
    "EXPONENTIAL": _exponential,
}
