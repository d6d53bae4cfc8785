"""Sato & Tsutsumi's jerk-limited acceleration process for the C axis (CIRP HPC 2012, Fig. 7).

The paper's flow, done before the run on the C command at the programmed feed: differentiate
to velocity; where the C acceleration exceeds its maximum, insert time; differentiate to
acceleration; where the C jerk exceeds its maximum, insert time; integrate twice to the revised
C command; take every other axis from the revised path position through the kinematics (the
tool path is not changed, only its timing). Here:

1. acceleration: the path speed is lowered wherever the C velocity (at most the programmed
   feed) would change faster than the C acceleration limit; the least time to insert is what
   TOPP-RA finds with the C velocity and acceleration limits and the feed as the only
   constraints (the other axes are not limited, as in the paper);
2. jerk: the C acceleration of that command jumps (by up to 2 a_max, from full acceleration to
   full deceleration); time is inserted at every jump by a moving average of the path position
   over ``tau = 2 a_max / j_max``, which turns each jump into a ramp no steeper than ``j_max``
   (the motion lasts ``tau`` longer);
   (the feed limit of step 1 is the lowest feed within the path travelled in ``tau``, so the
   average never exceeds the programmed feed);
3. the result is checked at the servo period; where C still exceeds a limit (path curvature
   adds jerk the moving average does not see), the C limits used in 1 are lowered near there
   and 1-2 are done again.

It limits C only on the spans where C moves; the summary shows the peaks it leaves on the other
axes there. On a span where C does not move (a 3-axis program on a machine with a C table), and
on a machine without a C axis, it limits every axis the same way: limiting C alone there would
limit nothing but the feed (the corpus's 3D_Chips.ngc on ``vmc_xyc``: a 0.70 s law for 38 s of
TOPP-RA's, X 4e5 times over its jerk; every axis: 507.9 s within every limit).
"""

from __future__ import annotations

import numpy as np

from .core import (Context, SpanLaw, check_duration, check_limits, hermite_law, run_method,
                   slowed_within)
from .geometry import AxisGrid, axis_grid, grid_for
from .spans import Span
from .toppra_ import toppra_velocity, velocity_law

__all__ = ["retime_sato", "moving_average_law", "fir_span"]

_ROUNDS = 30


def retime_sato(path, machine, period: float, **options):
    """Time law by Sato's process; see the module docstring."""
    return run_method(path, machine, period, "sato", _solve_span, **options)


def _limited_axes(machine, options, c_moves: bool = True) -> np.ndarray:
    """The axes the process limits: ``sato_axes`` if given, else C where it moves (``c_moves``),
    else every axis."""
    names = options.get("sato_axes") or (["C"] if "C" in machine.axis_names and c_moves
                                         else list(machine.axis_names))
    return np.array([machine.axis_names.index(n) for n in names])


def _solve_span(ctx: Context, span: Span) -> SpanLaw:
    return fir_span(ctx, span, _limited_axes(ctx.machine, ctx.options, _c_moves(ctx, span)))


def _c_moves(ctx: Context, span: Span) -> bool:
    """Whether the machine's C axis moves on the span (at the ends and the middle of each
    segment: a segment that turns C and back still moves it at its middle)."""
    if "C" not in ctx.machine.axis_names:
        return False
    c = ctx.machine.axis_names.index("C")
    k = np.arange(span.first, span.last + 1)
    path = ctx.path
    mid = ctx.sampler.axes(path.s0[k] + 0.5 * path.length[k], k)[:, c]
    ends = np.concatenate([ctx.sampler.start_axes[k, c], ctx.sampler.end_axes[k, c], mid])
    return bool(np.ptp(ends) > 1e-9)           # rad: below it, kinematics rounding


