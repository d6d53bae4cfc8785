"""trajgen batch on a real dask cluster on the loopback: a ``dask scheduler`` and two
``dask worker`` processes, each in a folder of its own, that may not open any file of the
client's (an audit hook in each worker refuses it), one worker killed mid-batch, and a task
that kills every worker it lands on."""

from __future__ import annotations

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

from conftest import MACHINES, toolpath

pytest.importorskip("distributed")
EXE = shutil.which("trajgen") or str(Path(sys.executable).parent / "trajgen")
DASK = shutil.which("dask") or str(Path(sys.executable).parent / "dask")

PRELOAD = '''
"""Worker preload: refuse the client's files; a program marked (POISON) kills its worker."""
import os, sys

FORBID = os.environ["TRAJGEN_TEST_FORBID"]


def _hook(event, args):
    if event in ("open", "os.listdir", "os.scandir") and args and args[0] is not None \\
            and not isinstance(args[0], int):
        path = os.path.abspath(os.fsdecode(args[0]))
        if path == FORBID or path.startswith(FORBID + os.sep):
            raise PermissionError(f"a worker opened the client's path {path}")


sys.addaudithook(_hook)
import trajgen.batch  # noqa: E402,F401

_batch = sys.modules["trajgen.batch"]
_real = _batch.__dict__.setdefault("_unpatched_run_task", _batch.run_task)  # preloads run twice


def run_task(task, machine=_batch._FROM_TASK):
    if b"(POISON)" in (task.get("program") or b""):
        os._exit(7)
    return _real(task, machine)


_batch.run_task = run_task
'''


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stop(proc: subprocess.Popen) -> None:
    """SIGTERM the process group we started, SIGKILL it if it lingers."""
    for sig, wait in ((signal.SIGTERM, 15), (signal.SIGKILL, 10)):
        if proc.poll() is not None:
            break
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        try:
            proc.wait(timeout=wait)
        except subprocess.TimeoutExpired:
            continue


