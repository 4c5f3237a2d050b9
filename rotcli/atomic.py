"""Atomic file writes: a temporary file in the destination folder, then a rename.

On any error the destination keeps its old content (or stays absent) and no
temporary file remains. A SIGKILL between the write and the rename can leave a
``.rotcli-*.tmp`` file, never a half-written destination.

Durability against power loss is opt-in (``durable=True``: ``fsync`` before the
rename), as in ``gzip --synchronous``: it is not needed for the guarantees above
(the page cache outlives the process) and it cost a sixth of the time of a
65 MB binary STL.
"""

import errno
import os
from pathlib import Path

from rotcli.errors import OutputError
from rotcli.interrupt import deferred

#: Temporary files this process has created and not yet renamed or removed.
_LIVE: set[str] = set()
#: ``"<batch>-<task>"`` of the cluster task running now, innermost last (:class:`task_attempt`).
_ATTEMPTS: list[str] = []


def write_atomic(path, data, *, durable=False):
    """Write ``data`` to ``path`` atomically, creating missing parent folders.

    Parameters
    ----------
    path : str or os.PathLike
        The destination file.
    data : bytes-like or list of bytes-like
        The complete new content, or its pieces in order.
    durable : bool
        ``fsync`` the file before renaming it into place.

    Raises
    ------
    OutputError
        When the folder cannot be created or the file cannot be written.
    """
    with _temporary_beside(path, durable) as handle:
        if isinstance(data, list):
            handle.writelines(data)
        else:
            handle.write(data)


def open_atomic(path, *, durable=False):
    """A context manager yielding a binary handle whose content replaces ``path`` on success.

    For output written piece by piece (streamed rotation). Same guarantees as
    :func:`write_atomic`: on any exception in the ``with`` block the temporary
    file is removed and ``path`` keeps its old content (or stays absent).

    Parameters
    ----------
    path : str or os.PathLike
        The destination file; missing parent folders are created.
    durable : bool
        ``fsync`` the file before renaming it into place.

    Raises
    ------
    OutputError
        When the folder cannot be created or the file cannot be written.
    """
    return _temporary_beside(path, durable)


def copy_atomic(source, path, *, durable=False):
    """Copy the file ``source`` to ``path`` atomically (same guarantees and options as :func:`write_atomic`)."""
    try:
        src = open(source, "rb")  # noqa: SIM115 - closed by the with below; opened first so its OSError is a read error
    except OSError as exc:
        raise OutputError(f"cannot read {source}: {exc.strerror or exc}") from exc
    import shutil

    with src, _temporary_beside(path, durable) as handle:
        shutil.copyfileobj(src, handle, 1 << 20)


def remove_temporaries():
    """Remove every temporary file this process still holds; return their paths.

    The last line of defence after a termination signal (:mod:`rotcli.interrupt`):
    the ``with`` blocks normally remove their own temporaries while the
    exception unwinds.
    """
    removed = sorted(_LIVE)
    for path in removed:
        _remove_quietly(path)
    return removed


class task_attempt:
    """Context manager: the temporaries made inside are named after one task of one batch.

    A cluster reruns the tasks of a worker that died; a SIGKILLed attempt can
    leave ``.rotcli-<batch>-<task>-*.tmp`` files beside its outputs, and the
    rerun removes them from each folder it writes to before it writes there.
    Temporaries of other tasks (perhaps being written right now by another
    worker) and of other batches are left alone.

    Parameters
    ----------
    batch : str
        Names one batch (random hex digits, the same on every worker).
    task : int
        The task's index in the batch.
    """

    def __init__(self, batch, task):
        self.name = f"{batch}-{task}"

    def __enter__(self):
        _ATTEMPTS.append(self.name)
        return self

    def __exit__(self, *exc_info):
        _ATTEMPTS.pop()
        return False


class _temporary_beside:
    """Context manager yielding a binary handle whose content replaces ``path`` on success."""

    def __init__(self, path, durable, place=True):
        self.path = Path(path)
        self.durable = durable
        self.place = place  # False: leave the finished temporary for the caller to rename

    def __enter__(self):
        folder = self.path.parent
        try:
            folder.mkdir(parents=True, exist_ok=True)
            with deferred():  # a signal between creating and registering would leak the file
                fd, self.tmp = _create_temporary(folder)
                _LIVE.add(self.tmp)
        except OSError as exc:
            raise OutputError(f"cannot write {self.path}: {exc.strerror or exc}") from exc
        self.handle = os.fdopen(fd, "wb")
        return self.handle

    def __exit__(self, exc_type, exc, tb):
        try:
            if exc_type is None:
                self.handle.flush()
                if self.durable:
                    os.fsync(self.handle.fileno())
            self.handle.close()
            if exc_type is None:
                _keep_mode(self.path, self.tmp)
                if not self.place:
                    return False
                with deferred():
                    os.replace(self.tmp, self.path)
                    _LIVE.discard(self.tmp)
                return False
        except OSError as error:
            _remove_quietly(self.tmp)
            raise OutputError(f"cannot write {self.path}: {error.strerror or error}") from error
        except BaseException:
            _remove_quietly(self.tmp)
            raise
        _remove_quietly(self.tmp)
        if isinstance(exc, OSError):
            raise OutputError(f"cannot write {self.path}: {exc.strerror or exc}") from exc
        return False