def fir_span(ctx: Context, span: Span, axes: np.ndarray, jerk_bound: bool = False,
             reach_s: float | None = None, local_factor: bool = False) -> SpanLaw:
    """Steps 1-3 on one span for the limited ``axes``.

    ``jerk_bound`` also bounds the path speed by ``cbrt(j / |q'''|)`` of every moving axis
    before step 1 (the jerk of the path's own curvature at constant speed) and takes ``tau``
    from the moving axes only; ``reach_s`` (s) widens the stretch around a sample over a limit
    whose limits step 3 lowers, to the time the moving average mixes (default: 6 points);
    ``local_factor`` lowers each stretch by its own excess instead of the span's worst."""
    T = ctx.period
    dt = ctx.options.get("grid_dt", 0.002)
    s = grid_for(ctx.path, span, ctx.machine, dt=dt, drop_stubs=jerk_bound)
    grid = axis_grid(ctx.path, span, ctx.sampler, s)
    free = np.full(ctx.v.size, np.inf)
    v_lim, a_lim = free.copy(), free.copy()
    v_lim[axes], a_lim[axes] = ctx.v[axes], ctx.a[axes]
    moving = axes[np.abs(grid.q1[:, axes]).max(axis=0) > 0] if jerk_bound else axes
    tau = float(np.max(2 * ctx.a[moving] / ctx.j[moving])) if moving.size else T
    grid = _feed_within_window(grid, tau)
    if jerk_bound:     # local (not spread like the feed: step 3 sees what the average mixes)
        with np.errstate(divide="ignore"):
            cap = np.min(np.cbrt(ctx.j[axes][None, :] / np.abs(grid.q3[:, axes])), axis=1,
                         initial=np.inf)
        grid = AxisGrid(grid.s, grid.q, grid.q1, grid.q2, grid.q3,
                        np.minimum(grid.sdot_max, cap))
    half = 6 if reach_s is None else max(6, int(np.ceil(reach_s / dt)))
    slow = np.ones(s.size)                 # per grid point: factor on the limits of step 1
    held = np.ones(s.size)                 # and on its speed bound, once a round stalls
    worst, before = None, None
    for _ in range(_ROUNDS):
        bounded = grid if np.all(held == 1.0) else AxisGrid(
            grid.s, grid.q, grid.q1, grid.q2, grid.q3, grid.sdot_max / held)
        if not np.any(np.isfinite(grid.q1[:, axes]) & (np.abs(grid.q1[:, axes]) > 0)):
            sd = toppra_velocity(_feed_only(bounded), free, free)  # C does not move: the feed
        else:
            sd = toppra_velocity(bounded, v_lim, a_lim, scale_points=slow)
        law = velocity_law(s, sd)
        check_duration(law.duration, ctx)
        law = moving_average_law(law, T, tau)
        t, s_k, values = _sampled(law, ctx.sampler)
        worst = check_limits(values, T, ctx.v, ctx.a, ctx.j, axes=axes, margin=1.0)
        if worst is None:
            break
        # lower the limits of step 1 around every sample that exceeds one; a sample held at the
        # feed (or at the jerk bound of its curvature) is not slowed by the limits: when a round
        # changes nothing, its speed bound is lowered too (see _stalled). Only for local
        # factors (jerk-fir): Sato's own rounds stall on the X-C circle too, but its law with
        # the bound lowered ran backwards by 4e-8 rad at its end (tried 2026-12-15, not kept)
        if local_factor:   # each stretch by its own excess (cube root: jerk ~ speed^3)
            bad, ratio = _bad_samples(values, T, ctx, axes, ratios=True)
            where = s_k[np.clip(bad, 0, s_k.size - 1)]
            idx = np.clip(np.searchsorted(s, where), 0, s.size - 1)
            near = np.clip(idx[:, None] + np.arange(-half, half + 1)[None, :], 0, s.size - 1)
            factor = np.ones(s.size)
            np.maximum.at(factor, near.ravel(), np.repeat(
                np.minimum(ratio, 2.0) ** (1 / 3) * 1.02, near.shape[1]))
            slow *= factor
            if _stalled(before, worst, bad):
                held *= factor
            before = (worst[0], bad.size)
            continue
        bad = _bad_samples(values, T, ctx, axes)
        where = s_k[np.clip(bad, 0, s_k.size - 1)]
        idx = np.unique(np.clip(np.searchsorted(s, where), 0, s.size - 1))
        near = np.unique(np.clip(idx[:, None] + np.arange(-half, half + 1)[None, :], 0,
                                 s.size - 1))
        slow[near] *= min(worst[0], 2.0) ** (1 / 3) * 1.02
    ctx.info["sato_tau_s"] = tau
    if worst is not None:      # the rounds did not get there: slowed uniformly until they do
        law = slowed_within(ctx, law, worst, axes=axes, line=ctx.path.line[span.first])
    return law


