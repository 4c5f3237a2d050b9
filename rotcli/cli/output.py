"""Number and JSON formatting shared by the commands."""

import json

import click


def format_number(value, precision=None):
    """Format a float for text output.

    Parameters
    ----------
    value : float
    precision : int, optional
        Digits after the decimal point; ``None`` for the shortest text that
        round-trips (``repr``), with integral values written without ``.0``.

    Returns
    -------
    str
        Never ``-0``.
    """
    value = float(value) + 0.0
    if precision is not None:
        text = f"{round(value, precision) + 0.0:.{precision}f}"
        return text[1:] if text.startswith("-") and float(text) == 0.0 else text
    if value.is_integer() and abs(value) < 1e16:
        return str(int(value))
    return repr(value)


def format_readable(value):
    """A float for people: 10 significant digits, never ``-0``."""
    text = f"{float(value) + 0.0:.10g}"
    return "0" if text == "-0" else text


def echo_json(data):
    """Print ``data`` as one JSON document (full float precision) on stdout."""
    click.echo(json.dumps(data, ensure_ascii=False, allow_nan=False))
