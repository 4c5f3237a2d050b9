"""A trimesh resolver that finds glTF URIs the way rotcli's own reader does.

trimesh's :class:`~trimesh.resolvers.FilePathResolver` strips spaces from a
URI and never percent-decodes it, so ``"Box%20With%20Spaces.bin"`` or
``" leading space.png"`` are "missing" to every command that hands a glTF to
trimesh (``info``, ``--check``, ``render``, cross-format ``apply``). This one
decodes with :func:`rotcli.formats.gltf_document.uri_path` (RFC 3986
percent-decoding only) and refuses what resolves outside the asset's folder.
Only the modules that already import trimesh import this one.
"""

from pathlib import Path

from trimesh.resolvers import FilePathResolver

from rotcli.formats.gltf_document import uri_path


class GltfResolver(FilePathResolver):
    """Resolve glTF buffer and image URIs against the asset's folder.

    Parameters
    ----------
    base_dir : str or os.PathLike
        The folder of the ``.gltf`` (or ``.glb``).
    """

    def __init__(self, base_dir):
        super().__init__(str(base_dir))

    def get(self, name):
        """The bytes of the file the URI reference ``name`` names (``KeyError``/``ValueError`` when it cannot)."""
        rel = uri_path(name)
        if not rel:
            raise ValueError(f"not a relative URI: {name!r}")
        base = Path(self.parent).resolve()
        target = (base / rel).resolve()
        if not target.is_relative_to(base):
            raise ValueError(f"URI {name!r} points outside {base}")
        try:
            return target.read_bytes()
        except FileNotFoundError:
            raise KeyError(name) from None
