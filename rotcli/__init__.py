"""rotcli: rotate mesh files losslessly and render before/after pictures.

Layers, data flowing one way: :mod:`rotcli.core` (pure numpy rotation math and
the spec language) → :mod:`rotcli.formats` / :mod:`rotcli.ops` (file formats,
checks, rendering, image comparison) → :mod:`rotcli.cli` (click commands).
"""

__version__ = "0.1.0"
