"""``rotcli info INPUT...``: one block or one JSON line per file, per-file errors, --jobs (issue 22 item 1).

Everything runs the installed rotcli in a subprocess, as a pipeline would.
"""

import json
import os
import subprocess
import sys

from conftest import REPO, SAMPLES

ENV = dict(os.environ, PYTHONPATH=str(REPO))
ROTCLI = [sys.executable, "-m", "rotcli"]
GOOD = [SAMPLES / "bracket.stl", SAMPLES / "bracket_ascii.stl", SAMPLES / "bracket.obj", SAMPLES / "bracket.glb"]


def rotcli(*args, input=None, cwd=None):
    return subprocess.run([*ROTCLI, *map(str, args)], input=input, capture_output=True, env=ENV, cwd=cwd, timeout=300)


def single(path, *options):
    done = rotcli("info", path, *options)
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_one_input_with_json_is_one_document_as_before():
    out = single(GOOD[0], "--json")
    info = json.loads(out)
    assert out == (json.dumps(info, ensure_ascii=False, allow_nan=False) + "\n").encode()
    assert out.count(b"\n") == 1


def test_several_inputs_as_text_are_one_block_per_file_under_a_header():
    done = rotcli("info", *GOOD)
    assert done.returncode == 0, done.stderr
    blocks = done.stdout.decode().split("\n\n==> ")
    assert len(blocks) == len(GOOD)
    for path, block in zip(GOOD, blocks, strict=True):
        header, _, body = block.removeprefix("==> ").partition("\n")
        assert header == f"{path} <=="
        assert body.rstrip("\n") == single(path).decode().rstrip("\n")


def test_several_inputs_as_json_lines_in_input_order():
    done = rotcli("info", *GOOD, "--json")
    assert done.returncode == 0, done.stderr
    lines = done.stdout.decode().splitlines()
    assert len(lines) == len(GOOD)
    for path, line in zip(GOOD, lines, strict=True):
        assert ", " not in line and ": " not in line.replace('": "', "")  # compact
        record = json.loads(line)
        assert record["file"] == str(path)
        assert record == json.loads(single(path, "--json"))


def test_an_unreadable_input_gets_a_record_and_the_rest_go_on(tmp_path):
    broken = tmp_path / "broken.stl"
    broken.write_bytes(b"\0" * 80 + b"\xff\xff\x00\x00" + b"\0" * 10)  # 65535 facets announced, none there
    inputs = [GOOD[0], tmp_path / "missing.obj", broken, GOOD[2]]
    done = rotcli("info", *inputs, "--json")
    assert done.returncode == 3, done.stderr
    records = [json.loads(line) for line in done.stdout.decode().splitlines()]
    assert [r["file"] for r in records] == [str(p) for p in inputs]
    assert records[0] == json.loads(single(GOOD[0], "--json"))
    assert records[3] == json.loads(single(GOOD[2], "--json"))
    for record in records[1:3]:
        assert set(record) == {"file", "error", "exit"} and record["exit"] == 3
        assert record["file"] in record["error"]
    errors = done.stderr.decode().splitlines()
    assert errors == [f"rotcli: error: {records[1]['error']}", f"rotcli: error: {records[2]['error']}"]
    text = rotcli("info", *inputs)
    assert text.returncode == 3 and text.stderr == done.stderr
    assert text.stdout.decode().count("==> ") == 2


def test_usage_error_of_an_input_wins_over_later_ones(tmp_path):
    """The batch rule of apply: the first failing file's exit code is the command's."""
    missing = tmp_path / "missing.stl"
    odd = tmp_path / "mesh.unknown-format"
    odd.write_bytes(b"x")
    done = rotcli("info", GOOD[0], missing, odd, "--json")
    records = [json.loads(line) for line in done.stdout.decode().splitlines()]
    assert [r.get("exit") for r in records] == [None, 3, records[2]["exit"]]
    assert done.returncode == 3


def test_jobs_2_prints_the_same_bytes_as_jobs_1(tmp_path):
    inputs = [*GOOD, tmp_path / "missing.stl", *GOOD]
    for options in (["--json"], []):
        one = rotcli("info", *inputs, "--jobs", "1", *options)
        two = rotcli("info", *inputs, "--jobs", "2", *options)
        assert one.returncode == two.returncode == 3
        assert one.stdout == two.stdout and one.stderr == two.stderr
        assert one.stdout.count(b"bracket.glb") >= 2


def test_dash_reads_standard_input_alone_and_among_files():
    data = (SAMPLES / "bracket.stl").read_bytes()
    alone = rotcli("info", "-", "--from", "stl", "--json", input=data)
    assert alone.returncode == 0, alone.stderr
    assert json.loads(alone.stdout)["file"] == "<stdin>"
    mixed = rotcli("info", GOOD[0], "-", "--from", "stl", "--json", input=data)
    assert mixed.returncode == 0, mixed.stderr
    first, second = (json.loads(line) for line in mixed.stdout.decode().splitlines())
    assert second["file"] == "<stdin>"
    assert {**second, "file": first["file"]} == first
    twice = rotcli("info", "-", "-", "--from", "stl", input=data)
    assert twice.returncode == 2 and twice.stdout == b""


def test_scheduler_refuses_standard_input():
    done = rotcli("info", "-", GOOD[0], "--from", "stl", "--scheduler", "tcp://127.0.0.1:1", input=b"")
    assert done.returncode == 2, done.stderr


def test_a_progress_bar_on_a_terminal_and_none_elsewhere():
    import pty

    main, secondary = pty.openpty()
    try:
        done = subprocess.run(
            [*ROTCLI, "info", *map(str, GOOD), "--json"], stdout=subprocess.PIPE, stderr=secondary, env=ENV, timeout=300
        )
    finally:
        os.close(secondary)
    screen = b""
    while True:
        try:
            chunk = os.read(main, 65536)
        except OSError:  # EIO: the terminal's other end is closed
            break
        if not chunk:
            break
        screen += chunk
    os.close(main)
    assert done.returncode == 0
    assert len(done.stdout.splitlines()) == len(GOOD)
    assert b"reading" in screen and b"%" in screen
    assert rotcli("info", *GOOD, "--json").stderr == b""
