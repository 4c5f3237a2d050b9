"""The material files and texture images a picture draws, found as the usual viewers find them, or warned about.

An OBJ's ``mtllib`` files and their ``map_Kd`` images are looked up here, not
by trimesh (which reads only the first ``mtllib``, looks textures up beside the
OBJ, never beside the MTL, and takes ``map_Kd -s 1 1 1 tex.png`` or
``.\\tex.png`` as the file name): a reference is tried as written, with ``\\``
as ``/``, in any letter case (a file exported on Windows or macOS), and last as
its file name alone, relative to the folder of the file that names it. trimesh
then reads one material text in which every ``map_Kd`` names a file found
here (:class:`ObjAssets`). A glTF's images are decoded once before trimesh
reads them (:func:`check_gltf_images`).

Whatever cannot be drawn -- a material library or a texture that is missing,
unreadable or does not decode, a material that no library defines -- is one
:class:`~rotcli.errors.RotcliWarning` per problem, naming the file asked for
and where it was looked for; the render batch collects them into its records
(stderr, report.json, HTML, JUnit), and ``render --strict`` fails on them.
"""

import os
import re
import warnings
from io import BytesIO
from pathlib import Path, PurePosixPath, PureWindowsPath

from rotcli.errors import RotcliWarning

#: ``mtllib`` and ``usemtl`` lines of an OBJ.
_OBJ_MATERIAL_LINE = re.compile(rb"(?m)^[ \t]*(mtllib|usemtl)[ \t]+([^\r\n]*?)[ \t]*\r?$")
#: What stands in an MTL given to trimesh for the n-th texture found here.
_TOKEN = "rotcli-texture-{}"


def find_file(reference, folder, base=None):
    """The file ``reference`` names relative to ``folder``, found as viewers find it.

    Tried in order: as written; with ``\\`` read as ``/``; each of those with
    every path part matched in any letter case when the exact name is absent;
    then the file name alone in ``folder`` (an absolute path of the machine that
    exported the file). A file outside ``base`` is never taken (as rotcli reads
    no glTF URI outside the asset's folder).

    Parameters
    ----------
    reference : str
        The name as written in the file (``textures\\Tex.png``).
    folder : pathlib.Path
        The folder of the file that holds the reference.
    base : pathlib.Path, optional
        The input's folder (default ``folder``).

    Returns
    -------
    (pathlib.Path or None, list of str, pathlib.Path or None)
        The file found (``None``: none), the relative forms looked for (for
        messages), and a file that was found outside ``base`` and left alone.
    """
    forms = [reference]
    if "\\" in reference:
        forms.append(reference.replace("\\", "/"))
    alone = PureWindowsPath(reference).name
    if alone and alone not in forms:
        forms.append(alone)
    fence = Path(os.path.abspath(folder if base is None else base)).resolve()
    outside = None
    for form in forms:
        found = _lookup(folder, form)
        if found is not None and not found.resolve().is_relative_to(fence):
            outside = outside or found.resolve()
        elif found is not None:
            return found, forms, None
    return None, forms, outside


def _lookup(folder, relative):
    """``folder / relative`` if it is a file, else the one file whose path parts match in any letter case."""
    exact = folder / relative
    if exact.is_file():
        return exact
    current = Path(folder)
    pure = PurePosixPath(relative)
    parts = pure.parts
    if pure.is_absolute():
        current, parts = Path(parts[0]), parts[1:]
    for part in parts:
        if part in ("", "."):
            continue
        if part == "..":
            current = current.parent
            continue
        candidate = current / part
        if not candidate.exists():
            try:
                names = sorted(os.listdir(current))
            except OSError:
                return None
            matches = [name for name in names if name.casefold() == part.casefold()]
            if not matches:
                return None
            candidate = current / matches[0]
        current = candidate
    return current if current.is_file() else None


def _looked(folder, forms):
    """``looked in /dir for a.png and b.png, in any letter case`` (the end of a not-found message)."""
    names = forms[0] if len(forms) == 1 else f"{', '.join(forms[:-1])} and {forms[-1]}"
    return f"looked in {os.path.abspath(folder)} for {names}, in any letter case"


def _quoted(text):
    """``'text'`` as written (``repr`` would double a Windows path's backslashes)."""
    return f"'{text}'"


def decode_problem(data):
    """Why image bytes do not decode (Pillow, as trimesh reads them), or ``None`` when they do."""
    from PIL import Image

    try:
        with Image.open(BytesIO(data)) as image:
            image.load()
    except Exception as exc:  # Pillow raises many types for a broken image
        from rotcli.ops.render.offscreen import one_line

        return one_line(exc) or type(exc).__name__
    return None


