"""rotcli.ops.run.allocator: roomy glibc thresholds inside Dask-style workers, and the memory given back after.

A Dask nanny starts its workers with ``MALLOC_TRIM_THRESHOLD_=65536``; these tests
start a Python process the same way and count the page faults of allocating and
freeing rotation-sized arrays, with and without :func:`roomy_allocator`.
"""

import json
import os
import subprocess
import sys

import pytest

from rotcli.ops.run.allocator import fixed_thresholds

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's allocator")

PROBE = """
import json, resource, sys
import numpy as np
from rotcli.ops.run.allocator import roomy_allocator

def faults_of_work():
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(40):
        points = np.ones((200_000, 3))  # 4.8 MB, as a 1 MB mesh's arrays are
        (points @ np.eye(3)).sum()
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before

def rss_kib():
    with open("/proc/self/status") as status:
        return next(int(line.split()[1]) for line in status if line.startswith("VmRSS:"))

plain = faults_of_work()
with roomy_allocator():
    faults_of_work()  # the first round grows the heap
    roomy = faults_of_work()
    held = np.ones((4_000_000,))  # 32 MB freed inside: the heap keeps it until the end
    del held
    inside = rss_kib()
after = rss_kib()
print(json.dumps({"plain": plain, "roomy": roomy, "inside": inside, "after": after}))
"""


def probe(**environ):
    env = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_")}
    done = subprocess.run(
        [sys.executable, "-c", PROBE], env={**env, **environ}, capture_output=True, text=True, check=True
    )
    return json.loads(done.stdout)


def test_in_a_dask_style_worker_the_arrays_reuse_memory_and_it_is_given_back_after():
    result = probe(MALLOC_TRIM_THRESHOLD_="65536")
    # fixed thresholds: each 4.8 MB array is mapped and faulted in afresh (up to ~1200 pages x 2 x 40;
    # transparent huge pages make fewer, larger faults)
    assert result["plain"] > 10_000
    assert result["roomy"] < 1_000
    assert result["after"] < result["inside"] - 20_000  # malloc_trim(0) returned the 32 MB


def test_without_fixed_thresholds_nothing_changes():
    assert fixed_thresholds({}) is None
    assert fixed_thresholds({"MALLOC_TRIM_THRESHOLD_": "65536"}) == (65536, 128 * 1024)
    assert fixed_thresholds({"MALLOC_TRIM_THRESHOLD_": "x"}) is None
    result = probe()
    # glibc's own dynamic thresholds already reuse the memory: the context leaves them alone
    assert result["plain"] < 10_000 and result["roomy"] < 10_000
