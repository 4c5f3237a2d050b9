"""pytest plugin for rendering and golden-image tests (loaded by ``pytest_plugins`` in conftest.py).

- ``--update-golden``: rewrite ``tests/golden/*.png`` from the current renders
  instead of comparing (then review the pictures and commit them).
- ``gl`` fixture: skips the test, with the reason, only when no EGL/OpenGL
  context can be created on this machine.
"""

from pathlib import Path

import pytest

GOLDEN = Path(__file__).resolve().parent / "golden"


def pytest_addoption(parser):
    parser.addoption(
        "--update-golden",
        action="store_true",
        default=False,
        help="rewrite tests/golden/*.png from the current renders instead of comparing",
    )


@pytest.fixture
def update_golden(request):
    """True when pytest runs with ``--update-golden``."""
    return request.config.getoption("--update-golden")


@pytest.fixture(scope="session")
def gl():
    """The OpenGL renderer string; skips when no context can be created."""
    from rotcli.errors import RenderEnvironmentError
    from rotcli.ops.render import render

    try:
        return render.gl_renderer_name()
    except RenderEnvironmentError as exc:
        pytest.skip(f"no EGL/OpenGL context on this machine: {exc}")
