"""``rotcli apply --scheduler`` on a real Dask cluster: same bytes as a local run, faults, unreachable schedulers.

One ``distributed.LocalCluster`` (two worker processes, one thread each, on
127.0.0.1) serves the module; rotcli itself always runs as users run it, the
installed command in a subprocess, from a working directory of its own (the
workers start elsewhere, so relative paths are exercised).
"""

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import SAMPLES, assert_one_error_line, corpus_path, run

distributed = pytest.importorskip("distributed", reason="the Dask extra is not installed (pip install '.[dask]')")

# keep both halves of the module on one pytest-xdist worker, so one cluster serves them (make test: --dist loadgroup)
pytestmark = pytest.mark.xdist_group("dask-cluster")

ROTCLI = str(Path(sys.executable).with_name("rotcli"))


@pytest.fixture(scope="module")
def cluster():
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
        ) as local,
        distributed.Client(local, set_as_default=False) as client,
    ):
        yield local, client


def rotcli(*args, cwd, env=None, timeout=120):
    return subprocess.run(
        [ROTCLI, *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=None if env is None else {**os.environ, **env},
    )


def tree(folder):
    """Every file under ``folder`` (relative name -> bytes), temporaries left by a SIGKILL aside."""
    return {
        p.relative_to(folder).as_posix(): p.read_bytes()
        for p in sorted(Path(folder).rglob("*"))
        if p.is_file() and not p.name.startswith(".rotcli-")
    }


def records(stdout, folder):
    """The ``--json`` records, without timings, with the output folder's name replaced."""
    lines = [json.loads(line) for line in stdout.splitlines()]
    for record in lines:
        record.pop("seconds", None)
    return json.loads(json.dumps(lines).replace(folder, "OUT"))


def mixed_inputs(tmp_path):
    """STL (binary and ASCII), OBJ with its .mtl and texture, glTF with .bin and texture, GLB: relative names."""
    sources = {
        "stl": corpus_path("stl/1002_tray_bottom.STL"),
        "obj": corpus_path("obj/capsule/capsule.obj"),
        "glb": corpus_path("gltf/NormalTangentMirrorTest-glb/NormalTangentMirrorTest.glb"),
    }
    inputs = tmp_path / "in"
    shutil.copytree(sources["obj"].parent, inputs / "capsule")
    shutil.copytree(corpus_path("gltf/BoxTextured-gltf/BoxTextured.gltf").parent, inputs / "boxtextured")
    shutil.copyfile(sources["stl"], inputs / "tray.stl")
    shutil.copyfile(sources["glb"], inputs / "mirror.glb")
    shutil.copyfile(SAMPLES / "bracket_ascii.stl", inputs / "bracket_ascii.stl")
    return [
        "in/tray.stl",
        "in/bracket_ascii.stl",
        "in/capsule/capsule.obj",
        "in/boxtextured/BoxTextured.gltf",
        "in/mirror.glb",
    ]


def test_cluster_writes_the_bytes_records_and_messages_of_a_local_run(tmp_path, cluster):
    local_cluster, _ = cluster
    names = mixed_inputs(tmp_path)
    scene_files = [name for name in names if name.endswith((".gltf", ".glb"))]
    for mode, inputs, extra in (("default", names, ()), ("bake", scene_files, ("--mode", "bake"))):
        args = [
            "apply",
            *inputs,
            "-r",
            "zup-to-yup",
            "-r",
            "axis:1,2,3:17",
            "--pivot",
            "center",
            *extra,
            "--check",
            "--json",
        ]
        local = rotcli(*args, "--out-dir", f"local-{mode}", cwd=tmp_path)
        remote = rotcli(
            *args, "--out-dir", f"cluster-{mode}", "--scheduler", local_cluster.scheduler_address, cwd=tmp_path
        )
        assert local.returncode == 0, local.stderr
        assert (remote.returncode, remote.stderr) == (0, local.stderr)
        assert records(remote.stdout, f"cluster-{mode}") == records(local.stdout, f"local-{mode}")
        expected = tree(tmp_path / f"local-{mode}")
        assert len(expected) >= len(inputs)
        assert tree(tmp_path / f"cluster-{mode}") == expected
    kinds = {name.rsplit(".", 1)[-1].lower() for name in tree(tmp_path / "local-default")}
    assert kinds >= {"stl", "obj", "mtl", "gltf", "bin", "glb", "png"}


def test_info_on_the_cluster_prints_the_bytes_of_a_local_run(tmp_path, cluster):
    local_cluster, _ = cluster
    names = [*mixed_inputs(tmp_path), "in/missing.stl"] * 3  # 18 files: several to a Dask task
    for options in (["--json"], []):
        local = rotcli("info", *names, *options, cwd=tmp_path)
        remote = rotcli("info", *names, *options, "--scheduler", local_cluster.scheduler_address, cwd=tmp_path)
        assert local.returncode == remote.returncode == 3, remote.stderr
        assert (remote.stdout, remote.stderr) == (local.stdout, local.stderr)
        assert remote.stdout.count("tray.stl") >= 3
    one = rotcli("info", names[0], "--json", "--scheduler", local_cluster.scheduler_address, cwd=tmp_path)
    assert one.returncode == 0 and one.stdout == rotcli("info", names[0], "--json", cwd=tmp_path).stdout


def test_a_malformed_input_gets_its_error_and_the_others_finish(tmp_path, cluster):
    local_cluster, _ = cluster
    names = mixed_inputs(tmp_path)
    shutil.copyfile(corpus_path("broken/glb-WrongJsonLength/WrongJsonLength.glb"), tmp_path / "in" / "broken.glb")
    names.insert(2, "in/broken.glb")
    args = ["apply", *names, "-r", "y:90", "--json"]
    local = rotcli(*args, "--out-dir", "local", cwd=tmp_path)
    remote = rotcli(*args, "--out-dir", "cluster", "--scheduler", local_cluster.scheduler_address, cwd=tmp_path)
    assert local.returncode == 3
    assert (remote.returncode, remote.stderr) == (local.returncode, local.stderr)
    assert remote.stderr.startswith("rotcli: error: in/broken.glb")
    assert len(records(remote.stdout, "cluster")) == len(names) - 1
    assert records(remote.stdout, "cluster") == records(local.stdout, "local")
    assert tree(tmp_path / "cluster") == tree(tmp_path / "local")


def test_a_worker_killed_mid_batch_has_its_tasks_rerun_and_every_output_is_complete(tmp_path, cluster):
    local_cluster, client = cluster
    client.wait_for_workers(2, timeout=60)
    source = corpus_path("obj/fandisk.obj")
    (tmp_path / "in").mkdir()
    names = []
    for index in range(24):
        shutil.copyfile(source, tmp_path / "in" / f"part{index:02}.obj")
        names.append(f"in/part{index:02}.obj")
    args = ["apply", *names, "-r", "axis:1,1,0:33", "--check", "--json"]
    local = rotcli(*args, "--out-dir", "local", cwd=tmp_path)
    assert local.returncode == 0, local.stderr

    pids_before = client.run(os.getpid)
    batch = subprocess.Popen(
        [ROTCLI, *args, "--out-dir", "cluster", "--scheduler", local_cluster.scheduler_address],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    out = tmp_path / "cluster"
    deadline = time.monotonic() + 60
    busy = {}
    while time.monotonic() < deadline and batch.poll() is None:
        busy = {address: keys for address, keys in client.processing().items() if keys}
        if out.is_dir() and any(out.glob("*.obj")) and busy:
            break
        time.sleep(0.02)
    done_before_kill = len(list(out.glob("*.obj")))
    assert batch.poll() is None and busy, "the batch ended before a worker could be killed"
    victim = sorted(busy)[0]
    os.kill(pids_before[victim], signal.SIGKILL)
    stdout, stderr = batch.communicate(timeout=120)

    assert done_before_kill < len(names)
    assert batch.returncode == 0, stderr
    assert records(stdout, "cluster") == records(local.stdout, "local")
    assert tree(out) == tree(tmp_path / "local")
    assert not list(out.glob(".rotcli-*")), "a rerun task removes what its killed attempt left"
    assert victim not in client.run(os.getpid) or client.run(os.getpid)[victim] != pids_before[victim]


def _write_picture(task):
    from rotcli.atomic import write_atomic

    write_atomic(task, b"complete")
    return task


def test_a_rerun_task_removes_the_temporaries_of_its_killed_attempt_and_no_others(tmp_path):
    import pickle

    from rotcli.ops.run.cluster import run_pickled

    out = tmp_path / "out"
    out.mkdir()
    killed = out / ".rotcli-0badcafe-5-0123456789ab.tmp"  # task 5 of this batch, SIGKILLed while writing
    others = [
        out / ".rotcli-0badcafe-55-0123456789ab.tmp",  # task 55: perhaps being written by another worker now
        out / ".rotcli-0badcafe-6-0123456789ab.tmp",
        out / ".rotcli-feedf00d-5-0123456789ab.tmp",  # task 5 of another batch
        out / ".rotcli-0123456789ab.tmp",  # a run outside any cluster batch
    ]
    for path in [killed, *others]:
        path.write_bytes(b"half")
    blob = pickle.dumps((4, [str(out / "a.png"), str(out / "b.png")]))  # tasks 4 and 5
    results = pickle.loads(run_pickled(str(tmp_path), _write_picture, "0badcafe", blob))
    assert results == [str(out / "a.png"), str(out / "b.png")]
    assert (out / "b.png").read_bytes() == b"complete"
    assert sorted(p for p in out.glob(".rotcli-*")) == sorted(others)


def test_python_client_map_of_apply_file_from_the_readme(tmp_path, cluster, monkeypatch):
    from test_api import readme_blocks

    local_cluster, _ = cluster
    (blocks,) = [b for b in readme_blocks("Beyond one machine", "python") if "client.map" in b]
    shutil.copytree(SAMPLES, tmp_path / "assets")
    monkeypatch.chdir(tmp_path)
    code = blocks.replace("tcp://scheduler-host:8786", local_cluster.scheduler_address)
    assert code != blocks
    namespace = {}
    exec(compile(code, "README.md (Beyond one machine)", "exec"), namespace)
    for name in ("bracket.stl", "bracket_ascii.stl"):
        expected = tmp_path / f"expected-{name}"
        import rotcli as api

        api.apply_file(tmp_path / "assets" / name, expected, "zup-to-yup")
        assert (tmp_path / "out" / name).read_bytes() == expected.read_bytes()


def test_scheduler_auto_reads_dasks_own_setting(tmp_path, cluster):
    local_cluster, _ = cluster
    shutil.copyfile(SAMPLES / "bracket.stl", tmp_path / "part.stl")
    done = rotcli(
        "apply",
        "part.stl",
        "-r",
        "x:90",
        "-o",
        "out.stl",
        "--scheduler",
        "auto",
        cwd=tmp_path,
        env={"DASK_SCHEDULER_ADDRESS": local_cluster.scheduler_address},
    )
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "out.stl").is_file()


# --- no cluster needed ------------------------------------------------------------------------------


def test_scheduler_auto_without_an_address_is_a_usage_error(tmp_path):
    env = {key: value for key, value in os.environ.items() if not key.startswith("DASK_")}
    done = subprocess.run(
        [ROTCLI, "apply", str(SAMPLES / "bracket.stl"), "-r", "x:90", "-o", "out.stl", "--scheduler", "auto"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
    )
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and "DASK_SCHEDULER_ADDRESS" in done.stderr
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("listening", [False, True], ids=["closed-port", "silent-server"])
def test_an_unreachable_scheduler_is_exit_4_in_bounded_time(tmp_path, listening):
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        port = server.getsockname()[1]
        if listening:
            server.listen(8)  # accepts connections and never answers the handshake
        else:
            server.close()
        start = time.monotonic()
        done = rotcli(
            "apply",
            SAMPLES / "bracket.stl",
            "-r",
            "x:90",
            "-o",
            "out.stl",
            "--scheduler",
            f"tcp://127.0.0.1:{port}",
            "--scheduler-timeout",
            "1",
            cwd=tmp_path,
            timeout=60,
        )
        elapsed = time.monotonic() - start
    assert done.returncode == 4, done.stderr
    assert done.stderr.count("\n") == 1 and done.stderr.startswith("rotcli: error: cannot reach the Dask scheduler")
    assert elapsed < 15, elapsed  # 1 s of timeout plus start-up and 'import distributed' on a busy machine
    assert not list(tmp_path.iterdir())


def test_scheduler_without_the_dask_extra_is_a_usage_error_naming_it(tmp_path):
    # what a machine without distributed sees: the import fails
    code = (
        "import sys; sys.modules['distributed'] = None; from rotcli.cli import main; "
        f"sys.exit(main(['apply', {str(SAMPLES / 'bracket.stl')!r}, '-r', 'x:90', '-o', 'out.stl', "
        "'--scheduler', 'tcp://127.0.0.1:8786']))"
    )
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and "pip install '.[dask]' in a rotcli checkout" in done.stderr
    assert "pip install 'rotcli-0.1.0-py3-none-any.whl[dask]' from a wheel" in done.stderr
    assert not list(tmp_path.iterdir())


def test_scheduler_refuses_jobs_and_standard_streams(tmp_path):
    stl = SAMPLES / "bracket.stl"
    assert_one_error_line(
        run("apply", stl, "-r", "x:90", "-o", tmp_path / "o.stl", "--jobs", "2", "--scheduler", "tcp://127.0.0.1:8786"),
        2,
    )
    assert_one_error_line(run("apply", stl, "-r", "x:90", "-o", "-", "--scheduler", "tcp://127.0.0.1:8786"), 2)
    assert_one_error_line(
        run(
            "apply",
            "-",
            "--from",
            "stl",
            "-r",
            "x:90",
            "-o",
            tmp_path / "o.stl",
            "--scheduler",
            "tcp://127.0.0.1:8786",
            input=stl.read_bytes(),
        ),
        2,
    )
    assert not list(tmp_path.iterdir())


def test_the_progress_bar_counts_cluster_tasks_on_a_terminal(tmp_path, cluster):
    import pty

    local_cluster, _ = cluster
    names = mixed_inputs(tmp_path)
    main, secondary = pty.openpty()
    try:
        done = subprocess.run(
            [ROTCLI, "apply", *names, "-r", "x:90", "--out-dir", "out", "--scheduler", local_cluster.scheduler_address],
            cwd=tmp_path,
            stderr=secondary,
            stdout=subprocess.DEVNULL,
            timeout=120,
        )
        os.close(secondary)
        screen = b""
        while True:
            try:
                chunk = os.read(main, 65536)
            except OSError:  # the terminal's other side is closed: all read
                break
            if not chunk:
                break
            screen += chunk
    finally:
        os.close(main)
    assert done.returncode == 0, screen
    assert b"rotating" in screen and b"100%" in screen
    assert len(tree(tmp_path / "out")) >= len(names)


def test_sigterm_mid_batch_cancels_the_tasks_not_started_and_leaves_no_partial_output(tmp_path, cluster):
    local_cluster, client = cluster
    client.wait_for_workers(2, timeout=60)
    source = corpus_path("obj/fandisk.obj")
    (tmp_path / "in").mkdir()
    names = []
    for index in range(40):
        shutil.copyfile(source, tmp_path / "in" / f"part{index:02}.obj")
        names.append(f"in/part{index:02}.obj")
    out = tmp_path / "out"
    batch = subprocess.Popen(
        [
            ROTCLI,
            "apply",
            *names,
            "-r",
            "x:33",
            "--check",
            "--out-dir",
            "out",
            "--scheduler",
            local_cluster.scheduler_address,
        ],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and batch.poll() is None and not (out.is_dir() and any(out.glob("*.obj"))):
        time.sleep(0.02)
    assert batch.poll() is None, "the batch ended before it could be interrupted"
    batch.send_signal(signal.SIGTERM)
    _, stderr = batch.communicate(timeout=60)
    assert batch.returncode == 128 + signal.SIGTERM
    assert stderr.splitlines()[-1] == "rotcli: error: interrupted by SIGTERM"
    # what was running when the client left finishes; nothing else starts
    settle = time.monotonic() + 30
    while time.monotonic() < settle and any(client.processing().values()):
        time.sleep(0.1)
    written = sorted(out.glob("*.obj"))
    assert 0 < len(written) < len(names)
    expected = tmp_path / "expected.obj"
    import rotcli as api

    api.apply_file(source, expected, "x:33")
    assert all(path.read_bytes() == expected.read_bytes() for path in written)


@pytest.mark.render
def test_render_batch_on_the_cluster_draws_the_local_pictures(tmp_path, cluster, gl):
    local_cluster, _ = cluster
    names = mixed_inputs(tmp_path)
    shutil.copyfile(corpus_path("broken/glb-WrongJsonLength/WrongJsonLength.glb"), tmp_path / "in" / "broken.glb")
    names.insert(1, "in/broken.glb")
    args = [
        "render",
        *names,
        "-r",
        "zup-to-yup",
        "--pivot",
        "center",
        "--size",
        "48",
        "--view",
        "iso,top",
        "--name",
        "{index}-{stem}.png",
    ]
    local = rotcli(*args, "--out-dir", "local", "--report", "report-local", cwd=tmp_path)
    remote = rotcli(
        *args,
        "--out-dir",
        "cluster",
        "--report",
        "report-cluster",
        "--scheduler",
        local_cluster.scheduler_address,
        cwd=tmp_path,
    )
    assert local.returncode == 3, local.stderr
    assert (remote.returncode, remote.stderr.replace("cluster", "OUT")) == (3, local.stderr.replace("local", "OUT"))
    assert tree(tmp_path / "cluster") == tree(tmp_path / "local")
    assert len(tree(tmp_path / "local")) == len(names) - 1


def test_render_scheduler_refuses_jobs(tmp_path):
    assert_one_error_line(
        run(
            "render",
            SAMPLES / "bracket.stl",
            "-o",
            tmp_path / "a.png",
            "--jobs",
            "2",
            "--scheduler",
            "tcp://127.0.0.1:8786",
        ),
        2,
    )
    assert not list(tmp_path.iterdir())
