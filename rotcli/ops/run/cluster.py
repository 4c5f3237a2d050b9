"""Batches on a Dask distributed cluster: ``--scheduler ADDRESS``.

:class:`DaskExecutor` is one more executor of the batch runner
(:mod:`rotcli.ops.run.batch`): ``run(fn, tasks)`` sends the tasks in chunks
(about eight per worker thread, :func:`chunk_size`), each chunk one Dask task
(``client.map(..., pure=False)``: the default ``pure=True`` would merge and
cache "identical" calls, wrong for functions that write files), keeps a
reference to every future (Dask forgets work nothing refers to) and yields
``(index, result)`` pairs as they finish (``distributed.as_completed``); the
runner puts them back in input order. Closing the generator cancels what has
not run yet.

What a cluster run relies on, and what it keeps:

- **Shared paths.** Workers read the inputs and write the outputs themselves,
  so every path must mean the same file on every worker (a shared filesystem
  mounted at the same place). A task runs in the submitting process's working
  directory (:func:`run_in_directory`), so relative paths, records and
  messages are exactly those of a local run.
- **Identical bytes.** The task is the same function a local batch runs.
- **Lost workers.** When a worker dies, the scheduler reruns its tasks on
  another one; each output is written through a temporary file and renamed
  (:mod:`rotcli.atomic`), so a destination is always old or complete, and a
  task that runs twice writes the same bytes twice. A worker SIGKILLed
  while writing leaves a ``.rotcli-<batch>-<task>-*.tmp`` file; the rerun of
  that task removes it (:class:`rotcli.atomic.task_attempt`).
- **Worker memory.** Dask's workers start with ``MALLOC_TRIM_THRESHOLD_``
  set, which made a rotation cost 1.7x its CPU time in a ``--jobs`` worker;
  a chunk runs with roomier allocator thresholds and gives the memory back
  when it ends (:mod:`rotcli.ops.run.allocator`).
- **Bounded connection.** :func:`connect` gives up after ``timeout`` seconds
  with an :class:`~rotcli.errors.OutputError` (exit 4, an environment error).

``distributed`` is an optional dependency (the ``dask`` extra; rotcli is not
on PyPI, so :data:`EXTRA` says how to install it from a checkout or a wheel),
imported only here and only when a scheduler is asked for.
"""

import asyncio
import os
import threading

from rotcli import __version__
from rotcli.errors import OutputError, UsageError

#: What to install for ``--scheduler`` (rotcli is not on PyPI: 'rotcli[dask]' would find nothing).
EXTRA = (
    f"install the dask extra: pip install '.[dask]' in a rotcli checkout, "
    f"or pip install 'rotcli-{__version__}-py3-none-any.whl[dask]' from a wheel"
)
#: Default ``--scheduler-timeout``: seconds to reach the scheduler before exit 4.
DEFAULT_TIMEOUT = 5.0
#: ``--scheduler auto`` reads this Dask setting (environment: ``DASK_SCHEDULER_ADDRESS``).
AUTO = "auto"


def import_distributed():
    """Import :mod:`distributed`, or explain how to get it.

    Raises
    ------
    UsageError
        The optional Dask packages are not installed.
    """
    try:
        import distributed
    except ImportError as exc:
        raise UsageError(f"--scheduler needs Dask distributed, which is not installed ({exc}): {EXTRA}") from None
    return distributed


def scheduler_address(option):
    """The address ``--scheduler`` names.

    Parameters
    ----------
    option : str
        ``tcp://HOST:PORT`` (any address Dask accepts), or ``auto`` for Dask's
        own ``scheduler-address`` setting, which the ``DASK_SCHEDULER_ADDRESS``
        environment variable or a Dask config file sets.

    Raises
    ------
    UsageError
        ``auto`` with no address configured, or an empty address; the Dask
        packages missing.
    """
    import_distributed()
    text = option.strip()
    if text.lower() != AUTO:
        if not text:
            raise UsageError("--scheduler: give the scheduler's address, e.g. tcp://HOST:8786, or auto")
        return text
    import dask.config

    address = dask.config.get("scheduler-address", None)
    if not address:
        raise UsageError(
            "--scheduler auto: Dask has no scheduler address configured "
            "(set DASK_SCHEDULER_ADDRESS=tcp://HOST:8786 or scheduler-address in Dask's config)"
        )
    return str(address)


def connect(address, timeout=DEFAULT_TIMEOUT):
    """A :class:`distributed.Client` of the scheduler at ``address``, within ``timeout`` seconds.

    Raises
    ------
    OutputError
        The scheduler cannot be reached (or does not answer) in time.
    UsageError
        The Dask packages are missing.
    """
    distributed = import_distributed()
    try:
        # Client(timeout=...) bounds the TCP connect but not the handshake: a server that accepts
        # and never answers would hang it forever. Ask the scheduler who it is first, within the deadline.
        asyncio.run(asyncio.wait_for(_identity(address, timeout), timeout))
        return distributed.Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, asyncio.TimeoutError) as exc:
        raise OutputError(
            f"cannot reach the Dask scheduler at {address} within {timeout:g} s: {_one_line(exc)}"
        ) from None
    except ValueError as exc:  # an address Dask cannot parse
        raise UsageError(f"--scheduler {address}: {_one_line(exc)}") from None


async def _identity(address, timeout):
    """The scheduler's answer to ``identity`` (raises ``OSError`` when nobody answers like a scheduler)."""
    from distributed.comm import connect as open_comm

    comm = await open_comm(address, timeout=timeout)
    try:
        await comm.write({"op": "identity", "reply": True})
        answer = await comm.read()
    finally:
        comm.abort()
    if not isinstance(answer, dict) or answer.get("type") != "Scheduler":
        raise OSError(f"{address} answered, but not as a Dask scheduler")
    return answer


