"""Atomic file writes: a temporary file in the destination folder, then a rename.

On any error the destination keeps its old content (or stays absent) and no
temporary file remains. A SIGKILL between the write and the rename can leave a
``.rotcli-*.tmp`` file, never a half-written destination.
"""

import os
import shutil
import tempfile
from pathlib import Path

from rotcli.errors import OutputError


def write_atomic(path, data):
    """Write ``data`` to ``path`` atomically, creating missing parent folders.

    Parameters
    ----------
    path : str or os.PathLike
        The destination file.
    data : bytes or bytes-like
        The complete new content.

    Raises
    ------
    OutputError
        When the folder cannot be created or the file cannot be written.
    """
    with _temporary_beside(path) as handle:
        handle.write(data)


def open_atomic(path):
    """A context manager yielding a binary handle whose content replaces ``path`` on success.

    For output written piece by piece (streamed rotation). Same guarantees as
    :func:`write_atomic`: on any exception in the ``with`` block the temporary
    file is removed and ``path`` keeps its old content (or stays absent).

    Parameters
    ----------
    path : str or os.PathLike
        The destination file; missing parent folders are created.

    Raises
    ------
    OutputError
        When the folder cannot be created or the file cannot be written.
    """
    return _temporary_beside(path)


def copy_atomic(source, path):
    """Copy the file ``source`` to ``path`` atomically (same guarantees as :func:`write_atomic`)."""
    try:
        src = open(source, "rb")
    except OSError as exc:
        raise OutputError(f"cannot read {source}: {exc.strerror or exc}") from exc
    with src, _temporary_beside(path) as handle:
        shutil.copyfileobj(src, handle, 1 << 20)


class _temporary_beside:
    """Context manager yielding a binary handle whose content replaces ``path`` on success."""

    def __init__(self, path):
        self.path = Path(path)

    def __enter__(self):
        folder = self.path.parent
        try:
            folder.mkdir(parents=True, exist_ok=True)
            fd, self.tmp = tempfile.mkstemp(prefix=".rotcli-", suffix=".tmp", dir=folder)
        except OSError as exc:
            raise OutputError(f"cannot write {self.path}: {exc.strerror or exc}") from exc
        self.handle = os.fdopen(fd, "wb")
        return self.handle

    def __exit__(self, exc_type, exc, tb):
        try:
            if exc_type is None:
                self.handle.flush()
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
