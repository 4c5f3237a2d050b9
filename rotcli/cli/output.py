"""Standard output for the commands: every write checked; number and JSON formatting.

Python's own ``sys.stdout`` can lose output silently: a large write to a file
that hits ``RLIMIT_FSIZE`` or a full disk returns a short count that
``BufferedWriter.write`` passes on without an error (Python ignores SIGXFSZ),
and click turns a closed pipe (EPIPE) into a quiet exit. :func:`checked_stdout`
puts a text stream over :class:`CheckedWriter` in ``sys.stdout`` instead, so
``click.echo``, help texts and mesh bytes written to ``sys.stdout.buffer`` all
go through one write loop that either writes every byte or raises
:class:`StdoutClosed` (the reader went away) or
:class:`~rotcli.errors.OutputError` (``-: cannot write: …``, exit 4).
"""

import contextlib
import errno
import io
import json
import os
import sys

import click

from rotcli.errors import OutputError

#: Bytes per ``write(2)``: small enough that a closed pipe is noticed early.
WRITE_CHUNK = 1 << 20


class StdoutClosed(Exception):
    """The reader of standard output went away (EPIPE).

    Not an :class:`OSError`, so that click's own EPIPE handling (a quiet
    ``sys.exit(1)``) never sees it; :func:`rotcli.cli.main` exits 141.
    """


class CheckedWriter(io.RawIOBase):
    """A raw stream over a file descriptor whose ``write`` writes everything or raises.

    After the first failure it discards further writes (the error is already
    on its way to the user), so that the flush at interpreter exit stays quiet.

    Parameters
    ----------
    fd : int
    """

    def __init__(self, fd):
        super().__init__()
        self.fd = fd
        self.failed = False

    def writable(self):
        return True

    def fileno(self):
        return self.fd

    def isatty(self):
        return os.isatty(self.fd)

    def write(self, data):
        view = memoryview(data).cast("B")
        total = len(view)
        if self.failed:
            return total
        try:
            while view:
                written = os.write(self.fd, view[:WRITE_CHUNK])
                if written <= 0:
                    raise OSError(errno.EIO, f"short write ({total - len(view)} of {total} bytes)")
                view = view[written:]
        except BrokenPipeError:
            self.failed = True
            raise StdoutClosed() from None
        except OSError as exc:
            self.failed = True
            raise OutputError(f"-: cannot write: {exc.strerror or exc}") from None
        return total


@contextlib.contextmanager
def checked_stdout():
    """Replace ``sys.stdout`` with a checked stream for the block (when it is a real file descriptor).

    The stream is flushed when the block ends normally, so a failure of the
    last write is reported too. In-process callers whose ``sys.stdout`` has no
    file descriptor (tests, notebooks) keep their stream.
    """
    original = sys.stdout
    try:
        fd = original.fileno()
        original.flush()
    except (AttributeError, OSError, ValueError):
        yield
        return
    raw = CheckedWriter(fd)
    stream = io.TextIOWrapper(
        io.BufferedWriter(raw),
        encoding=original.encoding,
        errors=original.errors,
        line_buffering=bool(original.line_buffering),
    )
    sys.stdout = stream
    try:
        yield
        stream.flush()
    except BaseException:
        if not raw.failed:  # what was printed before another error still goes out; that error wins
            with contextlib.suppress(StdoutClosed, OutputError):
                stream.flush()
        raise
    finally:
        raw.failed = True  # the stream is done: its flush at interpreter exit must stay quiet
        sys.stdout = original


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
