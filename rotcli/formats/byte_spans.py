"""Byte ranges that glTF accessors occupy in a buffer, and which of them share bytes.

An accessor's elements are ``count`` runs of ``elem`` bytes, ``stride`` bytes
apart. Overlaps are found by comparing such strided intervals (sorted by start,
then exactly: whole intervals, the same stride by residues, else byte masks
over the overlap only), so the cost does not grow with the buffer's size.
"""

import numpy as np


class Span:
    """The bytes of one footprint: ``count`` runs of ``elem`` bytes, ``stride`` apart, from ``start``."""

    __slots__ = ("buffer", "count", "elem", "end", "id", "start", "stride")

    def __init__(self, f, ident):
        self.buffer, self.start, self.stride = f["buffer"], f["start"], f["stride"]
        self.elem, self.count, self.id = f["elem"], f["count"], ident
        self.end = self.start + self.stride * (self.count - 1) + self.elem

    def solid(self):
        """Whether the runs touch (one interval ``[start, end)``)."""
        return self.count == 1 or self.stride == self.elem

    def mask(self, lo, hi):
        """Which bytes of ``[lo, hi)`` are in the span (bool array)."""
        offsets = (np.arange(lo, hi, dtype=np.int64) - self.start) % self.stride
        return offsets < self.elem


#: Bytes compared at a time when two spans of different strides overlap.
_MASK_BLOCK = 1 << 20


def share_bytes(a, b):
    """Whether two :class:`Span` of one buffer have a byte in common (exact, no per-byte work when strides match)."""
    lo, hi = max(a.start, b.start), min(a.end, b.end)
    if lo >= hi:
        return False
    if a.solid() and b.solid():
        return True
    if a.stride == b.stride and hi - lo >= a.stride:
        # inside both spans membership is periodic, and [lo, hi) holds a whole period
        shift = (b.start - a.start) % a.stride
        return shift < a.elem or (a.stride - shift) % a.stride < b.elem
    for first in range(lo, hi, _MASK_BLOCK):
        last = min(hi, first + _MASK_BLOCK)
        if (a.mask(first, last) & b.mask(first, last)).any():
            return True
    return False


def shared_ids(spans, classes):
    """Ids of spans that share a byte with a span of another id, where one of the two is a class.

    Parameters
    ----------
    spans : list of Span
    classes : int
        Ids below this are classes; the others label data that only matters
        when it overlaps a class.

    Returns
    -------
    set of int
    """
    shared: set[int] = set()
    by_buffer: dict[int, list[Span]] = {}
    for span in spans:
        by_buffer.setdefault(span.buffer, []).append(span)
    for group in by_buffer.values():
        group.sort(key=lambda span: span.start)
        active: list[Span] = []
        for span in group:
            active = [other for other in active if other.end > span.start]
            for other in active:
                if other.id != span.id and (other.id < classes or span.id < classes) and share_bytes(other, span):
                    shared.update((other.id, span.id))
            active.append(span)
    return shared
