"""rotcli.formats.textnum: the orjson fast paths write and read exactly what repr/float() do."""

import numpy as np
import pytest

from rotcli.formats import textnum


def _reference(values):
    """format_numbers as defined: repr of each value (+0.0), integral ones without '.0'."""
    out = []
    for v in np.asarray(values, dtype=np.float64).ravel().tolist():
        text = repr(v + 0.0)
        out.append((text[:-2] if text.endswith(".0") else text).encode())
    return out


def _hostile_values(n=200_000, seed=0):
    rng = np.random.default_rng(seed)
    bits = rng.integers(0, 2**64 - 1, n, dtype=np.uint64, endpoint=True)
    random_bits = bits.view(np.float64)
    random_bits = random_bits[np.isfinite(random_bits)]
    scaled = rng.standard_normal(n) * 10.0 ** rng.integers(-12, 22, n)
    edges = np.array(
        [
            0.0,
            -0.0,
            1.0,
            -1.0,
            3.0,
            1e16,
            -1e16,
            1e15,
            9999999999999998.0,
            2.0**53,
            1e-4,
            -1e-4,
            np.nextafter(1e-4, 0),
            1e-5,
            1.5e-7,
            5e-324,
            -5e-324,
            1.7976931348623157e308,
            0.1,
            1e22,
            textnum._SENTINEL * 0.5,
        ]
    )
    near = np.concatenate(
        [
            np.nextafter(1e-4, np.zeros(20)),
            np.nextafter(1e16, np.full(20, 1e20)),
            np.linspace(1e-6, 2e-4, 500),
            np.round(rng.standard_normal(500) * 1e4),
        ]
    )
    single = rng.standard_normal(n // 4).astype(np.float32).astype(np.float64)
    values = np.concatenate([random_bits, scaled, edges, near, single])
    rng.shuffle(values)
    return values


@pytest.mark.skipif(textnum._orjson is None, reason="orjson is not installed")
def test_orjson_spelling_equals_repr():
    values = _hostile_values()
    assert textnum.format_numbers(values) == _reference(values)
    assert textnum.format_joined(values, b" ") == b" ".join(_reference(values))


def test_without_orjson_the_bytes_are_the_same(monkeypatch):
    values = _hostile_values(20_000, seed=1)
    fast = textnum.format_numbers(values)
    monkeypatch.setattr(textnum, "_orjson", None)
    assert textnum.format_numbers(values) == fast == _reference(values)
    assert textnum.format_table(values[:3000].reshape(-1, 3), b" ", b"\n") == b"\n".join(
        b" ".join(row) for row in np.array(fast[:3000], dtype=object).reshape(-1, 3).tolist()
    )


def test_format_table_rows_and_columns():
    values = np.array([[1.0, -0.0, 2.5], [1e-5, 1e16, -3.0]])
    assert textnum.format_table(values, b" ", b"\n") == b"1 0 2.5\n1e-05 1e+16 -3"
    assert textnum.format_table(values.reshape(3, 2), b",", b";") == b"1,0;2.5,1e-05;1e+16,-3"


def test_sentinel_value_in_the_data_still_exact():
    values = np.array([textnum._SENTINEL, -textnum._SENTINEL, 1e-6, 2.0])
    assert textnum.format_numbers(values) == _reference(values)


def test_non_finite_values_fall_back_to_repr():
    assert textnum.format_numbers(np.array([np.nan, 1.0, np.inf])) == [b"nan", b"1", b"inf"]


@pytest.mark.skipif(textnum._orjson is None, reason="orjson is not installed")
def test_parse_joined_is_correctly_rounded():
    rng = np.random.default_rng(2)
    v = rng.standard_normal(20_000) * 10.0 ** rng.integers(-300, 300, 20_000)
    tokens = [b"%.25e" % x for x in v] + [b"%.17g" % x for x in v] + [b"%.6g" % x for x in v]
    tokens += [
        b"2.4703282292062327e-324",
        b"2.4703282292062328e-324",
        b"9007199254740993",
        b"123456789012345678901234567890",
        b"1e-400",
        b"1E5",
        b"-7",
    ]
    got = textnum.parse_joined(b",".join(tokens))
    assert got is not None
    assert got.tobytes() == np.array([float(t) for t in tokens]).tobytes()


@pytest.mark.parametrize(
    "text", [b"-0,1", b"1,-0", b"+1", b".5", b"2.", b"01", b"1,,2", b"1 2", b"1e999", b"nan", b"1,2]"]
)
def test_parse_joined_refuses_what_it_cannot_read_exactly(text):
    assert textnum.parse_joined(text) is None


def test_format_grid_puts_each_columns_separator():
    values = np.array([[1.0, 2.0, 3.0], [4.5, -0.0, 1e-7]])
    assert textnum.format_grid(values, [b" ", b"|", b"\n"]) == b"1 2|3\n4.5 0|1e-07"


class _OrjsonSpellingExponentsWithoutPlus:
    """orjson 3.10.0 as seen: ``1.2345678901234567e300`` where newer releases write ``e+300``."""

    OPT_SERIALIZE_NUMPY = 0

    @staticmethod
    def dumps(values, option=0):
        import orjson

        return orjson.dumps(values, option=orjson.OPT_SERIALIZE_NUMPY).replace(b"e+", b"e")


@pytest.mark.skipif(textnum._orjson is None, reason="orjson is not installed")
def test_an_orjson_that_spells_the_sentinel_otherwise_is_refused(monkeypatch):
    monkeypatch.setattr(textnum, "_orjson", _OrjsonSpellingExponentsWithoutPlus)
    assert not textnum._orjson_agrees()
    values = np.array([1e-6, 2.5, 1e300, 3e-5])
    assert textnum._bracketed(values.copy()) is None
    assert textnum.format_numbers(values) == _reference(values)
    assert textnum.format_joined(values, b" ") == b" ".join(_reference(values))
    assert textnum.format_table(values.reshape(2, 2), b" ", b"\n") == b"1e-06 2.5\n1e+300 3e-05"
