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


def _packed(fields, width):
    """Rows of 16 codes of ``width`` bits as rows of ``2 * width`` bytes, most significant field first."""
    per = 8 // width
    shifts = (np.arange(per - 1, -1, -1) * width).astype(np.uint16)
    grouped = fields.reshape(len(fields), 16 // per, per).astype(np.uint16)
    return (grouped << shifts).sum(axis=2).astype(np.uint8)


def _escaped(groups, escape):
    """Per row: the deltas at or above ``escape`` first (in order), then the rest; and how many there are."""
    wide = groups >= escape
    order = np.argsort(~wide, axis=1, kind="stable")
    return np.take_along_axis(groups, order, axis=1), wide.sum(axis=1)


def _coded(segments):
    """The bytes of byte-column segments, each its header then its groups' bodies, segment after segment.

    ``segments`` has shape (s, g, 16): per segment (one byte of the element in
    one block) ``g`` groups of 16 zigzagged deltas. Each group takes the
    shortest coding: all zero (nothing), 2-bit or 4-bit fields with the
    all-ones escape followed by the literal bytes, or 16 raw bytes.
    """
    s, g, _ = segments.shape
    groups = segments.reshape(s * g, 16)
    extra2, n2 = _escaped(groups, 3)
    extra4, n4 = _escaped(groups, 15)
    sizes = np.stack([4 + n2, 8 + n4, np.full(len(groups), 16)])
    codes = (np.argmin(sizes, axis=0) + 1).astype(np.uint8)
    codes[~groups.any(axis=1)] = 0
    bodies = np.zeros((len(groups), 24), np.uint8)
    lengths = np.zeros(len(groups), np.int64)
    for code, width, extra, count in ((1, 2, extra2, n2), (2, 4, extra4, n4)):
        rows = codes == code
        head = 16 * width // 8
        bodies[rows, :head] = _packed(np.minimum(groups[rows], (1 << width) - 1), width)
        bodies[rows, head : head + 16] = extra[rows]
        lengths[rows] = head + count[rows]
    bodies[codes == 3, :16] = groups[codes == 3]
    lengths[codes == 3] = 16
    fours = np.zeros((s, -(-g // 4) * 4), np.uint8)
    fours[:, :g] = codes.reshape(s, g)
    headers = (fours.reshape(s, -1, 4) << np.array([0, 2, 4, 6], np.uint8)).sum(axis=2).astype(np.uint8)
    # one row per segment header, then one per group: the masked rows, flattened, are the stream in order
    rows = np.zeros((s, 1 + g, 24), np.uint8)
    rows[:, 0, : headers.shape[1]] = headers
    rows[:, 1:] = bodies.reshape(s, g, 24)
    sizes = np.concatenate([np.full((s, 1), headers.shape[1]), lengths.reshape(s, g)], axis=1)
    return rows[np.arange(24) < sizes[:, :, None]].tobytes()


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
    full, rest = divmod(count, block_max)
    out = [b"\xa0"]
    if full:  # every full block at once: (block, byte k, group, 16) segments in stream order
        blocks = deltas[: full * block_max].reshape(full, block_max // 16, 16, stride).transpose(0, 3, 1, 2)
        out.append(_coded(blocks.reshape(full * stride, block_max // 16, 16)))
    if rest:
        groups = (rest + 15) // 16
        padded = np.zeros((groups * 16, stride), np.uint8)
        padded[:rest] = deltas[full * block_max :]
        out.append(_coded(padded.reshape(groups, 16, stride).transpose(2, 0, 1)))
    tail = max(stride, _TAIL_MIN)
    out.append(bytes(tail - stride) + bytes(baseline))
    return b"".join(out)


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
