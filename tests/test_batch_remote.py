"""trajgen batch beyond this filesystem: fsspec inputs and outputs (``memory://``), tasks that
carry their program and machine by content, outputs sent back to the client."""

from __future__ import annotations

import hashlib
import json
import shutil
import sys
from pathlib import Path

import fsspec
import pytest

import trajgen
from conftest import MACHINES, toolpath

tb = sys.modules["trajgen.batch"]     # the module (trajgen.batch is also the function)
BAD = b"G21 G90\nG1 X10 Y10 F100\nG1 X20 Q\n"
#: batch mechanics on a fast method that keeps every limit on these programs (Sato's)
FAST = {"retime": "sato", "compensate": "none", "period": 0.01}


@pytest.fixture
def mem():
    """A fresh memory:// store (fsspec's is one per process)."""
    fs = fsspec.filesystem("memory")
    for root in ("/cam", "/out"):
        if fs.exists(root):
            fs.rm(root, recursive=True)
    yield fs
    for root in ("/cam", "/out"):
        if fs.exists(root):
            fs.rm(root, recursive=True)


def put_library(fs) -> dict:
    programs = {"cam/ellipse.nc": (toolpath("sato_ellipse")).read_bytes(),
                "cam/sub/circle.ngc": (toolpath("sato_xc_circle")).read_bytes(),
                "cam/sub/bad.nc": BAD, "cam/notes.md": b"not a program"}
    for key, data in programs.items():
        fs.pipe_file("/" + key, data)
    return programs


def local_digests(tmp_path, programs) -> dict:
    """The same library converted from and to local folders: the reference bytes."""
    lib = tmp_path / "ref"
    for key, data in programs.items():
        (lib / key).parent.mkdir(parents=True, exist_ok=True)
        (lib / key).write_bytes(data)
    s = trajgen.batch([lib / "cam"], None, tmp_path / "ref_out", workers=1, **FAST)
    return {Path(r["output"]).relative_to(tmp_path / "ref_out").as_posix(): r["output_sha256"]
            for r in s.records if r["status"] == "ok"}


@pytest.mark.parametrize("workers,executor,scheduler", [(1, "process", None),
                                                        (2, "process", None),
                                                        (2, "dask", "inprocess")])
def test_memory_round_trip_same_bytes_as_local(tmp_path, mem, workers, executor, scheduler):
    programs = put_library(mem)
    s = trajgen.batch(["memory://cam/"], None, "memory://out/", workers=workers,
                      executor=executor, scheduler=scheduler, **FAST)
    assert s.ok == 2 and [r["input"] for r in s.failed] == ["memory://cam/sub/bad.nc"]
    assert s.failed[0]["error"].startswith("memory://cam/sub/bad.nc:3:")
    got = {r["output"][len("memory://out/"):]: r["output_sha256"] for r in s.records
           if r["status"] == "ok"}
    assert got == local_digests(tmp_path, programs)
    for key, digest in got.items():     # the records tell the truth about the store
        assert hashlib.sha256(mem.cat_file(f"/out/{key}")).hexdigest() == digest
    lines = [json.loads(x) for x in mem.cat_file("/out/manifest.jsonl").decode().splitlines()]
    assert [r["input"] for r in lines] == ["memory://cam/ellipse.nc", "memory://cam/sub/bad.nc",
                                           "memory://cam/sub/circle.ngc"]
    assert not [k for k in mem.find("/out") if k.rsplit("/", 1)[-1].startswith(".")]


def test_memory_resume_by_hashes(tmp_path, mem):
    put_library(mem)
    first = trajgen.batch(["memory://cam/"], None, "memory://out/", workers=1, **FAST)
    again = trajgen.batch(["memory://cam/"], None, "memory://out/", workers=1, **FAST,
                          resume=True)
    assert again.skipped == 2 and again.ok == 2
    mem.pipe_file("/out/ellipse.csv", b"edited")                       # a damaged output
    mem.pipe_file("/cam/sub/circle.ngc", (toolpath("sato_ellipse")).read_bytes())
    third = trajgen.batch(["memory://cam/"], None, "memory://out/", workers=1, **FAST,
                          resume=True)
    assert third.skipped == 0 and third.ok == 2
    assert mem.cat_file("/out/ellipse.csv").startswith(b"# format")
    circle = [r for r in third.records if r["input"].endswith("circle.ngc")][0]
    assert circle["output_sha256"] != [r for r in first.records
                                       if r["input"].endswith("circle.ngc")][0]["output_sha256"]


