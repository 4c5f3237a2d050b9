"""Every ``$`` example of README.md runs as shown (the Python blocks run in tests/test_api.py).

A fenced block whose lines start with ``$ `` is one shell session: its
commands run in order in one ``bash`` (so ``echo $?``, ``$!`` and
``${PIPESTATUS[0]}`` mean what they say), with standard error merged into
standard output, in a fresh folder holding the example files (:func:`files`),
with the installed ``rotcli`` first on ``PATH`` and ``CI`` unset. The lines
after a command, up to the next ``$``, are its whole output; a command with
none shown must print nothing.

What the environment decides is normalised, on both sides, and nothing else:

- an output line ``...`` stands for any number of lines (``explain`` shows a
  few of its 24 Euler rows);
- ``"seconds": <number>`` in ``--json`` records is a wall time;
- ``rotcli doctor`` describes the machine (versions, the OpenGL strings of
  each platform, where the validator is), so its lines are compared by their
  labels: the package names, ``rendering``, each platform, the validator, the
  decoder;
- the numbers of picture comparisons (mean, RMS and max error, PSNR, pixel
  positions, shares of pixels: the lines ``compare`` prints and the golden
  failures) depend on the OpenGL renderer's rasterisation, so they are compared
  as ``N``; verdicts, counts of pictures, names and exit codes are exact;
- ``sleep S; kill`` means "kill it while it writes": the test waits for
  rotcli's temporary file instead of a fixed time, which a loaded machine
  would outrun;
- multi-machine examples run on this one: ``tcp://HOST:8786`` is a scheduler
  the test starts on a free local port (``dask scheduler`` and ``dask
  worker`` lines start in the background and are stopped at the end), and
  ``/shared/`` is a folder of the test's.

Blocks that render skip, with the reason, where no EGL context can be created
(as every rendering test does).
"""

import os
import re
import shutil
import signal
import socket
import struct
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO, SAMPLES

README = REPO / "README.md"
BIN = Path(sys.executable).parent

FENCE = re.compile(r"^(?P<indent>\s*)```(?P<info>\S*)\s*$")
PICTURE_LINE = re.compile(r"mean error|max error|pixels \(|% of pixels over")
NUMBER = re.compile(r"\d+(?:\.\d+)?(?:e[+-]?\d+)?")
SECONDS = re.compile(r'"seconds": [0-9.e+-]+')
KILL_AFTER_SLEEP = re.compile(r"sleep [0-9.]+; kill")
MACHINE_REPORT = re.compile(r"^rotcli doctor\b(?!.*--json)")
DASK_DAEMON = re.compile(r"^dask (scheduler|worker)\b")


@dataclass
class Command:
    text: str
    expected: list = field(default_factory=list)


@dataclass
class Session:
    line: int
    commands: list


def sessions(text):
    """The ``$`` blocks of a Markdown text, each a :class:`Session` of commands and their shown output."""
    found = []
    lines = text.splitlines()
    index = 0
    while index < len(lines):
        opening = FENCE.match(lines[index])
        index += 1
        if not opening:
            continue
        indent, info, start = len(opening["indent"]), opening["info"], index
        body = []
        while index < len(lines) and not FENCE.match(lines[index]):
            body.append(lines[index][indent:])
            index += 1
        index += 1
        if info or not any(line.startswith("$ ") for line in body):
            continue
        commands = []
        continued = False
        for line in body:
            if line.startswith("$ "):
                commands.append(Command(line[2:]))
            elif continued:
                commands[-1].text += "\n" + line
            elif commands:
                commands[-1].expected.append(line)
            continued = line.endswith("\\")
        found.append(Session(start, commands))
    return found


SESSIONS = sessions(README.read_text(encoding="utf-8"))


