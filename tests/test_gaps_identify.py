"""``identify`` through the CLI and the API on logs of known loops (accel, delay, fit,
``--write``, ``--counts``), and ``tune --write`` / ``identify --write`` replacing the machine
file atomically (a failed write leaves the old file and no temporary one)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

import trajgen
from compensation.servo import from_config
from conftest import MACHINES, toolpath

EXE = shutil.which("trajgen") or str(Path(sys.executable).parent / "trajgen")
PERIOD = 1e-3
TABLE4 = dict(model="three-loop", Kpp=95.1, Kpi=50.0, Kvp=1000.0, Kvi=10.0, Kt=100.0,
              J=5.4663e-2, b=0.1)
CASCADE = dict(model="cascade", wn=250.0, R=1.5915494, Kpp=23.270623, delay=0.002)


def cli(*args):
    return subprocess.run([EXE, *map(str, args)], capture_output=True, text=True, timeout=300)


def write_log(path, config, command, per_unit=1.0):
    """A run log as a controller writes it: the feedback ``delay`` late, both errors; in
    encoder counts when ``per_unit`` (counts per mm) is not 1."""
    model = from_config(config)
    actual = model.simulate(command, PERIOD)
    d = model.delay_cycles(PERIOD)
    fb = np.concatenate([np.repeat(actual[:1], d), actual[:-d]]) if d else actual
    t = np.arange(command.size) * PERIOD
    cols = np.column_stack([command, fb, command - fb, command - actual]) * per_unit
    with open(path, "w") as fh:
        unit = "counts" if per_unit != 1.0 else "mm"
        fh.write(f"# units: t=s X={unit}\nt,X_command,X_feedback,X_fe_controller,X_fe_drive\n")
        np.savetxt(fh, np.column_stack([t, cols]), delimiter=",", fmt="%.9f")
    return path


def _value(stdout, name):
    return float(stdout.split(f"X: {name} ")[1].split()[0])


def test_accel_gives_kpi_through_cli_and_api(tmp_path):
    t = np.arange(4000) * PERIOD
    command = np.where(t < 0.5, 0.0, 0.5 * 50.0 * (t - 0.5) ** 2)
    log = write_log(tmp_path / "accel.csv", TABLE4, command)
    r = cli("identify", log, "--axis", "X", "--test", "accel", "--kpp", "95.1", "--set", "50")
    assert r.returncode == 0, r.stderr
    assert _value(r.stdout, "Kpi") == pytest.approx(50.0, rel=0.01)
    api = trajgen.identify(log, "X", "accel", kpp=95.1, set_value=50.0)["Kpi"]
    assert api.value == pytest.approx(_value(r.stdout, "Kpi"), rel=1e-5)
    assert api.coefficient == pytest.approx(1.0, rel=0.01)
    # without --kpp nor a machine: a one-line error
    bad = cli("identify", log, "--axis", "X", "--test", "accel")
    assert bad.returncode == 2 and len(bad.stderr.splitlines()) == 1, bad.stderr


def test_delay_through_cli_and_api(tmp_path):
    t = np.arange(6000) * PERIOD
    command = 5.0 * (1 - np.cos(2 * np.pi * 0.5 * t))
    log = write_log(tmp_path / "delay.csv", {**TABLE4, "Kpi": 0.0, "delay": 0.004}, command)
    r = cli("identify", log, "--axis", "X", "--test", "delay")
    assert r.returncode == 0, r.stderr
    assert abs(_value(r.stdout, "delay") - 0.004) <= PERIOD
    assert abs(trajgen.identify(log, "X", "delay")["delay"].value - 0.004) <= PERIOD


def test_counts_are_read_back_in_millimetres(tmp_path):
    from trajgen.io import read_log

    t = np.arange(3000) * PERIOD
    command = np.where(t < 0.5, 0.0, 20.0 * (t - 0.5))
    config = {**TABLE4, "Kpi": 0.0}
    counts = write_log(tmp_path / "counts.csv", config, command, per_unit=10000.0)
    log = read_log(counts, {"X": 10000.0})
    np.testing.assert_allclose(log.columns["X"]["command"], command, rtol=0, atol=1e-9)
    b = cli("identify", counts, "--axis", "X", "--test", "ramp", "--counts", "X=10000")
    assert b.returncode == 0, b.stderr
    assert _value(b.stdout, "Kpp") == pytest.approx(95.1, rel=0.01)
    api = trajgen.identify(counts, "X", "ramp", counts_per_unit={"X": 10000.0})["Kpp"]
    assert api.value == pytest.approx(95.1, rel=0.01)
    bad = cli("identify", counts, "--axis", "X", "--test", "ramp", "--counts", "X=abc")
    assert bad.returncode == 2 and "Traceback" not in bad.stderr


def _machine_with_start(tmp_path):
    """sato_xyc.toml with [servo.X] at the fit's start values (20 % off)."""
    text = (MACHINES / "sato_xyc.toml").read_text()
    text = text.replace("Kpp = 23.270623        # rad/(mm s)", "Kpp = 20.0        # rad/(mm s)", 1)
    assert "Kpp = 20.0" in text
    path = tmp_path / "m.toml"
    path.write_text(text)
    return path


