"""What rotcli runs on: its stack's versions and what rendering can use (``rotcli --version``, ``doctor``).

:func:`stack_versions` reads versions from the installed distributions'
metadata (:mod:`importlib.metadata`), never by importing the packages, so
``rotcli --version`` starts as fast as before it listed them. :func:`report`
adds what only trying tells: for each offscreen OpenGL platform (EGL, OSMesa)
the renderer, vendor and version strings of a context created in a child
process (``PYOPENGL_PLATFORM`` must be set before PyOpenGL is imported, and a
broken driver may crash or hang the process that tries), or the one-line
reason none was created; whether the Khronos glTF-Validator (node and the npm
package ``gltf-validator``) and a Draco decoder (the ``DracoPy`` module) are
there. Only the platform ``rotcli render`` uses is needed: the others and the
tools are reported, not required.
"""

import os
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

# json, shutil and subprocess are imported by the doctor's functions only: --version stays as light as before

#: Distributions every install has, in the order ``--version`` lists them.
STACK = ("numpy", "trimesh", "manifold3d", "OpenImageIO", "pyrender", "PyOpenGL", "click", "orjson", "lxml")
#: Distributions listed only when installed (the ``dask`` extra).
OPTIONAL = ("dask", "distributed")
#: Offscreen platforms probed, in order; ``rotcli render`` uses ``PYOPENGL_PLATFORM``, else the first.
PLATFORMS = ("egl", "osmesa")
DEFAULT_PLATFORM = PLATFORMS[0]
#: Seconds a platform probe may take (a cold EGL context on llvmpipe takes 1-3 s).
PROBE_TIMEOUT = 30.0
#: The Draco decoder rotcli would use for KHR_draco_mesh_compression.
DRACO_MODULE = "DracoPy"
VALIDATOR_PACKAGE = "gltf-validator"

_VERSION = re.compile(r"^Version:[ \t]*(\S+)", re.M)
_PROBE = """
import json, sys
from rotcli.errors import RotcliError
from rotcli.ops.render.offscreen import gl_strings
try:
    found = gl_strings()
except RotcliError as exc:  # the reason alone: rotcli's hint is for the platform render uses
    found = {"error": " ".join(str(exc.__cause__ or exc).split()) or type(exc.__cause__).__name__}
sys.stdout.write("\\n" + json.dumps(found))
"""


def stack_versions() -> dict[str, Any]:
    """rotcli's, Python's and the stack's versions, from metadata only.

    Returns
    -------
    dict
        ``rotcli`` (str), ``python`` (``{"version", "implementation"}``),
        ``platform`` (e.g. ``"Linux x86_64"``) and ``packages``: distribution
        name -> version, ``None`` for a missing one of :data:`STACK`;
        :data:`OPTIONAL` ones appear only when installed.
    """
    packages = {name: installed_version(name) for name in STACK}
    packages.update((name, found) for name in OPTIONAL if (found := installed_version(name)) is not None)
    machine = os.uname() if hasattr(os, "uname") else None
    return {
        "rotcli": installed_version("rotcli") or "unknown",
        "python": {
            "version": ".".join(map(str, sys.version_info[:3])),
            "implementation": sys.implementation.name.replace("cpython", "CPython").replace("pypy", "PyPy"),
        },
        "platform": f"{machine.sysname} {machine.machine}" if machine else sys.platform,
        "packages": packages,
    }


def installed_version(name):
    """The version of an installed distribution, or ``None``: its metadata's ``Version:`` header.

    Only the header block is read (``importlib.metadata.version`` parses the
    whole file as e-mail, 4x slower over the stack: numpy's holds its README).
    """
    from importlib import metadata

    try:
        found = metadata.distribution(name)
    except metadata.PackageNotFoundError:
        return None
    text = found.read_text("METADATA") or found.read_text("PKG-INFO") or ""
    match = _VERSION.search(text.split("\n\n", 1)[0])
    return match[1] if match else found.version


def version_lines(versions):
    """The text of ``rotcli --version``: ``rotcli X`` first (what scripts parse), then one line each."""
    python = versions["python"]
    lines = [
        f"rotcli {versions['rotcli']}",
        f"Python {python['version']} ({python['implementation']}) on {versions['platform']}",
    ]
    lines += [f"{name} {found or '(not installed)'}" for name, found in versions["packages"].items()]
    return lines


