"""The files an OBJ needs beside it: the ``.mtl`` files its ``mtllib`` lines name and their textures.

:func:`companions` lists them for :attr:`RotatedFile.copies <rotcli.formats.RotatedFile>`,
so that an output in another folder stays complete; missing ones and ones
outside the input folder are warnings (:class:`~rotcli.errors.RotcliWarning`), not errors.
"""

import re
import warnings
from pathlib import Path, PurePosixPath

from rotcli.errors import RotcliWarning
from rotcli.formats.textnum import NUMBER

#: MTL statements whose last argument is a texture file.
_MAP_KEYWORDS = {
    b"map_ka",
    b"map_kd",
    b"map_ks",
    b"map_ke",
    b"map_ns",
    b"map_d",
    b"map_bump",
    b"bump",
    b"disp",
    b"decal",
    b"norm",
    b"refl",
    b"map_pr",
    b"map_pm",
    b"map_ps",
    b"map_rma",
    b"map_orm",
}


#: MTL texture options and how many arguments each takes (``-o/-s/-t`` take 1 to 3 numbers).
_MAP_OPTIONS = {
    b"-blendu": 1,
    b"-blendv": 1,
    b"-bm": 1,
    b"-boost": 1,
    b"-cc": 1,
    b"-clamp": 1,
    b"-imfchan": 1,
    b"-texres": 1,
    b"-type": 1,
    b"-mm": 2,
    b"-o": 3,
    b"-s": 3,
    b"-t": 3,
}


def _relative_reference(text, folder, base):
    """Resolve a file reference from a ``.obj``/``.mtl``.

    Parameters
    ----------
    text : str
        The reference as written.
    folder : pathlib.Path
        Folder the reference is relative to.
    base : pathlib.Path
        The input folder; references must stay inside it.

    Returns
    -------
    (str or None, pathlib.Path or None, str or None)
        Relative POSIX path under ``base``, the absolute path, and a reason when
        it cannot be copied (``"absolute"`` or ``"outside"``).
    """
    posix = text.replace("\\", "/") if "\\" in text and not (folder / text).exists() else text
    if PurePosixPath(posix).is_absolute() or Path(posix).is_absolute() or re.match(r"^[A-Za-z]:/", posix):
        return None, Path(posix), "absolute"
    base = base.resolve()
    full = (folder / posix).resolve()
    try:
        relative = full.relative_to(base)
    except ValueError:
        return None, full, "outside"
    return relative.as_posix(), full, None


def _mtllib_names(argument, folder):
    """File names on one ``mtllib`` line: the whole text if such a file exists, else each word."""
    text = argument.decode("utf-8", errors="surrogateescape")
    if " " in text.strip() and not (folder / text).is_file():
        return text.split()
    return [text]


def texture_reference(line):
    """The texture file name of one ``.mtl`` line (``map_Kd -s 1 1 1 tex.png`` -> ``tex.png``), else ``None``.

    ``None`` for a line that is no texture statement (:data:`_MAP_KEYWORDS`)
    or names no file; options are skipped and the rest of the line, spaces
    included, is the name.
    """
    words = line.strip().split()
    if len(words) < 2 or words[0].lower() not in _MAP_KEYWORDS:
        return None
    k = 1
    while k < len(words) - 1 and words[k].lower() in _MAP_OPTIONS:
        limit = _MAP_OPTIONS[words[k].lower()]
        k += 1
        taken = 0
        while taken < limit and k < len(words) - 1 and (taken == 0 or re.fullmatch(NUMBER, words[k])):
            k += 1
            taken += 1
    # the rest of the line is the name (it may hold spaces)
    rest = line.strip()
    for word in words[:k]:
        rest = rest[len(word) :].lstrip()
    return rest.decode("utf-8", errors="surrogateescape") if rest else None


def _texture_names(mtl_bytes):
    """Texture file names referenced by an ``.mtl`` file (options skipped), in order."""
    names = (texture_reference(raw) for raw in mtl_bytes.split(b"\n"))
    return [name for name in names if name is not None]


def companions(source, mtllibs):
    """The ``.mtl`` files and textures an OBJ needs beside it.

    Parameters
    ----------
    source : rotcli.formats.Source
    mtllibs : list of (int, bytes)
        Line number and argument of each ``mtllib`` line.

    Returns
    -------
    dict of str to pathlib.Path
        Relative POSIX path (as the output must hold it) -> absolute source file.
        Missing files and references that are absolute or leave the input folder
        are left out with a :class:`~rotcli.errors.RotcliWarning`.
    """
    base = source.base_dir
    name = source.name
    copies = {}
    for _line, argument in mtllibs:
        for mtl_name in _mtllib_names(argument, base):
            relative, full, reason = _relative_reference(mtl_name, base, base)
            if not _usable(name, "mtllib", mtl_name, full, reason, "materials"):
                continue
            copies[relative] = full
            for texture in _texture_names(full.read_bytes()):
                relative_t, full_t, reason_t = _relative_reference(texture, full.parent, base)
                what = f"texture (from {mtl_name})"
                if _usable(name, what, texture, full_t, reason_t, "this texture"):
                    copies.setdefault(relative_t, full_t)
    return copies


def _usable(name, what, reference, full, reason, loses):
    """Warn and return False when a companion cannot be copied beside the output."""
    if reason == "absolute":
        warnings.warn(
            f"{name}: {what} {reference!r} is an absolute path; it is not copied beside the output",
            RotcliWarning,
            stacklevel=3,
        )
        return False
    if reason == "outside":
        warnings.warn(
            f"{name}: {what} {reference!r} is outside the input folder; it is not copied beside the output",
            RotcliWarning,
            stacklevel=3,
        )
        return False
    if not full.is_file():
        warnings.warn(
            f"{name}: {what} {reference!r} not found; the output will lack {loses}",
            RotcliWarning,
            stacklevel=3,
        )
        return False
    return True