def test_a_task_needs_none_of_the_clients_files(tmp_path):
    """A URDF machine and its program travel by content: the worker rebuilds them in a
    folder of its own after the client's copies are gone, with the same sha256 and bytes."""
    client = tmp_path / "client"
    client.mkdir()
    for name in ("xyc_urdf.toml", "xyc.urdf"):
        shutil.copy(MACHINES / name, client / name)
    shutil.copy(toolpath("sato_ellipse"), client / "part.nc")
    machine = trajgen.load_machine(client / "xyc_urdf.toml")
    spec = tb.machine_spec(client / "xyc_urdf.toml")
    assert sorted(spec["files"]) == ["xyc.urdf", "xyc_urdf.toml"]
    # feed, asked for with its limits exceeded: 1 s on the URDF machine (Sato's takes 12 s)
    options = {"retime": "feed", "compensate": "none", "allow_limit_exceed": True,
               "period": 0.01}
    reference = trajgen.convert(client / "part.nc", machine, **options).write(
        tmp_path / "ref.csv").read_bytes()
    task = {"input": str(client / "part.nc"), "program": (client / "part.nc").read_bytes(),
            "input_sha256": hashlib.sha256((client / "part.nc").read_bytes()).hexdigest(),
            "machine": spec, "machine_sha256": machine.sha256,
            "options": {**tb.DEFAULT_OPTIONS, **options}, "options_hash": "x",
            "output": "part.csv", "outdir": None}
    shutil.rmtree(client)
    tb._MACHINES.pop(machine.sha256, None)
    rec = tb.run_task(task)
    assert rec["status"] == "ok", rec["error"]
    assert rec["_data"] == reference
    assert rec["output_sha256"] == hashlib.sha256(reference).hexdigest()
    # a damaged machine file is that input's error, not a wrong machine
    tb._MACHINES.pop(machine.sha256, None)
    name, (digest, data) = "xyc.urdf", spec["files"]["xyc.urdf"]
    spec["files"][name] = (digest, data.replace(b"0", b"1", 1))
    rec = tb.run_task(task)
    assert rec["status"] == "error" and "sha256" in rec["error"]


def test_large_outputs_are_streamed_back_in_chunks(tmp_path, mem, monkeypatch):
    """An output over RETURN_LIMIT stays in the worker's file and comes back in CHUNK pieces
    (here lowered so that a small output takes several)."""
    monkeypatch.setattr(tb, "RETURN_LIMIT", 1000)
    monkeypatch.setattr(tb, "CHUNK", 4096)
    seen = []
    real = tb.read_chunk

    def spy(path, offset, size=None):
        seen.append(offset)
        return real(path, offset, 4096)

    monkeypatch.setattr(tb, "read_chunk", spy)
    put_library(mem)
    s = trajgen.batch(["memory://cam/"], None, "memory://out/", workers=1, **FAST)
    # workers=1 runs here and writes memory:// itself; send back through _deliver instead
    rec = tb.run_task({**s.records[0], "program": (toolpath("sato_ellipse")).read_bytes(),
                       "machine": None, "output": "ellipse.csv", "outdir": None})
    spool = rec["_spool"]
    assert "_data" not in rec and rec["_size"] > 3 * 4096
    tb._deliver(rec, tmp_path / "back")
    assert len(seen) == -(-Path(tmp_path / "back" / "ellipse.csv").stat().st_size // 4096)
    assert (tmp_path / "back" / "ellipse.csv").read_bytes() == mem.cat_file("/out/ellipse.csv")
    assert not Path(spool).exists()      # the worker's copy is removed
