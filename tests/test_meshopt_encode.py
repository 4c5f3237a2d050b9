"""The meshopt encoders: every stream decodes, through the decoder written from the specification, to its input.

(glTF-Transform decodes them too: tests/test_bake_optimised.py reads baked meshopt files back with it.)
"""

import numpy as np
import pytest

from rotcli.formats import meshopt
from rotcli.formats.meshopt_encode import encode_attributes, encode_indices


@pytest.mark.parametrize(("count", "stride"), [(0, 4), (1, 4), (15, 4), (16, 8), (17, 12), (300, 8), (5000, 16)])
@pytest.mark.parametrize("kind", ["random", "smooth", "constant"])
def test_attribute_streams_decode_to_their_input(count, stride, kind):
    rng = np.random.default_rng(count * stride)
    if kind == "random":  # 8-bit groups
        data = rng.integers(0, 256, (count, stride), dtype=np.uint8)
    elif kind == "smooth":  # small deltas: 2- and 4-bit groups with escapes
        data = (np.cumsum(rng.integers(-3, 4, (count, stride)), axis=0) % 256).astype(np.uint8)
    else:  # all-zero groups
        data = np.full((count, stride), 7, np.uint8)
    stream = encode_attributes(data.tobytes(), count, stride)
    assert meshopt.decode(stream, count, stride, "ATTRIBUTES") == data.tobytes()
    assert len(stream) >= meshopt.least_size(count, stride, "ATTRIBUTES")
    if kind == "constant":
        assert len(stream) == meshopt.least_size(count, stride, "ATTRIBUTES")  # nothing but headers and tail


@pytest.mark.parametrize("indices", [[], [0, 1, 2, 2, 1, 3], [5, 2**32 - 1, 0, 70000], list(range(1000, 0, -7))])
def test_index_streams_decode_to_their_input(indices):
    stream = encode_indices(indices)
    assert np.frombuffer(meshopt.decode(stream, len(indices), 4, "INDICES"), "<u4").tolist() == indices
