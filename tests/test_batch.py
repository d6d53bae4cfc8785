"""trajgen batch: mirrored outputs, manifest, failure isolation, determinism, resume, dask."""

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

import oracles
import trajgen
from conftest import MACHINES, toolpath

EXE = shutil.which("trajgen") or str(Path(sys.executable).parent / "trajgen")
BAD = "G21 G90\nG1 X10 Y10 F100\nG1 X20 Q\n"
#: batch mechanics on a fast method that keeps every limit on these programs (Sato's, checked
#: by convert; the defaults have their own test below)
FAST = {"retime": "sato", "compensate": "none", "period": 0.01}
FAST_CLI = ["--retime", "sato", "--compensate", "none", "--period", "0.01"]


def library(root: Path, copies: int = 2) -> Path:
    lib = root / "lib"
    (lib / "sub").mkdir(parents=True)
    shutil.copy(toolpath("sato_ellipse"), lib / "ellipse.nc")
    for k in range(copies):
        shutil.copy(toolpath("sato_xc_circle"), lib / "sub" / f"circle{k}.ngc")
    (lib / "sub" / "bad.nc").write_text(BAD)
    (lib / "notes.md").write_text("not a program")
    return lib


def manifest(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "manifest.jsonl").read_text().splitlines()]


def test_mirrors_the_tree_records_every_input_and_isolates_the_failure(tmp_path):
    lib = library(tmp_path)
    out = tmp_path / "out"
    summary = trajgen.batch([lib], None, out, workers=1, **FAST)
    assert summary.ok == 3 and [r["input"] for r in summary.failed] == [str(lib / "sub/bad.nc")]
    assert (out / "ellipse.csv").exists() and (out / "sub" / "circle1.csv").exists()
    assert not (out / "sub" / "bad.csv").exists() and not list(out.rglob("*.part"))
    lines = manifest(out)
    assert [Path(r["input"]).name for r in lines] == ["ellipse.nc", "bad.nc", "circle0.ngc",
                                                      "circle1.ngc"]
    bad = lines[1]
    assert bad["status"] == "error" and bad["error"].startswith(f"{lib / 'sub/bad.nc'}:3:")
    ok = lines[0]
    assert ok["status"] == "ok" and ok["duration_s"] > 0 and ok["peaks"]["X"]["v_peak"] > 0
    assert ok["machine_sha256"] == trajgen.default_machine().sha256
    assert ok["options"] == {"period": 0.01, "retime": "sato", "compensate": "none",
                             "allow_limit_exceed": False, "format": "csv"}
    assert len(ok["output_sha256"]) == 64 and ok["limits_exceeded"] == []


def test_same_bytes_whatever_the_number_of_workers_and_the_executor(tmp_path):
    lib = library(tmp_path, copies=3)
    digests = []
    for workers, executor, scheduler in ((1, "process", None), (2, "process", None),
                                         (2, "dask", "inprocess")):
        out = tmp_path / f"out{workers}{executor}"
        s = trajgen.batch([lib], None, out, workers=workers, executor=executor,
                          scheduler=scheduler, **FAST)
        assert s.ok == 4
        digests.append({Path(r["output"]).relative_to(out).as_posix(): r["output_sha256"]
                        for r in s.records if r["status"] == "ok"})
    assert digests[0] == digests[1] == digests[2]


def test_resume_skips_what_is_done_and_redoes_what_changed(tmp_path):
    lib = library(tmp_path)
    out = tmp_path / "out"
    trajgen.batch([lib], None, out, workers=1, **FAST)
    again = trajgen.batch([lib], None, out, workers=1, **FAST, resume=True)
    assert again.skipped == 3 and again.ok == 3          # the failure is tried again
    (out / "ellipse.csv").write_text("edited")            # a damaged output is redone
    shutil.copy(toolpath("sato_ellipse"), lib / "sub" / "circle0.ngc")  # a new input
    third = trajgen.batch([lib], None, out, workers=1, **FAST, resume=True)
    assert third.skipped == 1
    assert (out / "ellipse.csv").read_text().startswith("#")
    other = trajgen.batch([lib], None, out, workers=1, **{**FAST, "period": 0.02}, resume=True)
    assert other.skipped == 0                             # other options: all redone
    assert len(manifest(out)) == 4


