"""Retiming: every method on every shipped toolpath meets the limits it promises at the servo
period (1 % allowed, checked by the tests' own oracle on the written file), keeps the path,
never moves backwards, and the time-optimal ordering of the methods holds; blending, Ruckig
rapids and limit errors."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

import trajgen
from trajgen import LimitError
from trajgen.retime import METHODS

import oracles
from conftest import MACHINES, toolpath


def convert_plain(*args, **kwargs):
    """convert with the old defaults these tests time: the programmed feed unless a method
    is named, uncompensated, written although a limit the method does not keep is exceeded
    (these tests check the limits themselves)."""
    return trajgen.convert(*args, **{"retime": "feed", "compensate": "none",
                                     "allow_limit_exceed": True, **kwargs})


TOOLPATHS_AND_MACHINES = {
    "sato_3axis_nonuniform": "sato_xyc",
    "sato_xc_circle": "sato_xyc",
    "sato_ellipse": "sato_xyc",
    "pmm_rtcp_sweep": "pmm",
    "pmm_rabbit": "pmm",
}
LIMITED = ["sato", "toppra", "jerk-optimal", "jerk-fir"]
PERIOD = 1e-3


@functools.lru_cache(maxsize=None)
def converted(name: str, method: str, period: float = PERIOD):
    machine = MACHINES / f"{TOOLPATHS_AND_MACHINES[name]}.toml"
    # blended within 1 um and 1e-4 rad (G64 blends by default now: the tolerances explicit)
    return convert_plain(toolpath(name), machine, retime=method, compensate="none",
                         period=period, blend_tol=1e-3, blend_tol_rot=1e-4)


def machine_file(name: str):
    return MACHINES / f"{TOOLPATHS_AND_MACHINES[name]}.toml"


def written(result, tmp_path, name="commands.csv"):
    return result.write(tmp_path / name)


def promised(result, method):
    """(axis names, orders) a method promises to keep within the limits (the README)."""
    if method == "sato":
        return ["C"], (1, 2, 3)
    if method == "toppra":
        return None, (1, 2)
    return None, (1, 2, 3)


@pytest.mark.parametrize("method", LIMITED)
@pytest.mark.parametrize("name", sorted(TOOLPATHS_AND_MACHINES))
def test_limits_at_the_servo_period(name, method, tmp_path):
    r = converted(name, method)
    axes, orders = promised(r, method)
    oracles.assert_within_limits(written(r, tmp_path), machine_file(name), axes=axes,
                                 orders=orders)
    # the programmed feed is an upper bound of the path speed
    law = r.time_law
    feed = r.path.feed_at(law.s)
    moving = np.isfinite(feed) & (law.s_dot > 0)
    (_, dp) = r.path.evaluate(law.s, 1)
    speed = np.where(r.path.rotary_only[r.path.segment_of(law.s)],
                     np.linalg.norm(dp[:, 3:], axis=1), np.linalg.norm(dp[:, :3], axis=1))
    assert np.all(law.s_dot[moving] * speed[moving] <= feed[moving] * 1.01 + 1e-9)


#: the X-C circle's blends (C turning at up to 2.5 rad/mm^3 within 1e-4 rad) need C's jerk:
#: jerk-optimal takes 22.45 s there against TOPP-RA's velocity/acceleration-only 18.97 s
#: (1.18x; sato, which limits C's jerk alone, takes 29.7 s). Whether 1.10x is reachable under
#: C's jerk at all is not known (issue 15, open)
XC_CIRCLE_OVER_THE_TOPPRA_BOUND = pytest.mark.xfail(strict=True, reason=(
    "jerk-optimal on the blended X-C circle is 1.18x TOPP-RA's v/a-only time (C's jerk in the "
    "blends), over the 1.10x bound (issue 15, open)"))


@pytest.mark.parametrize("name,method", [(n, m) for n in sorted(TOOLPATHS_AND_MACHINES)
                                         for m in LIMITED])
def test_path_unchanged_and_monotone(name, method):
    r = converted(name, method)
    law = r.time_law
    assert np.all(np.diff(law.s) >= -1e-12)                      # never backwards
    poses = r.machine.kinematics.forward(r.trajectory.values,
                                         guess=r.machine.poses(r.path.evaluate(law.s, 0)[0]))
    original = r.path.original or r.path
    ref = r.machine.poses(original.evaluate(law.s, 0)[0])
    lin = np.linalg.norm(poses[:, :3] - ref[:, :3], axis=1).max()
    rot = np.abs(poses[:, 3:] - ref[:, 3:]).max()
    if r.path.original is None:      # no blending: the programmed geometry
        assert lin < 1e-6 and rot < 1e-9
    else:                            # blended within G64 P0.001 (1 um) and 1e-4 rad
        assert lin <= 1e-3 + 1e-9 and rot <= 1e-4 + 1e-12


@pytest.mark.parametrize("name", [
    pytest.param(n, marks=XC_CIRCLE_OVER_THE_TOPPRA_BOUND) if n == "sato_xc_circle"
    else n for n in sorted(TOOLPATHS_AND_MACHINES)])
def test_jerk_optimal_is_between_toppra_and_sato(name):
    t_jerk = converted(name, "jerk-optimal").summary["duration_s"]
    t_toppra = converted(name, "toppra").summary["duration_s"]
    t_sato = converted(name, "sato").summary["duration_s"]
    assert t_toppra <= t_jerk * 1.0001
    assert t_jerk <= 1.10 * t_toppra
    if "C" in converted(name, "sato").machine.axis_names:
        assert t_jerk <= t_sato * 1.0001


@pytest.mark.parametrize("name", sorted(TOOLPATHS_AND_MACHINES))
def test_jerk_fir_is_no_faster_than_toppra(name):
    # TOPP-RA (v, a only) is the lower bound of every jerk-limited law on the same path
    t_fir = converted(name, "jerk-fir").summary["duration_s"]
    assert converted(name, "toppra").summary["duration_s"] <= t_fir * 1.0001


def test_summary_per_method(tmp_path):
    r = converted("sato_ellipse", "jerk-optimal")
    s = r.summary
    assert s["retime"] == "jerk-optimal" and s["duration_s"] > 16
    assert s["solve_time_s"] > 0 and s["method"]["grid_points"] > 100
    # the summary's peaks are those of the file (the oracle's differences), to 0.1 %
    cmds = oracles.read_commands(written(r, tmp_path))
    file_peaks = oracles.peaks(cmds)["C"]
    c = s["axes"]["C"]
    assert c["v_peak"] == pytest.approx(file_peaks[1], rel=1e-3)
    assert c["a_peak"] == pytest.approx(file_peaks[2], rel=1e-3)
    assert 0 <= c["a_peak_t"] <= s["duration_s"]
    assert c["a_max"] == oracles.machine_limits(machine_file("sato_ellipse"))["C"]["a_max"]
    assert {"feed", "sato", "toppra", "jerk-optimal"} <= set(METHODS)


def test_sato_limits_c_only_and_leaves_the_others(tmp_path):
    r = converted("sato_xc_circle", "sato")
    path = written(r, tmp_path)
    oracles.assert_within_limits(path, machine_file("sato_xc_circle"), axes=["C"])
    # it is C's jerk that binds Sato's law (3573 of 3600 deg/s^3 when written)
    c = oracles.peaks(oracles.read_commands(path))["C"]
    assert c[3] > 0.95 * oracles.machine_limits(machine_file("sato_xc_circle"))["C"]["j_max"]
    # and no other axis is asked about: a limit on X that sato does not promise is not kept
    slow_x = convert_plain(toolpath("sato_xc_circle"), machine_file("sato_xc_circle"),
                             retime="sato", compensate="none", limits={"X.j_max": 100.0})
    assert oracles.violations(slow_x.write(tmp_path / "x.csv"), machine_file("sato_xc_circle"),
                              axes=["X"], orders=(3,), overrides={"X.j_max": 100.0})
    feed = converted("sato_xc_circle", "feed")
    assert r.summary["duration_s"] > feed.summary["duration_s"]


def test_blending_stays_within_the_tolerance_of_the_corner():
    text = "G21 G90 G0 X0 Y0 C0\nG64 P0.05\nG1 X50 F3000\nY50\nX0\nM2"
    r = convert_plain(text, retime="toppra", compensate="none")
    assert r.path.original is not None
    corner = np.array([50.0, 0.0])
    poses = r.machine.kinematics.forward(r.trajectory.values)
    dist = np.linalg.norm(poses[:, :2] - corner, axis=1).min()
    assert 0.0 < dist <= 0.05 + 1e-9             # cut, but within 0.05 mm of the corner
    assert dist > 0.02                            # ... and not needlessly close
    exact = convert_plain(text.replace("G64 P0.05", "G61"), retime="toppra", compensate="none")
    assert exact.summary["duration_s"] > r.summary["duration_s"]   # the corner was a stop
    poses = exact.machine.kinematics.forward(exact.trajectory.values)
    assert np.linalg.norm(poses[:, :2] - corner, axis=1).min() < 1e-9


def test_blend_tol_option_overrides_the_program():
    text = "G21 G90 G0 X0 Y0 C0\nG1 X50 F3000\nY50\nM2"
    a = convert_plain(text, retime="sato", compensate="none", blend_tol=0.1)
    # the corner an exact stop (G64 blends by default now, within the machine's 0.01 mm,
    # which costs sato nothing here: it limits C only)
    b = convert_plain(text, retime="sato", compensate="none", blend_tol=0.0)
    assert a.summary["duration_s"] < b.summary["duration_s"]
    assert a.trajectory.metadata["blend_tol_mm"] == 0.1


def test_rapids_by_ruckig_are_synchronised_and_limited():
    m = trajgen.default_machine()
    lims = oracles.machine_limits()
    text = "G21 G90 G0 X0 Y0 C0\nG1 X10 F600\nG0 X100 Y40 C90\nG1 X110 F600\nM2"
    for method in LIMITED:
        r = convert_plain(text, m, retime=method, compensate="none")
        values = r.trajectory.values
        span = [sp for sp in __import__("trajgen.retime.spans", fromlist=["x"]).split_spans(
            r.path) if sp.rapid][0]
        on = (r.time_law.s >= span.s0) & (r.time_law.s <= span.s1)
        seg = values[on]
        a0, a1 = seg[0], seg[-1]
        frac = (seg[:, 3] - a0[3]) / (a1[3] - a0[3])
        np.testing.assert_allclose(seg, a0 + frac[:, None] * (a1 - a0), atol=1e-9)
        # the rapid's own samples, in file units (C in deg), by the oracle's differences (the
        # stops either side belong to the feed spans, whose jerk toppra does not limit)
        file_units = seg * np.array([1, 1, 1, 180 / math.pi])
        ratios = []
        for order, key in ((1, "v_max"), (2, "a_max"), (3, "j_max")):
            d = oracles.differences(file_units, PERIOD, order).max(axis=0)
            limit = np.array([lims[n][key] for n in m.axis_names])
            assert np.all(d <= limit * (1 + oracles.REL_MARGIN)), (method, key, d)
            ratios.append(d / limit)
        # the slowest axis (C: 90 deg at 180 deg/s, 360 deg/s^2) is at its limits: Ruckig's
        # time-optimal profile; the other axes are synchronised to it
        assert ratios[0][3] > 0.9 and ratios[1][3] > 0.9, ratios


def test_rapid_outside_the_stroke_raises():
    with pytest.raises(LimitError, match="axis X.*position.*stroke") as info:
        convert_plain("G21 G0 X0 Y0 C0\nG0 X300\nM2", retime="toppra", compensate="none")
    assert info.value.axis == "X" and info.value.quantity == "position"


def test_feed_move_outside_the_stroke_raises():
    with pytest.raises(LimitError, match="axis Y") as info:
        convert_plain("G21 G0 X0 Y0 C0\nG1 Y250 F600\nM2", retime="sato", compensate="none")
    assert info.value.limit == 200.0


def test_a_path_end_far_outside_the_stroke_is_refused_before_retiming():
    # X a million metres off: TOPP-RA used to work a minute on it before the stroke check
    with pytest.raises(LimitError, match="axis X: position .* [(]the path at line 2 leaves") as e:
        convert_plain("G21 G1 X0 Y0 C0 F600\nG1 X-1000000000.0 F600\nM2", retime="toppra",
                        compensate="none")
    assert e.value.sample is None and e.value.limit == -200.0


@pytest.mark.parametrize("method", LIMITED)
def test_too_long_rapid_or_span_is_refused_before_it_is_sampled(method):
    from trajgen.errors import RetimeError

    slow = {"X.v_max": 0.01}        # mm/s: the 100 mm rapid takes 10^4 s (Ruckig: -101)
    with pytest.raises(RetimeError, match="line 2: the rapid takes at least 1e.04 s .*"
                                          "more than max_samples 200,000"):
        convert_plain("G21 G1 X0 Y0 C0 F600\nG0 X100\nM2", retime=method, limits=slow,
                        compensate="none", max_samples=200_000)
    # an arc a million kilometres round in inverse time (programmed in 46 ms, ends in the
    # stroke): its span law would take 3e7 s, and sampling it would allocate 26 GiB
    with pytest.raises((RetimeError, LimitError)):
        convert_plain("G93\nG1\nG3 X0 Y-88.628 I1000000000.0 J1000000000.0 F1298\n",
                        retime=method, compensate="none", period=0.01,
                        max_samples=200_000)


def test_limit_overrides_change_the_result(tmp_path):
    slow = convert_plain(toolpath("sato_ellipse"), retime="toppra", compensate="none",
                           limits={"C.a_max": 90.0})
    fast = converted("sato_ellipse", "toppra")
    assert slow.summary["duration_s"] > fast.summary["duration_s"]
    path = written(slow, tmp_path)
    oracles.assert_within_limits(path, machine_file("sato_ellipse"), orders=(1, 2),
                                 overrides={"C.a_max": 90.0})
    # ... and it is the override that binds: C reaches 90 deg/s^2 (the machine's is 360)
    assert oracles.peaks(oracles.read_commands(path))["C"][2] > 0.9 * 90.0


def test_dwell_and_exact_stop_are_kept():
    # G1 X10, a 0.25 s dwell, G1 X20: the jerk-limited law comes to rest exactly at X10 (no
    # overshoot, speed and acceleration zero there), holds it for the dwell (rounded up to whole
    # periods), and leaves from rest
    r = convert_plain("G21 G0 X0 Y0 C0\nG1 X10 F600\nG4 P0.25\nG1 X20\nM2",
                        retime="jerk-optimal", compensate="none")
    x = r.trajectory.column("X")
    held = np.flatnonzero(np.abs(x - 10.0) < 1e-9)
    assert np.all(np.diff(held) == 1)                       # one hold, not several touches
    assert 0.25 - 1e-9 <= (held.size - 1) * PERIOD <= 0.25 + 3 * PERIOD
    assert np.all(x[:held[0]] < 10.0) and np.all(x[held[-1] + 1:] > 10.0)  # no overshoot
    v = np.diff(x) / PERIOD
    # the stop: speed falls to (near) zero on the last periods before the hold, and
    # starts from it after (an exact stop, not a blend through X10 at speed)
    assert abs(v[held[0] - 1]) < 0.5 and abs(v[held[-1]]) < 0.5, (v[held[0] - 3:held[0]],
                                                                    v[held[-1]:held[-1] + 3])
    assert v[held[0] - 100] > 5.0                           # and it was moving before


def test_straight_line_far_from_the_origin_has_no_curvature_noise(tmp_path):
    # a 0.45 mm line 3,000 mm along the path: finite differences leave rounding noise of
    # 1e-8 in q'' that made TOPP-RA's LP fail; it must come out as exact zeros
    from trajgen.retime.geometry import axis_grid, grid_for
    from trajgen.retime.spans import split_spans
    from trajgen.sampling import Sampler

    text = "G21 G90 G0 X0 Y0 C0\nG1 X3000 F3000\nG1 X3000.4 Y-0.2\nM2"
    axes = {a: {"units": "mm", "min": -5000.0, "max": 5000.0, "v_max": 250.0, "a_max": 2000.0,
                "j_max": 2e4} for a in ("X", "Y", "Z")}
    axes["C"] = {"units": "deg", "v_max": 180.0, "a_max": 360.0, "j_max": 3600.0}
    m = trajgen.machine_from_dict({"name": "long", "kinematics": {"type": "xyc"}, "axes": axes})
    path = trajgen.build_path(trajgen.parse(text))
    span = [s for s in split_spans(path) if not s.rapid][-1]
    grid = axis_grid(path, span, Sampler(path, m), grid_for(path, span, m, dt=0.001))
    assert np.all(grid.q2 == 0.0) and np.all(grid.q3 == 0.0)
    r = convert_plain(text, m, retime="jerk-optimal", compensate="none")
    path = r.write(tmp_path / "long.csv")
    oracles.assert_within_limits(path, {"axes": axes})


def test_grid_resolves_a_tight_blend_the_feed_grid_would_miss():
    from trajgen.retime.blend import blend_path
    from trajgen.retime.geometry import grid_for, resolve_features
    from trajgen.retime.spans import split_spans
    from trajgen.sampling import Sampler

    text = "G21 G90 G0 X0 Y0 C0\nG64 P0.05\nG1 X20 F3000\nY20\nX0\nM2"
    m = trajgen.default_machine()
    path, _ = blend_path(trajgen.build_path(trajgen.parse(text)), 0.05)
    span = [s for s in split_spans(path) if not s.rapid][0]
    coarse = grid_for(path, span, m, dt=0.02)
    fine = resolve_features(path, span, Sampler(path, m), coarse, *m.limit_arrays())
    assert np.all(np.isin(coarse, fine))               # only adds points
    corner = path.original.s0[1]                       # the first corner's arc length
    near = lambda s: np.count_nonzero(np.abs(s - corner) < 1.0)  # noqa: E731
    assert near(fine) >= 4 * max(near(coarse), 1)      # ... and adds them at the corner


PROGRAMS = __import__("pathlib").Path(__file__).parent / "programs"


def test_toppra_on_a_span_whose_grid_points_collapse_in_sigma():
    # found by bench/bench_batch.py (its small_program(183), kept in tests/programs): TOPP-RA
    # grid points that are equal once normalised to [0, 1] ("Bad input gridpoints")
    result = convert_plain(PROGRAMS / "regress_toppra_sigma_collapse.nc", retime="toppra",
                             compensate="none")
    # no law is faster than the programmed feed on every move, nor than the velocity limits
    path = result.path
    feed = (path.kind != 0) & np.isfinite(path.feed)
    least = float(np.sum(path.length[feed] / np.minimum(path.feed[feed], 250.0)))
    assert least <= result.summary["duration_s"] <= 3 * least


# (was xfail: TOPP-RA overshot Y's a_max by 39 % here; the closed-form reachability passes
# and the check at the servo period keep it now)
def test_toppra_keeps_the_limits_on_the_collapsed_grid_program(tmp_path):
    result = convert_plain(PROGRAMS / "regress_toppra_sigma_collapse.nc", retime="toppra",
                             compensate="none")
    oracles.assert_within_limits(result.write(tmp_path / "c.csv"), orders=(1, 2))
