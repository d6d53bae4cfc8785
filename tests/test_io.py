"""Command files: round trips, determinism, atomic writes, no NaN written."""

from __future__ import annotations

import os

import numpy as np
import pytest

import trajgen
from trajgen import io as tio
from trajgen.trajectory import Trajectory


def traj(n=500, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    values = np.cumsum(rng.normal(0, 0.01, (n, 3)), axis=0)
    values[:, 2] *= 0.01  # a rotary column in rad
    return Trajectory(t=t, values=values, names=("X", "Y", "C"), units=("mm", "mm", "rad"),
                      metadata={"source": "x.nc", "period_s": 1e-3, "retime": "feed"})


def test_csv_round_trip(tmp_path):
    a = traj()
    f = tio.write_csv(a, tmp_path / "a.csv")
    b = tio.read_csv(f)
    assert b.names == a.names and b.units == a.units
    np.testing.assert_allclose(b.t, a.t, atol=1e-12)
    np.testing.assert_allclose(b.values[:, :2], a.values[:, :2], atol=5e-10)
    np.testing.assert_allclose(b.values[:, 2], a.values[:, 2], atol=1e-11)  # 1e-9 deg
    assert b.metadata["source"] == "x.nc" and b.metadata["retime"] == "feed"
    text = f.read_text()
    assert text.startswith("# format: trajgen-commands 1\n")
    assert "# units: t=s X=mm Y=mm C=deg\n" in text
    assert "\nt,X,Y,C\n" in text


def test_csv_nine_decimals_and_no_negative_zero(tmp_path):
    a = Trajectory(t=np.array([0.0, 1e-3]), values=np.array([[-1e-13, 1.0], [2.5, -0.0]]),
                   names=("X", "Y"), units=("mm", "mm"))
    rows = tio.write_csv(a, tmp_path / "z.csv").read_text().splitlines()[-2:]
    assert rows == ["0.000000000,0.000000000,1.000000000", "0.001000000,2.500000000,0.000000000"]


def test_npz_round_trip_and_determinism(tmp_path):
    a = traj()
    f1 = tio.write_npz(a, tmp_path / "a.npz")
    f2 = tio.write_npz(a, tmp_path / "b.npz")
    assert f1.read_bytes() == f2.read_bytes()
    b = tio.read_npz(f1)
    np.testing.assert_array_equal(b.t, a.t)
    np.testing.assert_allclose(b.values, a.values, rtol=1e-15, atol=1e-15)
    assert b.metadata["source"] == "x.nc"


def test_gcode_writer_per_sample_and_merged(tmp_path):
    t = np.arange(101) * 1e-3
    x = np.linspace(0, 10, 101)  # a straight line: merges into one block
    c = np.zeros(101)
    a = Trajectory(t=t, values=np.column_stack([x, c]), names=("X", "C"), units=("mm", "rad"))
    per = tio.write_gcode(a, tmp_path / "a.ngc").read_text().splitlines()
    blocks = [ln for ln in per if ln.startswith("G1 ") and "F60000" in ln]
    assert len(blocks) == 100
    merged = tio.write_gcode(a, tmp_path / "b.ngc", tolerance=1e-3).read_text().splitlines()
    g1 = [ln for ln in merged if ln.startswith("G1 ")]
    assert g1[-1] == "G1 X10.000000 C0.000000 F600"   # 10 mm in 0.1 s = 1/600 min
    assert "G93" in merged


def test_gcode_merge_respects_tolerance(tmp_path):
    t = np.arange(400) * 1e-3
    x = 10 * np.sin(t * 10)
    a = Trajectory(t=t, values=np.column_stack([x]), names=("X",), units=("mm",))
    ends = tio._merge_blocks(np.column_stack([x]), 1e-3)
    starts = np.concatenate(([0], ends[:-1]))
    for s, e in zip(starts, ends):
        frac = (np.arange(s, e + 1) - s) / (e - s)
        line = x[s] + frac * (x[e] - x[s])
        assert np.max(np.abs(x[s:e + 1] - line)) <= 1e-3 + 1e-12
    assert len(ends) < 399


def test_gcode_refuses_multi_letter_axes(tmp_path):
    a = Trajectory(t=np.zeros(1), values=np.zeros((1, 1)), names=("L1",), units=("mm",))
    with pytest.raises(tio.WriteError, match="one-letter axis words"):
        tio.write_gcode(a, tmp_path / "l.ngc")
    assert not (tmp_path / "l.ngc").exists()


@pytest.mark.parametrize("fmt", ["csv", "npz", "gcode"])
def test_nan_is_never_written(tmp_path, fmt):
    a = traj(20)
    a.values[7, 1] = np.nan
    target = tmp_path / f"n.{fmt}"
    with pytest.raises(tio.WriteError, match="sample 7"):
        tio.write(a, target, fmt)
    assert not target.exists()
    assert os.listdir(tmp_path) == []


def test_failure_midway_leaves_no_partial_file_and_keeps_the_old_one(tmp_path):
    target = tmp_path / "keep.csv"
    good = traj(100)
    tio.write_csv(good, target)
    before = target.read_bytes()
    with pytest.raises(OSError, match="simulated failure"):
        tio.write_csv(traj(50000, seed=1), target, chunk_rows=1000, _fail_after=20000)
    assert target.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["keep.csv"]  # no temporary file left behind


def test_failure_midway_of_a_new_file_leaves_nothing(tmp_path):
    target = tmp_path / "new.csv"
    with pytest.raises(OSError, match="simulated failure"):
        tio.write_csv(traj(5000), target, chunk_rows=1000, _fail_after=3000)
    assert os.listdir(tmp_path) == []


def _killed_writer(target, flag, unnamed=True):
    """Start a child writing a 400 000-row CSV to ``target`` slowly; it creates ``flag`` when
    its first chunk is being written. Returns the process."""
    import subprocess
    import sys

    code = (
        "import numpy as np, time\n"
        "from trajgen import io as tio\n"
        "from trajgen.trajectory import Trajectory\n"
        + ("" if unnamed else "tio._unnamed = lambda folder: None\n") +
        "n = 400000\n"
        "t = Trajectory(t=np.arange(n) * 1e-3, values=np.zeros((n, 3)), names=('X','Y','Z'),"
        " units=('mm',)*3)\n"
        "orig = tio._fixed\n"
        "def slow(v, d):\n"
        f"    open({str(flag)!r}, 'a').close()\n"
        "    time.sleep(0.05)\n"
        "    return orig(v, d)\n"
        "tio._fixed = slow\n"
        f"tio.write_csv(t, {str(target)!r}, chunk_rows=1000)\n"
    )
    return subprocess.Popen([sys.executable, "-c", code])


def _wait_for(flag, proc, seconds=60.0):
    import time

    deadline = time.time() + seconds
    while time.time() < deadline and not flag.exists():
        assert proc.poll() is None, f"the writer exited with {proc.returncode} before writing"
        time.sleep(0.02)
    assert flag.exists(), "the writer never started writing"
    time.sleep(0.3)                       # a few chunks into the file


def _open_files_in(pid: int, folder) -> list[str]:
    out = []
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if target.startswith(str(folder) + "/"):
            out.append(target)
    return out


@pytest.mark.skipif(not hasattr(os, "O_TMPFILE"), reason="O_TMPFILE is Linux only")
def test_sigkill_midway_leaves_nothing_in_the_folder(tmp_path):
    """SIGKILL during a write: the unnamed temporary file goes with the process."""
    import signal

    folder = tmp_path / "out"
    folder.mkdir()
    proc = _killed_writer(folder / "killed.csv", tmp_path / "writing")
    try:
        _wait_for(tmp_path / "writing", proc)
        # the write is in progress: an unnamed (deleted) file in the folder is open, none named
        open_here = _open_files_in(proc.pid, folder)
        assert open_here and all(t.endswith("(deleted)") for t in open_here), open_here
        assert os.listdir(folder) == []
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert os.listdir(folder) == []


def test_sigkill_midway_without_o_tmpfile_leaves_a_part_the_next_write_removes(tmp_path):
    import signal

    folder = tmp_path / "out"
    folder.mkdir()
    proc = _killed_writer(folder / "killed.csv", tmp_path / "writing", unnamed=False)
    try:
        _wait_for(tmp_path / "writing", proc)
        parts = [p.name for p in folder.iterdir()]
        assert len(parts) == 1 and parts[0].startswith(".killed.csv.") and \
            parts[0].endswith(".part") and (folder / parts[0]).stat().st_size > 0
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert [p.name for p in folder.iterdir()] == parts      # the kill left it, hidden
    tio._SWEPT.clear()                   # the next run: a new process (it sweeps once a minute)
    tio.write_csv(traj(10), folder / "fresh.csv")
    assert sorted(p.name for p in folder.iterdir()) == parts + ["fresh.csv"]  # too young
    old = os.stat(folder / parts[0]).st_mtime - 2 * tio.STALE_PART_S
    os.utime(folder / parts[0], (old, old))
    tio._SWEPT.clear()
    tio.write_csv(traj(10), folder / "next.csv")
    assert sorted(p.name for p in folder.iterdir()) == ["fresh.csv", "next.csv"]


def test_a_live_writers_part_file_is_not_removed(tmp_path):
    import fcntl

    part = tmp_path / ".busy.csv.abc.part"
    with open(part, "w") as fh:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        old = os.stat(part).st_mtime - 2 * tio.STALE_PART_S
        os.utime(part, (old, old))
        assert tio.remove_stale_parts(tmp_path) == []
        tio.write_csv(traj(10), tmp_path / "other.csv")
        assert part.exists()
    assert tio.remove_stale_parts(tmp_path) == [part.name]


def test_overwrite_replaces_atomically_and_keeps_the_umask_mode(tmp_path):
    target = tmp_path / "a.csv"
    tio.write_csv(traj(10), target)
    tio.write_csv(traj(20, seed=3), target)
    assert tio.read_csv(target).t.size == 20 and os.listdir(tmp_path) == ["a.csv"]
    umask = os.umask(0)
    os.umask(umask)
    assert os.stat(target).st_mode & 0o777 == 0o666 & ~umask


@pytest.mark.parametrize("fmt", ["csv", "npz", "gcode"])
def test_fsspec_memory_target_round_trip_and_same_bytes(tmp_path, fmt):
    import fsspec

    fs = fsspec.filesystem("memory")
    a = traj(300)
    url = f"memory://io-test/{fmt}/sub/a.{fmt}"
    assert tio.write(a, url, fmt) == url
    local = tio.write(a, tmp_path / f"a.{fmt}", fmt)
    assert fs.cat_file(url) == local.read_bytes()
    assert fs.ls(f"/io-test/{fmt}/sub", detail=False) == [f"/io-test/{fmt}/sub/a.{fmt}"]
    fs.rm(f"/io-test/{fmt}", recursive=True)


def test_fsspec_failed_write_leaves_no_key_and_keeps_the_old_one():
    import fsspec

    fs = fsspec.filesystem("memory")
    url = "memory://io-fail/keep.csv"
    tio.write_csv(traj(100), url)
    before = fs.cat_file(url)
    with pytest.raises(OSError, match="simulated failure"):
        tio.write_csv(traj(50000, seed=1), url, chunk_rows=1000, _fail_after=20000)
    assert fs.cat_file(url) == before and fs.ls("/io-fail", detail=False) == ["/io-fail/keep.csv"]
    with pytest.raises(tio.WriteError):
        bad = traj(20)
        bad.values[3, 0] = np.nan
        tio.write_csv(bad, "memory://io-fail/new.csv")
    assert fs.ls("/io-fail", detail=False) == ["/io-fail/keep.csv"]
    fs.rm("/io-fail", recursive=True)


def test_write_to_folder_names_the_file_after_the_source(tmp_path):
    result = trajgen.convert("G21 G1 X1 Y1 F600\nG1 X2\nM2", compensate="none")
    f = result.write(tmp_path, "npz")
    assert f.name == "program.npz"
