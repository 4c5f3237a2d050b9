"""Draco streams of untrusted files: their declared counts checked, then decoded under a memory bound.

:func:`read_header` parses the Draco bitstream header (``"DRACO"``, version,
encoder type, method, flags) and, for the 2.2 mesh bitstream that current
encoders write, the connectivity counts that follow it: faces and points
(sequential) or faces and encoded vertices (edgebreaker). :func:`check_counts`
compares them with the glTF accessors and bounds both by the stream's own size
before anything is decoded. :func:`decode` runs DracoPy (native code), for
a stream whose counts could not be read, in a forked child under
``RLIMIT_AS`` and ``RLIMIT_CPU`` limits set from the stream's size, so a
decoder that crashes or allocates without bound on such input costs one
:class:`rotcli.errors.InputError`, never the process.
"""

import sys
from typing import NamedTuple

from rotcli.errors import InputError

MAGIC = b"DRACO"
#: The header's metadata flag, its mesh encoder type and its two mesh encoding methods.
METADATA_FLAG = 0x8000
MESH, SEQUENTIAL, EDGEBREAKER = 1, 0, 1
#: Decoded bytes (float32 attributes and uint32 indices) allowed per compressed byte, above
#: :data:`OUTPUT_FLOOR`. A 1.3 M-triangle icosphere decodes 31 bytes per byte; 1024 leaves 30x room.
OUTPUT_PER_BYTE = 1024
OUTPUT_FLOOR = 16 << 20
#: Peak memory of DracoPy relative to its decoded output (about 4 measured, on the icosphere).
_PEAK_FACTOR = 6
_CHILD_BASE = 256 << 20


class Header(NamedTuple):
    """What a Draco stream declares before its payload.

    ``faces`` and ``points`` are ``None`` where the header does not give them
    here (other bitstream versions, metadata before the connectivity, point
    clouds); ``points_exact`` tells whether ``points`` is the decoded point
    count (sequential) or a lower bound of it (edgebreaker's encoded vertices,
    which attribute seams split into more points).
    """

    version: tuple
    encoder_type: int
    method: int
    flags: int
    faces: int | None
    points: int | None
    points_exact: bool


def _varint(stream, pos):
    value = shift = 0
    while True:
        if pos >= len(stream):
            raise InputError("the Draco header is truncated")
        byte = stream[pos]
        pos += 1
        value |= (byte & 0x7F) << shift
        if not byte & 0x80:
            return value, pos
        shift += 7
        if shift > 28:
            raise InputError("a count in the Draco header is longer than 5 bytes")


def read_header(stream):
    """The :class:`Header` of a Draco stream.

    Parameters
    ----------
    stream : bytes
        The bufferView's bytes.

    Raises
    ------
    InputError
        The stream does not start with a Draco header, or it is truncated.
    """
    if len(stream) < 11 or stream[:5] != MAGIC:
        raise InputError("the stream is not Draco (no 'DRACO' header)")
    version = (stream[5], stream[6])
    encoder_type, method = stream[7], stream[8]
    flags = int.from_bytes(stream[9:11], "little")
    faces = points = None
    exact = False
    if version == (2, 2) and encoder_type == MESH and not flags & METADATA_FLAG:
        if method == SEQUENTIAL:
            faces, pos = _varint(stream, 11)
            points, _ = _varint(stream, pos)
            exact = True
        elif method == EDGEBREAKER:
            points, pos = _varint(stream, 12)  # after the traversal decoder type
            faces, _ = _varint(stream, pos)
    return Header(version, encoder_type, method, flags, faces, points, exact)


def output_bound(length):
    """Most decoded bytes (float32 values, uint32 indices) a stream of ``length`` bytes may declare."""
    return OUTPUT_FLOOR + OUTPUT_PER_BYTE * length