class ObjAssets:
    """A trimesh resolver for one OBJ: its material libraries merged, each ``map_Kd`` naming a file found here.

    trimesh's OBJ reader asks a resolver for the first ``mtllib`` name and then
    for each ``map_Kd`` name of that text: it gets the merged text of every
    library found (:func:`find_file`), whose ``map_Kd`` lines name tokens for
    the images found and decoded; a texture that is not is left out with a
    warning, so its material is drawn in its colour.

    Parameters
    ----------
    path : pathlib.Path
        The OBJ file.
    data : bytes
        Its text (UTF-8).
    name : str
        What warnings call the file (as given on the command line).

    Attributes
    ----------
    textures : dict of str to (str, bytes)
        Token -> (the name as written in its MTL, the image's bytes).
    """

    def __init__(self, path, data, name):
        self.file_name = path.name
        self.parent = str(path.parent)
        self.name = name
        self.textures = {}
        self._found = {}
        libraries: list[str] = []
        used: list[str] = []
        if b"mtllib" in data or b"usemtl" in data:
            for match in _OBJ_MATERIAL_LINE.finditer(data):
                text = match.group(2).decode("utf-8", errors="surrogateescape")
                (libraries if match.group(1) == b"mtllib" else used).append(text)
        self._material_text, defined, complete = self._libraries(path.parent, libraries)
        missing = sorted({m for m in used if m and m not in defined})
        if missing and complete and libraries:  # without any mtllib nothing was asked for that is missing
            where = ", ".join(_quoted(lib) for lib in libraries)
            noun = "material" if len(missing) == 1 else "materials"
            warnings.warn(
                f"{name}: {noun} {', '.join(_quoted(m) for m in missing)} (usemtl) not defined in {where}; "
                "drawn in the default colour",
                RotcliWarning,
                stacklevel=2,
            )

    def _libraries(self, folder, libraries):  # folder: the OBJ's, which no file read may leave
        """(merged MTL text, material names defined, whether every library was read)."""
        lines: list[bytes] = []
        defined: set[str] = set()
        complete = True
        for argument in libraries:
            names = [argument] if find_file(argument, folder)[0] is not None else argument.split() or [argument]
            for library in names:
                found, forms, outside = find_file(library, folder)
                if outside is not None:
                    complete = False
                    warnings.warn(
                        f"{self.name}: material library {_quoted(library)} (mtllib) is {outside}, outside the "
                        f"input's folder {os.path.abspath(folder)}: not read; its materials are drawn in the "
                        "default colour",
                        RotcliWarning,
                        stacklevel=3,
                    )
                    continue
                if found is None:
                    complete = False
                    warnings.warn(
                        f"{self.name}: material library {_quoted(library)} (mtllib) not found; "
                        f"{_looked(folder, forms)}; its materials are drawn in the default colour",
                        RotcliWarning,
                        stacklevel=3,
                    )
                    continue
                try:
                    text = found.read_bytes()
                except OSError as exc:
                    complete = False
                    warnings.warn(
                        f"{self.name}: material library {_quoted(library)} (mtllib) cannot be read: "
                        f"{exc.strerror or exc} ({found}); its materials are drawn in the default colour",
                        RotcliWarning,
                        stacklevel=3,
                    )
                    continue
                lines += self._material_lines(text, library, found.parent, folder, defined)
        return b"\n".join(lines), defined, complete

    def _material_lines(self, text, library, folder, base, defined):
        """The lines of one MTL as trimesh gets them (``map_Kd`` naming a token, or left out)."""
        from rotcli.formats.obj_materials import texture_reference

        lines = []
        for line in text.splitlines():
            words = line.split()
            keyword = words[0].lower() if words else b""
            if keyword == b"newmtl":
                defined.add(b" ".join(words[1:]).decode("utf-8", errors="surrogateescape"))
            elif keyword == b"map_kd":
                reference = texture_reference(line)
                token = None if reference is None else self._texture(reference, library, folder, base)
                if token is not None:
                    lines.append(f"map_Kd {token}".encode("ascii"))
                continue
            lines.append(line)
        return lines

    def _texture(self, reference, library, folder, base):
        """The token of a texture found and decoded, else ``None`` with a warning (one per file named)."""
        key = (str(folder), reference)
        if key not in self._found:
            self._found[key] = self._find_texture(reference, library, folder, base)
        return self._found[key]

    def _find_texture(self, reference, library, folder, base):
        what = f"{self.name}: texture {_quoted(reference)} (map_Kd in {library})"
        found, forms, outside = find_file(reference, folder, base)
        if outside is not None:
            warnings.warn(
                f"{what} is {outside}, outside the input's folder {os.path.abspath(base)}: not read; drawn without it",
                RotcliWarning,
                stacklevel=5,
            )
            return None
        if found is None:
            warnings.warn(f"{what} not found; {_looked(folder, forms)}; drawn without it", RotcliWarning, stacklevel=5)
            return None
        try:
            data = found.read_bytes()
        except OSError as exc:
            warnings.warn(
                f"{what} cannot be read: {exc.strerror or exc} ({found}); drawn without it", RotcliWarning, stacklevel=5
            )
            return None
        problem = decode_problem(data)
        if problem is not None:
            warnings.warn(f"{what} does not decode: {problem} ({found}); drawn without it", RotcliWarning, stacklevel=5)
            return None
        token = _TOKEN.format(len(self.textures))
        self.textures[token] = (reference, data)
        return token

    def __getitem__(self, name):
        return self.get(name)

    def get(self, name):
        """The bytes of a texture token, else the merged material text (what trimesh asks ``mtllib`` for)."""
        if name in self.textures:
            return self.textures[name][1]
        if not self._material_text:
            raise FileNotFoundError(name)  # trimesh then draws without materials; the warnings said why
        return self._material_text

    def texture_name(self, token):
        """The name a token stands for, as written in its MTL (``token`` itself when it is none of ours)."""
        return self.textures.get(token, (token, b""))[0]


