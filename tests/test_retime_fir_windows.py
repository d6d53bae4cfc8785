"""jerk-fir's windowed rounds on a long span (trajgen.retime.sato._windowed_rounds): after the
first round, a round samples, averages and checks only the stretches TOPP-RA changed, never
the whole span again until the last check; every axis's v, a, j still kept at the servo
period (by differences), at the cycle time of whole-span rounds.

The spans here are short (cheap tests): ``LOCAL_MIN`` is lowered so that they are windowed."""

from __future__ import annotations

import numpy as np

import trajgen
from trajgen.retime import sato
from trajgen.retime.core import check_limits

from test_retime_fir import VMC, cam_program


def local_program(length=900.0, bumps=(150.0, 450.0, 750.0)):
    """A gentle wave of 1 mm segments (within every limit at the feed) with three narrow
    bumps of 0.4 mm, where the jerk of the curvature exceeds the limits: excess is local."""
    x = np.arange(0.0, length + 1e-9, 1.0)
    y = 20 * np.sin(x / 90)
    for b in bumps:
        y += 0.4 * np.exp(-((x - b) / 1.5) ** 2)
    body = "\n".join(f"X{a:.4f} Y{c:.4f}" for a, c in zip(x, y))
    return "G21 G90 G0 X0 Y0 Z0\nG1 F4000\n" + body + "\nM2"


def _convert(monkeypatch, program, local_min):
    """jerk-fir with windowed rounds from ``local_min`` grid points; per windowed round, the
    rows it sampled (axis commands computed) and the rows of the span."""
    monkeypatch.setattr(sato, "LOCAL_MIN", local_min)
    rounds = []
    windowed = sato._windowed

    def counted(ctx, *args):
        axes = ctx.sampler.axes
        sampled = [0]

        def counting(s, segment=None):
            sampled[0] += len(s)
            return axes(s, segment)

        ctx.sampler.axes = counting
        try:
            out = windowed(ctx, *args)
        finally:
            ctx.sampler.axes = axes
        rounds.append((sampled[0], out[1][2].size))
        return out

    monkeypatch.setattr(sato, "_windowed", counted)
    result = trajgen.convert(program, VMC, retime="jerk-fir", compensate="none")
    v, a, j = result.machine.limit_arrays()
    assert check_limits(result.trajectory.values, 1e-3, v, a, j) is None
    return result, rounds


def test_a_round_after_the_first_samples_only_what_it_changed(monkeypatch):
    _, rounds = _convert(monkeypatch, local_program(), local_min=1000)
    assert len(rounds) >= 3                   # the span needed rounds, and they were windowed
    for sampled, rows in rounds:
        # measured: at most 8.8 % of the span's rows in one round (a whole-span pass: 100 %)
        assert sampled <= 0.15 * rows, (sampled, rows)


def test_windowed_rounds_keep_the_limits_and_the_cycle_of_whole_span_rounds(monkeypatch):
    windowed, rounds = _convert(monkeypatch, local_program(), local_min=1000)
    whole, none = _convert(monkeypatch, local_program(), local_min=10 ** 9)
    assert rounds and not none
    # measured 14.125 s windowed, 14.127 s whole-span
    assert abs(windowed.summary["duration_s"] / whole.summary["duration_s"] - 1) < 0.005
    # excess everywhere (a dense CAM polyline): windows over half the span, limits kept
    _, rounds = _convert(monkeypatch, cam_program(3000), local_min=1000)
    assert len(rounds) >= 3


def _long_span(program):
    """The blended path of ``program`` on the VMC, its longest feed span and the sampler."""
    from trajgen.resolve import resolve_machine
    from trajgen.retime import METHODS
    from trajgen.retime.spans import split_spans
    from trajgen.sampling import Sampler
    from trajgen.stages.blend import blend
    from trajgen.stages.plan import plan

    mach = resolve_machine(VMC)
    _, path = plan(program, mach, period=1e-3, chord_tol=0.5e-3, max_samples=10 ** 8)
    path, _ = blend(path, METHODS["jerk-fir"], None, None, mach)
    span = max((sp for sp in split_spans(path) if not sp.rapid), key=lambda sp: sp.length)
    return mach, path, span, Sampler(path, mach)


def test_topp_solved_on_stretches_is_the_whole_span_solution(monkeypatch):
    """_StretchedTopp against toppra_velocity on the whole grid, round after round of limits
    lowered at a few places: the same numbers, bit for bit (the rounds' laws rest on it).
    Stretches start one point around the changes, so most must grow to meet the previous
    solution again."""
    monkeypatch.setattr(sato._StretchedTopp, "margin", 1)
    from trajgen.retime.geometry import AxisGrid, axis_grid, grid_for
    from trajgen.retime.toppra_ import toppra_velocity

    mach, path, span, sampler = _long_span(cam_program(600))
    s = grid_for(path, span, mach, dt=0.002, drop_stubs=True)
    grid = axis_grid(path, span, sampler, s)
    v, a, _ = mach.limit_arrays()
    topp = sato._StretchedTopp(grid, v, a)
    slow, held = np.ones(s.size), np.ones(s.size)
    rng = np.random.default_rng(1)
    touched = None
    for k in range(6):
        sd = topp.solve(slow, held, touched)
        bounded = AxisGrid(grid.s, grid.q, grid.q1, grid.q2, grid.q3, grid.sdot_max / held)
        assert np.array_equal(sd, toppra_velocity(bounded, v, a, scale_points=slow)), k
        touched = np.unique(np.clip(rng.integers(0, s.size, 5)[:, None]
                                    + np.arange(-6, 7)[None, :], 0, s.size - 1))
        slow[touched] *= 1.3
        if k % 2:
            held[touched] *= 1.1
    assert touched.size < 0.2 * s.size          # stretches, not the span


def test_merged_grid_rows_are_the_whole_grid():
    """toppra_span's refinement on a long grid: the rows of the new points merged into the
    old grid's are axis_grid's on the refined grid, bit for bit (XYC maps each point alone)."""
    from trajgen.retime.geometry import axis_grid, cleaned, grid_for, merged, raw_axis_grid
    from trajgen.retime.toppra_ import _refine

    mach, path, span, sampler = _long_span(cam_program(600))
    s = grid_for(path, span, mach, dt=0.002, drop_stubs=True)
    s2 = _refine(s, s[::97])
    fresh = s2[~np.isin(s2, s)]
    assert 0 < fresh.size < s2.size
    got = cleaned(merged(raw_axis_grid(path, span, sampler, s),
                         raw_axis_grid(path, span, sampler, fresh)))
    want = axis_grid(path, span, sampler, s2)
    for name in ("s", "q", "q1", "q2", "q3", "sdot_max"):
        assert np.array_equal(getattr(got, name), getattr(want, name)), name