def _stalled(before, worst, bad) -> bool:
    """The round left the same worst excess on as many samples as the round before: the
    excess is where the axis limits do not hold the speed (the feed, the curvature's jerk
    bound). Measured 2026-12-15: such spans ran all 30 rounds unchanged and were then slowed
    whole (Heatsink_Bottom.tap on vmc_xyc, three spans); only then is the speed bound lowered,
    so a span that converges keeps the law it had (the default's compensation figures rest on
    those laws)."""
    return before is not None and before[1] == bad.size and abs(before[0] - worst[0]) <= (
        1e-9 * worst[0])


def _feed_within_window(grid, tau):
    """The feed limit lowered to its smallest value within the path travelled in ``tau``, so
    that the moving average (which mixes the speeds of ``tau``) stays under the feed."""
    from scipy.ndimage import minimum_filter1d

    from .geometry import AxisGrid

    feed = grid.sdot_max
    if not np.any(np.isfinite(feed)):
        return grid
    reach = np.nanmax(np.where(np.isfinite(feed), feed, np.nan)) * tau
    step = np.median(np.diff(grid.s))
    size = int(min(2 * np.ceil(reach / step) + 1, 2 * grid.s.size + 1))
    low = minimum_filter1d(np.where(np.isfinite(feed), feed, 1e300), size=size, mode="nearest")
    return AxisGrid(grid.s, grid.q, grid.q1, grid.q2, grid.q3, np.where(np.isfinite(feed), low,
                                                                           np.inf))


def _feed_only(grid):
    from .geometry import AxisGrid

    zero = np.zeros_like(grid.q1)
    return AxisGrid(grid.s, grid.q, zero, zero, zero, grid.sdot_max)


def moving_average_law(law: SpanLaw, T: float, tau: float) -> SpanLaw:
    """Step 2: the path position of ``law`` averaged over ``tau`` (on the servo period), which
    turns every jump of the path acceleration into a ramp of duration ``tau``."""
    n = int(np.ceil(law.duration / T - 1e-9))
    s, _, _ = law.evaluate(np.arange(n + 1) * T)        # held at the end after the duration
    w = max(int(round(tau / T)), 1)
    padded = np.concatenate([np.full(w - 1, s[0]), s, np.full(w - 1, s[-1])])
    cum = np.concatenate(([0.0], np.cumsum(padded)))
    avg = (cum[w:] - cum[:-w]) / w                      # n + w values, from rest to rest
    t_avg = np.arange(avg.size) * T
    v = np.gradient(avg, t_avg) if avg.size > 1 else np.zeros(1)
    v[0] = v[-1] = 0.0
    return hermite_law(t_avg, avg, np.maximum(v, 0.0))


def _sampled(law: SpanLaw, sampler):
    t = law.knots
    s, _, _ = law.evaluate(t)
    s = np.concatenate([[s[0]] * 2, s, [s[-1]] * 2])
    return t, s, sampler.axes(s)


def _bad_samples(values, T, ctx, axes, ratios=False):
    """Samples over a limit (and, with ``ratios``, by how much: value / limit)."""
    bad, over = [], []
    for order, lim in ((1, ctx.v), (2, ctx.a), (3, ctx.j)):
        r = (np.abs(np.diff(values[:, axes], n=order, axis=0)) / T ** order
             / lim[axes]).max(axis=1)
        k = np.flatnonzero(r > 1.0)
        bad.append(k + order // 2)
        over.append(r[k])
    if ratios:
        return np.concatenate(bad), np.concatenate(over)
    return np.concatenate(bad)