@pytest.mark.slow
def test_fit_through_cli_writes_the_machine_file(tmp_path):
    t = np.arange(3000) * PERIOD
    command = 10.0 * np.sin(2 * np.pi * 1.5 * t) * np.minimum(t / 0.3, 1.0)
    log = write_log(tmp_path / "fit.csv", CASCADE, command)
    machine = _machine_with_start(tmp_path)
    r = cli("identify", log, "--axis", "X", "--test", "fit", "-m", machine)
    assert r.returncode == 0, r.stderr
    assert _value(r.stdout, "Kpp") == pytest.approx(23.270623, rel=0.01)
    assert _value(r.stdout, "wn") == pytest.approx(250.0, rel=0.01)
    api = trajgen.identify(log, "X", "fit", machine=machine)
    assert api["Kpp"].value == pytest.approx(_value(r.stdout, "Kpp"), rel=1e-5)
    before = machine.read_text()
    w = cli("identify", log, "--axis", "X", "--test", "fit", "-m", machine, "--write")
    assert w.returncode == 0, w.stderr
    table = tomllib.loads(machine.read_text())
    assert table["servo"]["X"]["Kpp"] == pytest.approx(23.270623, rel=0.01)
    assert table["servo"]["Y"] == tomllib.loads(before)["servo"]["Y"]
    assert "# The experimental apparatus of Sato & Tsutsumi" in machine.read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fit.csv", "m.toml"]
    trajgen.load_machine(machine)
    # the same run logged in counts: --counts gives the residual in mm again (the fit's
    # parameters are ratios, the residual is not), without it the residual is 1e4 times larger
    counts = write_log(tmp_path / "counts.csv", CASCADE, command, per_unit=10000.0)
    mm_rms = float(r.stdout.split("fit residual rms ")[1].split()[0])
    c = cli("identify", counts, "--axis", "X", "--test", "fit", "-m", machine, "--counts",
            "X=10000")
    assert c.returncode == 0, c.stderr
    assert float(c.stdout.split("fit residual rms ")[1].split()[0]) == \
        pytest.approx(mm_rms, rel=0.05, abs=1e-9)
    assert _value(c.stdout, "Kpp") == pytest.approx(23.270623, rel=0.01)


def _failing_replace(monkeypatch):
    def fail(src, dst):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(os, "replace", fail)


@pytest.mark.parametrize("command", ["tune", "identify"])
def test_write_into_the_machine_file_is_atomic(command, tmp_path, monkeypatch):
    from typer.testing import CliRunner

    from cli.main import app

    machine = _machine_with_start(tmp_path)
    before = machine.read_bytes()
    if command == "tune":
        args = ["tune", str(machine), "--wn", "300", "--write"]
    else:
        t = np.arange(3000) * PERIOD
        command_ = 10.0 * np.sin(2 * np.pi * 1.5 * t) * np.minimum(t / 0.3, 1.0)
        log = write_log(tmp_path / "fit.csv", CASCADE, command_)
        args = ["identify", str(log), "--axis", "X", "--test", "fit", "-m", str(machine),
                "--write"]
    _failing_replace(monkeypatch)                        # the rename at the end fails
    res = CliRunner().invoke(app, args)
    assert res.exit_code in (1, 2), res.output
    assert machine.read_bytes() == before                # the old file, whole
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".part")]
    monkeypatch.undo()
    res = CliRunner().invoke(app, args)                  # and the same write, not failing
    assert res.exit_code == 0, res.output
    assert machine.read_bytes() != before
    trajgen.load_machine(machine)


def test_report_folder_is_not_left_half_written(tmp_path, monkeypatch):
    from typer.testing import CliRunner

    from cli.main import app
    from conftest import TOOLPATHS

    runner = CliRunner()
    res = runner.invoke(app, ["convert", str(toolpath("sato_xc_circle")), "-o",
                              str(tmp_path), "-q", "--period", "0.01", "--retime", "feed",
                              "--compensate", "none", "--allow-limit-exceed"])
    assert res.exit_code == 0, res.output
    report = tmp_path / "report"
    args = ["simulate", str(tmp_path / "sato_xc_circle.csv"), "--reference",
            str(toolpath("sato_xc_circle")), "-o", str(report), "-q"]
    assert runner.invoke(app, args).exit_code == 0
    good = {p.name: p.read_bytes() for p in report.iterdir()}
    _failing_replace(monkeypatch)
    res = runner.invoke(app, args)
    assert res.exit_code in (1, 2)
    # every file of the report is the old one, whole; nothing temporary left
    assert {p.name: p.read_bytes() for p in report.iterdir()} == good