def _create_temporary(folder):
    """Create ``folder/.rotcli-[<batch>-<task>-]<12 random hex digits>.tmp`` exclusively (mode 0600).

    Returns ``(fd, path)``. Inside a :class:`task_attempt`, first removes what
    an earlier attempt of the same task left in ``folder``.

    What ``tempfile.mkstemp`` does, without importing ``tempfile`` (and
    ``random``, ``shutil``) on every start.
    """
    prefix = f".rotcli-{_ATTEMPTS[-1]}-" if _ATTEMPTS else ".rotcli-"
    if _ATTEMPTS:
        _remove_earlier_attempts(folder, prefix)
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_BINARY", 0)
    for _ in range(100):
        path = os.path.join(folder, f"{prefix}{os.urandom(6).hex()}.tmp")
        try:
            return os.open(path, flags, 0o600), path
        except FileExistsError:
            continue
    raise FileExistsError(f"no unused temporary name in {folder}")


def _remove_earlier_attempts(folder, prefix):
    """Remove ``folder``'s temporaries named ``prefix*.tmp`` that this process does not hold."""
    try:
        names = os.listdir(folder)
    except OSError:
        return
    for name in names:
        path = os.path.join(folder, name)
        if name.startswith(prefix) and name.endswith(".tmp") and path not in _LIVE:
            try:
                os.unlink(path)
            except OSError:
                pass


def _keep_mode(path, tmp):
    """Give the new file the old file's permissions, or the umask default for a new file."""
    try:
        mode = os.stat(path).st_mode & 0o7777
    except FileNotFoundError:
        umask = os.umask(0)
        os.umask(umask)
        mode = 0o666 & ~umask
    os.chmod(tmp, mode)


def _remove_quietly(path):
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass
    _LIVE.discard(path)


#: errno values after which os.copy_file_range / os.sendfile cannot be used here (not a write failure).
_NO_FAST_COPY = {"EXDEV", "ENOSYS", "EINVAL", "EOPNOTSUPP", "ENOTSUP", "EBADF", "ESPIPE"}


def copy_range(handle, source, offset, count):
    """Append ``count`` bytes of the open file ``source`` from ``offset`` to the binary ``handle``.

    The bytes go from file to file in the kernel (``os.copy_file_range``, else
    ``os.sendfile``, else 1 MiB ``pread``/``write``), never all in memory: what
    GLB node mode uses to copy a BIN chunk it does not change into the
    temporary of :func:`open_atomic`. Write errors (a full disk, ``EFBIG``)
    propagate as ``OSError``; the ``with`` block turns them into OutputError.

    Parameters
    ----------
    handle : binary file object
        Open for writing at its end (flushed here, and left positioned after the copy).
    source : binary file object
        Open for reading; its own file position is not used or changed.
    offset, count : int

    Returns
    -------
    int
        Bytes copied: fewer than ``count`` only when ``source`` ends first.
    """
    import errno

    handle.flush()
    src = source.fileno()
    try:
        out = handle.fileno()
    except (AttributeError, OSError):  # a handle with no descriptor (standard output's forwarder): write()
        out = None

    def kernel_copy(at, n):
        return os.copy_file_range(src, out, n, at)

    def kernel_send(at, n):
        return os.sendfile(out, src, at, n)

    def buffered(at, n):
        part = os.pread(src, min(n, 1 << 20), at)
        handle.write(part)
        handle.flush()
        return len(part)

    methods = [
        m
        for m, ok in (
            (kernel_copy, out is not None and hasattr(os, "copy_file_range")),
            (kernel_send, out is not None and hasattr(os, "sendfile")),
            (buffered, True),
        )
        if ok
    ]
    done = 0
    for method in methods:
        try:
            while done < count:
                got = method(offset + done, min(count - done, 1 << 30))
                if not got:  # the end of the source, or a file system this call cannot copy from
                    break
                done += got
        except OSError as exc:
            if errno.errorcode.get(exc.errno or 0) not in _NO_FAST_COPY or method is buffered:
                raise
        if done >= count:
            break
    handle.seek(0, os.SEEK_END)
    return done


