"""The process's one offscreen OpenGL renderer (pyrender on EGL).

A process holds at most one :class:`pyrender.OffscreenRenderer`: created on
first use, resized when a picture has another panel size (pyrender then
reallocates its framebuffer; the context stays), and deleted at exit
(:func:`close_renderer`, registered with :mod:`atexit`). A batch of files
therefore pays for the EGL context once. pyrender contexts belong to one
thread, so every use holds :data:`GL_LOCK`; parallel batches use processes,
each with its own renderer.

``PYOPENGL_PLATFORM`` is set to ``egl`` before pyrender is imported unless the
user chose a platform. Every failure to get or use a context is a
:class:`~rotcli.errors.RenderEnvironmentError` (exit 4) with one hint line.
"""

import atexit
import os
import sys
import threading
import types

import numpy as np

from rotcli.errors import RenderEnvironmentError

NO_OPENGL_HINT = (
    "install Mesa's EGL (Debian/Ubuntu: apt-get install libegl1 libgl1-mesa-dri) or a GPU driver, "
    "and leave PYOPENGL_PLATFORM unset or set it to egl"
)

#: Serialises every use of the shared renderer (pyrender contexts are per thread).
GL_LOCK = threading.RLock()
_RENDERER = None


def import_pyrender():
    """Import pyrender on EGL (unless ``PYOPENGL_PLATFORM`` says otherwise).

    Raises
    ------
    RenderEnvironmentError
        pyrender or PyOpenGL cannot be imported on this machine.
    """
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    _skip_unused_pyrender_modules()
    try:
        import pyrender
    except Exception as exc:  # PyOpenGL raises ImportError, OSError, ValueError... on a bare machine
        raise RenderEnvironmentError(no_opengl_message(exc)) from exc
    return pyrender


def _skip_unused_pyrender_modules():
    """Keep pyrender from importing its on-screen viewer (pyglet) and text renderer (freetype).

    ``import pyrender`` loads both eagerly, about 0.3 s of a cold ``rotcli render``
    (``python -X importtime``: pyrender.viewer 0.16 s, pyrender.font 0.14 s),
    and rotcli draws offscreen without text. Stand-ins take their place when
    pyrender has not been imported yet; using either raises.
    """
    if "pyrender" in sys.modules:
        return

    def unavailable(*_args, **_kwargs):
        raise RenderEnvironmentError("pyrender's viewer and text drawing are not loaded by rotcli")

    viewer = types.ModuleType("pyrender.viewer", "rotcli's stand-in: rotcli never opens a window")
    vars(viewer)["Viewer"] = unavailable
    font = types.ModuleType("pyrender.font", "rotcli's stand-in: rotcli draws no text with pyrender")
    vars(font)["FontCache"] = _NoFonts
    sys.modules.setdefault("pyrender.viewer", viewer)
    sys.modules.setdefault("pyrender.font", font)


class _NoFonts:
    """pyrender's renderer makes a font cache and clears it on delete; rotcli asks it for no font."""

    def __init__(self, font_dir=None):
        self.font_dir = font_dir

    def get_font(self, font_name, font_pt):
        raise RenderEnvironmentError(f"pyrender font {font_name!r} requested, but rotcli loads no fonts")

    def clear(self):
        pass


def shared_renderer(width, height):
    """The process's OffscreenRenderer, sized ``width x height`` (call with :data:`GL_LOCK` held)."""
    global _RENDERER  # noqa: PLW0603 - one renderer per process, its EGL context paid for once
    if _RENDERER is None:
        pyrender = import_pyrender()
        try:
            _RENDERER = pyrender.OffscreenRenderer(width, height)
        except Exception as exc:  # EGL failures surface as AssertionError, ValueError, RuntimeError, ...
            raise RenderEnvironmentError(no_opengl_message(exc)) from exc
        atexit.register(close_renderer)
    _RENDERER.viewport_width = width
    _RENDERER.viewport_height = height
    return _RENDERER


