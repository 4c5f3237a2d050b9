"""The batch runner (rotcli.ops.run.batch): input order whatever the executor, cancellation, captured errors.

These are the contract other executors (the Dask executor) and both batches
on the one process pool (apply's, render's) rely on, tested with real worker
processes.
"""

import multiprocessing
import os
import pickle
import time
import warnings

import pytest

from rotcli.errors import CheckFailed, InputError, RotcliWarning
from rotcli.ops.run import batch


def _square(task):
    return task * task


def _slow_square(task):
    """Later tasks finish first, so completion order is the reverse of input order."""
    index, count = task
    time.sleep(0.05 * (count - index))
    return index * index


def _mark(task):
    folder, index = task
    open(os.path.join(folder, f"{index}.started"), "w").close()
    time.sleep(0.3)
    return index


_STARTS = []  # in a worker: how often the initializer ran there


def _start_worker(tag):
    _STARTS.append((tag, os.getpid()))


def _pid_and_starts(task):
    time.sleep(0.02)
    return os.getpid(), list(_STARTS)


def _late_failure(task):
    """Task 3 fails at once; the tasks before it finish later (completion order is not input order)."""
    if task == 3:
        raise ZeroDivisionError("task 3")
    time.sleep(0.4)
    return task


def _fails_on_odd(task):
    if task % 2:
        warnings.warn(f"task {task} is odd", RotcliWarning, stacklevel=2)
        raise InputError(f"task {task}: odd")
    return task


class ReversedExecutor:
    """A test executor that reports every result in reverse input order."""

    def run(self, fn, tasks):
        results = [(index, fn(task)) for index, task in enumerate(tasks)]
        yield from reversed(results)


@pytest.mark.parametrize(
    "executor",
    [batch.SerialExecutor(), ReversedExecutor(), batch.ProcessExecutor(jobs=3)],
    ids=["serial", "reversed", "processes"],
)
def test_results_come_in_input_order(executor):
    tasks = [(i, 6) for i in range(6)]
    assert list(batch.run_batch(_slow_square, tasks, executor=executor)) == [i * i for i in range(6)]


def test_many_small_tasks_travel_in_chunks_and_keep_their_order():
    tasks = list(range(103))  # 103 // (8 * 2) = 6 per chunk, the last one short
    results = list(batch.run_batch(_square, tasks, executor=batch.ProcessExecutor(jobs=2)))
    assert results == [i * i for i in range(103)]


def test_the_initializer_runs_once_in_each_worker_before_its_tasks():
    import functools

    executor = batch.ProcessExecutor(jobs=2, initializer=functools.partial(_start_worker, "gl"))
    results = list(batch.run_batch(_pid_and_starts, range(40), executor=executor))
    assert _STARTS == []  # not in this process
    workers = {pid for pid, _ in results}
    assert 1 <= len(workers) <= 2 and os.getpid() not in workers
    for pid, starts in results:
        assert starts == [("gl", pid)]  # once, in the process that ran the task, before it


def test_an_exception_comes_in_input_order_after_the_results_before_it():
    others = set(multiprocessing.active_children())
    seen = []
    with pytest.raises(ZeroDivisionError, match="task 3") as raised:
        for result in batch.run_batch(_late_failure, range(8), executor=batch.ProcessExecutor(jobs=2)):
            seen.append(result)
    assert seen == [0, 1, 2]  # as a serial run gives them, although task 3 failed first
    assert isinstance(raised.value.__cause__, batch.RemoteTraceback)
    assert "_late_failure" in str(raised.value.__cause__)  # the worker's traceback, for --debug
    assert set(multiprocessing.active_children()) - others == set()
    with pytest.raises(ZeroDivisionError):
        list(batch.run_batch(_late_failure, range(8)))  # serial: the same exception at the same place


def test_executor_for_picks_serial_for_one_job_or_one_task():
    assert isinstance(batch.executor_for(1, 10), batch.SerialExecutor)
    assert isinstance(batch.executor_for(4, 1), batch.SerialExecutor)
    pool = batch.executor_for(8, 3, initializer=print)
    assert isinstance(pool, batch.ProcessExecutor) and pool.jobs == 3 and pool.initializer is print


def test_closing_the_batch_cancels_pending_tasks_and_stops_the_workers(tmp_path):
    tasks = [(str(tmp_path), i) for i in range(20)]
    # processes other tests of this pytest worker left behind are not this executor's
    others = set(multiprocessing.active_children())
    results = batch.run_batch(_mark, tasks, executor=batch.ProcessExecutor(jobs=2))
    assert next(results) == 0
    results.close()
    started = len(list(tmp_path.glob("*.started")))
    assert started < 8, started  # two workers, a few tasks each at most, never all twenty
    assert set(multiprocessing.active_children()) - others == set()
    time.sleep(0.5)
    assert len(list(tmp_path.glob("*.started"))) == started  # nothing runs after close


def test_capture_turns_library_errors_and_warnings_into_a_picklable_outcome():
    results = list(batch.run_batch(lambda t: batch.capture(_fails_on_odd, t), [0, 1, 2]))
    assert [r.value for r in results] == [0, None, 2]
    assert [type(r.error) for r in results] == [type(None), InputError, type(None)]
    assert results[1].warnings == ["task 1 is odd"]
    error = CheckFailed("out.stl: check failed: positions: off")
    error.report = {"passed": False}
    outcome = pickle.loads(pickle.dumps(batch.Outcome(value=("record", None), error=error)))
    assert str(outcome.error) == str(error) and outcome.error.report == {"passed": False}


def test_a_bug_in_a_task_propagates():
    with pytest.raises(ZeroDivisionError):
        list(batch.run_batch(lambda t: batch.capture(lambda: 1 / t), [1, 0]))
