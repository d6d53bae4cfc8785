"""Issue 13's guarantees: the defaults (jerk-limited, pre-warped with the servo models) keep
every limit, checked here independently by differences; what a method does not keep fails
with the LimitError line or, asked for by name, is written with the exceedances listed."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

import trajgen
from cli.main import app
from compensation.strategies import DEFAULT_STRATEGY, STRATEGIES
from trajgen.retime import DEFAULT_METHOD, METHODS

from conftest import MACHINES

PROGRAM = "G21 G90\nG0 X0 Y0 C0\nG1 X8 Y2 C20 F1200\nG1 X2 Y6 C-10\nG1 X0 Y0 C0\nM2"


def exceeded_by_differences(traj, machine, margin=1.01):
    """(axis, order) pairs whose |d^k/dt^k| by differences at the period exceeds the limit."""
    out = set()
    period = traj.period
    for i, name in enumerate(traj.names):
        lim = machine.axes[name]
        for order, limit in ((1, lim.v_max), (2, lim.a_max), (3, lim.j_max)):
            d = np.abs(np.diff(traj.values[:, i], n=order)) / period ** order
            if d.max() > limit * margin:
                out.add((name, order))
    return out


def test_the_defaults_are_registry_properties():
    spec = METHODS[DEFAULT_METHOD]
    machine = trajgen.default_machine()
    assert spec.jerk_limited and spec.promises_all(machine)
    assert DEFAULT_STRATEGY in STRATEGIES and DEFAULT_STRATEGY != "none"


def test_default_convert_is_jerk_limited_compensated_and_keeps_every_limit():
    machine = trajgen.default_machine()
    r = trajgen.convert(PROGRAM, period=0.002)
    assert r.summary["retime"] == DEFAULT_METHOD
    assert r.summary["compensate"] == DEFAULT_STRATEGY
    assert r.metadata["compensate"] == DEFAULT_STRATEGY
    assert exceeded_by_differences(r.trajectory, machine) == set()
    assert r.exceeded == [] and "limits_exceeded" not in r.metadata


@pytest.mark.slow
# (was xfail: the corners of this program were exact stops where the smoothed law's averaging
# spiked C's jerk by 1.9 % at 6.1x; G64 blends them by default now and it keeps every limit)
def test_the_uncompensated_law_of_the_default_run_keeps_every_limit():
    machine = trajgen.default_machine()
    r = trajgen.convert(PROGRAM, period=0.002)
    # the uncompensated law of the same run keeps them too, with the correction's room left
    plain = trajgen.convert(PROGRAM, options=trajgen.ConvertOptions.from_metadata(
        r.metadata, compensate="none"))
    assert exceeded_by_differences(plain.trajectory, machine) == set()
    assert plain.summary["samples"] == r.summary["samples"]


def test_no_servo_models_no_compensation_and_the_reason_says_so():
    r = trajgen.convert("G21 G1 X5 Y2 F600\nG1 X0 Y0\nM2", MACHINES / "vmc_xyc.toml",
                        period=0.002)
    assert r.summary["compensate"] == "none"
    assert "no servo models" in r.summary["compensate_reason"]


@pytest.mark.parametrize("method", ["feed", "toppra"])
def test_a_limit_the_method_does_not_keep_fails_or_is_listed(method):
    machine = trajgen.default_machine()
    text = "G21 G90\nG0 X0 Y0 C0\nG1 X20 C90 F3000\nG1 X0 C0\nM2"
    with pytest.raises(trajgen.LimitError, match="does not keep it; allow_limit_exceed"):
        trajgen.convert(text, retime=method, compensate="none", period=0.002)
    r = trajgen.convert(text, retime=method, compensate="none", period=0.002,
                        allow_limit_exceed=True)
    found = exceeded_by_differences(r.trajectory, machine)
    listed = {(e.axis, e.order) for e in r.exceeded}
    assert found and listed == found
    assert all(not e.promised for e in r.exceeded)
    assert r.metadata["limits_exceeded"].count(" > ") == len(found)
    assert any(w.startswith("limit exceeded") for w in r.warnings)


def test_check_lists_every_exceeded_limit_and_fails(tmp_path):
    prog = tmp_path / "p.nc"
    prog.write_text("G21 G90\nG0 X0 Y0 C0\nG1 X20 C90 F3000\nG1 X0 C0\nM2\n")
    runner = CliRunner()
    res = runner.invoke(app, ["check", str(prog), "--retime", "feed", "--compensate", "none",
                              "--period", "0.002"])
    assert res.exit_code == 2
    assert "limits exceeded" in res.output
    assert "limit exceeded: C jerk" in res.output and "line 3" in res.output
    ok = runner.invoke(app, ["check", str(prog), "--compensate", "none", "--period", "0.002"])
    assert ok.exit_code == 0, ok.output
    assert ": ok:" in ok.output and "(max 3600)" in ok.output


def test_allow_limit_exceed_on_the_command_line_warns_on_stderr(tmp_path):
    prog = tmp_path / "p.nc"
    prog.write_text("G21 G90\nG0 X0 Y0 C0\nG1 X20 C90 F3000\nG1 X0 C0\nM2\n")
    runner = CliRunner()
    res = runner.invoke(app, ["convert", str(prog), "--retime", "feed", "--compensate",
                              "none", "-o", str(tmp_path), "--period", "0.002"])
    assert res.exit_code == 2 and "--allow-limit-exceed" in res.output
    res = runner.invoke(app, ["convert", str(prog), "--retime", "feed", "--compensate",
                              "none", "-o", str(tmp_path), "--period", "0.002",
                              "--allow-limit-exceed"])
    assert res.exit_code == 0
    assert "warning: limit exceeded" in res.output
    header = (tmp_path / "p.csv").read_text().split("\nt,")[0]
    assert "# limits_exceeded: C jerk" in header


def test_timing_limit_on_the_command_line_is_recorded(tmp_path):
    prog = tmp_path / "p.nc"
    prog.write_text(PROGRAM + "\n")
    res = CliRunner().invoke(app, ["convert", str(prog), "-o", str(tmp_path), "--period",
                                   "0.002", "--timing-limit", "C.j_max=1800",
                                   "--compensate", "none"])
    assert res.exit_code == 0, res.output
    meta = trajgen.read(tmp_path / "p.csv").metadata
    assert meta["timing_limits"] == "C.j_max=1800"
