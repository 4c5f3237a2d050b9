"""An OBJ rotated one piece of whole lines at a time (a file on disk or standard input).

:func:`open_stream` / :class:`ObjStream` rotate a file or standard input one
piece of whole lines at a time (about 1 MiB), each piece read exactly as a
whole file is (a :class:`rotcli.formats.obj_layout.Layout`), so memory stays
flat and the bytes and messages are those of :func:`rotcli.formats.obj.rotate`.
"""

from pathlib import Path

import numpy as np

from rotcli.errors import InputError
from rotcli.formats.obj_layout import Layout
from rotcli.formats.obj_materials import companions
from rotcli.formats.obj_text import (
    MALFORMED,
    NO_VERTICES,
    NUL,
    encoded_text,
    no_vertices_message,
    nul_message,
    ranked_error,
    text_encoding,
    utf8_text,
    utf16_cut,
)


def open_stream(path):
    """An :class:`ObjStream` of a file on disk or of standard input (``"-"``), or ``None``.

    Only the first bytes are read (for the byte-order mark); standard input
    is read when the stream is. ``None`` (a file that cannot be opened) means
    the in-memory path, which words the problem.

    Parameters
    ----------
    path : str or os.PathLike
        A file, or ``-`` for standard input.
    """
    import os
    import sys

    if str(path) == "-":
        return ObjStream(None, sys.stdin.buffer.read(4), None)
    try:
        with open(path, "rb") as handle:
            stat = os.fstat(handle.fileno())
            head = handle.read(4)
    except OSError:
        return None
    return ObjStream(Path(path), head, stat)


