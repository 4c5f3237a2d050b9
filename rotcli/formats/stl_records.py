"""The pieces both STL readers share: the binary record layout and the facet transform.

:mod:`rotcli.formats.stl` (binary files, the format interface, streams) and
:mod:`rotcli.formats.stl_ascii` (ASCII text) both import this module and it
imports neither, so the two never import each other. A binary STL is an
80-byte header, a little-endian uint32 facet count and :data:`RECORD_BYTES`
per facet (normal, three vertices as float32, a 2-byte attribute word);
:func:`transform_facets` rotates facets given as (normal, v1, v2, v3) rows,
whatever file they came from.
"""

import numpy as np

from rotcli.core.matrix import is_mirror, linear_scale, signed_permutation
from rotcli.errors import InputError

#: The binary header, before the facet count.
HEADER_BYTES = 80
#: One binary facet record: normal, three vertices (12 float32), the attribute word.
RECORD_BYTES = 50
#: A UTF-8 byte-order mark some exporters write before ``solid``.
BOM = b"\xef\xbb\xbf"


def binary_count(data):
    """The facet count when ``data`` is a binary STL by its size, else ``None``.

    Parameters
    ----------
    data : bytes

    Returns
    -------
    int or None
    """
    if len(data) < HEADER_BYTES + 4:
        return None
    count = int.from_bytes(data[HEADER_BYTES : HEADER_BYTES + 4], "little")
    extra = len(data) - (HEADER_BYTES + 4 + RECORD_BYTES * count)
    return count if 0 <= extra < RECORD_BYTES else None


def record_floats(buffer, count):
    """The 12 float32 of each record (normal, 3 vertices) as a strided view.

    Returns
    -------
    ndarray, shape (count, 12), ``<f4``
        A view into ``buffer`` (writeable when ``buffer`` is a bytearray).
    """
    raw = np.frombuffer(buffer, dtype=np.uint8, count=RECORD_BYTES * count, offset=HEADER_BYTES + 4)
    return raw.reshape(count, RECORD_BYTES)[:, :48].view("<f4")


def binary_mismatch(data):
    """Why ``data`` is not a binary STL: its size against the count at byte 80 (for messages)."""
    count = int.from_bytes(data[HEADER_BYTES : HEADER_BYTES + 4], "little")
    return f"not a binary STL (size {len(data)} does not match 84 + 50 × count {count})"


def transform_facets(records, matrix):
    """Transform facet records: vertices by the full matrix, normals by the normal matrix.

    For a similarity ``M = [s Q, t]`` the normal matrix is ``Q`` (unit normals
    stay unit). When ``M`` mirrors, vertices 2 and 3 of every facet swap
    places so the winding (and the right-hand-rule normal ``Q n``) stays
    outward.

    Parameters
    ----------
    records : ndarray, shape (n, 4, 3)
        Per facet the normal then three vertices, any float dtype.
    matrix : ndarray, shape (4, 4), float64

    Returns
    -------
    ndarray, shape (n, 4, 3), float64
    """
    matrix = np.asarray(matrix, dtype=np.float64)
    flat = np.asarray(records, dtype=np.float64).reshape(-1, 3)
    # one contiguous (4n, 3) product is much faster than a batched one. einsum,
    # not BLAS: its loop gives the same bits on every CPU (BLAS kernels differ in
    # FMA use) and never stalls on busy cores (multithreaded dgemm with k = 3 did)
    out = np.einsum("ij,kj->ik", flat, matrix[:3, :3], order="C")
    out.reshape(-1, 12)[:, 3:] += np.tile(matrix[:3, 3], 3)  # 2x faster than adding to out[:, 1:, :]
    out = out.reshape(-1, 4, 3)
    scale = linear_scale(matrix)
    if scale != 1.0:
        out[:, 0, :] /= scale
    if is_mirror(matrix):
        reverse_winding(out)
    return out


def reverse_winding(records):
    """Swap vertices 2 and 3 of every facet in place (``records``: shape (n, 4, 3), normal first)."""
    second = records[:, 2, :].copy()
    records[:, 2, :] = records[:, 3, :]
    records[:, 3, :] = second


def rotate_records(named, floats, matrix):
    """Rotate binary STL records in place, as :func:`transform_facets` then a float32 cast would.

    Parameters
    ----------
    named : object with ``name``
        Names the file in messages.
    floats : ndarray, shape (m, 12), ``<f4``
        Writeable view of the records' normal and three vertices.
    matrix : ndarray, shape (4, 4), float64

    Raises
    ------
    InputError
        Non-finite rotated vertices (before anything of ``floats`` changes).

    Notes
    -----
    For exact right-angle turns (:func:`rotcli.core.matrix.signed_permutation`) the float64
    products are exact, so a float32 permutation gives the same values. Two
    things differ: a zero result, which the float64 sum always gives as
    ``+0`` (adding ``+0.0`` to the permutation's possible ``-0`` makes it so
    and changes nothing else), and non-finite inputs (``inf · 0`` is NaN):
    rows holding those are recomputed the general way.
    """
    records = floats.reshape(-1, 4, 3)
    matrix = np.asarray(matrix, dtype=np.float64)
    turn = None if matrix[:3, 3].any() else signed_permutation(matrix[:3, :3])
    if turn is None:
        rotated = transform_facets(records, matrix)
        require_finite_vertices(named, rotated)
        floats[...] = rotated.reshape(-1, 12)
        return
    columns, signs = turn
    out = floats[:, (np.arange(0, 12, 3)[:, None] + columns).ravel()]
    out *= np.tile(signs, 4)
    out += np.float32(0.0)
    finite = np.isfinite(out)
    if not finite.all():
        out3 = out.reshape(-1, 4, 3)
        # a row is finite exactly when its input row is (a permutation), as for the rotated float64 values
        require_finite_vertices(named, out3)
        special = ~finite.reshape(-1, 4, 3).all(axis=2)
        redo = np.einsum("ij,kj->ik", records[special].astype(np.float64), matrix[:3, :3])
        vertex = np.broadcast_to(np.arange(4) > 0, special.shape)[special]
        redo[vertex] += matrix[:3, 3]
        out3[special] = redo
    if is_mirror(matrix):  # mirror:x and the like are signed permutations too
        reverse_winding(out.reshape(-1, 4, 3))
    floats[...] = out


def require_finite_vertices(source, records):
    """Refuse NaN/infinite vertices (NaN normals, which some exporters write for degenerate facets, pass)."""
    if not np.isfinite(records[:, 1:, :]).all():
        raise InputError(f"{source.name}: vertex coordinates are not all finite (NaN or infinity)")
