"""Decimal numbers in text mesh formats (OBJ, ASCII STL): bulk parsing and shortest round-trip output."""

import numpy as np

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
    # repr of the whole list formats every float in C; an integral float's repr
    # is the only one that ends in ".0" (large ones use exponents without it).
    text = repr(flat.tolist())[1:-1] + ", "
    return text.replace(".0, ", ", ").encode("ascii").split(b", ")[:-1]