@pytest.fixture
def cluster(tmp_path):
    """(scheduler address, client folder): workers refuse to open anything in the folder."""
    from dask.distributed import Client

    client_root = tmp_path / "client"
    client_root.mkdir()
    (tmp_path / "preload.py").write_text(PRELOAD)
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "1",
           "DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION": "1.0",
           "TRAJGEN_TEST_FORBID": str(client_root)}
    procs = []
    try:
        sched_dir = tmp_path / "scheduler"
        sched_dir.mkdir()
        procs.append(subprocess.Popen(
            [DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
            cwd=sched_dir, env=env, start_new_session=True, stdout=subprocess.DEVNULL,
            stderr=open(sched_dir / "log", "w")))
        for k in (1, 2):
            wdir = tmp_path / f"worker{k}"
            wdir.mkdir()
            procs.append(subprocess.Popen(
                [DASK, "worker", address, "--nthreads", "1", "--nworkers", "1",
                 "--no-dashboard", "--name", f"w{k}", "--local-directory", str(wdir),
                 "--preload", str(tmp_path / "preload.py")],
                cwd=wdir, env=env, start_new_session=True, stdout=subprocess.DEVNULL,
                stderr=open(wdir / "log", "w")))
        with Client(address, timeout=60) as c:
            c.wait_for_workers(2, timeout=120)
        yield address, client_root
    finally:
        for proc in reversed(procs):
            stop(proc)


def worker_pids(address) -> dict:
    from dask.distributed import Client

    with Client(address, timeout=30) as c:
        return c.run(os.getpid)


@pytest.mark.slow
def test_batch_on_a_loopback_cluster_sharing_no_files(cluster, tmp_path):
    address, root = cluster
    for name in ("xyc_urdf.toml", "xyc.urdf"):       # a URDF machine: its sibling travels too
        shutil.copy(MACHINES / name, root / name)
    lib = root / "lib"
    lib.mkdir()
    # a sixth of the ellipse: the URDF machine's IK is pinocchio's, row by row (the whole
    # ellipse took 23 s a conversion here), and what the inputs hold does not matter
    head = toolpath("sato_ellipse").read_text().splitlines()[:170]
    for k in range(6):
        (lib / f"p{k}.nc").write_text("\n".join(head + ["M2", ""]))
    (lib / "p9_poison.nc").write_text("(POISON)\nG21 G90 G1 X1 Y1 F600\nM2\n")
    out = root / "out"
    cmd = [EXE, "batch", str(lib), "-o", str(out), "-m", str(root / "xyc_urdf.toml"),
           "--executor", "dask", "--scheduler", address, "--retime", "toppra", "--compensate",
           "none", "--allow-limit-exceed", "--period", "0.005", "--json"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=root, start_new_session=True)
    try:
        # kill one worker once two inputs are done: the task it held is run again
        deadline = time.time() + 300
        while time.time() < deadline:
            text = (out / "manifest.jsonl").read_text() if (out / "manifest.jsonl").exists() \
                else ""
            if text.count("\n") >= 2 or proc.poll() is not None:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the batch ended before a worker could be killed"
        # the poison sorts last: it is still queued, so this kill is the only death so far
        victim = sorted(worker_pids(address).values())[0]
        os.kill(victim, signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=400)
    finally:
        stop(proc)
    assert proc.returncode == 2, stderr               # one input failed: the poison
    assert "Traceback" not in stderr
    events = [json.loads(line) for line in stdout.splitlines()]
    summary = events[-1]
    assert summary["event"] == "summary" and summary["ok"] == 6
    assert summary["failed"] == [str(lib / "p9_poison.nc")]
    lines = [json.loads(x) for x in (out / "manifest.jsonl").read_text().splitlines()]
    assert len(lines) == 7
    poison = [r for r in lines if r["input"].endswith("poison.nc")][0]
    assert "worker process died" in poison["error"]
    assert victim not in worker_pids(address).values()           # it was really killed
    # every output came back to the client: the same bytes as a conversion here
    import trajgen

    ref = trajgen.convert(lib / "p0.nc", root / "xyc_urdf.toml", retime="toppra",
                          compensate="none", allow_limit_exceed=True,
                          period=0.005).write(tmp_path / "ref.csv").read_bytes()
    ok = [r for r in lines if r["status"] == "ok"]
    assert sorted(Path(r["output"]).name for r in ok) == [f"p{k}.csv" for k in range(6)]
    for r in ok:            # the files differ only in the source name of the header
        name = Path(r["input"]).name.encode()
        assert Path(r["output"]).parent == out
        assert Path(r["output"]).read_bytes() == ref.replace(b"source: p0.nc", b"source: " + name)
    # the worker logs show the audit hook never fired (a refused open would fail the task)
    for k in (1, 2):
        assert "client's path" not in (tmp_path / f"worker{k}" / "log").read_text()


@pytest.mark.slow
def test_workers_write_a_url_target_themselves_and_resume_by_hashes(cluster, tmp_path):
    """An fsspec URL outside the client's folder (here file://, as a shared store would be):
    the workers write to it, the client only reads it back to resume."""
    address, root = cluster
    lib = root / "lib"
    lib.mkdir()
    for k in range(3):
        shutil.copy(toolpath("sato_xc_circle"), lib / f"c{k}.nc")
    store = f"file://{tmp_path / 'store' / 'out'}"
    cmd = [EXE, "batch", str(lib), "-o", store, "--executor", "dask", "--scheduler", address,
           "--retime", "sato", "--compensate", "none", "--period", "0.01", "--json"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=root)
    assert r.returncode == 0, r.stderr
    lines = [json.loads(x) for x in (tmp_path / "store" / "out" / "manifest.jsonl")
             .read_text().splitlines()]
    assert [r_["output"] for r_ in lines] == [f"{store}/c{k}.csv" for k in range(3)]
    r = subprocess.run(cmd + ["--resume"], capture_output=True, text=True, timeout=300, cwd=root)
    assert r.returncode == 0 and json.loads(r.stdout.splitlines()[-1])["skipped"] == 3
