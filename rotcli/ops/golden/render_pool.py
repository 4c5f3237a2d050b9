"""Run a render batch serially or in worker processes, and stop it cleanly on a signal.

:func:`run_tasks` calls :func:`rotcli.ops.golden.render_batch.render_file` for each
task and yields its records in input order. With ``jobs > 1`` each worker is
a process with its own OpenGL context (pyrender contexts are per thread, so
never threads). On SIGINT, SIGTERM, SIGHUP or SIGQUIT pending work is
dropped at once, the workers are terminated (each removes the temporary file
it was writing: pictures are written atomically, so a destination is either
old or complete) and :class:`Interrupted` is raised, carrying the signal;
the CLI exits 128+N.

This is the render side's own small pool loop; it has one entry point so a
project-wide batch runner can replace it.
"""

import signal
import sys
from contextlib import contextmanager

#: Signals that stop a batch (SIGKILL cannot be caught).
STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT")
                     if hasattr(signal, name))


class Interrupted(BaseException):
    """A stop signal arrived; ``signum`` says which. A BaseException so that no ``except Exception`` swallows it."""

    def __init__(self, signum):
        super().__init__(f"interrupted by {signal.Signals(signum).name}")
        self.signum = signum


def run_tasks(tasks, settings, jobs=1, executor=None):
    """Yield the records of every task (``list`` per task), in input order.

    Parameters
    ----------
    tasks : list of rotcli.ops.golden.render_batch.FileTask
    settings : rotcli.ops.golden.render_batch.RenderSettings
    jobs : int
        Worker processes; 1 renders in this process with its shared renderer.
    executor : object, optional
        An executor of :mod:`rotcli.ops.run.batch` (``--scheduler``: a Dask
        cluster whose worker processes each hold their own OpenGL context);
        ``jobs`` is then unused.

    Raises
    ------
    Interrupted
        A stop signal arrived (after the workers were stopped).
    RenderEnvironmentError
        No OpenGL context.
    """
    from rotcli.ops.golden.render_batch import render_file

    with _signals_raise():
        if executor is not None:
            from rotcli.ops.run.batch import run_batch

            yield from run_batch(_render_file_star, [(task, settings) for task in tasks], executor=executor)
            return
        if jobs <= 1 or len(tasks) <= 1:
            for task in tasks:
                yield render_file(task, settings)
            return
        import multiprocessing

        # fork: the parent has not created an OpenGL context (only planned the batch), so each
        # worker starts without one and creates its own; it also skips re-importing rotcli.
        method = "fork" if sys.platform.startswith("linux") else "spawn"
        pool = multiprocessing.get_context(method).Pool(min(jobs, len(tasks)), initializer=_worker_start)
        try:
            arguments = [(task, settings) for task in tasks]
            yield from pool.imap(_render_file_star, arguments, chunksize=1)
            pool.close()
        except BaseException:
            pool.terminate()  # SIGTERM to every worker: each cleans up and exits within a frame
            raise
        finally:
            pool.join()


def _render_file_star(arguments):
    from rotcli.ops.golden.render_batch import render_file

    return render_file(*arguments)


def _worker_start():
    """In each worker: the parent alone decides on Ctrl-C; SIGTERM unwinds (removing temporaries) and exits."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for signum in STOP_SIGNALS:
        if signum != signal.SIGINT:
            signal.signal(signum, _exit_on_signal)


def _exit_on_signal(signum, _frame):
    raise SystemExit(128 + signum)


@contextmanager
def _signals_raise():
    """While the batch runs, every stop signal raises :class:`Interrupted` in the main thread."""
    def handler(signum, _frame):
        raise Interrupted(signum)

    previous = {}
    try:
        for signum in STOP_SIGNALS:
            try:
                previous[signum] = signal.signal(signum, handler)
            except (ValueError, OSError):  # not the main thread, or not allowed here
                pass
        try:
            yield
        except KeyboardInterrupt:
            raise Interrupted(signal.SIGINT) from None
    finally:
        for signum, old in previous.items():
            signal.signal(signum, old)
