"""Wavefront OBJ: rotate ``v`` and ``vn`` lines in place, leave every other byte alone.

Only the first three numbers of each ``v`` line (transformed with the full 4x4)
and of each ``vn`` line (with the normal matrix ``Q`` of ``M = [s Q, t]``, so
unit normals stay unit; not renormalised) are rewritten; when ``M`` mirrors,
the references of every ``f`` line are reversed after the first
(:func:`rotcli.formats.obj_layout.reversed_faces`) so faces stay outward.
The text between and after them (separators, ``w``, vertex colours, comments,
``\\r``) and every other line are kept byte for byte, so faces, groups,
materials and line endings survive exactly. The file is handled as bytes, never
decoded, so no byte outside the rewritten numbers can change; the exception is
UTF-16 (LE or BE, with its byte-order mark, as some Windows tools save OBJ),
which is read as UTF-8 and written back in UTF-16, every other character
unchanged. A UTF-8 byte-order mark is kept as it is; UTF-32, invalid UTF-16
and NUL bytes (binary data, or UTF-16 without its mark) are an
:class:`~rotcli.errors.InputError`. :func:`rotcli.formats.obj_text.utf8_source` gives the text to
readers that know only UTF-8 without a mark (trimesh, for ``info``,
``--check``, ``render`` and conversions). A
``v x y z w`` line is the point ``xyz / w``: ``w`` is kept and the translation
is scaled by it; three or more numbers after ``z`` are vertex colours.

Numbers are read as float64 (decimal with optional sign, fraction and exponent:
``+1``, ``2.``, ``.5``, ``1E2``; not ``nan``/``inf``) and written back in the
shortest form that round-trips the float64 result (Python ``repr``), with
integral values written without ``.0`` and ``-0`` written as ``0``. A ``v``/``vn``
line whose first three fields are not such numbers is an
:class:`~rotcli.errors.InputError` naming the file and line: writing it back
unrotated would silently corrupt the mesh. Faces are not rewritten and are not
validated (a 2-vertex face passes through as it is).

The ``.mtl`` files named by ``mtllib`` and the texture maps they name are
reported as :attr:`RotatedFile.copies <rotcli.formats.RotatedFile>` so that an
output in another folder stays complete; missing ones and ones outside the
input folder are warnings, not errors.

The code: :mod:`rotcli.formats.obj_layout` (lines, numbers, faces),
:mod:`rotcli.formats.obj_materials` (``.mtl`` and texture companions),
:mod:`rotcli.formats.obj_stream` (piece by piece) and
:mod:`rotcli.formats.obj_text` (encodings and problems).
"""

import numpy as np

from rotcli.formats import require_bake
from rotcli.formats.obj_layout import Layout
from rotcli.formats.obj_materials import companions
from rotcli.formats.obj_stream import open_stream

__all__ = ["NAMES", "STREAMS_STDIN", "open_stream", "rotate", "world_positions"]

NAMES = ("obj",)


def world_positions(source):
    """World positions of an OBJ (:mod:`rotcli.formats` interface): each ``v`` xyz, divided by its ``w`` if any."""
    return Layout(source).positions()


def rotate(source, matrix, *, mode, output_name):
    """Rotate an OBJ, rewriting only the numbers of its ``v`` and ``vn`` lines.

    Parameters
    ----------
    source : rotcli.formats.Source
    matrix : ndarray, shape (4, 4), float64
        Rigid transform, column vectors (``p' = M @ p``); normals get its 3x3 part.
    mode : str
        Must be ``"bake"``.
    output_name : str
        Unused: an OBJ output has no new companion files.

    Returns
    -------
    rotcli.formats.RotatedFile
        ``copies`` holds the ``.mtl`` files and their textures by relative path.

    Raises
    ------
    UsageError
        ``mode`` other than ``"bake"``.
    InputError
        Binary data, no ``v`` lines, or a ``v``/``vn`` line without 3 numbers.
    """
    from rotcli.formats import RotatedFile

    require_bake(mode, source)
    layout = Layout(source)
    # a no-op rotation keeps the input bytes (no reformatted numbers)
    data = source.data if np.array_equal(matrix, np.eye(4)) else layout.rewrite(matrix)
    return RotatedFile(data=data, copies=companions(source, layout.mtllibs), counts=layout.counts)


#: ``apply`` may stream standard input through :func:`open_stream`
#: (:class:`rotcli.formats.obj_stream.ObjStream`, piece by piece).
STREAMS_STDIN = True
