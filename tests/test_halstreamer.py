"""The halstreamer format: one line of joint values per servo period, its .hal snippet and
sidecar JSON; played through LinuxCNC's own streamer when halrun is installed."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import trajgen
from trajgen.halstreamer import MAX_PINS, fifo_depth, write_halstreamer
from trajgen.io import WriteError

from conftest import toolpath

EXE = shutil.which("trajgen") or str(Path(sys.executable).parent / "trajgen")


@pytest.fixture(scope="module")
def circle():
    return trajgen.convert(toolpath("sato_xc_circle"), period=0.002)


def test_one_line_per_sample_in_file_units_no_header(circle, tmp_path):
    out = circle.write(tmp_path / "c.stream")
    assert out == tmp_path / "c.stream"
    rows = out.read_text().splitlines()
    traj = circle.trajectory
    assert len(rows) == len(traj) == circle.summary["samples"]
    data = np.array([[float(x) for x in r.split(" ")] for r in rows])
    assert data.shape == (len(traj), 4)
    expected = traj.values * np.array([1, 1, 1, 180 / np.pi])       # C in degrees
    assert np.max(np.abs(data - expected)) < 1e-9
    assert all(re.fullmatch(r"-?\d+\.\d{9}( -?\d+\.\d{9}){3}", r) for r in rows[:200])
    # the same bytes as the CSV's value columns (one writer's numbers, another's layout)
    csv = circle.write(tmp_path / "c.csv").read_text().splitlines()
    body = [line.split(",", 1)[1].replace(",", " ") for line in csv if line[:1].isdigit()]
    assert body == rows


def test_hal_snippet_matches_the_stream(circle, tmp_path):
    out = circle.write(tmp_path / "c.stream")
    hal = (tmp_path / "c.hal").read_text()
    assert re.search(r"^loadrt streamer depth=(\d+) cfg=ffff$", hal, re.M)
    depth = int(re.search(r"depth=(\d+)", hal).group(1))
    assert depth == fifo_depth(4) and 8 * 5 * depth <= 128_000
    assert "addf streamer.0 servo-thread" in hal
    for i, name in enumerate("XYZC"):
        assert re.search(rf"^net trajgen-{name}-pos-cmd streamer\.0\.pin\.{i}\b", hal, re.M)
    assert "2000000 ns" in hal and "SERVO_PERIOD = 2000000" in hal
    assert f"halstreamer {out.name}" in hal


def test_sidecar_has_the_header(circle, tmp_path):
    circle.write(tmp_path / "c.stream")
    side = json.loads((tmp_path / "c.json").read_text())
    csv = trajgen.read(circle.write(tmp_path / "c.csv"))
    assert side["columns"] == ["X", "Y", "Z", "C"]
    assert side["units"] == {"X": "mm", "Y": "mm", "Z": "mm", "C": "deg"}
    assert side["samples"] == len(csv.t) and side["hal_cfg"] == "ffff"
    for key, value in csv.metadata.items():
        assert str(side["metadata"][key]) == value, key


def test_deterministic_and_atomic(circle, tmp_path):
    a = circle.write(tmp_path / "a.stream").read_bytes()
    b = circle.write(tmp_path / "a.stream").read_bytes()
    assert a == b
    bad = circle.trajectory
    values = bad.values.copy()
    values[100, 3] = np.nan
    nan = trajgen.Trajectory(t=bad.t, values=values, names=bad.names, units=bad.units,
                             metadata=bad.metadata)
    with pytest.raises(WriteError, match="column C: sample 100: value is not finite"):
        write_halstreamer(nan, tmp_path / "n.stream")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.hal", "a.json", "a.stream"]


def test_too_many_joints_is_refused(tmp_path):
    n = MAX_PINS + 1
    traj = trajgen.Trajectory(t=np.arange(3) * 1e-3, values=np.zeros((3, n)),
                              names=tuple(f"L{i}" for i in range(n)), units=("mm",) * n,
                              metadata={"period_s": 1e-3})
    with pytest.raises(WriteError, match="at most 20 pins"):
        write_halstreamer(traj, tmp_path / "x.stream")
    assert not any(tmp_path.iterdir())


def test_cli_format_and_extension(tmp_path):
    r = subprocess.run([EXE, "convert", toolpath("sato_ellipse"), "-o", tmp_path,
                        "--format", "halstreamer", "--period", "0.01", "--compensate", "none", "-q"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert {p.name for p in tmp_path.iterdir()} == {"sato_ellipse.stream", "sato_ellipse.hal",
                                                   "sato_ellipse.json"}


def _halrun_env(fifo_dir: str):
    env = dict(os.environ)
    if os.geteuid() == 0:          # rtapi_app refuses root without a fallback user ...
        import pwd

        env["RTAPI_UID"] = str(pwd.getpwnam("nobody").pw_uid)
    os.chmod(fifo_dir, 0o777)      # ... who must reach its socket
    env["RTAPI_FIFO_PATH"] = os.path.join(fifo_dir, "fifo")
    return env


@pytest.mark.skipif(not (shutil.which("halrun") and shutil.which("halstreamer")),
                    reason="LinuxCNC's halrun is not installed")
def test_linuxcnc_streamer_plays_the_file(circle, tmp_path):
    """The snippet loads in LinuxCNC's HAL, halstreamer accepts every line, and the pins carry
    the file's values, one row per thread period (LinuxCNC's sampler records them)."""
    short = trajgen.Trajectory(t=circle.trajectory.t[:60], values=circle.trajectory.values[:60],
                               names=circle.trajectory.names, units=circle.trajectory.units,
                               metadata=circle.trajectory.metadata)
    write_halstreamer(short, tmp_path / "s.stream")
    recorded = tmp_path / "rec.txt"
    nets = "\n".join(f"net trajgen-{n}-pos-cmd => sampler.0.pin.{i}" for i, n in
                     enumerate(short.names))
    (tmp_path / "t.hal").write_text(f"""loadrt threads name1=servo-thread period1=2000000
