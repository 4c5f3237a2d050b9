"""Shared test helpers: the corpus location and an in-process CLI runner."""

import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
from click.testing import CliRunner

from rotcli.cli import main

REPO = Path(__file__).resolve().parents[1]
#: Real mesh files written by others (../shared/corpus next to the checkout).
CORPUS = REPO.parent / "shared" / "corpus"
SAMPLES = REPO / "sample_meshes"


@pytest.fixture(autouse=True)
def _not_on_ci(monkeypatch):
    """Run every test as off CI, whatever runs the suite.

    CI services set ``CI=true``, which changes what ``--update-golden`` means
    (a baseline written on CI is not a pass); the tests of that rule set
    ``CI`` themselves.
    """
    monkeypatch.delenv("CI", raising=False)


def corpus_path(relative):
    """Path of a corpus file, skipping the test with the reason when the corpus is absent."""
    path = CORPUS / relative
    if not CORPUS.is_dir():
        pytest.skip(f"corpus folder {CORPUS} is absent")
    if not path.exists():
        pytest.skip(f"corpus file {relative} is absent")
    return path


def corpus_files(pattern):
    """Corpus files matching a glob (for parametrising); empty when the corpus is absent."""
    if not CORPUS.is_dir():
        return []
    return sorted(p.relative_to(CORPUS).as_posix() for p in CORPUS.glob(pattern) if p.is_file())


@dataclass
class Result:
    """Outcome of one in-process ``rotcli`` run."""

    code: int
    stdout_bytes: bytes
    stderr: str

    @property
    def stdout(self):
        return self.stdout_bytes.decode()


def run(*args, input=None, env=None):
    """Run ``rotcli ARGS`` in-process through :func:`rotcli.cli.main` and capture its streams.

    Parameters
    ----------
    *args : str or os.PathLike
        The command line after ``rotcli``.
    input : bytes or str, optional
        Standard input.
    env : dict, optional
        Extra environment variables.
    """
    try:
        runner = CliRunner(mix_stderr=False)  # click 8.1: stderr apart only when asked
    except TypeError:
        runner = CliRunner()  # click >= 8.2: always apart (mix_stderr is gone)
    with runner.isolation(input=input, env=env) as (out, err, *_mixed):
        code = main([str(a) for a in args])
        sys.stdout.flush()
        sys.stderr.flush()
        return Result(code, out.getvalue(), err.getvalue().decode())


def assert_one_error_line(result, code):
    """The documented failure shape: exit ``code``, one ``rotcli: error:`` line, no traceback."""
    assert result.code == code, (result.code, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("rotcli: error: "), result.stderr
    assert "Traceback" not in result.stderr


pytest_plugins = ["golden_plugin"]
