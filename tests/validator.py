"""Pytest helper: run the Khronos glTF-Validator (``node_modules/gltf-validator``) on files."""

import json
import shutil
import subprocess
from collections import Counter
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
SCRIPT = HERE / "gltf_validator.mjs"
PACKAGE = HERE.parent / "node_modules" / "gltf-validator"


def _require():
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not on PATH: cannot run the glTF-Validator")
    if not (PACKAGE / "package.json").is_file():
        pytest.skip(f"npm package gltf-validator is not installed in {PACKAGE.parent} (run npm ci)")
    return node


def validate_many(paths):
    """Validator reports (dicts) for several files, in order, from one node process."""
    node = _require()
    if not paths:
        return []
    proc = subprocess.run([node, str(SCRIPT), *map(str, paths)], capture_output=True, timeout=300)
    if proc.returncode != 0:
        raise RuntimeError(f"glTF-Validator failed: {proc.stderr.decode(errors='replace')}")
    return json.loads(proc.stdout)


def validate(path):
    """The validator report (a dict) for one ``.gltf``/``.glb`` file."""
    return validate_many([path])[0]


def error_codes(report):
    """Counter of the error codes (severity 0) in a report."""
    return Counter(m["code"] for m in report["issues"]["messages"] if m["severity"] == 0)