class Staged:
    """Files written to temporaries first, renamed into place together, undone together on failure.

    For one output and its companions (an OBJ's ``.mtl`` and textures, a
    glTF's ``.bin``): either every destination ends up new, or every one keeps
    its old bytes (or stays absent), and folders created for them are removed
    again. Use as a context manager; an exception in the block (a failed
    check, a full disk, a termination signal) undoes everything, a normal exit
    places what is still pending.

    Companions usually have to be in place before the main file can be
    checked (the main file refers to them by name): :meth:`place` renames one
    file early, keeping the file it replaces as a hidden backup until
    :meth:`commit` or :meth:`rollback`.

    Parameters
    ----------
    durable : bool
        ``fsync`` every file before it is renamed into place.
    """

    def __init__(self, *, durable=False):
        self.durable = durable
        self._pending = {}  # destination -> finished temporary
        self._placed = []  # (destination, backup of the old file or None), in order
        self._created = []  # folders this transaction created, outermost first

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.commit()
        else:
            self.rollback()
        return False

    def write(self, path, data):
        """Write ``data`` (bytes-like or a list of pieces) to a temporary for ``path``; return the temporary."""
        with self._temporary(path) as handle:
            if isinstance(data, list):
                handle.writelines(data)
            else:
                handle.write(data)
        return self._pending[Path(path)]

    def copy(self, source, path):
        """Copy the file ``source`` to a temporary for ``path``; return the temporary."""
        try:
            src = open(source, "rb")  # noqa: SIM115 - closed by the with below, as in copy_atomic
        except OSError as exc:
            raise OutputError(f"cannot read {source}: {exc.strerror or exc}") from exc
        import shutil

        with src, self._temporary(path) as handle:
            shutil.copyfileobj(src, handle, 1 << 20)
        return self._pending[Path(path)]

    def open(self, path):
        """A context manager yielding a binary handle; its content becomes ``path``'s pending temporary."""
        return self._temporary(path)

    def temporary(self, path):
        """The finished, not yet placed temporary of ``path``."""
        return self._pending[Path(path)]

    def place(self, path):
        """Rename the temporary of ``path`` into place now, keeping the old file until commit or rollback."""
        path = Path(path)
        tmp = self._pending.pop(path)
        backup = None
        try:
            if path.is_dir():
                raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR))
            backup = _backup(path)
            with deferred():
                os.replace(tmp, path)
                _LIVE.discard(tmp)
                self._placed.append((path, backup))
        except OSError as exc:
            _remove_quietly(tmp)
            if backup is not None:
                _remove_quietly(backup)
            raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from exc

    def commit(self):
        """Place every pending file (in the order written) and drop the backups."""
        for path in list(self._pending):
            self.place(path)
        for _, backup in self._placed:
            if backup is not None:
                _remove_quietly(backup)
        self._placed = []

    def rollback(self):
        """Remove pending temporaries, put back the old files, remove created folders."""
        for tmp in self._pending.values():
            _remove_quietly(tmp)
        self._pending = {}
        for path, backup in reversed(self._placed):
            try:
                with deferred():
                    if backup is None:
                        os.unlink(path)
                    else:
                        os.replace(backup, path)
                        _LIVE.discard(backup)
            except OSError:  # nothing better to do than leave the new file: the error is reported anyway
                pass
        self._placed = []
        for folder in reversed(self._created):
            try:
                folder.rmdir()
            except OSError:
                break

    def _temporary(self, path):
        path = Path(path)
        if any(path == placed for placed, _ in self._placed):
            raise ValueError(f"{path} is already in place in this transaction")
        if path in self._pending:  # written twice: the last content wins
            _remove_quietly(self._pending.pop(path))
        return _StagedFile(self, path)


class _StagedFile(_temporary_beside):
    """A temporary of a :class:`Staged` transaction: finished, it is pending instead of renamed."""

    def __init__(self, stage, path):
        super().__init__(path, stage.durable, place=False)
        self.stage = stage
        self.missing = [p for p in reversed(self.path.parents) if not p.exists()]

    def __enter__(self):
        handle = super().__enter__()
        self.stage._created += [p for p in self.missing if p not in self.stage._created]
        return handle

    def __exit__(self, exc_type, exc, tb):
        result = super().__exit__(exc_type, exc, tb)
        if exc_type is None:
            self.stage._pending[self.path] = self.tmp
        return result


def _backup(path):
    """Keep the file at ``path`` (if any) under a registered temporary name; return that name or ``None``.

    A hard link keeps the old bytes without copying them; a file system
    without hard links gets a copy.
    """
    if not os.path.lexists(path):
        return None
    for _ in range(100):
        backup = os.path.join(path.parent, f".rotcli-{os.urandom(6).hex()}.tmp")
        try:
            with deferred():
                os.link(path, backup, follow_symlinks=False)
                _LIVE.add(backup)
            return backup
        except FileExistsError:
            continue
        except OSError:
            break
    import shutil

    with deferred():
        fd, backup = _create_temporary(path.parent)
        _LIVE.add(backup)
    os.close(fd)
    try:
        shutil.copy2(path, backup)
    except BaseException:
        _remove_quietly(backup)
        raise
    return backup
