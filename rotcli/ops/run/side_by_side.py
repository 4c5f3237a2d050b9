"""Independent computations side by side, in threads.

numpy releases the GIL in its loops, sorts, gathers and copies, so two
independent computations on one big mesh (``info``'s analyses of its meshes
and the sort behind its centroid) take about the longer one's time on two
cores rather than their sum. Each result is what the call returns when it
runs alone: threads change when work happens, not what it computes. What they
cost is memory: both calls' temporaries are held at once, and glibc gives each
thread its own heap, so pair a big computation only with a small one.
"""

import os

#: Below this many elements of work a thread costs more than it saves (starting one takes ~0.1 ms).
SMALL_WORK = 1 << 16


def side_by_side(*calls, work=None):
    """Call ``calls`` (callables without arguments) side by side and return their results in order.

    Parameters
    ----------
    *calls : callable
        Independent computations: none may write what another reads.
    work : int, optional
        How big the work is (faces, say). Below :data:`SMALL_WORK`, or with
        one CPU, the calls run one after another in this thread.

    Returns
    -------
    list
        ``[calls[0](), calls[1](), ...]``.

    Raises
    ------
    Exception
        The first call's exception, in call order, once every call has
        finished (a thread cannot be stopped part way).
    """
    if len(calls) < 2 or (work is not None and work < SMALL_WORK) or _cpus() < 2:
        return [call() for call in calls]
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=len(calls) - 1, thread_name_prefix="rotcli-side") as pool:
        others = [pool.submit(call) for call in calls[1:]]
        try:
            first = calls[0]()
        finally:
            for future in others:
                future.exception()  # wait for each before anything is raised
        return [first] + [future.result() for future in others]


def _cpus():
    # The CPUs this process may run on (a container's or taskset's limit), not the machine's.
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1