def test_the_readme_has_shell_examples_and_the_parser_reads_them():
    assert len(SESSIONS) >= 10
    # every "$ " line of the README is a command of some session: none is left out untested
    shown = re.findall(r"^\s*\$ ", README.read_text(encoding="utf-8"), flags=re.M)
    assert sum(len(s.commands) for s in SESSIONS) == len(shown)
    sample = sessions("text\n```\n$ a \\\n   b\nout 1\n\nout 2\n$ c\n```\n```make\n$ not a session\n```\n")
    assert [(c.text, c.expected) for c in sample[0].commands] == [("a \\\n   b", ["out 1", "", "out 2"]), ("c", [])]
    assert len(sample) == 1


# --- the example files -----------------------------------------------------------------------------


def _binary_stl(path, facets, seed):
    rng = np.random.default_rng(seed)
    records = np.zeros(facets, dtype=[("f", "<f4", (12,)), ("a", "<u2")])
    records["f"] = rng.standard_normal((facets, 12), dtype=np.float32)
    path.write_bytes(path.stem.encode().ljust(80) + struct.pack("<I", facets) + records.tobytes())


def _plain_obj(path):
    """sample_meshes/bracket.obj without its material lines: an OBJ with no companion files."""
    lines = (SAMPLES / "bracket.obj").read_text().splitlines()
    path.write_text("\n".join(line for line in lines if not line.startswith(("mtllib", "usemtl"))) + "\n")


def _nan_normal_glb(path):
    """sample_meshes/bracket.glb with NORMAL element 7 (accessors[1]) set to NaN."""
    data = bytearray((SAMPLES / "bracket.glb").read_bytes())
    json_length = struct.unpack_from("<I", data, 12)[0]
    bin_start = 20 + json_length + 8
    struct.pack_into("<f", data, bin_start + 720 + 7 * 12, float("nan"))  # bufferViews[1] starts at 720
    path.write_bytes(bytes(data))


def _render(args, cwd):
    done = subprocess.run(
        [str(BIN / "rotcli"), "render", *args], cwd=cwd, capture_output=True, text=True, timeout=300, check=False
    )
    assert done.returncode == 0, done.stderr


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """The folder every session starts from (hard-linked into a fresh copy for each).

    - everything in sample_meshes/ (``bracket.*``, ``bracket_ascii.stl``,
      ``bracket_zup.stl``, ``textures/``), and ``part.stl``, a copy of
      ``bracket_zup.stl``;
    - ``tray.stl``: 6,000 random facets (300 KB, more than a pipe or
      ``ulimit -f 100`` holds); ``big.stl``: 1,000,000 (50 MB, long enough
      to be interrupted);
    - ``bad.stl``: ASCII STL with a word for a number on line 4;
      ``scan.glb``: the bracket with a NaN normal; ``scan.obj`` /
      ``u32.obj``: the bracket in UTF-16 LE / UTF-32, each after its
      byte-order mark;
    - ``models/``: two OBJ files without materials;
    - ``assets/`` and ``golden/``: a batch for golden checks (built where the
      session needs it, see :func:`golden_files`).
    """
    root = tmp_path_factory.mktemp("readme-files")
    for item in SAMPLES.iterdir():
        if item.is_file() and item.suffix != ".py":
            shutil.copy2(item, root / item.name)
    shutil.copytree(SAMPLES / "textures", root / "textures")
    shutil.copy2(SAMPLES / "bracket_zup.stl", root / "part.stl")
    _binary_stl(root / "tray.stl", 6_000, seed=1)
    _binary_stl(root / "big.stl", 1_000_000, seed=2)
    (root / "bad.stl").write_text(
        "solid bad\nfacet normal 0 0 1\nouter loop\nvertex 0 0 zero\nvertex 1 0 0\n"
        "vertex 0 1 0\nendloop\nendfacet\nendsolid bad\n"
    )
    _nan_normal_glb(root / "scan.glb")
    text = (SAMPLES / "bracket.obj").read_text()
    (root / "scan.obj").write_bytes(b"\xff\xfe" + text.encode("utf-16-le"))
    (root / "u32.obj").write_bytes(b"\xff\xfe\x00\x00" + text.encode("utf-32-le"))
    (root / "models").mkdir()
    _plain_obj(root / "models" / "bracket.obj")
    _plain_obj(root / "models" / "plate.obj")
    return root