source s.hal
loadrt sampler depth=1000 cfg=ffff
addf sampler.0 servo-thread
{nets}
start
loadusr -w halstreamer s.stream
loadusr -w sleep 0.5
loadusr -w halsampler -n 200 {recorded}
""")
    import tempfile

    fifo_dir = tempfile.mkdtemp(prefix="trajgen-rtapi-", dir="/tmp")
    env = _halrun_env(fifo_dir)
    try:
        r = subprocess.run(["halrun", "-f", "t.hal"], cwd=tmp_path, env=env,
                           capture_output=True, text=True, timeout=120)
    finally:
        subprocess.run(["halrun", "-U"], cwd=tmp_path, env=env, capture_output=True,
                       timeout=60)
        shutil.rmtree(fifo_dir, ignore_errors=True)
    if "insmod for threads failed" in r.stderr or "exited without becoming ready" in r.stderr:
        pytest.skip(f"no HAL here: {r.stderr.strip().splitlines()[-1]}")
    assert r.returncode == 0, r.stderr
    got = np.loadtxt(recorded, ndmin=2)
    want = np.loadtxt(tmp_path / "s.stream", ndmin=2)
    start = int(np.argmax(np.all(np.abs(got - want[0]) < 1e-6, axis=1)))
    assert np.all(np.abs(got[start] - want[0]) < 1e-6), got[:5]
    played = got[start:start + len(want)]
    assert played.shape == want.shape
    assert np.max(np.abs(played - want)) < 1e-6          # halsampler prints 6 decimals


def test_read_back_and_simulate_the_stream(circle, tmp_path):
    out = circle.write(tmp_path / "c.stream")
    back = trajgen.read(out)
    traj = circle.trajectory
    assert back.names == traj.names and back.units == traj.units
    assert np.max(np.abs(back.t - traj.t)) < 1e-12
    assert np.max(np.abs(back.values[:, :3] - traj.values[:, :3])) < 1e-9          # mm
    assert np.max(np.abs(back.values[:, 3] - traj.values[:, 3])) < 1e-9 * np.pi / 180
    from_stream = trajgen.simulate(out, circle.machine, toolpath("sato_xc_circle"))
    from_memory = trajgen.simulate(circle, circle.machine, toolpath("sato_xc_circle"))
    assert from_stream.metrics["contour_error_max_um"] == pytest.approx(
        from_memory.metrics["contour_error_max_um"], rel=1e-6)
    (tmp_path / "c.json").unlink()
    with pytest.raises(trajgen.InputFileError, match="needs its sidecar"):
        trajgen.read(out)
