"""Run one function over many tasks: serially, in the local process pool, or elsewhere.

This is rotcli's one process pool: ``apply`` and ``render`` batches (``--jobs``)
both run on :class:`ProcessExecutor`, the only place that starts worker
processes, makes them stop cleanly on a termination signal and collects their
results.

The pieces, each small and replaceable:

- a **task function**: a top-level (picklable) function of one task that does
  one file and returns a picklable result; :func:`capture` turns its library
  errors and warnings into an :class:`Outcome`, so one bad file never stops
  the others;
- an **executor**: an object with ``run(fn, tasks)``, a generator yielding
  ``(index, result)`` pairs *as tasks finish*, in any order; for a task that
  raised it may yield ``(index, TaskError(exc))`` instead of raising at once.
  Closing the generator (or an exception thrown into it, e.g.
  :class:`rotcli.interrupt.Interrupted`) must cancel pending work and stop
  running work before it returns. :class:`SerialExecutor` and
  :class:`ProcessExecutor` are the local ones; a Dask executor is
  ``client.map(fn, tasks, pure=False)`` + ``distributed.as_completed`` with
  ``client.cancel`` in its ``finally``;
- :func:`run_batch`, which yields the results **in input order** whatever the
  executor's order, and raises a task's exception when its turn comes, so
  output (``--json`` lines, messages, pictures drawn before a failure) is
  the same for every executor.

Interface contract (stable; other executors rely on it)::

    for result in run_batch(fn, tasks, executor=ProcessExecutor(jobs=4)):
        ...

Workers: ``min(jobs, tasks)`` processes, forked on Linux (they start at once,
without re-importing rotcli; spawned elsewhere). ``initializer`` (picklable:
a top-level function, or a :func:`functools.partial` of one) runs once in
each worker before its first task and sets up per-process state, such as a
render batch's OpenGL renderer (:func:`rotcli.ops.render.offscreen.start_worker`:
one per worker process, never threads). Many small tasks travel in chunks
(about eight per worker), few go one by one.

Cancellation and signals: the parent process turns a termination signal into
:class:`rotcli.interrupt.Interrupted` (:func:`rotcli.interrupt.raising_on_signals`,
which ``rotcli.cli.main`` holds for every command). A worker of
:class:`ProcessExecutor` turns SIGTERM, SIGINT, SIGHUP and SIGQUIT into
:class:`rotcli.interrupt.Interrupted` while a task runs (its atomic writes
remove their temporaries) and then exits with 128 + N; between tasks it exits
at once. On cancellation the parent drops the pending tasks, sends SIGTERM to
the workers and waits for them, so every destination is old or complete-new
when :func:`run_batch` returns or raises.
"""

import os
import sys
import traceback
import warnings
from dataclasses import dataclass, field

from rotcli.errors import RotcliError, RotcliWarning

#: Seconds a cancelled worker gets to clean up after SIGTERM before SIGKILL.
STOP_GRACE = 5.0


@dataclass
class Outcome:
    """The picklable result of one task run through :func:`capture`.

    Attributes
    ----------
    value : object
        What the function returned (``None`` after an error, unless the
        error carries a partial result, see ``error``).
    error : RotcliError or None
        The library error the function raised.
    warnings : list of str
        The :class:`~rotcli.errors.RotcliWarning` messages it emitted.
    """

    value: object = None
    error: RotcliError | None = None
    warnings: list = field(default_factory=list)


def capture(fn, *args, **kwargs):
    """Call ``fn(*args, **kwargs)``, catching library errors and warnings into an :class:`Outcome`.

    Other exceptions (bugs) propagate, as do :class:`KeyboardInterrupt` and
    :class:`rotcli.interrupt.Interrupted`.
    """
    outcome = Outcome()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RotcliWarning)
        try:
            outcome.value = fn(*args, **kwargs)
        except RotcliError as exc:
            outcome.error = exc
    outcome.warnings = [str(w.message) for w in caught if issubclass(w.category, RotcliWarning)]
    return outcome


class TaskError:
    """A task's exception on its way to :func:`run_batch`, which raises it in the task's turn (picklable).

    Parameters
    ----------
    error : BaseException
    trace : str
        The traceback as text where the task ran (another process), or ``""``.
    """

    def __init__(self, error, trace=""):
        self.error = error
        self.trace = trace

    def reraise(self):
        """Raise :attr:`error`, with the worker's traceback as its cause when there is one."""
        if self.trace:
            raise self.error from RemoteTraceback(self.trace)
        raise self.error


class RemoteTraceback(Exception):
    """Where a task's exception was raised in a worker process (its ``__cause__``, shown with ``--debug``)."""

    def __str__(self):
        return f'\n"""\n{self.args[0]}"""'


def run_batch(fn, tasks, *, executor=None):
    """Yield ``fn(task)`` for every task, in input order.

    Parameters
    ----------
    fn : callable
        A top-level function of one task (picklable for process and remote executors).
    tasks : sequence
        The tasks (picklable for process and remote executors).
    executor : object, optional
        With ``run(fn, tasks)`` as described in the module docstring; default
        :class:`SerialExecutor`.

    Yields
    ------
    object
        Each task's result, as soon as it and every task before it are done.
        Closing this generator early cancels the remaining tasks.

    Raises
    ------
    Exception
        What a task raised (a bug, or an error the task function lets through),
        once the results of every task before it have been yielded; the
        remaining tasks are then cancelled.
    """
    tasks = list(tasks)
    executor = executor if executor is not None else SerialExecutor()
    waiting = {}
    next_index = 0
    results = executor.run(fn, tasks)
    try:
        for index, finished in results:
            waiting[index] = finished
            while next_index in waiting:
                result = waiting.pop(next_index)
                if isinstance(result, TaskError):
                    result.reraise()
                yield result
                next_index += 1
    finally:
        results.close()
    if next_index != len(tasks):
        raise RuntimeError(f"the executor returned {next_index} of {len(tasks)} results")


