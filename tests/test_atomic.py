"""Atomic writes: the destination is the old file or the complete new one, never a temp file."""

import json
import os
from pathlib import Path

import pytest

from rotcli import atomic
from rotcli.atomic import copy_atomic, write_atomic
from rotcli.errors import OutputError


def leftovers(folder):
    return [p.name for p in folder.iterdir() if p.name.startswith(".rotcli-")]


def test_write_creates_folders_and_replaces(tmp_path):
    target = tmp_path / "a" / "b" / "out.bin"
    write_atomic(target, b"one")
    write_atomic(target, b"two")
    assert target.read_bytes() == b"two"
    assert leftovers(target.parent) == []


def test_failed_rename_keeps_old_content_and_no_temp(tmp_path, monkeypatch):
    target = tmp_path / "out.bin"
    target.write_bytes(b"old")

    def broken_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OutputError, match="No space left"):
        write_atomic(target, b"new")
    assert target.read_bytes() == b"old"
    assert leftovers(tmp_path) == []


def test_error_while_writing_removes_temp(tmp_path):
    target = tmp_path / "out.bin"
    target.write_bytes(b"old")
    with pytest.raises(TypeError):
        write_atomic(target, object())
    assert target.read_bytes() == b"old"
    assert leftovers(tmp_path) == []


def test_unwritable_destination_is_an_output_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_bytes(b"")
    with pytest.raises(OutputError, match="cannot write"):
        write_atomic(blocker / "sub" / "out.bin", b"x")


def test_keeps_permissions_of_the_replaced_file(tmp_path):
    target = tmp_path / "out.bin"
    target.write_bytes(b"old")
    target.chmod(0o640)
    write_atomic(target, b"new")
    assert target.stat().st_mode & 0o777 == 0o640


def test_copy_atomic(tmp_path):
    src = tmp_path / "src.png"
    src.write_bytes(b"\x89PNG" * 1000)
    copy_atomic(src, tmp_path / "out" / "copy.png")
    assert (tmp_path / "out" / "copy.png").read_bytes() == src.read_bytes()
    with pytest.raises(OutputError):
        copy_atomic(tmp_path / "missing.png", tmp_path / "out" / "x.png")
    assert leftovers(tmp_path / "out") == []


def _count_fsyncs(monkeypatch):
    calls = []
    real = os.fsync
    monkeypatch.setattr(atomic.os, "fsync", lambda fd: (calls.append(fd), real(fd))[1])
    return calls


def test_fsync_only_when_durable(tmp_path, monkeypatch):
    calls = _count_fsyncs(monkeypatch)
    atomic.write_atomic(tmp_path / "a", b"x")
    atomic.copy_atomic(tmp_path / "a", tmp_path / "b")
    with atomic.open_atomic(tmp_path / "c") as handle:
        handle.write(b"y")
    assert calls == []
    atomic.write_atomic(tmp_path / "a", b"x", durable=True)
    atomic.copy_atomic(tmp_path / "a", tmp_path / "b", durable=True)
    with atomic.open_atomic(tmp_path / "c", durable=True) as handle:
        handle.write(b"y")
    assert len(calls) == 3
    assert (tmp_path / "b").read_bytes() == b"x" and (tmp_path / "c").read_bytes() == b"y"


@pytest.mark.parametrize("name", ["bracket.obj", "bracket.stl", "bracket_ascii.stl", "bracket.gltf", "bracket.glb"])
def test_apply_fsync_flushes_every_file_it_writes(tmp_path, monkeypatch, name):
    from conftest import run

    src = Path(__file__).resolve().parents[1] / "sample_meshes" / name
    calls = _count_fsyncs(monkeypatch)
    result = run("apply", src, "-r", "x:90", "--out-dir", tmp_path / "plain", "--json")
    assert result.code == 0 and calls == []
    result = run("apply", src, "-r", "x:90", "--out-dir", tmp_path / "durable", "--fsync", "--json")
    assert result.code == 0, result.stderr
    written = json.loads(result.stdout_bytes)["written"]
    assert len(calls) == len(written) >= 1


# --------------------------------------------------------------------------- Staged: one output and its companions


def test_staged_commit_places_everything_and_drops_the_backups(tmp_path):
    (tmp_path / "old.bin").write_bytes(b"old bin")
    with atomic.Staged() as stage:
        stage.write(tmp_path / "old.bin", b"new bin")
        stage.write(tmp_path / "sub" / "main.gltf", [b"new ", b"main"])
        stage.place(tmp_path / "old.bin")
        assert (tmp_path / "old.bin").read_bytes() == b"new bin"
        assert not (tmp_path / "sub" / "main.gltf").exists()  # pending until the commit
        assert stage.temporary(tmp_path / "sub" / "main.gltf").endswith(".tmp")
    assert (tmp_path / "sub" / "main.gltf").read_bytes() == b"new main"
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["main.gltf", "old.bin", "sub"]


def test_staged_rollback_restores_old_bytes_and_removes_new_files_and_folders(tmp_path):
    (tmp_path / "old.bin").write_bytes(b"old bin")
    (tmp_path / "old.bin").chmod(0o640)
    with pytest.raises(RuntimeError), atomic.Staged() as stage:
        stage.write(tmp_path / "old.bin", b"new bin")
        stage.copy(tmp_path / "old.bin", tmp_path / "a" / "b" / "copy.bin")
        stage.write(tmp_path / "a" / "main.obj", b"main")
        stage.place(tmp_path / "old.bin")
        stage.place(tmp_path / "a" / "b" / "copy.bin")
        raise RuntimeError("the check failed")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.bin"]
    assert (tmp_path / "old.bin").read_bytes() == b"old bin"
    assert (tmp_path / "old.bin").stat().st_mode & 0o777 == 0o640  # the old file itself, not a copy
    assert set() == atomic._LIVE


def test_remove_temporaries_clears_what_an_interrupted_write_left(tmp_path):
    handle = atomic.open_atomic(tmp_path / "out.bin").__enter__()
    handle.write(b"partial")
    assert leftovers(tmp_path) and atomic.remove_temporaries()
    assert leftovers(tmp_path) == [] and set() == atomic._LIVE
    handle.close()
