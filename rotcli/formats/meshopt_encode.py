"""``EXT_meshopt_compression`` encoders for the bake, written from the extension's specification.

Only what re-encoding a baked buffer view needs, each the exact inverse of
:mod:`rotcli.formats.meshopt`'s decoder: ``ATTRIBUTES`` (header ``0xa0``; per
block, per byte of the element, 2-bit headers choosing for each group of 16
zigzag byte deltas all-zero, 2-bit, 4-bit (with escapes to literal bytes) or
raw, the smallest; the first element as the tail's baseline) without a filter,
and ``INDICES`` (header ``0xd1``; zigzag varint deltas against one baseline).
Index data that was ``TRIANGLES`` is written as ``INDICES``, which the
specification allows for any index data: the FIFO triangle coder is not
needed to stay compressed.
"""

import numpy as np

_TAIL_MIN = 32


def _zigzag8(d):
    d = d.astype(np.int8)
    return ((d.astype(np.int16) << 1) ^ (d.astype(np.int16) >> 7)).astype(np.uint8)


def _pack(codes, width):
    """16 codes of ``width`` bits into ``16 * width / 8`` bytes, most significant field first."""
    per = 8 // width
    fields = codes.reshape(-1, per).astype(np.uint16)
    shifts = np.arange(per - 1, -1, -1) * width
    return bytes((fields << shifts).sum(axis=1).astype(np.uint8))


def _group(deltas):
    """(2-bit header code, bytes) of one group of 16 zigzagged deltas: the shortest coding."""
    if not deltas.any():
        return 0, b""
    best = (3, bytes(deltas))
    for code, width in ((1, 2), (2, 4)):
        escape = (1 << width) - 1
        fields = np.minimum(deltas, escape)
        extra = bytes(deltas[deltas >= escape])
        if 16 * width // 8 + len(extra) < len(best[1]):
            best = (code, _pack(fields, width) + extra)
    return best


def encode_attributes(data, count, stride):
    """An ``ATTRIBUTES`` stream (no filter) that decodes to ``data``.

    Parameters
    ----------
    data : bytes-like
        ``count · stride`` bytes: the buffer view's contents.
    count : int
    stride : int
        A multiple of 4 up to 256.

    Returns
    -------
    bytes
    """
    rows = np.frombuffer(bytes(data), np.uint8).reshape(count, stride)
    baseline = rows[0] if count else np.zeros(stride, np.uint8)
    previous = np.vstack([baseline[None, :], rows[:-1]]) if count else rows
    deltas = _zigzag8((rows.astype(np.int16) - previous.astype(np.int16)) & 0xFF)
    block_max = min((8192 // stride) & ~15, 256)
    out = bytearray(b"\xa0")
    for first in range(0, count, block_max):
        block = deltas[first : first + block_max]
        groups = (len(block) + 15) // 16
        padded = np.zeros((groups * 16, stride), np.uint8)
        padded[: len(block)] = block
        for k in range(stride):
            header = bytearray((groups + 3) // 4)
            body = bytearray()
            for g in range(groups):
                code, coded = _group(padded[g * 16 : (g + 1) * 16, k])
                header[g >> 2] |= code << ((g & 3) << 1)
                body += coded
            out += header + body
    tail = max(stride, _TAIL_MIN)
    out += bytes(tail - stride) + bytes(baseline)
    return bytes(out)


def encode_indices(indices):
    """An ``INDICES`` stream that decodes to ``indices`` (non-negative integers below 2**32)."""
    out = bytearray(b"\xd1")
    last = 0
    for value in np.asarray(indices, dtype=np.int64).tolist():
        delta = (value - last + 2**31) % 2**32 - 2**31  # as a signed 32-bit difference
        last = value
        code = (((delta << 1) ^ (delta >> 31)) & 0xFFFFFFFF) << 1  # zigzag, baseline 0
        while True:
            byte, code = code & 0x7F, code >> 7
            out.append(byte | (0x80 if code else 0))
            if not code:
                break
    return bytes(out) + bytes(4)