def check_gltf_images(document, name):
    """Warn about each image of a glTF document that a texture uses but that does not decode.

    Parameters
    ----------
    document : rotcli.formats.gltf_document.Document
        The checked document, loaded with ``images_optional=True``.
    name : str
        What warnings call the file.
    """
    from rotcli.formats.gltf_document import decode_data_uri

    used = {t.get("source") for t in document.items("textures") if isinstance(t, dict)}
    for index, image in enumerate(document.items("images")):
        if index not in used or not isinstance(image, dict):
            continue
        where = f"images[{index}]"
        if index in document.missing_images:
            rel, looked = document.missing_images[index]
            warnings.warn(
                f"{name}: image {rel!r} ({where}) is missing: looked for {looked}; drawn without it",
                RotcliWarning,
                stacklevel=2,
            )
            continue
        if image.get("mimeType") == "image/ktx2":
            label = repr(image.get("uri", f"bufferView {image.get('bufferView')}"))
            warnings.warn(
                f"{name}: image {label} ({where}) is KTX2, which rotcli does not decode; drawn without it",
                RotcliWarning,
                stacklevel=2,
            )
            continue
        try:
            if index in document.image_files:
                label, file = document.image_files[index]
                data = file.read_bytes()
                label = repr(label)
            elif isinstance(image.get("uri"), str):
                label, data = "(data: URI)", decode_data_uri(document, image["uri"], where)
            elif isinstance(image.get("bufferView"), int):
                label, data = f"(bufferView {image['bufferView']})", _view_bytes(document, image["bufferView"])
            else:
                continue
        except Exception as exc:  # an unreadable file or a bad view: the image cannot be drawn either way
            from rotcli.ops.render.offscreen import one_line

            problem = one_line(exc) or type(exc).__name__
            warnings.warn(
                f"{name}: image {where} cannot be read: {problem}; drawn without it", RotcliWarning, stacklevel=2
            )
            continue
        problem = decode_problem(data)
        if problem is not None:
            warnings.warn(
                f"{name}: image {label} ({where}) does not decode: {problem}; drawn without it",
                RotcliWarning,
                stacklevel=2,
            )


def _view_bytes(document, index):
    """The bytes of bufferView ``index``."""
    view = document.items("bufferViews")[index]
    start = int(view.get("byteOffset", 0))
    return bytes(memoryview(document.buffer(view["buffer"]))[start : start + int(view["byteLength"])])


def untextured_warning(name, geometry, assets=None):
    """Warn when ``geometry``'s material has a texture its faces cannot show (no texture coordinates).

    ``assets``: the :class:`ObjAssets` the file was read with, for the texture's name as written.
    """
    visual = geometry.visual
    if visual.kind != "texture" or getattr(visual, "uv", None) is not None:
        return
    material = getattr(visual, "material", None)
    image = getattr(material, "image", None) or getattr(material, "baseColorTexture", None)
    if image is None:
        return
    texture = getattr(image, "info", {}).get("file_path", "")
    if isinstance(assets, ObjAssets):
        texture = assets.texture_name(texture)
    label = f"texture {_quoted(texture)}" if texture else "its texture"
    warnings.warn(
        f"{name}: material {getattr(material, 'name', '')!r}: {label} is not drawn: the faces using it have "
        "no texture coordinates (vt / TEXCOORD_0); drawn in its colour",
        RotcliWarning,
        stacklevel=2,
    )
