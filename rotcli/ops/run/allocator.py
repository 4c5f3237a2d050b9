"""glibc's allocator inside a Dask worker: roomy thresholds while rotcli's tasks run.

A Dask nanny starts its workers with ``MALLOC_TRIM_THRESHOLD_=65536``
(``distributed.nanny.pre-spawn-environ``), so that freed memory goes back to
the operating system. Setting that variable also freezes glibc's mmap
threshold at 128 KiB: every array larger than that is mapped, its pages
faulted in and zeroed, and unmapped again when freed, and the top of the heap
is trimmed after each free. A rotation allocates and frees many such arrays;
it cost 1.7x the CPU time of the same rotation in a ``--jobs`` worker
(``benchmarks/bench_cluster.py``). While a chunk of rotcli tasks runs,
:func:`roomy_allocator` raises both thresholds; when the last chunk running
in the process ends, ``malloc_trim(0)`` gives the memory back and the
worker's own thresholds return, so between tasks the worker holds what Dask
intends. Elsewhere (no such variable, or not glibc) it does nothing.
"""

import os
import threading

#: ``mallopt`` parameters (glibc's malloc.h).
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
#: The thresholds while rotcli's tasks run: larger than any array a chunk of files allocates at once.
_ROOMY = 1 << 30
#: glibc's mmap threshold when ``MALLOC_TRIM_THRESHOLD_`` fixed it (DEFAULT_MMAP_THRESHOLD_MIN).
_GLIBC_MMAP_THRESHOLD = 128 * 1024

_lock = threading.Lock()
_active = 0


def fixed_thresholds(environ=os.environ):
    """The ``(trim, mmap)`` thresholds the environment fixed for this process, or None if it fixed none.

    Parameters
    ----------
    environ : mapping
        The environment the process started with.
    """
    trim = environ.get("MALLOC_TRIM_THRESHOLD_")
    mmap = environ.get("MALLOC_MMAP_THRESHOLD_")
    if trim is None and mmap is None:
        return None  # glibc adapts its thresholds itself: nothing to fix
    try:
        return (
            int(trim) if trim is not None else 128 * 1024,
            int(mmap) if mmap is not None else _GLIBC_MMAP_THRESHOLD,
        )
    except ValueError:
        return None


class roomy_allocator:
    """Context manager: raise glibc's trim and mmap thresholds for the tasks run inside.

    Nested and concurrent uses (chunks in several threads of one worker)
    restore the thresholds when the last one ends.
    """

    def __enter__(self):
        global _active  # noqa: PLW0603 - one count per process, as the allocator's settings are
        libc = _glibc()
        self.restore = fixed_thresholds() if libc is not None else None
        if self.restore is not None:
            with _lock:
                if _active == 0:
                    libc.mallopt(_M_TRIM_THRESHOLD, _ROOMY)
                    libc.mallopt(_M_MMAP_THRESHOLD, _ROOMY)
                _active += 1
        return self

    def __exit__(self, *exc_info):
        global _active  # noqa: PLW0603
        if self.restore is not None:
            libc = _glibc()
            with _lock:
                _active -= 1
                if _active == 0:
                    trim, mmap = self.restore
                    libc.mallopt(_M_TRIM_THRESHOLD, trim)
                    libc.mallopt(_M_MMAP_THRESHOLD, mmap)
                    libc.malloc_trim(0)
        return False


def _glibc():
    """This process's C library if it has glibc's ``mallopt`` and ``malloc_trim``, else None."""
    import ctypes
    import sys

    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL(None)
        libc.mallopt, libc.malloc_trim  # noqa: B018 - missing on musl and other C libraries
    except (OSError, AttributeError):
        return None
    return libc
