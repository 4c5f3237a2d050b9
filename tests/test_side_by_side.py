"""side_by_side: results in call order, exceptions after every call has finished, small work serial."""

import threading
import time

import pytest

from rotcli.ops.run import side_by_side as module
from rotcli.ops.run.side_by_side import SMALL_WORK, side_by_side


@pytest.fixture
def two_cpus(monkeypatch):
    monkeypatch.setattr(module, "_cpus", lambda: 2)


def test_results_come_in_call_order_from_other_threads(two_cpus):
    started = threading.Event()

    def waits_for_the_other():
        assert started.wait(10), "the calls did not run at the same time"
        return "first", threading.get_ident()

    def starts():
        started.set()
        return "second", threading.get_ident()

    (first, here), (second, there) = side_by_side(waits_for_the_other, starts, work=SMALL_WORK)
    assert (first, second) == ("first", "second")
    assert here == threading.get_ident() != there


@pytest.mark.parametrize("cpus, work", [(2, SMALL_WORK - 1), (1, 1 << 30)])
def test_small_work_or_one_cpu_runs_in_this_thread(monkeypatch, cpus, work):
    monkeypatch.setattr(module, "_cpus", lambda: cpus)
    assert side_by_side(threading.get_ident, threading.get_ident, work=work) == [threading.get_ident()] * 2


def test_an_exception_is_raised_once_every_call_has_finished(two_cpus):
    finished = []

    def slow():
        time.sleep(0.2)
        finished.append("slow")
        raise KeyError("second")

    def fails():
        raise ValueError("first")

    with pytest.raises(ValueError, match="first"):
        side_by_side(fails, slow, work=SMALL_WORK)
    assert finished == ["slow"]
    with pytest.raises(KeyError, match="second"):
        side_by_side(lambda: 1, slow, work=SMALL_WORK)
