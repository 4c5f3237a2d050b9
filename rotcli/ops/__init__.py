"""Operations on mesh files and pictures, one sub-package per idea.

``run`` (the batch runner: one process pool, Dask) and ``scene`` (files as
world-space meshes, pivots) are at the bottom; ``inspect`` (counts, manifold
properties) and ``render`` (one offscreen picture) build on ``scene``;
``transform`` (apply, check) builds on ``scene``, ``inspect`` and ``run``;
``golden`` (comparisons, baselines, the render batch, reports) on ``render``,
``scene`` and ``run``. No sub-package imports one above it, and no
``__init__.py`` imports its modules, so importing one module loads only what
it needs.

``doctor`` (what rotcli runs on: versions, OpenGL platforms) stands beside
them and imports only ``render``'s offscreen renderer.
"""
