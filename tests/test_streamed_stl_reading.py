"""The independent reader takes a binary STL from disk a piece of records at a time, with the same result."""

import struct

import numpy as np
import pytest

from conftest import corpus_files, corpus_path
from rotcli.errors import InputError
from rotcli.formats import read_source
from rotcli.ops.scene import meshes


def assert_same_as_general(path):
    streamed = meshes.load(path)
    general = meshes._load(read_source(path))
    assert (streamed.format, streamed.encoding, streamed.name) == (general.format, general.encoding, general.name)
    assert len(streamed.meshes) == len(general.meshes)
    for a, b in zip(streamed.meshes, general.meshes, strict=True):
        assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces) and a.welded
    return streamed


@pytest.mark.parametrize("relative", corpus_files("stl/*"))
def test_corpus_stl_reads_as_before(relative):
    assert_same_as_general(corpus_path(relative))


def test_pieces_of_records_join_up(tmp_path, monkeypatch):
    rng = np.random.default_rng(0)
    corners = rng.normal(size=(1000, 3, 3)).astype("<f4")
    records = b"".join(b"\0" * 12 + c.tobytes() + b"\0\0" for c in corners)
    path = tmp_path / "soup.stl"
    path.write_bytes(b"solid but binary".ljust(80) + struct.pack("<I", 1000) + records + b"\n\n")  # trailing bytes
    whole = assert_same_as_general(path)
    small = meshes._load_binary_stl(path, None, piece=7)
    assert np.array_equal(small.meshes[0].vertices, whole.meshes[0].vertices)
    assert np.array_equal(small.meshes[0].faces, whole.meshes[0].faces)


def test_truncated_and_ascii_files_take_the_general_path_and_its_errors(tmp_path):
    path = tmp_path / "short.stl"
    path.write_bytes(b"\0" * 80 + struct.pack("<I", 10) + b"\0" * 100)
    assert meshes._load_binary_stl(path, None) is None
    with pytest.raises(InputError, match="header says 10 facets"):
        meshes.load(path)
    ascii_path = tmp_path / "a.stl"
    ascii_path.write_text("solid a\nendsolid a\n")
    assert meshes._load_binary_stl(ascii_path, None) is None
