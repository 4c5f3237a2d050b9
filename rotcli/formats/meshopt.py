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


def _attributes(stream, count, stride):
    tail = max(stride, _TAIL_MIN)
    if len(stream) < 1 + tail or stream[0] != 0xA0:
        raise InputError("not an attribute stream (header 0xa0 and tail expected)")
    end = len(stream) - tail
    last = np.frombuffer(stream, np.uint8, stride, len(stream) - stride).copy()
    out = np.empty((count, stride), np.uint8)
    block_max = min((8192 // stride) & ~15, 256)
    pos = 1
    view = np.frombuffer(stream, np.uint8)
    for first in range(0, count, block_max):
        n = min(count - first, block_max)
        groups = (n + 15) // 16
        for k in range(stride):
            head = (groups + 3) // 4
            if pos + head > end:
                raise _short()
            header = view[pos : pos + head]
            pos += head
            deltas = np.empty(groups * 16, np.uint8)
            for g in range(groups):
                bits = (int(header[g // 4]) >> (2 * (g % 4))) & 3
                pos = _group(view, pos, end, bits, deltas[16 * g : 16 * g + 16])
            values = np.cumsum(_unzigzag8(deltas[:n]), dtype=np.uint64) + int(last[k])
            out[first : first + n, k] = (values & 0xFF).astype(np.uint8)
            last[k] = out[first + n - 1, k]
    if pos != end:
        raise InputError(f"the attribute stream has {end - pos} bytes left over")
    return out.tobytes()


def _group(view, pos, end, bits, target):
    if bits == 0:
        target[:] = 0
        return pos
    if bits == 3:
        if pos + 16 > end:
            raise _short()
        target[:] = view[pos : pos + 16]
        return pos + 16
    width = 2 if bits == 1 else 4
    size = 16 * width // 8
    if pos + size > end:
        raise _short()
    packed = view[pos : pos + size]
    pos += size
    per = 8 // width
    shifts = np.arange(per - 1, -1, -1, dtype=np.uint8) * width  # most significant first
    codes = ((packed[:, None] >> shifts[None, :]) & ((1 << width) - 1)).reshape(16)
    sentinel = (1 << width) - 1
    extra = np.flatnonzero(codes == sentinel)
    if pos + len(extra) > end:
        raise _short()
    codes = codes.astype(np.uint8)
    codes[extra] = view[pos : pos + len(extra)]
    target[:] = codes
    return pos + len(extra)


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
    edges = [(0, 0)] * 16
    verts = [0] * 16
    out = np.empty(count, np.uint64)
    next_, last = 0, 0

    def index():
        nonlocal last
        v = data.varint()
        delta = ~(v >> 1) if v & 1 else v >> 1
        last = (last + delta) & 0xFFFFFFFF
        return last

    def push_edge(a, b):
        edges.insert(0, (a, b))
        del edges[16:]

    def push_vertex(v):
        verts.insert(0, v)
        del verts[16:]

    for t, code in enumerate(codes):
        hi, lo = code >> 4, code & 15
        if hi < 15:
            a, b = edges[hi]
            if lo == 0:
                c = next_
                next_ += 1
                push_vertex(c)
            elif lo < 13:
                c = verts[lo]
            elif lo < 15:
                c = last = (last + (-1 if lo == 13 else 1)) & 0xFFFFFFFF
                push_vertex(c)
            else:
                c = index()
                push_vertex(c)
            push_edge(c, b)
            push_edge(a, c)
        else:
            if lo < 14:
                zw = codeaux[lo]
                a = next_
                next_ += 1
                explicit_a = False
            else:
                zw = data.byte()
                if zw == 0:
                    next_ = 0
                explicit_a = lo == 15
                if explicit_a:
                    a = index()
                else:
                    a = next_
                    next_ += 1
            z, w = zw >> 4, zw & 15
            found = []
            for sel in (z, w):
                if sel == 0:
                    v = next_
                    next_ += 1
                    fresh = True
                elif sel < 15 or lo < 14:
                    v = verts[sel - 1]
                    fresh = False
                else:
                    v = index()
                    fresh = True
                found.append((v, fresh))
            (b, fresh_b), (c, fresh_c) = found
            push_edge(b, a)
            push_edge(c, b)
            push_edge(a, c)
            push_vertex(a)
            if fresh_b:
                push_vertex(b)
            if fresh_c:
                push_vertex(c)
        out[3 * t : 3 * t + 3] = (a, b, c)
    if data.pos != data.end:
        raise InputError(f"the triangle stream has {data.end - data.pos} bytes left over")
    return out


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