def render_platform():
    """The platform ``rotcli render`` creates its context on: ``PYOPENGL_PLATFORM``, else ``egl``."""
    return (os.environ.get("PYOPENGL_PLATFORM") or DEFAULT_PLATFORM).strip().lower()


def probe_platform(platform, *, timeout=PROBE_TIMEOUT):
    """Create an offscreen OpenGL context on ``platform`` in a child process and read its strings.

    Parameters
    ----------
    platform : str
        A ``PYOPENGL_PLATFORM`` value (``egl``, ``osmesa``).
    timeout : float
        Seconds before the child is killed.

    Returns
    -------
    dict
        ``platform``, ``ok`` (bool), ``renderer``, ``vendor``, ``version``
        (``GL_RENDERER``/``GL_VENDOR``/``GL_VERSION``, ``None`` when not ok) and
        ``error`` (one line, ``None`` when ok).
    """
    import subprocess

    result = {"platform": platform, "ok": False, "renderer": None, "vendor": None, "version": None, "error": None}
    package_root = str(Path(__file__).resolve().parents[3])  # the folder holding rotcli/, for the child's imports
    env = dict(os.environ, PYOPENGL_PLATFORM=platform)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (package_root, env.get("PYTHONPATH")) if p)
    try:
        child = subprocess.run(
            [sys.executable, "-c", _PROBE],
            capture_output=True,
            text=True,
            timeout=timeout,
            env=env,
            stdin=subprocess.DEVNULL,
            check=False,
        )
    except subprocess.TimeoutExpired:
        result["error"] = f"no answer within {timeout:g} s (the probe was stopped)"
        return result
    except OSError as exc:
        result["error"] = f"cannot start {sys.executable}: {_one_line(exc)}"
        return result
    found = _last_json_line(child.stdout)
    if found is None:
        result["error"] = _child_failure(child)
    elif "error" in found:
        result["error"] = found["error"]
    else:
        result.update(ok=True, renderer=found.get("renderer"), vendor=found.get("vendor"), version=found.get("version"))
    return result


def validator_status(start=None):
    """Whether the Khronos glTF-Validator can run: ``node`` on ``PATH`` and the npm package.

    The package is looked for as node resolves it: ``node_modules/gltf-validator``
    in ``start`` (default: the current folder) and every folder above it, then
    beside the rotcli checkout, then in ``NODE_PATH``.

    Returns
    -------
    dict
        ``available`` (bool), ``node`` (path or ``None``), ``node_version``,
        ``package`` (folder or ``None``), ``package_version`` and ``reason``
        (one line when not available, else ``None``).
    """
    import json
    import shutil
    import subprocess

    node = shutil.which("node")
    status: dict[str, Any] = {
        "available": False,
        "node": node,
        "node_version": None,
        "package": None,
        "package_version": None,
        "reason": None,
    }
    for folder in _validator_folders(start):
        manifest = folder / "package.json"
        if manifest.is_file():
            status["package"] = str(folder)
            try:
                status["package_version"] = json.loads(manifest.read_text(encoding="utf-8")).get("version")
            except (OSError, ValueError, AttributeError):
                status["package_version"] = None
            break
    if node is not None:
        try:
            done = subprocess.run(
                [node, "--version"], capture_output=True, text=True, timeout=10, stdin=subprocess.DEVNULL, check=False
            )
            status["node_version"] = done.stdout.strip() or None
        except (OSError, subprocess.TimeoutExpired) as exc:
            status["reason"] = f"node does not run: {_one_line(exc)}"
            return status
    if status["node"] is None:
        status["reason"] = "node is not on PATH"
    elif status["package"] is None:
        status["reason"] = f"the npm package {VALIDATOR_PACKAGE} is not installed (npm install {VALIDATOR_PACKAGE})"
    else:
        status["available"] = True
    return status


def draco_status():
    """Whether the Draco decoder module imports: ``available``, ``module``, ``version``, ``reason``."""
    status = {"available": False, "module": DRACO_MODULE, "version": None, "reason": None}
    try:
        module = __import__(DRACO_MODULE)
    except Exception as exc:  # ImportError, or a broken build raising anything while loading
        status["reason"] = _one_line(exc) or type(exc).__name__
        return status
    status["version"] = installed_version(DRACO_MODULE) or getattr(module, "__version__", None)
    status["available"] = True
    return status