def check_counts(header, length, attributes, indices):
    """Refuse declared counts that disagree with the accessors or that the stream's size cannot hold.

    Parameters
    ----------
    header : Header
        The stream's header.
    length : int
        The stream's size in bytes.
    attributes : list of (str, int, int, int)
        ``(semantic, accessor index, count, components)`` of the decoded attributes.
    indices : tuple of (int, int) or None
        ``(accessor index, count)`` of the indices, ``None`` for a point primitive.

    Returns
    -------
    int
        The decoded bytes the accessors declare (at most :func:`output_bound`).

    Raises
    ------
    InputError
        A phrase saying which count is impossible.
    """
    if header.faces is not None:
        if indices is not None and indices[1] != 3 * header.faces:
            raise InputError(
                f"the Draco stream declares {header.faces} triangles, accessors[{indices[0]}] declares "
                f"{indices[1]} indices"
            )
        for semantic, index, count, _ in attributes:
            if header.points_exact and count != header.points:
                raise InputError(
                    f"the Draco stream declares {header.points} points, accessors[{index}] ({semantic}) declares "
                    f"{count}"
                )
            if not header.points_exact and not header.points <= count <= 3 * header.faces:
                raise InputError(
                    f"the Draco stream declares {header.points} vertices in {header.faces} triangles, "
                    f"accessors[{index}] ({semantic}) declares {count} values"
                )
    declared = 4 * sum(count * comps for _, _, count, comps in attributes) + 4 * (indices[1] if indices else 0)
    if header.faces is not None:
        declared = max(declared, 12 * header.faces + 4 * header.points)
    if declared > output_bound(length):
        raise InputError(
            f"declares {declared} decoded bytes, more than its {length} compressed bytes can hold "
            f"(at most {output_bound(length)})"
        )
    return declared


def child_limit(declared):
    """Bytes of address space a decoding child may add to its parent's, for ``declared`` decoded bytes."""
    return _CHILD_BASE + _PEAK_FACTOR * declared


def decode(stream, unique_ids, declared, *, isolate):
    """Decode a Draco stream with DracoPy, in a memory-bounded child process when ``isolate`` (on Linux).

    A fork costs 15-90 ms (measured on 2 loaded cores), 40x the decoding of a
    small primitive, so the caller isolates only the streams whose counts
    :func:`read_header` could not read: a header that :func:`check_counts`
    accepted bounds what Draco allocates, and no input has crashed DracoPy
    2.2 in-process (tens of thousands of fuzzed streams).

    Parameters
    ----------
    stream : bytes
        The checked stream.
    unique_ids : iterable of int
        The Draco attribute ids to return.
    declared : int
        The decoded bytes :func:`check_counts` accepted (sets the child's memory limit).
    isolate : bool
        Decode in a child process under ``RLIMIT_AS`` / ``RLIMIT_CPU``.

    Returns
    -------
    tuple
        ``(points, faces, attributes)``: the number of points, the ``(n, 3)`` uint32
        face array or ``None`` (a point cloud) and ``{unique_id: (components, data)}``
        (``None`` for an id the stream lacks).

    Raises
    ------
    InputError
        The stream does not decode, the decoder crashed or it needed more memory
        or time than the limits allow.
    """
    unique_ids = list(unique_ids)
    if not isolate or sys.platform != "linux":  # RLIMIT_AS is Linux's; elsewhere check_counts is the bound
        return _decode_here(stream, unique_ids)
    return _decode_in_child(stream, unique_ids, child_limit(declared))


def _decode_here(stream, unique_ids):
    import DracoPy

    try:
        mesh = DracoPy.decode(stream)
    except MemoryError:
        raise InputError("the Draco stream needs more memory than this process may use") from None
    except Exception as exc:  # DracoPy raises its own types and ValueError for bad streams
        raise InputError(f"the Draco stream does not decode ({type(exc).__name__}: {exc})") from None
    points = getattr(mesh, "points", None)
    if points is None:
        raise InputError("the Draco stream decodes no vertices")
    attributes = {}
    for unique_id in unique_ids:
        attribute = mesh.get_attribute_by_unique_id(unique_id)
        attributes[unique_id] = None if attribute is None else (int(attribute["num_components"]), attribute["data"])
    faces = getattr(mesh, "faces", None)
    return len(points), faces, attributes


def _decode_in_child(stream, unique_ids, extra):
    from rotcli.confined import Confinement, run_confined

    seconds = 30 + len(stream) // (1 << 20) * 10
    try:
        return run_confined(_decode_here, stream, unique_ids, extra_memory=extra, cpu_seconds=seconds)
    except Confinement as exc:
        raise InputError(f"the Draco decoder {exc.reason} on this stream") from None
