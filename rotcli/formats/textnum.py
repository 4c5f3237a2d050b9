"""Decimal numbers in text mesh formats (OBJ, ASCII STL): bulk parsing and shortest round-trip output.

Output is Python's ``repr`` of each float64 (the shortest text that reads
back as the same value), with integral values written without ``.0`` and
``-0`` written as ``0``. When the optional ``orjson`` package is installed its
C formatter writes the numbers (about 20 times faster than ``repr``); its
shortest digits are the same as ``repr``'s, and the one way its text differs
(magnitudes below ``1e-4``, which ``repr`` writes with an exponent such as
``1e-05`` and orjson as ``0.00001`` or ``1e-5``) is rewritten with ``repr``
for those values only, so the bytes are the same with or without it.
"""

import types

import numpy as np

_orjson: types.ModuleType | None
try:
    import orjson as _orjson
except ImportError:  # optional: the repr path writes the same bytes, only slower
    _orjson = None

#: A decimal number as OBJ and ASCII STL writers produce it (no nan/inf, no hex).
NUMBER = rb"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?"


def parse_numbers(fields):
    """Parse number fields that already matched :data:`NUMBER`.

    Parameters
    ----------
    fields : list of bytes

    Returns
    -------
    ndarray, shape (len(fields),), float64
    """
    if not fields:
        return np.zeros(0)
    return np.array(b" ".join(fields).split(), dtype=np.float64)


def format_numbers(values):
    """Shortest round-trip text of each float64 value, integral ones without ``.0``.

    Parameters
    ----------
    values : ndarray, float64, any shape
        Finite values.

    Returns
    -------
    list of bytes
        One entry per value in C order; ``-0.0`` is written ``0``, ``3.0`` as ``3``.
    """
    flat = np.asarray(values, dtype=np.float64).ravel() + 0.0  # + 0.0 turns -0.0 into 0.0
    if flat.size == 0:
        return []
    text = _bracketed(flat)
    if text is None:
        return _repr_joined(flat, b",").split(b",")
    tokens = text.split(b",")
    tokens[0] = tokens[0][1:]
    tokens[-1] = tokens[-1][:-1]
    return tokens


def format_joined(values, separator=b","):
    """The numbers of :func:`format_numbers` joined by ``separator``, as one bytes object.

    Parameters
    ----------
    values : ndarray, float64, any shape
        Finite values (C order).
    separator : bytes
        Not a character of a number (not a digit, ``.``, ``e``, ``+``, ``-``).

    Returns
    -------
    bytes
        ``separator.join(format_numbers(values))``, without building one
        object per number.
    """
    flat = np.asarray(values, dtype=np.float64).ravel() + 0.0
    if flat.size == 0:
        return b""
    text = _bracketed(flat)
    if text is None:
        return _repr_joined(flat, separator)
    text = text[1:-1]
    return text if separator == b"," else text.replace(b",", separator)


def format_table(values, column=b" ", row=b"\n"):
    """Rows of numbers as :func:`format_numbers` writes them, as one bytes object.

    Parameters
    ----------
    values : ndarray, shape (m, k), float64
        Finite values, ``m >= 1``.
    column, row : bytes
        One byte each: between the numbers of a row, and between rows (none
        after the last row).

    Returns
    -------
    bytes
    """
    columns = np.asarray(values).shape[1]
    return format_grid(values, [column] * (columns - 1) + [row])


def format_grid(values, after):
    """Like :func:`format_table` with a separator byte of its own after each column.

    Parameters
    ----------
    values : ndarray, shape (m, k), float64
        Finite values, ``m >= 1``.
    after : list of k bytes
        One byte each: ``after[j]`` follows every number of column ``j`` except
        the very last number (``after[-1]`` separates the rows).

    Returns
    -------
    bytes
    """
    values = np.asarray(values, dtype=np.float64)
    flat = values.ravel() + 0.0
    text = _bracketed(flat)
    if text is None:
        text = b"[" + _repr_joined(flat, b",") + b"]"
    raw = np.frombuffer(text, dtype=np.uint8)[1:-1].copy()
    commas = np.flatnonzero(raw == ord(","))
    for j, byte in enumerate(after):
        if byte != b",":
            raw[commas[j :: len(after)]] = ord(byte)
    return raw.tobytes()


