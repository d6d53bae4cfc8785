"""The limit oracle of the tests against closed forms, and the production limit check
(``check_limits``, ``check_stroke``, ``LimitError``) on constructed violations.

The oracle (tests/oracles.py) must see a limit the file breaks and must measure the peaks an
analytic profile has; the production check must name the axis, sample, quantity, value, limit
and unit of a violation it is handed."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import trajgen
from trajgen import LimitError
from trajgen.retime.core import LIMIT_MARGIN, check_limits, check_stroke, violation_error

import oracles
from conftest import MACHINES, toolpath

SATO = MACHINES / "sato_xyc.toml"
PERIOD = 1e-3


def _write(text, tmp_path, name="p.csv", retime="feed", compensate="none", **kw):
    result = trajgen.convert(text, SATO, retime=retime, compensate=compensate, **kw)
    return result.write(tmp_path / name)


def test_oracle_measures_the_closed_form_peaks_of_a_circle(tmp_path):
    # a full circle of r = 20 mm at F3000 (50 mm/s) under the programmed feed: on X and Y,
    # v = 50 mm/s, a = v^2/r = 125 mm/s^2, j = v^3/r^2 = 312.5 mm/s^3 (between the ends)
    path = _write("G21 G90 G0 X20 Y0 C0\nG1 F3000\nG3 X20 Y0 I-20 J0\nM2", tmp_path,
                  chord_tol=1e-6, allow_limit_exceed=True)
    cmds = oracles.read_commands(path)
    v, a, j = oracles.circle_peaks(20.0, 50.0)
    inside = slice(50, len(cmds.t) - 50)           # away from the feed's steps at the ends
    x = cmds.values[inside, cmds.names.index("X")][:, None]
    assert oracles.differences(x, PERIOD, 1).max() == pytest.approx(v, rel=1e-4)
    assert oracles.differences(x, PERIOD, 2).max() == pytest.approx(a, rel=1e-3)
    assert oracles.differences(x, PERIOD, 3).max() == pytest.approx(j, rel=2e-2)
    assert cmds.t[-1] == pytest.approx(2 * math.pi * 20.0 / 50.0, abs=2 * PERIOD)


def test_oracle_sees_the_feed_steps_it_must_see(tmp_path):
    # the feed method starts at full speed: a velocity step of 50 mm/s in one period is an
    # acceleration of 5e4 mm/s^2 > 2000 (X), which the oracle must report
    path = _write("G21 G90 G0 X0 Y0 C0\nG1 X20 F3000\nM2", tmp_path, allow_limit_exceed=True)
    bad = oracles.violations(path, SATO)
    assert any(b.startswith("axis X: sample") and "acceleration" in b for b in bad), bad
    assert not oracles.violations(path, SATO, orders=(1,))     # 50 mm/s < 250
    # and a tightened velocity limit is seen too
    assert oracles.violations(path, SATO, orders=(1,), overrides={"X.v_max": 40.0})


def test_oracle_sees_the_stroke_and_a_time_column_off_the_grid(tmp_path):
    path = _write("G21 G90 G0 X0 Y0 C0\nG1 X150 F6000\nM2", tmp_path, allow_limit_exceed=True)
    assert oracles.violations(path, SATO, orders=(), overrides={"X.max": 100.0}) == \
        ["axis X: position 150 > max 100"]
    text = path.read_text().replace("\n0.002000000,", "\n0.002500000,", 1)
    path.write_text(text)
    assert any("grid" in b for b in oracles.violations(path, SATO, orders=()))


def test_rapid_meets_the_jerk_limited_closed_form(tmp_path):
    # G0 X100 alone is Ruckig's time-optimal 7-phase move: T = L/v + v/a + a/j
    # = 0.4 + 0.125 + 0.05 = 0.575 s on X (250 mm/s, 2000 mm/s^2, 40000 mm/s^3), at the limits
    path = _write("G21 G90 G0 X0 Y0 C0\nG0 X100\nM2", tmp_path, retime="toppra")
    cmds = oracles.assert_within_limits(path, SATO)
    assert cmds.t[-1] == pytest.approx(oracles.jerk_limited_time(100, 250, 2000, 4e4),
                                       abs=3 * PERIOD)
    p = oracles.peaks(cmds)["X"]
    assert p[1] == pytest.approx(250, rel=2e-3) and p[2] == pytest.approx(2000, rel=1e-2)
    assert p[3] > 0.9 * 4e4


def test_toppra_line_meets_the_trapezoid_closed_form(tmp_path):
    # 100 mm at F15000 (250 mm/s = v_max X): the v, a-optimal law is a trapezoid,
    # T = L/v + v/a = 0.525 s; TOPP-RA on its grid may take a little longer, never less
    path = _write("G21 G90 G0 X0 Y0 C0\nG1 X100 F15000\nM2", tmp_path, retime="toppra",
                  allow_limit_exceed=True)                  # toppra does not keep the jerk
    cmds = oracles.assert_within_limits(path, SATO, orders=(1, 2))
    best = oracles.trapezoid_time(100, 250, 2000)
    assert best - 2 * PERIOD <= cmds.t[-1] <= best * 1.02


def test_jerk_optimal_line_meets_the_jerk_limited_closed_form(tmp_path):
    path = _write("G21 G90 G0 X0 Y0 C0\nG1 X100 F15000\nM2", tmp_path, retime="jerk-optimal")
    cmds = oracles.assert_within_limits(path, SATO)
    # IPOPT on its grid: 0.631 s against the 0.575 s of the exact 7-phase law when written
    # (the law is a piecewise cubic in s on a coarse grid, so it rounds the jerk's corners)
    best = oracles.jerk_limited_time(100, 250, 2000, 4e4)
    assert best - 2 * PERIOD <= cmds.t[-1] <= best * 1.12


# ---------------------------------------------------------------- the production check itself

def _ramp(n=50):
    return np.zeros((n, 2))


@pytest.mark.parametrize("order,name", [(1, "velocity"), (2, "acceleration"), (3, "jerk")])
def test_check_limits_names_axis_sample_order_value_limit(order, name):
    v, a, j = np.array([10.0, 10.0]), np.array([100.0, 100.0]), np.array([1e3, 1e3])
    lim = (v, a, j)[order - 1][1]
    values = _ramp()
    # one k-th difference of exactly 1.5 x the limit on axis 1: a kick at sample 20 summed k
    # times (the k-th difference of the k-fold sum is the kick again, at index 20 - k)
    kick = np.zeros(values.shape[0])
    kick[20] = 1.5 * lim * PERIOD ** order
    for _ in range(order):
        kick = np.cumsum(kick)
    values[:, 1] = kick
    worst = check_limits(values, PERIOD, v, a, j, orders=(order,))
    ratio, axis, sample, got_order, value, limit = worst
    assert (axis, got_order, limit) == (1, order, lim)
    assert ratio == pytest.approx(1.5, rel=1e-9) and value == pytest.approx(1.5 * lim, rel=1e-9)
    assert sample == 20 - order          # the k-th difference index whose last sample is 20
    # just inside the margin: no violation; the check of axis 0 alone: none either
    assert check_limits(values * (LIMIT_MARGIN - 1e-3) / 1.5, PERIOD, v, a, j,
                        orders=(order,)) is None
    assert check_limits(values, PERIOD, v, a, j, orders=(order,), axes=[0]) is None
    machine = trajgen.load_machine(SATO)
    err = violation_error(machine, (ratio, 3, sample, order, value, limit), offset=100)
    assert isinstance(err, LimitError)
    deg = 180 / math.pi
    assert (err.axis, err.sample, err.quantity) == ("C", 100 + sample, name)
    assert err.value == pytest.approx(value * deg) and err.limit == pytest.approx(limit * deg)
    unit = "deg/s" + ("" if order == 1 else f"^{order}")
    assert str(err) == (f"axis C: sample {100 + sample}: {name} {value * deg:.6g} {unit} "
                        f"exceeds the limit {limit * deg:.6g} {unit}")
    assert "\n" not in str(err)


def test_check_limits_reports_the_worst_of_several():
    v, a, j = np.array([10.0, 10.0]), np.array([1e9] * 2), np.array([1e12] * 2)
    values = np.zeros((10, 2))
    values[3:, 0] = 0.012            # 12 mm/s on axis 0 between samples 2 and 3
    values[6:, 1] = 0.02             # 20 mm/s on axis 1 between samples 5 and 6
    ratio, axis, sample, order, value, limit = check_limits(values, PERIOD, v, a, j,
                                                            orders=(1,))
    assert (axis, sample, order) == (1, 5, 1) and ratio == pytest.approx(2.0)


def test_check_stroke_names_axis_sample_value_bound_and_unit():
    machine = trajgen.load_machine(SATO)
    axes = np.zeros((8, 4))
    axes[5, 1] = 201.5               # Y beyond max 200 at sample 5
    with pytest.raises(LimitError) as info:
        check_stroke(machine, axes, offset=1000)
    err = info.value
    assert (err.axis, err.sample, err.quantity) == ("Y", 1005, "position")
    assert err.value == 201.5 and err.limit == 200.0
    assert str(err) == ("axis Y: sample 1005: position 201.5 mm exceeds the limit 200 mm "
                        "(the path leaves the stroke)")
    axes[5, 1] = 0.0
    axes[2, 0] = -250.0
    with pytest.raises(LimitError) as info:
        check_stroke(machine, axes)
    assert (info.value.axis, info.value.sample, info.value.limit) == ("X", 2, -200.0)


def test_convert_refuses_a_compensation_beyond_a_limit_with_the_fields():
    # static pre-warp on the ellipse under TOPP-RA (which keeps v and a, not the jerk): the
    # headroom for the correction is reserved automatically, the jerk TOPP-RA leaves is
    # refused with its fields, and asked for by name the file keeps v and a by the oracle
    with pytest.raises(LimitError) as info:
        trajgen.convert(toolpath("sato_ellipse"), SATO, retime="toppra",
                        compensate="static", smooth=False, period=0.01)
    err = info.value
    assert err.quantity == "jerk" and err.sample is not None
    assert err.value > err.limit and err.axis in ("X", "Y", "Z", "C")
    assert "--allow-limit-exceed" in str(err) and "\n" not in str(err)
    r = trajgen.convert(toolpath("sato_ellipse"), SATO, retime="toppra", compensate="static",
                        smooth=False, period=0.01, allow_limit_exceed=True)
    assert float(r.metadata["time_scale"]) > 1.0
    assert f"{err.axis} jerk" in r.metadata["limits_exceeded"]
    import tempfile
    with tempfile.TemporaryDirectory() as folder:
        oracles.assert_within_limits(r.write(Path(folder) / "c.csv"), SATO, orders=(1, 2))