def cluster_executor(option, timeout=DEFAULT_TIMEOUT, *, jobs=1):
    """The executor of ``--scheduler OPTION`` (:func:`scheduler_address`) for a command that also has ``--jobs``.

    Raises
    ------
    UsageError
        ``--jobs`` above 1 as well (a local pool and a cluster exclude each
        other), or what :func:`scheduler_address` refuses.
    """
    if jobs > 1:
        raise UsageError("--jobs runs a local pool and --scheduler a cluster: give one of them")
    return DaskExecutor(scheduler_address(option), timeout)


class DaskExecutor:
    """Run a batch's tasks on a Dask cluster (see the module docstring).

    Parameters
    ----------
    address : str
        The scheduler's address (:func:`scheduler_address`).
    timeout : float
        Seconds to reach the scheduler.
    """

    def __init__(self, address, timeout=DEFAULT_TIMEOUT):
        self.address = address
        self.timeout = timeout

    def run(self, fn, tasks):
        """Yield ``(index, fn(task))`` for every task as the cluster finishes them."""
        import functools
        import pickle

        distributed = import_distributed()
        client = connect(self.address, self.timeout)
        futures = []
        try:
            # tasks and results travel as pickled bytes: Dask ships bytes as they are, while it walks
            # tuples, dicts and arrays object by object (measured 1-3 ms a task on 2 busy cores)
            # many small tasks travel in chunks, as in the local pool: one Dask task per file cost
            # about 10 ms of scheduling each (400 files of 1 MB: --jobs 2 1.82 s, the cluster 6.14 s)
            size = chunk_size(len(tasks), sum(client.nthreads().values()))
            firsts = range(0, len(tasks), size)
            task_fn = functools.partial(run_pickled, os.getcwd(), fn, os.urandom(4).hex())
            chunks = [pickle.dumps((first, tasks[first : first + size]), protocol=5) for first in firsts]
            futures = client.map(task_fn, chunks, pure=False)
            index_of = {future.key: first for first, future in zip(firsts, futures, strict=True)}
            # with_results: results are gathered in batches in the background, not one round trip each
            finished = distributed.as_completed(futures, loop=client.loop, with_results=True, raise_errors=False)
            for future, result in finished:
                index = index_of[future.key]
                if future.status != "finished":
                    try:
                        future.result()
                    except (distributed.KilledWorker, distributed.client.FutureCancelledError, OSError) as exc:
                        last = min(index + size, len(tasks))
                        which = f"task {last}" if last == index + 1 else f"tasks {index + 1}-{last}"
                        raise OutputError(
                            f"the Dask cluster at {self.address} lost {which} of "
                            f"{len(tasks)}: {type(exc).__name__}: {_one_line(exc)}"
                        ) from None
                for offset, item in enumerate(pickle.loads(result)):
                    yield index + offset, item
        finally:
            pending = [future for future in futures if not future.done()]
            if pending:
                client.cancel(pending)
            client.close()


def chunk_size(count, workers):
    """Tasks per Dask task: about eight chunks per worker thread (as :class:`~rotcli.ops.run.batch.ProcessExecutor`).

    Parameters
    ----------
    count : int
        Tasks in the batch.
    workers : int
        Worker threads of the cluster now (0 while none has joined: counted as 1).
    """
    return max(1, count // (8 * max(1, workers)))


#: One rotcli task at a time per worker process: the working directory is process-wide.
_DIRECTORY_LOCK = threading.Lock()


def run_pickled(cwd, fn, batch, blob):
    """On a worker: unpickle a chunk of tasks, :func:`run_in_directory` each in order, pickle the list of results.

    Parameters
    ----------
    cwd : str
        The submitting process's working directory.
    fn : callable
        The task function.
    batch : str
        Names the batch (:class:`rotcli.atomic.task_attempt`).
    blob : bytes
        The pickled ``(index of the first task, list of tasks)``.

    A task that raises ends the chunk with its :class:`~rotcli.ops.run.batch.TaskError`
    (the batch runner raises it in its turn), so the results before it still arrive.
    """
    import pickle
    import traceback

    from rotcli.ops.run.allocator import roomy_allocator
    from rotcli.ops.run.batch import TaskError

    first, tasks = pickle.loads(blob)
    results = []
    with roomy_allocator():
        for index, task in enumerate(tasks, first):
            try:
                results.append(run_in_directory(cwd, fn, task, attempt=(batch, index)))
            except Exception as exc:
                results.append(TaskError(exc, traceback.format_exc()))
                break
    return pickle.dumps(results, protocol=5)


def run_in_directory(cwd, fn, task, *, attempt=None):
    """Run ``fn(task)`` on a worker in the submitting process's working directory.

    Paths in the task then mean what they meant where the batch was started
    (given a shared filesystem mounted at the same place); the worker's own
    directory is restored afterwards. Where ``cwd`` does not exist on the
    worker, the task runs where the worker is (absolute paths still work).

    Parameters
    ----------
    cwd : str
    fn : callable
    task : object
    attempt : tuple of (str, int), optional
        ``(batch, task index)``: the task's temporaries are named after them
        (:class:`rotcli.atomic.task_attempt`).
    """
    from contextlib import nullcontext

    from rotcli.atomic import task_attempt

    with _DIRECTORY_LOCK, task_attempt(*attempt) if attempt else nullcontext():
        before = os.getcwd()
        try:
            os.chdir(cwd)
        except OSError:
            return fn(task)
        try:
            return fn(task)
        finally:
            os.chdir(before)


def _one_line(exc):
    text = " ".join(str(exc).split())
    if not text and isinstance(exc, (TimeoutError, asyncio.TimeoutError)):
        return "no answer"
    return text or type(exc).__name__