def test_fail_fast_stops_at_the_first_failure(tmp_path):
    lib = library(tmp_path)
    s = trajgen.batch([lib], None, tmp_path / "out", workers=1, fail_fast=True, **FAST)
    assert s.stopped and len(s.records) == 2 and s.records[-1]["status"] == "error"


def test_list_file_inputs_and_cli_exit_codes(tmp_path):
    lib = library(tmp_path)
    listing = tmp_path / "programs.txt"
    listing.write_text("# two programs\nlib/ellipse.nc\nlib/sub/circle0.ngc\n")
    r = subprocess.run([EXE, "batch", str(listing), "-o", str(tmp_path / "out"), *FAST_CLI,
                        "--json"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    events = [json.loads(line) for line in r.stdout.splitlines()]
    assert events[-1]["event"] == "summary" and events[-1]["ok"] == 2
    assert (tmp_path / "out" / "lib" / "sub" / "circle0.csv").exists()
    # feed keeps no jerk limit: asked for by name, written with one warning per limit
    r = subprocess.run([EXE, "batch", str(lib), "-o", str(tmp_path / "out2"), "--period",
                        "0.01", "--retime", "feed", "--compensate", "none",
                        "--allow-limit-exceed", "--workers", "2"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "3 ok" in r.stdout and "failed: " in r.stdout
    assert "Traceback" not in r.stderr and "bad.nc:3:" in r.stderr
    assert f"{lib / 'ellipse.nc'}: warning: limit exceeded" in r.stderr
    r = subprocess.run([EXE, "batch", str(tmp_path / "missing"), "-o", str(tmp_path / "o3")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "missing: no such file or folder" in r.stderr


COPIES = 200
SHORT_PROGRAM = "G21 G90\nG0 X0 Y0 Z0 C0\nG1 X10 Y5 F600\nG2 X20 Y5 I5 J0 C30\nG1 X0 Y0 C0\nM2\n"


def test_an_interrupted_batch_resumes_without_redoing_or_half_files(tmp_path):
    lib = tmp_path / "lib"
    lib.mkdir()
    # many short inputs (a conversion takes about 20 ms: a few long ones were all done before
    # the signal arrived once TOPP-RA's passes became closed forms)
    for k in range(COPIES):
        (lib / f"p{k:03d}.nc").write_text(SHORT_PROGRAM)
    out = tmp_path / "out"
    cmd = [EXE, "batch", str(lib), "-o", str(out), "--workers", "1", "--retime", "toppra",
           "--compensate", "none", "--allow-limit-exceed", "-q"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline:
        text = (out / "manifest.jsonl").read_text() if (out / "manifest.jsonl").exists() else ""
        if text.count("\n") >= 2:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=120)
    # a user's stop: exit 2 and one line that says how to go on (1 is an internal error)
    assert proc.returncode == 2, stderr
    assert "Traceback" not in stderr and "--resume" in stderr.strip().splitlines()[-1]
    assert not [p for p in out.rglob("*") if p.name.startswith(".")]
    done = [json.loads(line) for line in (out / "manifest.jsonl").read_text().splitlines()
            if line.strip()]
    assert 2 <= len(done) < COPIES
    before = {r["output"]: os.stat(r["output"]).st_mtime_ns for r in done}
    s = trajgen.batch([lib], None, out, workers=1, retime="toppra", compensate="none",
                      allow_limit_exceed=True, resume=True)
    assert s.ok == COPIES and s.skipped == len(done)
    assert all(os.stat(p).st_mtime_ns == m for p, m in before.items())


def test_a_limit_error_is_that_inputs_line_and_allowing_it_writes_with_the_record(tmp_path):
    """feed keeps no jerk limit: each input's LimitError is its one manifest line and the
    others go on; asked for by name, the outputs are written, the exceeded limits in the
    header and the record, and the oracle finds them really exceeded."""
    lib = library(tmp_path, copies=1)
    out = tmp_path / "out"
    s = trajgen.batch([lib], None, out, workers=1, retime="feed", compensate="none",
                      period=0.01)
    assert s.ok == 0 and len(s.records) == 3 and not list(out.rglob("*.csv"))
    for rec in s.records:
        assert rec["status"] == "error" and "\n" not in rec["error"]
        if not rec["input"].endswith("bad.nc"):
            assert "exceeds the limit" in rec["error"] and "allow" in rec["error"]
    assert [r["status"] for r in manifest(out)] == ["error"] * 3
    allowed = trajgen.batch([lib], None, out, workers=1, retime="feed", compensate="none",
                            period=0.01, allow_limit_exceed=True, resume=True)
    assert allowed.skipped == 0 and allowed.ok == 2      # other options: all redone
    for rec in allowed.records:
        if rec["status"] == "ok":
            assert rec["options"]["allow_limit_exceed"] is True
            assert rec["limits_exceeded"] and all(w.startswith("limit exceeded")
                                                  for w in rec["limits_exceeded"])
            assert "limits_exceeded" in Path(rec["output"]).read_text()[:4000]
            assert oracles.violations(rec["output"], MACHINES / "sato_xyc.toml")


SMALL = "G21 G90\nG1 X5 Y3 C30 F600\nG1 X8 Y0 C45\nG1 X0 Y0 C0\nM2\n"


def test_the_default_batch_keeps_every_limit_and_records_the_defaults(tmp_path):
    """No options: convert's defaults (jerk-limited, compensated with the machine's servo
    models), written out in the manifest; the file keeps every limit by the oracle."""
    lib = tmp_path / "lib"
    lib.mkdir()
    (lib / "small.nc").write_text(SMALL)
    out = tmp_path / "out"
    s = trajgen.batch([lib], None, out, workers=1)
    (rec,) = manifest(out)
    assert s.ok == 1 and rec["status"] == "ok", rec["error"]
    assert rec["options"] == {"retime": trajgen.retime.DEFAULT_METHOD, "compensate": "auto",
                              "allow_limit_exceed": False, "period": 1e-3, "format": "csv"}
    assert rec["options"]["retime"] == "jerk-fir" and rec["limits_exceeded"] == []
    header = Path(rec["output"]).read_text()[:4000]
    assert "# retime: jerk-fir" in header and "# compensate: optimal" in header
    oracles.assert_within_limits(rec["output"], MACHINES / "sato_xyc.toml")
    # the same job asked for with the defaults spelled out is the same job: resume skips it
    again = trajgen.batch([lib], None, out, workers=1, retime="jerk-fir",
                          compensate="auto", allow_limit_exceed=False, period=1e-3,
                          format="csv", resume=True)
    assert again.skipped == 1


def test_the_local_cluster_workers_do_not_get_the_nannys_malloc_trim_threshold():
    """dask's nanny sets MALLOC_TRIM_THRESHOLD_=65536 in its workers by default, which made a
    conversion there 1.8x slower than in a pool worker (bench_batch); batch's LocalCluster
    configuration removes it (and the profiler) from what the nanny spawns."""
    dask = pytest.importorskip("dask")
    nanny = pytest.importorskip("distributed.nanny")
    from trajgen.batch import WORKER_CONFIG

    assert "MALLOC_TRIM_THRESHOLD_" in nanny._get_env_variables(
        "distributed.nanny.pre-spawn-environ") or "MALLOC_TRIM_THRESHOLD_" in os.environ
    with dask.config.set(WORKER_CONFIG):
        env = nanny._get_env_variables("distributed.nanny.pre-spawn-environ")
        assert env.get("MALLOC_TRIM_THRESHOLD_") == os.environ.get("MALLOC_TRIM_THRESHOLD_")
        assert dask.config.get("distributed.worker.profile.enabled") is False
