"""jerk-optimal's NLP on a long span: a budget counted in windows, the stretches that win the
most first, and a stretch whose law leaves a limit keeps jerk-fir's.

On a span longer than three windows IPOPT solves at most one window per ``_BUDGET`` ms
of the span's jerk-fir law (at least ``_LEAST``; no limit where that law is far from the
bound), where that law loses the most time to TOPP-RA's v/a-only bound; the spliced law is
checked at the servo period and a stretch near a sample over a limit is given back to
jerk-fir. Limits are checked independently, by differences of the written file.
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path

import numpy as np
import pytest

import trajgen
import trajgen.retime.jerk_opt as jerk_opt

import oracles
from conftest import MACHINES

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "bench"))
from bench_retime import cam_polyline  # noqa: E402

MACHINE = MACHINES / "vmc_xyc.toml"
#: a dense CAM contour: 0.5 mm chords at 3 m/min, blended within 0.01 mm (2 s of motion)
PROGRAM = cam_polyline(200)


@functools.lru_cache(maxsize=None)
def converted(method: str, budget: int | None = None, always: float = jerk_opt._ALWAYS,
              far_max: int = jerk_opt._FAR_MAX):
    """``budget``: ``jerk_opt._BUDGET``, ms of jerk-fir's law per NLP window (no floor);
    ``always``, ``far_max``: ``jerk_opt._ALWAYS``, ``_FAR_MAX``."""
    if budget is None:
        return trajgen.convert(PROGRAM, MACHINE, retime=method, compensate="none")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(jerk_opt, "_BUDGET", budget)
        mp.setattr(jerk_opt, "_LEAST", 1)
        mp.setattr(jerk_opt, "_ALWAYS", always)
        mp.setattr(jerk_opt, "_FAR_MAX", far_max)
        return trajgen.convert(PROGRAM, MACHINE, retime=method, compensate="none")


def test_the_windows_stay_within_the_budget_and_more_budget_wins_time(tmp_path):
    fir = converted("jerk-fir").time_law.duration
    samples = int(fir / 1e-3)
    results = {}
    for budget in (samples, samples // 3, 1):       # 1, 3 and every window it asks for
        r = converted("jerk-optimal", budget)
        info = r.time_law.info
        assert info["nlp_windows"] <= max(samples // budget, 1), (budget, info)
        results[budget] = (info["nlp_windows"], r.time_law.duration)
        oracles.assert_within_limits(r.write(tmp_path / f"b{budget}.csv"), MACHINE)
    windows = [results[b][0] for b in (samples, samples // 3, 1)]
    times = [results[b][1] for b in (samples, samples // 3, 1)]
    assert windows[0] == 1 and windows[2] > 1, results          # it asks for more than one
    assert windows[1] == min(3, windows[2]), results
    # the first window is where jerk-fir loses the most: it alone wins most of what all do
    assert times[0] < fir * 0.99, (times, fir)
    assert times[2] <= times[1] <= times[0], results
    assert fir - times[0] > 0.5 * (fir - times[2]), (fir, times)


def test_no_budget_where_jerk_fir_is_far_from_the_bound():
    # jerk-fir is 4 % over TOPP-RA here: with 0.5 % as "far", every window it asks for
    samples = int(converted("jerk-fir").time_law.duration / 1e-3)
    unlimited = converted("jerk-optimal", 1).time_law.info["nlp_windows"]
    far = converted("jerk-optimal", samples, always=0.005).time_law.info["nlp_windows"]
    near = converted("jerk-optimal", samples, always=0.5).time_law.info["nlp_windows"]
    assert far == unlimited > near == 1, (far, unlimited, near)
    # but a span longer than _FAR_MAX windows keeps its budget (this one: 1,390 intervals)
    long = converted("jerk-optimal", samples, always=0.005, far_max=6).time_law.info
    assert long["nlp_windows"] == 1, long


def test_a_stretch_over_a_limit_keeps_the_jerk_fir_law(tmp_path, monkeypatch):
    # the NLP solved 40 % over every limit: each stretch's law exceeds one at the servo period
    # and is given back to jerk-fir, which says so with its line; every limit kept
    monkeypatch.setattr(jerk_opt, "_TIGHT", 1.4)
    monkeypatch.setattr(jerk_opt, "_SOLVERS", {})
    monkeypatch.setattr(jerk_opt, "_BUDGET", 1)      # every window the stretches ask for
    r = trajgen.convert(PROGRAM, MACHINE, retime="jerk-optimal", compensate="none")
    info = r.time_law.info
    assert info["fir_stretches"] >= 1 and info["fir_spans"] == 1, info
    assert any("exceeds a limit at the servo period" in w and w.startswith("line ")
               for w in r.warnings), r.warnings
    assert r.time_law.duration == pytest.approx(converted("jerk-fir").time_law.duration,
                                                rel=1e-12)
    oracles.assert_within_limits(r.write(tmp_path / "over.csv"), MACHINE)


def test_the_stretches_that_win_the_most_per_window_come_first():
    lost = np.zeros(2000)
    lost[0:200] = 1e-4            # 0.02 s over one window
    lost[400:600] = 5e-4          # 0.1 s over one window: the best
    lost[800:1400] = 2e-4         # 0.12 s over 600 intervals: 5 windows, 0.024 s each
    stretches = [(0, 200), (400, 600), (800, 1400)]
    assert jerk_opt._best(stretches, lost, 200, 1) == [(400, 600)]
    assert jerk_opt._best(stretches, lost, 200, 2) == [(0, 200), (400, 600)]
    # five windows: the long stretch wins the most in all but per window: the other two
    assert jerk_opt._best(stretches, lost, 200, 5) == [(0, 200), (400, 600)]
    # the long one once the budget holds it, in path order; never over the budget
    assert jerk_opt._best(stretches, lost, 200, 6) == [(400, 600), (800, 1400)]
    assert jerk_opt._best(stretches, lost, 200, 7) == stretches
    assert jerk_opt._windows(600, 200, jerk_opt._kept(200)) == 5


def test_a_sample_over_a_limit_away_from_every_stretch_gives_the_jerk_fir_law(monkeypatch):
    # a sample over a limit in the middle of the span, between the two stretches (at its
    # ends): no stretch to give back, so the span's jerk-fir law (once, no endless re-check)
    monkeypatch.setattr(jerk_opt, "_over", lambda axes, ctx: np.array([axes.shape[0] // 2]))
    r = trajgen.convert(PROGRAM, MACHINE, retime="jerk-optimal", compensate="none")
    assert r.time_law.info["fir_spans"] == 1, r.time_law.info
    assert r.time_law.duration == pytest.approx(converted("jerk-fir").time_law.duration,
                                                rel=1e-12)