def executor_for(jobs, count, *, initializer=None):
    """The local executor for ``--jobs``: serial for one job or one task, else the process pool.

    Parameters
    ----------
    jobs : int
    count : int
        How many tasks the batch has.
    initializer : callable, optional
        For the pool: run once in each worker (:class:`ProcessExecutor`). A
        serial batch runs in this process, which needs no set-up of its own.
    """
    if jobs > 1 and count > 1:
        return ProcessExecutor(jobs=min(jobs, count), initializer=initializer)
    return SerialExecutor()


class SerialExecutor:
    """Run the tasks one after the other in this process."""

    def run(self, fn, tasks):
        for index, task in enumerate(tasks):
            yield index, fn(task)


class ProcessExecutor:
    """Run the tasks in a pool of worker processes on this machine.

    Parameters
    ----------
    jobs : int
        Number of worker processes.
    initializer : callable, optional
        Called with no arguments once in each worker, after its signal
        handlers are set and before its first task (picklable: a top-level
        function or a :func:`functools.partial` of one).
    """

    def __init__(self, jobs, initializer=None):
        self.jobs = jobs
        self.initializer = initializer

    def run(self, fn, tasks):
        import concurrent.futures
        import multiprocessing

        # fork: workers start at once, without re-importing rotcli (spawn elsewhere)
        context = multiprocessing.get_context("fork" if sys.platform.startswith("linux") else "spawn")
        before = set(multiprocessing.active_children())
        pool = concurrent.futures.ProcessPoolExecutor(
            max_workers=self.jobs, mp_context=context, initializer=_worker_started, initargs=(self.initializer,)
        )
        futures = {}
        # many small tasks travel in chunks: one round trip per task was a sixth of a
        # 200-file batch (--jobs 2 1.12x -> 1.3x); few tasks go one by one, so a
        # cancelled batch stops within one task
        size = max(1, len(tasks) // (8 * self.jobs))
        try:
            futures = {
                pool.submit(_in_worker_chunk, fn, tasks[first : first + size]): first
                for first in range(0, len(tasks), size)
            }
            for future in concurrent.futures.as_completed(futures):
                for offset, result in enumerate(future.result()):
                    yield futures[future] + offset, result
            pool.shutdown(wait=True)
        finally:
            cancelled = any(not future.done() for future in futures)
            if cancelled:
                pool.shutdown(wait=False, cancel_futures=True)
                _stop(set(multiprocessing.active_children()) - before)
            pool.shutdown(wait=True)
            if cancelled:
                # the pool's manager thread reaps the workers stopped above too: a process can
                # look alive here for a moment after it ended; none may outlive the batch
                _reap(before)


# --------------------------------------------------------------------------- inside a worker process

_running = False  # a task is running in this worker (its temporaries need the unwinding)


def _worker_started(initializer=None):
    import signal

    from rotcli.interrupt import SIGNALS

    for number in SIGNALS:
        signal.signal(number, _worker_signal)
    if initializer is not None:
        initializer()


def _worker_signal(signum, frame):
    import signal

    from rotcli.interrupt import SIGNALS, Interrupted, ignore

    for number in SIGNALS:
        # a Python no-op, not SIG_IGN: a signal already pending would make Python print a traceback
        signal.signal(number, ignore)
    if not _running:
        os._exit(128 + signum)
    raise Interrupted(signum)


def _in_worker(fn, task):
    """Run one task in a worker; after a termination signal, clean up and end the process."""
    global _running  # noqa: PLW0603 - one flag per worker process, read by its signal handler
    from rotcli.atomic import remove_temporaries
    from rotcli.interrupt import Interrupted

    _running = True
    try:
        return fn(task)
    except Interrupted as exc:
        remove_temporaries()
        os._exit(exc.exit_code)
    finally:
        _running = False


def _in_worker_chunk(fn, chunk):
    """:func:`_in_worker` for each task of ``chunk``, in order; the list of results.

    A task that raises ends the chunk: its :class:`TaskError` is the last item,
    so the results before it still reach the parent.
    """
    results = []
    for task in chunk:
        try:
            results.append(_in_worker(fn, task))
        except Exception as exc:
            results.append(TaskError(exc, traceback.format_exc()))
            break
    return results


def _reap(before):
    """Wait until every child process started since ``before`` has ended; stop stragglers."""
    import multiprocessing
    import time

    deadline = time.monotonic() + STOP_GRACE
    while (left := set(multiprocessing.active_children()) - before) and time.monotonic() < deadline:
        time.sleep(0.01)
    _stop(left)


def _stop(processes):
    """SIGTERM the workers (they remove their temporaries and exit), then wait; SIGKILL stragglers."""
    import time

    for process in processes:
        process.terminate()
    deadline = time.monotonic() + STOP_GRACE
    for process in processes:
        process.join(max(0.0, deadline - time.monotonic()))
        if process.is_alive():
            process.kill()
            process.join()