class ObjStream:
    """An OBJ rotated a piece of whole lines at a time, with the bytes and errors of :func:`rotcli.formats.obj.rotate`.

    Each piece (about :data:`PIECE` bytes, cut after a ``\\n``; longer lines
    make longer pieces) is read as :func:`rotcli.formats.obj.rotate` reads a whole file: the
    block path where its ``v``/``vn`` lines are ``KW x y z``, the line path
    otherwise (``w``, vertex colours, comments, other separators), and the
    same checks. Its line numbers count from the start of the file, and a
    problem found in one piece is reported only once the rest of the file
    shows no problem that the whole-file reading meets first (invalid UTF-16,
    NUL bytes, a malformed line, a number out of range, no vertices), so the
    message is the one :func:`rotcli.formats.obj.rotate` gives. UTF-16 text is decoded and
    encoded again piece by piece.

    Standard input is read once: when a pivot needs a first pass, that pass
    also copies it into an anonymous temporary file (gone when closed, even
    on a crash) that the second pass reads. A file on disk that changes
    between or during the passes is an :class:`~rotcli.errors.InputError`.

    Attributes
    ----------
    path : pathlib.Path or None
        ``None`` for standard input.
    name : str
    counts : dict
        ``vertices``, ``faces``, ``normals``, after a pass.
    copies : dict of str to pathlib.Path
        The ``.mtl`` files and textures, as :attr:`RotatedFile.copies
        <rotcli.formats.RotatedFile>`, after :meth:`write_rotated`.
    """

    #: Bytes read at a time (whole lines are handled, so pieces vary a little).
    PIECE = 1 << 20

    def __init__(self, path, head, stat):
        self.path = path
        self.name = str(path) if path is not None else "<stdin>"
        self._head, self._stat = head, stat
        self._unreadable: InputError | None = None
        try:
            self.prefix, self.codec = text_encoding(head, self.name)
        except InputError as exc:  # reported by the first pass, as the whole-file reading does
            self.prefix, self.codec, self._unreadable = b"", None, exc
        self._spool = None
        self._stdin_used = False
        self.counts, self.copies = {}, {}

    @property
    def base_dir(self):
        """Folder the ``mtllib`` references resolve against (as :attr:`Source.base_dir <rotcli.formats.Source>`)."""
        return self.path.parent if self.path is not None else Path.cwd()

    def extreme_positions(self):
        """Per-axis minima and maxima of the ``v`` points of each piece, shape (2 * pieces, 3), float64."""
        from rotcli.core.bounds import column_bounds

        rows: list[np.ndarray] = []
        for layout, _text in self._layouts(spool=True):
            points = layout.positions()
            if len(points):
                rows += column_bounds(points)
        return np.array(rows, dtype=np.float64).reshape(-1, 3)

    def distinct_positions(self):
        """The distinct ``v`` points (each piece's, then merged), shape (k, 3), float64.

        Their mean is :func:`rotcli.ops.scene.pivot.pivot_point`'s ``centroid`` of
        all the points; this holds every distinct point at once.
        """
        parts = [np.unique(layout.positions(), axis=0) for layout, _text in self._layouts(spool=True)]
        return np.unique(np.concatenate(parts), axis=0) if parts else np.zeros((0, 3))

    def write_rotated(self, out, matrix):
        """Write the rotated OBJ to ``out`` (``None``: only read and check it); sets ``counts`` and ``copies``.

        Raises
        ------
        InputError
            The message :func:`rotcli.formats.obj.rotate` gives for the whole file. What was
            already written to ``out`` is then to be discarded (the caller
            writes atomically).
        """
        matrix = np.asarray(matrix, dtype=np.float64)
        identity = np.array_equal(matrix, np.eye(4))
        mtllibs = []
        if out is not None:
            out.write(self.prefix)
        try:
            for layout, text in self._layouts(spool=False):
                mtllibs += layout.mtllibs
                if out is not None:
                    out.write(encoded_text(text if identity else layout.rewrite(matrix), self.codec))
        finally:
            if self._spool is not None:
                self._spool.close()
        self.copies = companions(self, mtllibs)

    def _layouts(self, spool):
        """Yield ``(layout, text)`` for each piece; raise the file's first problem at the end.

        ``spool``: this pass is a first one (standard input is kept for the next).
        """
        from rotcli.formats import Source

        if self._unreadable is not None:
            raise self._unreadable
        counts = dict.fromkeys(("vertices", "faces", "normals"), 0)
        problem = None

        for first_line, text in self._pieces(spool):
            if problem is not None:
                # only a problem the whole-file reading meets first can replace it
                if b"\x00" in text:
                    problem = min(problem, ranked_error(NUL, nul_message(self.name)), key=lambda e: e.rank)
                elif problem.rank > MALFORMED:
                    try:
                        Layout(Source(text, self.path, "obj"), first_line=first_line, piece=True)
                    except InputError as exc:
                        problem = min(problem, exc, key=lambda e: e.rank)
                continue
            try:
                layout = Layout(Source(text, self.path, "obj"), first_line=first_line, piece=True)
            except InputError as exc:
                problem = exc
                continue
            for key in counts:
                counts[key] += layout.counts[key]
            yield layout, text
        if problem is None and not counts["vertices"] + counts["normals"]:
            problem = ranked_error(NO_VERTICES, no_vertices_message(self.name))
        if problem is not None:
            raise problem
        self.counts = counts

    def _pieces(self, spool):
        """Yield ``(first line number (0-based), UTF-8 text of whole lines)`` of the file after its mark."""
        line = 0
        pending = []
        for text in self._texts(spool):
            cut = text.rfind(b"\n") + 1
            if not cut:
                pending.append(text)
                continue
            pending.append(text[:cut])
            piece = b"".join(pending)
            yield line, piece
            line += piece.count(b"\n")
            pending = [text[cut:]]
        rest = b"".join(pending)
        if rest:
            yield line, rest

    def _texts(self, spool):
        """Yield the text after the byte-order mark as UTF-8, in blocks of about :data:`PIECE` bytes."""
        offset = len(self.prefix)
        carry = self._head[offset:]
        for block in self._blocks(spool):
            data = carry + block if carry else block
            cut = utf16_cut(data, self.codec) if self.codec else len(data)
            yield utf8_text(data[:cut], self.codec, self.name, offset)
            offset += cut
            carry = data[cut:]
        if carry:
            yield utf8_text(carry, self.codec, self.name, offset)

    def _blocks(self, spool):
        """Yield the raw bytes after the first four, from the file, standard input or its spool."""
        import os
        import sys
        import tempfile

        if self.path is None and self._spool is None:
            if self._stdin_used:
                raise RuntimeError("standard input was already read")  # pragma: no cover - apply reads it once
            self._stdin_used = True
            if spool:
                self._spool = tempfile.TemporaryFile()  # noqa: SIM115 - kept for a second pass, closed with the stream
            while block := sys.stdin.buffer.read(self.PIECE):
                if self._spool is not None:
                    self._spool.write(block)
                yield block
            return
        if self._spool is not None:
            self._spool.seek(0)
            while block := self._spool.read(self.PIECE):
                yield block
            return
        changed = InputError(f"{self.name}: the file changed while it was read")
        try:
            handle = open(self.path, "rb")  # noqa: SIM115 - closed by the with below; opened first for this error
        except OSError:
            raise changed from None
        with handle:
            stat = os.fstat(handle.fileno())
            if _identity(stat) != _identity(self._stat):
                raise changed
            handle.seek(len(self._head))
            done = len(self._head)
            while block := handle.read(self.PIECE):
                done += len(block)
                yield block
            if done != self._stat.st_size or _identity(os.fstat(handle.fileno())) != _identity(self._stat):
                raise changed


def _identity(stat):
    """What tells that a file changed: device, inode, size, modification time."""
    return stat.st_dev, stat.st_ino, stat.st_size, stat.st_mtime_ns
