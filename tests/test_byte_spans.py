"""rotcli.formats.byte_spans: strided-interval overlaps agree with a byte-by-byte count."""

import numpy as np

from rotcli.formats.byte_spans import Span, share_bytes, shared_ids


def _span(start, stride, elem, count, ident=0, buffer=0):
    return Span({"buffer": buffer, "start": start, "stride": stride, "elem": elem, "count": count}, ident)


def _bytes(span):
    return {span.start + i * span.stride + k for i in range(span.count) for k in range(span.elem)}


def test_share_bytes_matches_brute_force():
    rng = np.random.default_rng(0)
    for _ in range(3000):
        spans = []
        for _ in range(2):
            elem = int(rng.integers(1, 13))
            stride = elem if rng.random() < 0.3 else int(rng.integers(elem, 3 * elem + 8))
            if rng.random() < 0.3 and spans:
                stride = max(spans[0].stride, elem)
            spans.append(_span(int(rng.integers(0, 60)), stride, elem, int(rng.integers(1, 12))))
        a, b = spans
        assert share_bytes(a, b) == bool(_bytes(a) & _bytes(b)), (vars_of(a), vars_of(b))
        assert share_bytes(b, a) == share_bytes(a, b)


def vars_of(span):
    return {k: getattr(span, k) for k in Span.__slots__}


def test_interleaved_attributes_do_not_conflict():
    position = _span(0, 24, 12, 1000, ident=0)
    normal = _span(12, 24, 12, 1000, ident=1)
    assert shared_ids([position, normal], classes=2) == set()
    alias = _span(0, 24, 12, 1000, ident=2)
    assert shared_ids([position, normal, alias], classes=3) == {0, 2}


def test_only_pairs_with_a_class_count_and_buffers_are_separate():
    a = _span(0, 4, 4, 10, ident=5)
    b = _span(8, 4, 4, 10, ident=6)
    assert shared_ids([a, b], classes=2) == set()  # neither is a class
    c = _span(0, 4, 4, 10, ident=0, buffer=1)
    assert shared_ids([a, c], classes=1) == set()
    d = _span(36, 4, 4, 1, ident=0)
    assert shared_ids([a, d], classes=1) == {0, 5}


def test_long_overlap_of_different_strides_is_exact():
    a = _span(0, 12, 12, 300000, ident=0)  # 3.6 MB, solid
    b = _span(3, 16, 1, 200000, ident=1)
    assert shared_ids([a, b], classes=1) == {0, 1}
    c = _span(0, 8, 4, 500000, ident=0)
    d = _span(4, 24, 4, 100000, ident=1)  # always in c's gaps
    assert shared_ids([c, d], classes=1) == set()
