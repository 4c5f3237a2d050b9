"""Run one function in a forked child under memory and CPU limits: native code fed untrusted bytes.

A decoder written in C++ (DracoPy) can crash or allocate without bound on a
hostile stream. :func:`run_confined` forks, sets ``RLIMIT_AS`` and
``RLIMIT_CPU`` in the child, runs the function there and sends its result (or
the :class:`~rotcli.errors.RotcliError` it raised) back through a pipe, so a
crash, an allocation past the limit or a runaway loop costs one
:class:`Confinement` exception in the caller, never the process. The child's
stderr goes to ``/dev/null`` and faulthandler is off in it: a native crash's
message must not add lines to rotcli's one error line. Linux only (the
limits are Linux's); the caller decides what to do elsewhere.

This is not a worker pool (:mod:`rotcli.ops.run.batch` holds the only one):
one child, one call, no signals forwarded, no temporaries.

:func:`native_stderr_silenced` is the in-process half of the same rule: native
code that reports a failure on file descriptor 2 itself (DracoPy's encoder
prints ``Draco encoding error: ...`` before it raises) writes nowhere while it
runs, so the error line rotcli prints stays the only one.
"""

import contextlib
import os
import pickle
import warnings

from rotcli.errors import RotcliError


class Confinement(Exception):
    """The confined call did not return: ``reason`` says why, in words for an error line."""

    def __init__(self, reason):
        super().__init__(reason)
        self.reason = reason


def run_confined(fn, *args, extra_memory, cpu_seconds):
    """``fn(*args)`` computed in a forked child process under resource limits.

    Parameters
    ----------
    fn : callable
        Runs in the child; its result must pickle.
    *args
        Its arguments (the child is a fork: nothing is pickled on the way in).
    extra_memory : int
        Bytes of address space the child may use beyond this process's current size.
    cpu_seconds : int
        CPU time the child may use (SIGXCPU after it, SIGKILL 5 s later).

    Returns
    -------
    object
        What ``fn`` returned.

    Raises
    ------
    RotcliError
        What ``fn`` raised, if it was one (re-raised here).
    Confinement
        The child crashed (a signal), ran out of time or memory, or failed otherwise.
    """
    import resource

    limit = _address_space() + extra_memory
    read_end, write_end = os.pipe()
    with warnings.catch_warnings():
        # Python 3.12+ warns about fork with threads alive; the child only computes and exits
        warnings.simplefilter("ignore", DeprecationWarning)
        pid = os.fork()
    if pid == 0:  # the child: compute, send the result or the error, never return into the caller
        status = 0
        try:
            import faulthandler

            os.close(read_end)
            os.dup2(os.open(os.devnull, os.O_WRONLY), 2)
            faulthandler.disable()
            resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
            resource.setrlimit(resource.RLIMIT_CPU, (cpu_seconds, cpu_seconds + 5))
            try:
                result = ("ok", fn(*args))
            except RotcliError as exc:
                result = ("raised", exc)
            except MemoryError:
                result = ("memory", None)
            with os.fdopen(write_end, "wb") as pipe:
                pipe.write(pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL))
        except BaseException:
            status = 1
        finally:
            os._exit(status)
    os.close(write_end)
    with os.fdopen(read_end, "rb") as pipe:
        payload = pipe.read()
    _, wait_status = os.waitpid(pid, 0)
    if os.WIFSIGNALED(wait_status):
        number = os.WTERMSIG(wait_status)
        raise Confinement("ran out of time" if number in (9, 24) else f"crashed (signal {number})")
    if os.WEXITSTATUS(wait_status) or not payload:
        raise Confinement("failed (within its memory limit)")
    kind, value = pickle.loads(payload)
    if kind == "memory":
        raise Confinement(f"needs more memory than its input's size allows ({extra_memory >> 20} MiB)")
    if kind == "raised":
        raise value
    return value


def _address_space():
    """This process's virtual memory size in bytes (Linux)."""
    with open("/proc/self/statm") as statm:
        return int(statm.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")


@contextlib.contextmanager
def native_stderr_silenced():
    """While the block runs, file descriptor 2 is ``/dev/null`` (restored after, whatever happens).

    For short native calls only: it is process-wide, so anything else writing to
    stderr meanwhile is lost too (what the CLI wrote before is out already:
    ``click.echo`` flushes each message).
    """
    saved = os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