def _repr_joined(flat, separator):
    """The slow, reference spelling: ``repr`` of each value (``flat`` has no ``-0.0``)."""
    # repr of the whole list formats every float in C; an integral float's repr
    # is the only one that ends in ".0" (large ones use exponents without it).
    text = repr(flat.tolist())[1:-1] + ", "
    return text.replace(".0, ", ", ")[:-2].encode("ascii").replace(b", ", separator)


#: ``repr`` writes nonzero magnitudes below this with an exponent; orjson does not always.
_SMALL = 1e-4
#: Stands in for the values below :data:`_SMALL` while orjson writes the rest.
_SENTINEL = 1.2345678901234567e300
_SENTINEL_TEXT = b"1.2345678901234567e+300"
#: Values whose spelling depends on formatting choices (exponent thresholds and
#: padding, integral values, halfway digits), checked once against ``repr``.
_PROBES = (
    1.0,
    3.0,
    -7.0,
    0.1,
    0.5,
    2.5e-3,
    1e-4,
    9.999999999999999e-05,
    1e-05,
    1.5e-07,
    5e-324,
    1e15,
    9999999999999998.0,
    1e16,
    1.2345678901234568e17,
    1e22,
    1.7976931348623157e308,
    123.456,
    2.0**53,
    0.3,
    2.675,
    1e-320,
    -1.2345e-300,
    100.0,
)


def _orjson_agrees():
    """Whether this orjson spells the probe values as ``repr`` does (else it is not used)."""
    flat = np.array(_PROBES)
    text = _bracketed(flat.copy())
    return text is not None and text[1:-1] == _repr_joined(flat, b",")


def _bracketed(flat):
    """``b"[n0,n1,...]"`` spelled as :func:`_repr_joined` spells them, or ``None`` without orjson.

    Parameters
    ----------
    flat : ndarray, shape (n,), float64
        ``n >= 1``, no ``-0.0``; modified where values are below :data:`_SMALL`.
    """
    if _orjson is None or not np.isfinite(flat).all() or np.any(np.abs(flat) == _SENTINEL):
        return None
    small = np.flatnonzero((flat != 0) & (np.abs(flat) < _SMALL))
    if small.size:
        originals = flat[small]
        respelled = [repr(v).encode("ascii") for v in originals.tolist()]
        flat[small] = _SENTINEL
    text = _orjson.dumps(flat, option=_orjson.OPT_SERIALIZE_NUMPY).replace(b".0,", b",")
    if text.endswith(b".0]"):
        text = text[:-3] + b"]"
    if small.size:
        # only a +-_SENTINEL token contains this text, and no value was +-_SENTINEL
        pieces = text.split(_SENTINEL_TEXT)
        if len(pieces) != small.size + 1:
            flat[small] = originals  # callers fall back to repr on these values
            return None  # this orjson spells the sentinel otherwise (3.10.0-3.11.6 write e300, not e+300)
        merged = [b""] * (2 * len(pieces) - 1)
        merged[0::2] = pieces
        merged[1::2] = respelled
        text = b"".join(merged)
    return text


def parse_joined(text):
    """Parse comma-separated numbers in JSON number syntax with orjson's C parser.

    Parameters
    ----------
    text : bytes
        ``b"n,n,...,n"``: JSON numbers (``-1.5``, ``2e-3``; not ``+1``,
        ``.5``, ``2.`` or ``01``, which :data:`NUMBER` also allows).

    Returns
    -------
    ndarray, shape (k,), float64, or None
        The values (correctly rounded, as ``float()`` reads them); ``None``
        without orjson, for text that is not such a list, or when a token is
        ``-0`` (orjson reads it as the integer 0, losing the sign). Callers
        then take their general path.
    """
    if _orjson is None or b"-0," in text or text.endswith(b"-0"):
        return None
    try:
        values = _orjson.loads(b"[" + text + b"]")
        return np.array(values, dtype=np.float64)
    except (ValueError, TypeError, OverflowError):
        return None


if _orjson is not None and not _orjson_agrees():
    _orjson = None
