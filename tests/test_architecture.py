"""The invariants of docs/ARCHITECTURE.md, checked on the source: every import and call under rotcli/ is parsed.

Imports are read with :mod:`ast` wherever they are (module level, inside
functions, under ``if TYPE_CHECKING:``), so a lazy import is held to the same
rules as a top-level one.
"""

import ast
import re

import pytest

from conftest import REPO

PACKAGE = REPO / "rotcli"
ARCHITECTURE = REPO / "docs" / "ARCHITECTURE.md"

#: The layers, lowest first; a module may import only its own layer and those below.
#: The ground: what every layer may use and what uses nothing above it.
GROUND = {
    "rotcli.errors",
    "rotcli.records",
    "rotcli.interrupt",
    "rotcli.atomic",
    "rotcli.confined",
    "rotcli.__version__",
}
LAYERS = ["ground", "core", "formats", "ops", "api", "cli", "package"]


def _module_name(path):
    parts = path.relative_to(REPO).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}
TREES = {name: ast.parse(path.read_text(encoding="utf-8"), str(path)) for name, path in MODULES.items()}


def _layer(module):
    if module in GROUND:
        return "ground"
    if module in ("rotcli", "rotcli.__main__"):
        return "package"
    parts = module.split(".")
    return {"api": "api"}.get(parts[1], parts[1])


def _imported(module, tree):
    """``(module, line)`` for every rotcli import in ``tree``; ``from a import b`` is ``a.b`` when that is a module."""
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative import
                base = ".".join(module.split(".")[: len(module.split(".")) - node.level + 1] + ([base] if base else []))
            for alias in node.names:
                target = f"{base}.{alias.name}"
                # the version is the package's one constant: importing it runs nothing (test below)
                known = target in MODULES or target == "rotcli.__version__"
                found.append((target if known else base, node.lineno))
    return [(name, line) for name, line in found if name == "rotcli" or name.startswith("rotcli.")]


