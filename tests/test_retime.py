"""Retiming: every method on every shipped toolpath meets the limits it promises at the servo
period (1 % allowed), keeps the path, never moves backwards, and the time-optimal ordering of
the methods holds; blending, Ruckig rapids and limit errors."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

import trajgen
from trajgen import LimitError
from trajgen.retime import METHODS
from trajgen.retime.core import check_limits

from conftest import MACHINES, TOOLPATHS

TOOLPATHS_AND_MACHINES = {
    "sato_3axis_nonuniform": "sato_xyc",
    "sato_xc_circle": "sato_xyc",
    "sato_ellipse": "sato_xyc",
    "pmm_rtcp_sweep": "pmm",
    "pmm_rabbit": "pmm",
}
LIMITED = ["sato", "toppra", "jerk-optimal"]
PERIOD = 1e-3


@functools.lru_cache(maxsize=None)
def converted(name: str, method: str, period: float = PERIOD):
    machine = MACHINES / f"{TOOLPATHS_AND_MACHINES[name]}.toml"
    # blended within 1 um and 1e-4 rad (G64 blends by default now: the tolerances explicit)
    return trajgen.convert(TOOLPATHS / f"{name}.nc", machine, retime=method, period=period,
                           blend_tol=1e-3, blend_tol_rot=1e-4)


def promised(result, method):
    """(axes, orders) a method promises to keep within the limits."""
    m = result.machine
    if method == "sato":
        axes = [m.axis_names.index("C")] if "C" in m.axis_names else None
        return axes, (1, 2, 3)
    if method == "toppra":
        return None, (1, 2)
    return None, (1, 2, 3)


@pytest.mark.parametrize("method", LIMITED)
@pytest.mark.parametrize("name", sorted(TOOLPATHS_AND_MACHINES))
def test_limits_at_the_servo_period(name, method):
    r = converted(name, method)
    v, a, j = r.machine.limit_arrays()
    axes, orders = promised(r, method)
    worst = check_limits(r.trajectory.values, PERIOD, v, a, j, orders=orders, axes=axes)
    assert worst is None, worst
    # the programmed feed is an upper bound of the path speed
    law = r.time_law
    feed = r.path.feed_at(law.s)
    moving = np.isfinite(feed) & (law.s_dot > 0)
    (_, dp) = r.path.evaluate(law.s, 1)
    speed = np.where(r.path.rotary_only[r.path.segment_of(law.s)],
                     np.linalg.norm(dp[:, 3:], axis=1), np.linalg.norm(dp[:, :3], axis=1))
    assert np.all(law.s_dot[moving] * speed[moving] <= feed[moving] * 1.01 + 1e-9)


@pytest.mark.parametrize("method", LIMITED)
@pytest.mark.parametrize("name", sorted(TOOLPATHS_AND_MACHINES))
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


@pytest.mark.parametrize("name", sorted(TOOLPATHS_AND_MACHINES))
def test_jerk_optimal_is_between_toppra_and_sato(name):
    t_jerk = converted(name, "jerk-optimal").summary["duration_s"]
    t_toppra = converted(name, "toppra").summary["duration_s"]
    t_sato = converted(name, "sato").summary["duration_s"]
    assert t_toppra <= t_jerk * 1.0001
    assert t_jerk <= 1.10 * t_toppra
    if "C" in converted(name, "sato").machine.axis_names:
        assert t_jerk <= t_sato * 1.0001


def test_summary_per_method():
    r = converted("sato_ellipse", "jerk-optimal")
    s = r.summary
    assert s["retime"] == "jerk-optimal" and s["duration_s"] > 16
    assert s["solve_time_s"] > 0 and s["method"]["grid_points"] > 100
    c = s["axes"]["C"]
    assert c["a_peak"] <= c["a_max"] * 1.01 and 0 <= c["a_peak_t"] <= s["duration_s"]
    assert set(METHODS) == {"feed", "sato", "toppra", "jerk-optimal"}


def test_sato_limits_c_only_and_leaves_the_others():
    r = converted("sato_xc_circle", "sato")
    axes = r.summary["axes"]
    assert axes["C"]["j_peak"] <= axes["C"]["j_max"] * 1.01
    # the feed's velocity steps at the start and end are left on X (not limited by sato)
    feed = converted("sato_xc_circle", "feed")
    assert r.summary["duration_s"] > feed.summary["duration_s"]


def test_blending_stays_within_the_tolerance_of_the_corner():
    text = "G21 G90 G0 X0 Y0 C0\nG64 P0.05\nG1 X50 F3000\nY50\nX0\nM2"
    r = trajgen.convert(text, retime="toppra")
    assert r.path.original is not None
    corner = np.array([50.0, 0.0])
    poses = r.machine.kinematics.forward(r.trajectory.values)
    dist = np.linalg.norm(poses[:, :2] - corner, axis=1).min()
    assert 0.0 < dist <= 0.05 + 1e-9             # cut, but within 0.05 mm of the corner
    assert dist > 0.02                            # ... and not needlessly close
    exact = trajgen.convert(text.replace("G64 P0.05", "G61"), retime="toppra")
    assert exact.summary["duration_s"] > r.summary["duration_s"]   # the corner was a stop
    poses = exact.machine.kinematics.forward(exact.trajectory.values)
    assert np.linalg.norm(poses[:, :2] - corner, axis=1).min() < 1e-9


def test_blend_tol_option_overrides_the_program():
    text = "G21 G90 G0 X0 Y0 C0\nG1 X50 F3000\nY50\nM2"
    a = trajgen.convert(text, retime="sato", blend_tol=0.1)
    b = trajgen.convert(text, retime="sato")
    assert a.summary["duration_s"] < b.summary["duration_s"]
    assert a.trajectory.metadata["blend_tol_mm"] == 0.1


def test_rapids_by_ruckig_are_synchronised_and_limited():
    m = trajgen.default_machine()
    text = "G21 G90 G0 X0 Y0 C0\nG1 X10 F600\nG0 X100 Y40 C90\nG1 X110 F600\nM2"
    for method in LIMITED:
        r = trajgen.convert(text, m, retime=method)
        v, a, j = m.limit_arrays()
        values = r.trajectory.values
        span = [sp for sp in __import__("trajgen.retime.spans", fromlist=["x"]).split_spans(
            r.path) if sp.rapid][0]
        on = (r.time_law.s >= span.s0) & (r.time_law.s <= span.s1)
        seg = values[on]
        a0, a1 = seg[0], seg[-1]
        frac = (seg[:, 3] - a0[3]) / (a1[3] - a0[3])
        np.testing.assert_allclose(seg, a0 + frac[:, None] * (a1 - a0), atol=1e-9)
        assert check_limits(seg, PERIOD, v, a, j) is None
        # at least one axis reaches a limit: time optimal within Ruckig's profile
        assert np.max(np.abs(np.diff(seg, axis=0)) / PERIOD / v) > 0.3


def test_rapid_outside_the_stroke_raises():
    with pytest.raises(LimitError, match="axis X.*position.*stroke") as info:
        trajgen.convert("G21 G0 X0 Y0 C0\nG0 X300\nM2", retime="toppra")
    assert info.value.axis == "X" and info.value.quantity == "position"


def test_feed_move_outside_the_stroke_raises():
    with pytest.raises(LimitError, match="axis Y") as info:
        trajgen.convert("G21 G0 X0 Y0 C0\nG1 Y250 F600\nM2", retime="sato")
    assert info.value.limit == 200.0


def test_a_path_end_far_outside_the_stroke_is_refused_before_retiming():
    # X a million metres off: TOPP-RA used to work a minute on it before the stroke check
    with pytest.raises(LimitError, match="axis X: position .* [(]the path at line 2 leaves") as e:
        trajgen.convert("G21 G1 X0 Y0 C0 F600\nG1 X-1000000000.0 F600\nM2", retime="toppra")
    assert e.value.sample is None and e.value.limit == -200.0


@pytest.mark.parametrize("method", LIMITED)
def test_too_long_rapid_or_span_is_refused_before_it_is_sampled(method):
    from trajgen.errors import RetimeError

    slow = {"X.v_max": 0.01}        # mm/s: the 100 mm rapid takes 10^4 s (Ruckig: -101)
    with pytest.raises(RetimeError, match="line 2: the rapid takes at least 1e.04 s .*"
                                          "more than max_samples 200,000"):
        trajgen.convert("G21 G1 X0 Y0 C0 F600\nG0 X100\nM2", retime=method, limits=slow,
                        max_samples=200_000)
    # an arc a million kilometres round in inverse time (programmed in 46 ms, ends in the
    # stroke): its span law would take 3e7 s, and sampling it would allocate 26 GiB
    with pytest.raises((RetimeError, LimitError)):
        trajgen.convert("G93\nG1\nG3 X0 Y-88.628 I1000000000.0 J1000000000.0 F1298\n",
                        retime=method, period=0.01,
                        max_samples=200_000)


def test_limit_overrides_change_the_result():
    slow = trajgen.convert(TOOLPATHS / "sato_ellipse.nc", retime="toppra",
                           limits={"C.a_max": 90.0})
    fast = converted("sato_ellipse", "toppra")
    assert slow.summary["duration_s"] > fast.summary["duration_s"]
    assert slow.summary["axes"]["C"]["a_peak"] <= 90.0 * 1.01


def test_dwell_and_exact_stop_are_kept():
    r = trajgen.convert("G21 G0 X0 Y0 C0\nG1 X10 F600\nG4 P0.25\nG1 X20\nM2", retime="jerk-optimal")
    x = r.trajectory.column("X")
    held = np.abs(x - 10.0) < 1e-9
    assert held.sum() * PERIOD >= 0.25 - 1e-9


def test_straight_line_far_from_the_origin_has_no_curvature_noise():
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
    r = trajgen.convert(text, m, retime="jerk-optimal")
    assert check_limits(r.trajectory.values, PERIOD, *m.limit_arrays()) is None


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


def test_toppra_on_a_span_whose_grid_points_collapse_in_sigma():
    # found by bench/bench_batch.py: one of its generated programs gave TOPP-RA grid points
    # that are equal once normalised to [0, 1] ("Bad input gridpoints")
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "bench"))
    from bench_batch import small_program

    result = trajgen.convert(small_program(183), retime="toppra")
    assert result.summary["duration_s"] > 0
