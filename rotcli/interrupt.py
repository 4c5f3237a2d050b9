"""Termination signals as an exception, so that ``with`` blocks clean up.

A process that runs :func:`raising_on_signals` turns the first SIGINT,
SIGTERM, SIGHUP or SIGQUIT into :class:`Interrupted`, raised in the main
thread wherever it is. The exception unwinds every ``with`` block (an atomic
write removes its temporary file) up to the caller, which exits with
:attr:`Interrupted.exit_code` (128 + N, the shell's convention). Later signals
are only recorded, so that the clean-up itself is never interrupted; SIGKILL
cannot be caught, and is the one way a ``.rotcli-*.tmp`` file can remain.

:class:`Interrupted` derives from :class:`BaseException`, like
:class:`KeyboardInterrupt`, so ``except Exception`` never swallows it.
"""

import contextlib
import signal
import threading

#: The catchable termination signals (SIGPIPE is reported as a closed output instead).
SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT") if hasattr(signal, name))


class Interrupted(BaseException):
    """A termination signal arrived.

    Parameters
    ----------
    signum : int
        The signal's number.
    """

    def __init__(self, signum):
        super().__init__(signum)
        self.signum = signum

    @property
    def exit_code(self):
        """128 + the signal's number."""
        return 128 + self.signum

    @property
    def name(self):
        """The signal's name, e.g. ``SIGTERM``."""
        return signal.Signals(self.signum).name

    def __str__(self):
        return f"interrupted by {self.name}"


def _raise_once(signum, frame):
    for other in SIGNALS:  # from here on, clean-up runs to its end
        signal.signal(other, ignore)
    raise Interrupted(signum)


def ignore(signum, frame):
    """A handler that does nothing (unlike ``SIG_IGN``, safe for a signal that is already pending)."""


@contextlib.contextmanager
def raising_on_signals(handler=_raise_once):
    """Turn termination signals into :class:`Interrupted` inside the block.

    Outside the main thread (where Python cannot set handlers) the block runs
    unchanged. The previous handlers are restored on exit.

    Parameters
    ----------
    handler : callable, optional
        ``handler(signum, frame)``; the default raises :class:`Interrupted`
        once and ignores later signals.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {number: signal.signal(number, handler) for number in SIGNALS}
    try:
        yield
    finally:
        for number, old in previous.items():
            signal.signal(number, old)


@contextlib.contextmanager
def deferred():
    """Hold termination signals back for the block (a few system calls that must not be split).

    A signal that arrives meanwhile is delivered, and its handler runs, when
    the block ends. Outside the main thread the block runs unchanged.
    """
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "pthread_sigmask"):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
