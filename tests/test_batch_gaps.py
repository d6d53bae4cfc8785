"""Batch claims that had no test: a worker killed mid-run (the batch finishes, resume then
skips everything), ``--fail-fast`` and ``--compensate`` through the CLI, and the manifest's
final rewrite being atomic."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import trajgen
from conftest import TOOLPATHS, toolpath

EXE = shutil.which("trajgen") or str(Path(sys.executable).parent / "trajgen")
BAD = "G21 G90\nG1 X10 Y10 F100\nG1 X20 Q\n"


def manifest(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "manifest.jsonl").read_text().splitlines()]


def _children(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(entry.name))
    return out


def _workers(pid: int) -> list[int]:
    found = []
    for child in _children(pid):
        try:
            cmd = (Path("/proc") / str(child) / "cmdline").read_bytes()
        except OSError:
            continue
        if b"spawn_main" in cmd:
            found.append(child)
    return found


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc to find the workers")
def test_a_killed_worker_fails_nothing_and_resume_skips_all(tmp_path):
    lib = tmp_path / "lib"
    lib.mkdir()
    for k in range(6):
        shutil.copy(toolpath("sato_ellipse"), lib / f"p{k}.nc")
    out = tmp_path / "out"
    # through the API in a fresh interpreter: the venv's ``trajgen`` wrapper script calls
    # main() without an ``if __name__ == "__main__"`` guard, which spawned workers re-run
    # (see the report); pip's console script has the guard
    script = ("import sys, trajgen\n"
              "s = trajgen.batch([sys.argv[1]], None, sys.argv[2], workers=2, "
              "retime='toppra', compensate='none', allow_limit_exceed=True, "
              "period=0.002)\n"
              "print(s.ok, len(s.failed))\n"
              "sys.exit(2 if s.failed else 0)\n")
    proc = subprocess.Popen([sys.executable, "-c", script, str(lib), str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(Path(__file__).parent.parent)})
    killed = None
    deadline = time.time() + 120
    while time.time() < deadline and killed is None and proc.poll() is None:
        workers = _workers(proc.pid)
        if workers and (out / "manifest.jsonl").exists():
            killed = workers[0]
            os.kill(killed, signal.SIGKILL)            # a worker we started, by its id
        time.sleep(0.05)
    stdout, stderr = proc.communicate(timeout=300)
    assert killed is not None, "no worker seen"
    # the tasks of the dead worker were run again alone: every input converts
    assert proc.returncode == 0 and stdout.split() == ["6", "0"], (stdout, stderr)
    assert "Traceback" not in stderr
    lines = manifest(out)
    assert [Path(r["input"]).name for r in lines] == [f"p{k}.nc" for k in range(6)]
    assert all(r["status"] == "ok" for r in lines)
    assert not list(out.rglob("*.part"))
    # the same program under six names: the same bytes but for the header's source line
    bodies = {Path(r["output"]).read_text().replace(Path(r["input"]).name, "p.nc")
              for r in lines}
    assert len(bodies) == 1
    again = trajgen.batch([lib], None, out, workers=1, retime="toppra", compensate="none",
                          allow_limit_exceed=True, period=0.002, resume=True)
    assert again.skipped == 6 and again.ok == 6


def _library(root: Path) -> Path:
    lib = root / "lib"
    lib.mkdir()
    shutil.copy(toolpath("sato_ellipse"), lib / "a.nc")
    (lib / "b.nc").write_text(BAD)
    shutil.copy(toolpath("sato_xc_circle"), lib / "c.nc")
    return lib


def test_cli_fail_fast_stops_at_the_first_failure(tmp_path):
    lib = _library(tmp_path)
    out = tmp_path / "out"
    r = subprocess.run([EXE, "batch", str(lib), "-o", str(out), "--workers", "1", "--period",
                        "0.01", "--retime", "sato", "--compensate", "none", "--fail-fast"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, r.stderr
    assert "stopped at the first failure" in r.stdout
    assert r.stderr.strip().splitlines() == [f"{lib / 'b.nc'}:3:8: " +
                                             r.stderr.split(":3:8: ", 1)[1].strip()]
    lines = manifest(out)
    assert [Path(x["input"]).name for x in lines] == ["a.nc", "b.nc"]
    assert (out / "a.csv").exists() and not (out / "c.csv").exists()
    # without it the batch goes on past the failure
    r = subprocess.run([EXE, "batch", str(lib), "-o", str(tmp_path / "all"), "--workers", "1",
                        "--period", "0.01", "--retime", "sato", "--compensate", "none"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and (tmp_path / "all" / "c.csv").exists()


def test_cli_batch_with_compensate_writes_what_convert_writes(tmp_path):
    lib = tmp_path / "lib"
    lib.mkdir()
    shutil.copy(toolpath("sato_ellipse"), lib / "a.nc")
    options = ["--period", "0.01", "--retime", "feed", "--compensate", "static",
               "--allow-limit-exceed"]
    r = subprocess.run([EXE, "batch", str(lib), "-o", str(tmp_path / "b"), "--workers", "1",
                        *options, "-q"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    c = subprocess.run([EXE, "convert", str(lib / "a.nc"), "-o", str(tmp_path / "c"), *options,
                        "-q"], capture_output=True, text=True, timeout=300)
    assert c.returncode == 0, c.stderr
    batched = (tmp_path / "b" / "a.csv").read_bytes()
    assert b"# compensate: static" in batched
    assert batched == (tmp_path / "c" / "a.csv").read_bytes()
    (rec,) = manifest(tmp_path / "b")
    assert rec["options"]["compensate"] == "static" and rec["status"] == "ok"


def test_the_manifest_rewrite_is_atomic(tmp_path, monkeypatch):
    lib = _library(tmp_path)
    out = tmp_path / "out"
    real = os.replace

    def failing(src, dst):
        if Path(dst).name == "manifest.jsonl":
            raise OSError(28, "No space left on device")
        return real(src, dst)

    monkeypatch.setattr(os, "replace", failing)
    with pytest.raises((OSError, trajgen.errors.TrajgenError)):
        trajgen.batch([lib], None, out, workers=1, period=0.01, retime="feed",
                      compensate="none", allow_limit_exceed=True)
    # the lines appended as the tasks finished are all there, whole, and nothing temporary
    lines = manifest(out)
    assert sorted(Path(x["input"]).name for x in lines) == ["a.nc", "b.nc", "c.nc"]
    assert not [p for p in out.iterdir() if p.name.endswith(".part")]
    monkeypatch.undo()
    again = trajgen.batch([lib], None, out, workers=1, period=0.01, retime="feed",
                          compensate="none", allow_limit_exceed=True, resume=True)
    assert again.skipped == 2
    assert [Path(x["input"]).name for x in manifest(out)] == ["a.nc", "b.nc", "c.nc"]