def report(*, platforms: Sequence[str] | None = None, timeout: float = PROBE_TIMEOUT) -> dict[str, Any]:
    """Everything ``rotcli doctor`` says: :func:`stack_versions` plus rendering, validator and Draco.

    Parameters
    ----------
    platforms : sequence of str, optional
        Platforms to probe; by default :data:`PLATFORMS` and the one render
        uses when it is another.
    timeout : float
        Seconds per platform probe.

    Returns
    -------
    dict
        The keys of :func:`stack_versions`, ``rendering`` (``platform``: the
        one render uses, ``usable``: whether it created a context,
        ``platforms``: one :func:`probe_platform` result each, ``hint``: what
        to do when not usable, else ``None``), ``gltf_validator``
        (:func:`validator_status`), ``draco`` (:func:`draco_status`) and
        ``ok``: rendering is usable (nothing else is required).
    """
    used = render_platform()
    names = list(platforms) if platforms is not None else list(PLATFORMS) + ([used] if used not in PLATFORMS else [])
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=len(names)) as pool:  # the children run side by side
        probes = list(pool.map(lambda name: probe_platform(name, timeout=timeout), names))
    by_name = {probe["platform"]: probe for probe in probes}
    usable = by_name[used]["ok"] if used in by_name else probe_platform(used, timeout=timeout)["ok"]
    working = [probe["platform"] for probe in probes if probe["ok"]]
    hint = None
    if not usable:
        from rotcli.ops.render.offscreen import NO_OPENGL_HINT

        hint = f"set PYOPENGL_PLATFORM={working[0]} (it creates a context here)" if working else NO_OPENGL_HINT
    return {
        **stack_versions(),
        "rendering": {"platform": used, "usable": usable, "platforms": probes, "hint": hint},
        "gltf_validator": validator_status(),
        "draco": draco_status(),
        "ok": usable,
    }


def report_lines(found):
    """The text of ``rotcli doctor`` for a :func:`report` dict."""
    lines = version_lines(found)
    rendering = found["rendering"]
    usable = "ok" if rendering["usable"] else "NOT AVAILABLE"
    lines += ["", f"rendering: {usable} (rotcli render uses PYOPENGL_PLATFORM={rendering['platform']})"]
    for probe in rendering["platforms"]:
        if probe["ok"]:
            lines.append(f"  {probe['platform']}: {probe['renderer']} | {probe['vendor']} | OpenGL {probe['version']}")
        else:
            lines.append(f"  {probe['platform']}: no context: {probe['error']}")
    if rendering["hint"]:
        lines.append(f"  fix: {rendering['hint']}")
    validator, draco = found["gltf_validator"], found["draco"]
    if validator["available"]:
        lines.append(
            f"glTF-Validator: {VALIDATOR_PACKAGE} {validator['package_version']} in {validator['package']}, "
            f"node {validator['node_version']}"
        )
    else:
        lines.append(f"glTF-Validator: not available: {validator['reason']}")
    if draco["available"]:
        lines.append(f"Draco decoder: {draco['module']} {draco['version']}")
    else:
        lines.append(f"Draco decoder: not available: {draco['module']}: {draco['reason']}")
    return lines


def _validator_folders(start):
    here = Path(start or os.getcwd()).resolve()
    folders = [parent / "node_modules" / VALIDATOR_PACKAGE for parent in (here, *here.parents)]
    folders.append(Path(__file__).resolve().parents[3] / "node_modules" / VALIDATOR_PACKAGE)
    folders += [Path(p) / VALIDATOR_PACKAGE for p in os.environ.get("NODE_PATH", "").split(os.pathsep) if p]
    return folders


def _last_json_line(text):
    import json

    for raw in reversed((text or "").splitlines()):
        line = raw.strip()
        if line.startswith("{"):
            try:
                found = json.loads(line)
            except ValueError:
                return None
            return found if isinstance(found, dict) else None
    return None


def _child_failure(child):
    """One line for a probe that printed no answer: its signal or exit status and last error line."""
    if child.returncode < 0:
        import signal

        try:
            name = signal.Signals(-child.returncode).name
        except ValueError:
            name = f"signal {-child.returncode}"
        what = f"the probe crashed ({name})"
    else:
        what = f"the probe exited with status {child.returncode}"
    last = [line.strip() for line in (child.stderr or "").splitlines() if line.strip()]
    return f"{what}: {last[-1]}" if last else what


def _one_line(exc):
    return " ".join(str(exc).split())
