"""OBJ text: its byte-order marks and encodings, and the ranked problems its readers report.

An OBJ is bytes read as they are (UTF-8, ASCII or any ASCII-compatible text),
or UTF-16 LE/BE after its byte-order mark, which the readers turn into UTF-8
and the writer back into UTF-16. A problem carries a *rank*: the order in
which the whole-file reading of :mod:`rotcli.formats.obj` meets it, so the
streamed reading, which sees the file piece by piece, reports the same one.
"""

from rotcli.errors import InputError

#: Ranks of the problems an OBJ can have, in the order the whole-file reading
#: meets them (the streamed reading reports the same one).
DECODING, NUL, MALFORMED, RANGE, NO_VERTICES = range(5)


def ranked_error(rank: int, message: str) -> InputError:
    """An :class:`~rotcli.errors.InputError` with its ``rank``, which orders it against the problems of other pieces.

    A plain ``InputError`` (not a subclass), so that every command, the batch
    runners included, reports it by its class as it reports any other.
    """
    error = InputError(message)
    error.rank = rank
    return error


def nul_message(name):
    """The message for a file with NUL bytes (binary data, or UTF-16 without its mark)."""
    return f"{name}: contains NUL bytes; not a text OBJ file (UTF-16 text needs a byte-order mark)"


def no_vertices_message(name):
    """The message for a file without ``v`` lines."""
    return f"{name}: no vertices ('v' lines); not an OBJ mesh"


UTF8_BOM = b"\xef\xbb\xbf"
#: UTF-16 byte-order marks and their codecs.
_UTF16 = ((b"\xff\xfe", "utf-16-le"), (b"\xfe\xff", "utf-16-be"))
#: UTF-32 byte-order marks (the little-endian one starts like UTF-16's).
_UTF32 = (b"\xff\xfe\x00\x00", b"\x00\x00\xfe\xff")


def text_encoding(head: bytes, name: str) -> tuple[bytes, str | None]:
    """The byte-order mark an OBJ starts with and the codec of the text after it.

    Parameters
    ----------
    head : bytes
        The file's first bytes (4 are enough).
    name : str
        For messages.

    Returns
    -------
    bom : bytes
        ``b""``, the UTF-8 mark or a UTF-16 mark; kept as it is in the output.
    codec : str or None
        ``"utf-16-le"``/``"utf-16-be"``, or ``None`` for bytes read as they are
        (UTF-8, ASCII, or any other ASCII-compatible text).

    Raises
    ------
    InputError
        UTF-32, which no OBJ reader reads.
    """
    if head.startswith(_UTF32):
        raise ranked_error(DECODING, f"{name}: UTF-32 text is not supported; save the OBJ as UTF-8 or UTF-16")
    if head.startswith(UTF8_BOM):
        return UTF8_BOM, None
    for bom, codec in _UTF16:
        if head.startswith(bom):
            return bom, codec
    return b"", None


def utf8_text(raw, codec, name, offset):
    """Text after the byte-order mark as UTF-8 bytes (``raw`` itself when ``codec`` is ``None``).

    Parameters
    ----------
    raw : bytes
    codec : str or None
    name : str
    offset : int
        Where ``raw`` starts in the file, for the message.

    Raises
    ------
    InputError
        Bytes that are not valid text in ``codec``, naming the byte offset.
    """
    if codec is None:
        return raw
    try:
        return raw.decode(codec).encode("utf-8")
    except UnicodeDecodeError as exc:
        where = offset + exc.start
        raise ranked_error(DECODING, f"{name}: byte {where}: not valid {codec.upper()} text ({exc.reason})") from None


def encoded_text(text, codec):
    """UTF-8 ``text`` back in ``codec`` (the inverse of :func:`utf8_text`)."""
    return text if codec is None else text.decode("utf-8").encode(codec)


def utf8_source(source):
    """The OBJ with its text in UTF-8 and no byte-order mark, for readers that know only that (trimesh).

    Parameters
    ----------
    source : rotcli.formats.Source

    Returns
    -------
    rotcli.formats.Source
        ``source`` itself when it has no byte-order mark.

    Raises
    ------
    InputError
        As :func:`utf8_text`.
    """
    from rotcli.formats import Source

    bom, codec = text_encoding(source.data[:4], source.name)
    if not bom:
        return source
    return Source(utf8_text(source.data[len(bom) :], codec, source.name, len(bom)), source.path, source.format)


def utf16_cut(data, codec):
    """Length of the longest prefix of ``data`` that ends between two UTF-16 code points."""
    cut = len(data) & ~1
    if cut and 0xD8 <= data[cut - 1 if codec == "utf-16-le" else cut - 2] <= 0xDB:
        cut -= 2  # a high surrogate: its pair is in the next block
    return cut
