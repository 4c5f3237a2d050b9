"""Atomic file writes: a temporary file in the destination folder, then a rename.

On any error the destination keeps its old content (or stays absent) and no
temporary file remains. A SIGKILL between the write and the rename can leave a
``.rotcli-*.tmp`` file, never a half-written destination.

Durability against power loss is opt-in (``durable=True``: ``fsync`` before the
rename), as in ``gzip --synchronous``: it is not needed for the guarantees above
(the page cache outlives the process) and it cost a sixth of the time of a
65 MB binary STL.
"""

import os
from pathlib import Path

from rotcli.errors import OutputError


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
        src = open(source, "rb")
    except OSError as exc:
        raise OutputError(f"cannot read {source}: {exc.strerror or exc}") from exc
    import shutil

    with src, _temporary_beside(path, durable) as handle:
        shutil.copyfileobj(src, handle, 1 << 20)


class _temporary_beside:
    """Context manager yielding a binary handle whose content replaces ``path`` on success."""

    def __init__(self, path, durable):
        self.path = Path(path)
        self.durable = durable

    def __enter__(self):
        folder = self.path.parent
        try:
            folder.mkdir(parents=True, exist_ok=True)
            fd, self.tmp = _create_temporary(folder)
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
                os.replace(self.tmp, self.path)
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
    """Create ``folder/.rotcli-<12 random hex digits>.tmp`` exclusively (mode 0600); return ``(fd, path)``.

    What ``tempfile.mkstemp`` does, without importing ``tempfile`` (and
    ``random``, ``shutil``) on every start.
    """
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_BINARY", 0)
    for _ in range(100):
        path = os.path.join(folder, f".rotcli-{os.urandom(6).hex()}.tmp")
        try:
            return os.open(path, flags, 0o600), path
        except FileExistsError:
            continue
    raise FileExistsError(f"no unused temporary name in {folder}")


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
    out, src = handle.fileno(), source.fileno()

    def kernel_copy(at, n):
        return os.copy_file_range(src, out, n, at)

    def kernel_send(at, n):
        return os.sendfile(out, src, at, n)

    def buffered(at, n):
        part = os.pread(src, min(n, 1 << 20), at)
        handle.write(part)
        handle.flush()
        return len(part)

    methods = [m for m, ok in ((kernel_copy, hasattr(os, "copy_file_range")),
                               (kernel_send, hasattr(os, "sendfile")), (buffered, True)) if ok]
    done = 0
    for method in methods:
        try:
            while done < count:
                got = method(offset + done, min(count - done, 1 << 30))
                if not got:  # the end of the source, or a file system this call cannot copy from
                    break
                done += got
        except OSError as exc:
            if errno.errorcode.get(exc.errno) not in _NO_FAST_COPY or method is buffered:
                raise
        if done >= count:
            break
    handle.seek(0, os.SEEK_END)
    return done