def start_worker(width=16, height=16):
    """Make this process's one renderer: the initializer of a render batch's worker processes.

    Each worker draws every picture it is given with its own renderer, made
    here before its first task (so its EGL context costs the worker's start,
    not its first picture) and resized as pictures need. When no context can
    be made nothing is raised here: the first picture raises the
    :class:`~rotcli.errors.RenderEnvironmentError` and its message (exit 4).
    The workers are forked from a process that has drawn nothing yet (the CLI
    plans the batch first): a child of a process that holds an EGL context
    would hang in Mesa.

    Parameters
    ----------
    width, height : int
        The size to make it at (the batch's panel size).
    """
    try:
        with GL_LOCK:
            shared_renderer(width, height)
    except RenderEnvironmentError:
        pass


def draw(renderer, scene):
    """One frame of ``scene``: ``ndarray (h, w, 3)`` uint8, row 0 at the top."""
    pyrender = import_pyrender()
    try:
        colour, _depth = renderer.render(scene, flags=pyrender.RenderFlags.NONE)
    except Exception as exc:  # a context that was created but cannot draw
        reason = one_line(exc) or type(exc).__name__
        raise RenderEnvironmentError(f"OpenGL could not draw the picture ({reason}); {NO_OPENGL_HINT}") from exc
    return np.ascontiguousarray(colour[:, :, :3], dtype=np.uint8)


def release_scene(renderer, scene):
    """Free the GPU buffers and textures of meshes no longer in ``scene`` (an emptied scene frees all).

    pyrender frees a mesh's buffers only when the *next* frame no longer
    draws it, so without this the last file of a batch would stay uploaded
    until the process ends; with it, memory is flat over a batch.
    """
    pyrender = import_pyrender()
    platform = getattr(renderer, "_platform", None)
    inner = getattr(renderer, "_renderer", None)
    if platform is None or inner is None:
        return
    platform.make_current()
    try:
        inner._update_context(scene, pyrender.RenderFlags.NONE)
    finally:
        platform.make_uncurrent()


def gl_renderer_name():
    """The OpenGL renderer string of the shared context (e.g. ``llvmpipe (LLVM 15.0.6, 256 bits)``)."""
    return gl_strings()["renderer"]


def gl_strings():
    """``renderer``, ``vendor`` and ``version`` strings of the shared context (created if need be)."""
    import_pyrender()
    with GL_LOCK:
        renderer = shared_renderer(*(renderer_size() or (16, 16)))
        renderer._platform.make_current()
        from OpenGL import GL

        try:
            return {
                key: (GL.glGetString(name) or b"").decode(errors="replace")
                for key, name in (("renderer", GL.GL_RENDERER), ("vendor", GL.GL_VENDOR), ("version", GL.GL_VERSION))
            }
        finally:
            renderer._platform.make_uncurrent()


def renderer_size():
    """``(width, height)`` of the shared renderer, or ``None`` when there is none yet."""
    renderer = _RENDERER
    return None if renderer is None else (renderer.viewport_width, renderer.viewport_height)


def close_renderer():
    """Delete the process's shared OpenGL renderer (registered with :mod:`atexit`)."""
    global _RENDERER
    with GL_LOCK:
        renderer, _RENDERER = _RENDERER, None
        if renderer is not None:
            try:
                renderer.delete()
            except Exception:  # the context may already be gone at interpreter exit
                pass


def no_opengl_message(exc):
    """The one-line exit-4 message for a context that cannot be created."""
    platform = os.environ.get("PYOPENGL_PLATFORM", "egl")
    reason = one_line(exc) or type(exc).__name__
    return f"cannot create an OpenGL context (PYOPENGL_PLATFORM={platform}: {reason}); {NO_OPENGL_HINT}"


def one_line(exc):
    """An exception's text on one line."""
    return " ".join(str(exc).split())