def _third_party(tree):
    """Top-level package names of every import in ``tree``, with the line."""
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(alias.name.split(".")[0], node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            found.append((node.module.split(".")[0], node.lineno))
    return found


def _calls(tree):
    """``(dotted name, call node)`` for every call whose function is a name or an attribute chain."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            parts, func = [], node.func
            while isinstance(func, ast.Attribute):
                parts.append(func.attr)
                func = func.value
            if isinstance(func, ast.Name):
                parts.append(func.id)
                yield ".".join(reversed(parts)), node


def test_the_layers_import_downward_only():
    upward = []
    for module, tree in TREES.items():
        rank = LAYERS.index(_layer(module))
        for target, line in _imported(module, tree):
            if LAYERS.index(_layer(target)) > rank:
                upward.append(
                    f"{MODULES[module].relative_to(REPO)}:{line}: {module} ({_layer(module)}) imports "
                    f"{target} ({_layer(target)})"
                )
    assert not upward, "\n".join(upward)


#: The sub-packages of rotcli/ops/, lowest first (rotcli/ops/__init__.py): each imports its own rank and below.
OPS_RANKS = {"run": 0, "scene": 0, "inspect": 1, "render": 1, "transform": 2, "golden": 2, "doctor": 2}


def _ops_package(module):
    parts = module.split(".")
    return parts[2] if len(parts) > 3 and parts[1] == "ops" else None


def test_the_ops_sub_packages_import_in_one_direction():
    found = []
    packages = {p.name for p in (PACKAGE / "ops").iterdir() if (p / "__init__.py").is_file()}
    assert packages == set(OPS_RANKS), "rotcli/ops/ has other sub-packages than OPS_RANKS (and the docs) name"
    for module, tree in TREES.items():
        own = _ops_package(module)
        if own is None:
            continue
        for target, line in _imported(module, tree):
            other = _ops_package(target)
            if other is not None and other != own and OPS_RANKS[other] >= OPS_RANKS[own]:
                found.append(f"{MODULES[module].relative_to(REPO)}:{line}: ops/{own} imports ops/{other}")
    assert not found, "\n".join(found)


def test_the_package_imports_nothing_when_it_is_imported():
    """``import rotcli`` (and so ``from rotcli import __version__``) runs no import: the API loads on first use."""
    tree = TREES["rotcli"]
    statements = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    assert not statements, [ast.unparse(n) for n in statements]
    guarded = [n for n in tree.body if isinstance(n, ast.If) and ast.unparse(n.test) == "TYPE_CHECKING"]
    assert guarded, "the public names are imported under `if TYPE_CHECKING:` for type checkers"


def test_core_does_no_io_and_imports_nothing_of_rotcli_but_errors():
    io_modules = {"os", "io", "pathlib", "shutil", "subprocess", "sys", "tempfile", "socket", "glob", "mmap"}
    found = []
    for module, tree in TREES.items():
        if _layer(module) != "core":
            continue
        where = MODULES[module].relative_to(REPO)
        found += [f"{where}:{line}: imports {name}" for name, line in _third_party(tree) if name in io_modules]
        found += [
            f"{where}:{line}: imports {name}"
            for name, line in _imported(module, tree)
            if _layer(name) != "core" and name != "rotcli.errors"
        ]
        found += [
            f"{where}:{call.lineno}: calls {name}()"
            for name, call in _calls(tree)
            if name in ("open", "print", "input")
        ]
    assert not found, "\n".join(found)


def _mode(call):
    """The mode of an ``open()`` call: its second argument or ``mode=``, when given as a literal."""
    arguments = call.args[1:2] + [k.value for k in call.keywords if k.arg == "mode"]
    for argument in arguments:
        if isinstance(argument, ast.Constant) and isinstance(argument.value, str):
            return argument.value
    return "r"


WRITERS = re.compile(
    r"(^|\.)(write_bytes|write_text|replace|rename|renames|link|symlink|copy|copy2|copyfile|"
    r"copyfileobj|copytree|move)$"
)


def test_nothing_but_atomic_writes_a_destination():
    found = []
    for module, tree in TREES.items():
        if module == "rotcli.atomic":
            continue
        for name, call in _calls(tree):
            where = f"{MODULES[module].relative_to(REPO)}:{call.lineno}"
            if name in ("open", "io.open") and set(_mode(call)) & set("wax+"):
                found.append(f"{where}: open(..., {_mode(call)!r})")
            elif (
                name.startswith(("os.", "shutil.")) or name.endswith((".write_bytes", ".write_text"))
            ) and WRITERS.search(name):
                found.append(f"{where}: {name}()")
    assert not found, "\n".join(found)


#: Where a child process ends itself with os._exit: a pool worker on a termination signal (128 + N,
#: the shell's convention), and the one-shot confined child (rotcli.confined) after its one call.
POOL_WORKERS = {"rotcli.ops.run.batch", "rotcli.confined"}


def test_only_the_cli_talks_to_the_terminal_and_maps_errors_to_exit_codes():
    found = []
    for module, tree in TREES.items():
        if _layer(module) in ("cli", "package"):
            continue
        where = MODULES[module].relative_to(REPO)
        found += [f"{where}:{line}: imports click" for name, line in _third_party(tree) if name == "click"]
        for name, call in _calls(tree):
            terminal = name.startswith(("sys.stdout.", "sys.stderr."))
            if terminal or name in ("print", "sys.exit", "exit", "quit", "input"):
                found.append(f"{where}:{call.lineno}: {name}()")
            if name == "os._exit" and module not in POOL_WORKERS:
                found.append(f"{where}:{call.lineno}: {name}()")
        for node in ast.walk(tree):
            if isinstance(node, ast.Raise) and node.exc is not None and module not in POOL_WORKERS:
                raised = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
                if isinstance(raised, ast.Name) and raised.id == "SystemExit":
                    found.append(f"{where}:{node.lineno}: raise SystemExit")
    assert not found, "\n".join(found)


#: Each heavy or optional library is imported by these modules (file names) and no other.
OWNERS = {
    "pyrender": {"offscreen.py"},
    "OpenGL": {"offscreen.py"},
    "multiprocessing": {"batch.py"},
    "manifold3d": {"manifold_adapter.py"},
    "distributed": {"cluster.py"},
    "dask": {"cluster.py"},
    "OpenImageIO": {"images.py", "compare.py"},
}


def test_one_module_starts_worker_processes():
    """The one process pool: ``ProcessPoolExecutor`` and ``multiprocessing`` appear in ops/run/batch.py only."""
    users = set()
    for module, tree in TREES.items():
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and node.attr == "ProcessPoolExecutor":
                users.add(module)
            if isinstance(node, ast.alias) and node.name in ("ProcessPoolExecutor", "Pool"):
                users.add(module)
    assert users <= {"rotcli.ops.run.batch"}, sorted(users)


@pytest.mark.parametrize("library", sorted(OWNERS))
def test_each_heavy_library_has_its_own_module(library):
    users = {MODULES[m].name for m, tree in TREES.items() if any(n == library for n, _ in _third_party(tree))}
    assert users <= OWNERS[library], f"{library} imported by {sorted(users - OWNERS[library])}"


def test_heavy_libraries_are_imported_where_they_are_used_not_at_module_level():
    """So importing a module costs nothing until a function that needs the library runs."""
    heavy = {"trimesh", "pyrender", "OpenGL", "OpenImageIO", "manifold3d", "distributed", "dask", "scipy"}
    found = []
    for module, tree in TREES.items():
        for node in tree.body:
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
                found += [f"{module}:{node.lineno}: {n}" for n in names if n.split(".")[0] in heavy]
    # the resolver subclasses trimesh's, and is itself imported only inside the functions that need it
    assert all(f.startswith("rotcli.formats.gltf_resolver:") for f in found), "\n".join(found)


def test_the_code_map_names_every_package():
    text = ARCHITECTURE.read_text(encoding="utf-8")
    packages = sorted(p.parent.relative_to(REPO).as_posix() + "/" for p in PACKAGE.rglob("__init__.py"))
    missing = [p for p in packages if f"`{p}`" not in text]
    assert not missing, f"docs/ARCHITECTURE.md does not name {missing}"
    named = set(re.findall(r"`(rotcli/[\w/]+/)`", text))
    assert named <= set(packages), f"docs/ARCHITECTURE.md names missing packages: {sorted(named - set(packages))}"


def test_the_checks_see_a_violation():
    """The parsers above find what they look for (a check that finds nothing in any code proves nothing)."""
    tree = ast.parse(
        "import os\nfrom rotcli.ops import x\ndef f():\n    open(p, 'wb')\n    shutil.copyfile(a, b)\n"
        "    print(1)\n    raise SystemExit(2)\n"
    )
    assert ("rotcli.ops", 2) in _imported("rotcli.core.spec", tree)
    assert [name for name, _ in _calls(tree)] == ["open", "shutil.copyfile", "print", "SystemExit"]
    assert _mode(next(call for name, call in _calls(tree) if name == "open")) == "wb"
    assert WRITERS.search("shutil.copyfile") and not WRITERS.search("os.path.exists")
    assert ("os", 1) in _third_party(tree)
