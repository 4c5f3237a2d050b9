"""rotcli: rotate mesh files losslessly and render before/after pictures.

Layers, data flowing one way: :mod:`rotcli.core` (pure numpy rotation math and
the spec language) → :mod:`rotcli.formats` / :mod:`rotcli.ops` (file formats,
checks, rendering, image comparison) → :mod:`rotcli.api` (the public Python
functions) → :mod:`rotcli.cli` (click commands over those functions).

The public functions are attributes of this package, loaded on first use
(PEP 562), so ``import rotcli`` imports neither numpy nor trimesh::

    import rotcli
    rotcli.matrix("y:90")                                    # 4x4 numpy array
    rotcli.apply_file("part.stl", "part-yup.stl", "zup-to-yup", check=True)

See :mod:`rotcli.api` for every function and :mod:`rotcli.errors` for what they raise.
"""

TYPE_CHECKING = False  # typing.TYPE_CHECKING without importing typing (12 ms); type checkers read it as True
if TYPE_CHECKING:  # what type checkers and editors see; at run time __getattr__ imports each on first use
    from rotcli.api import apply_file, compare_images, doctor, explain, info, matrix, render_file, versions
    from rotcli.records import ApplyRecord, CompareReport, RenderRecord

__version__ = "0.1.0"

#: Public names -> the module that defines them (imported by :func:`__getattr__` when first read).
_LAZY = {
    "matrix": "rotcli.api",
    "explain": "rotcli.api",
    "info": "rotcli.api",
    "compare_images": "rotcli.api",
    "render_file": "rotcli.api",
    "apply_file": "rotcli.api",
    "versions": "rotcli.api",
    "doctor": "rotcli.api",
    "ApplyRecord": "rotcli.records",
    "CompareReport": "rotcli.records",
    "RenderRecord": "rotcli.records",
}

__all__ = [  # the keys of _LAZY (tests/test_api.py checks), spelled out for static tools
    "ApplyRecord",
    "CompareReport",
    "RenderRecord",
    "__version__",
    "apply_file",
    "compare_images",
    "doctor",
    "explain",
    "info",
    "matrix",
    "render_file",
    "versions",
]


def __getattr__(name: str) -> object:
    module_name = _LAZY.get(name)
    if module_name is None:
        raise AttributeError(f"module 'rotcli' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module_name), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})