def golden_files(root):
    """``assets/`` and its baselines in ``golden/``: two pass, one fails, one has none, one is malformed.

    The baselines are this machine's own renders (at 256 px, the README's
    size), so the passes and the failure do not depend on the renderer;
    ``bracket.png``'s baseline is the bracket turned 3° (a real difference).
    """
    assets, golden = root / "assets", root / "golden"
    assets.mkdir()
    golden.mkdir()
    shutil.copy2(SAMPLES / "bracket.glb", assets / "bracket.glb")
    shutil.copy2(SAMPLES / "bracket_zup.stl", assets / "part.stl")
    _plain_obj(assets / "plate.obj")
    _binary_stl(assets / "tray.stl", 200, seed=3)
    glb = bytearray((SAMPLES / "bracket.glb").read_bytes()[:24])
    struct.pack_into("<I", glb, 8, len(glb))  # a GLB whose JSON chunk says it is longer than the file
    (assets / "wheel.glb").write_bytes(bytes(glb))
    turned = subprocess.run(
        [str(BIN / "rotcli"), "apply", "assets/bracket.glb", "-r", "y:3", "-o", "turned/bracket.glb"],
        cwd=root,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert turned.returncode == 0, turned.stderr
    _render(["turned/bracket.glb", "--size", "256", "-o", "golden/bracket.png"], root)
    shutil.rmtree(root / "turned")
    for name in ("part.stl", "plate.obj"):
        _render([f"assets/{name}", "--size", "256", "-o", f"golden/{Path(name).stem}.png"], root)


# --- running a session -------------------------------------------------------------------------------


def _free_port():
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _normalise(lines, *, pictures):
    out = []
    for line in lines:
        text = SECONDS.sub('"seconds": N', line.rstrip())
        out.append(NUMBER.sub("N", text) if pictures and PICTURE_LINE.search(text) else text)
    while out and not out[-1]:
        out.pop()
    return out


def _label(line):
    """What a line of a machine report is about: ``egl`` of ``  egl: llvmpipe ...``, ``numpy`` of ``numpy 2.4.6``."""
    if ": " in line:
        return line.split(": ", 1)[0]
    words = line.split()
    return line[: len(line) - len(line.lstrip())] + words[0] if words else ""


def _matches(expected, actual):
    """Line-by-line equality where an expected line ``...`` stands for any number of lines."""
    if not expected:
        return not actual
    if expected[0].strip() == "...":
        return any(_matches(expected[1:], actual[i:]) for i in range(len(actual) + 1))
    return bool(actual) and expected[0] == actual[0] and _matches(expected[1:], actual[1:])


def _marker(number):
    """A line that marks where a command's output starts, keeping ``$?`` for a following ``echo $?``."""
    return f"__status=$?; echo '@@{number}@@'; (exit $__status)"


def _script(commands, address):
    """The session as one bash script printing a marker before each command's output."""
    parts = ["exec 2>&1", "shopt -s globstar"]
    for number, command in enumerate(commands):
        text = command.text.replace("tcp://HOST:8786", address).replace("/shared/", "shared/")
        # wait for the temporary file of the rotcli started in the background, not a fixed time
        text = KILL_AFTER_SLEEP.sub(
            "for _ in $(seq 6000); do compgen -G 'out/.rotcli-*.tmp' >/dev/null && break; sleep 0.01; done; kill", text
        )
        parts += [_marker(number), text]
    parts.append(_marker(len(commands)))
    return "\n".join(parts) + "\n"


def _environment():
    env = {k: v for k, v in os.environ.items() if k != "CI" and not k.startswith("ROTCLI_")}
    env["PATH"] = f"{BIN}{os.pathsep}{env.get('PATH', '')}"
    env["LC_ALL"] = "C.UTF-8"
    return env


def _start_cluster(daemons, folder, env):
    """Start the session's ``dask scheduler`` / ``dask worker`` lines on this machine; return the address."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    processes = []
    for number, command in enumerate(daemons):
        argv = command.text.split("#")[0].split()
        argv[0] = str(BIN / "dask")
        if argv[1] == "scheduler":
            argv += ["--host", "127.0.0.1", "--port", str(port), "--no-dashboard"]
        else:
            argv = [a.replace("tcp://HOST:8786", address) for a in argv] + ["--no-dashboard"]
        log = open(folder / f"dask-{number}.log", "wb")  # noqa: SIM115 - closed with the process
        processes.append(
            (subprocess.Popen(argv, cwd=folder, env=env, stdout=log, stderr=log, start_new_session=True), log)
        )
        if argv[1] == "scheduler":
            _wait_for_port(port)
    _wait_for_workers(address, len(daemons) - 1, folder, env)
    return address, processes


def _wait_for_port(port, timeout=120):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with socket.socket() as probe:
            if probe.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.1)
    raise AssertionError(f"no scheduler on port {port}")


def _wait_for_workers(address, count, folder, env):
    code = (
        f"import distributed; c = distributed.Client({address!r}, timeout=60); "
        f"c.wait_for_workers({count}, timeout=120); c.close()"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=folder, env=env, capture_output=True, text=True, timeout=300, check=False
    )
    assert done.returncode == 0, done.stderr


def _stop(processes):
    for process, _ in processes:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGTERM)
    for process, log in processes:
        try:
            process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
        log.close()


def _needs_gl(session):
    """Whether a session draws (or shows a machine that can draw: ``rotcli doctor`` says ``rendering: ok``)."""
    return any(re.search(r"rotcli render|--render|rotcli doctor", c.text) for c in session.commands)


@pytest.mark.parametrize("session", SESSIONS, ids=[f"README.md:{s.line}" for s in SESSIONS])
def test_readme_shell_example_runs_as_shown(session, files, tmp_path, request):
    if _needs_gl(session):
        request.getfixturevalue("gl")
    folder = tmp_path / "work"
    shutil.copytree(files, folder, copy_function=os.link)
    (folder / "shared").mkdir()
    if any(re.search(r"\bassets/|golden", c.text) for c in session.commands):
        golden_files(folder)
    env = _environment()
    daemons = [c for c in session.commands if DASK_DAEMON.match(c.text)]
    commands = [c for c in session.commands if c not in daemons]
    address, processes = "tcp://HOST:8786", []
    try:
        if daemons:
            address, processes = _start_cluster(daemons, folder, env)
        done = subprocess.run(
            ["bash", "-c", _script(commands, address)],
            cwd=folder,
            env=env,
            stdout=subprocess.PIPE,
            stdin=subprocess.DEVNULL,
            timeout=600,
            check=False,
        )
    finally:
        _stop(processes)
    output = done.stdout.decode("utf-8", "replace")
    pieces = re.split(r"@@(\d+)@@\n?", output)
    by_number = {int(pieces[i]): pieces[i + 1] for i in range(1, len(pieces) - 1, 2)}
    pictures = _needs_gl(session)
    for number, command in enumerate(commands):
        assert number in by_number, f"the session stopped before {command.text!r}:\n{output}"
        actual = _normalise(by_number[number].splitlines(), pictures=pictures)
        expected = _normalise(command.expected, pictures=pictures)
        if MACHINE_REPORT.match(command.text):
            actual, expected = [_label(line) for line in actual], [_label(line) for line in expected]
        assert _matches(expected, actual), (
            f"README.md:{session.line}: $ {command.text}\n--- shown\n"
            + "\n".join(expected)
            + "\n--- printed\n"
            + "\n".join(actual)
        )
