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
   and 1-2 are done again. TOPP-RA is solved again only on the stretches around the lowered
   points, from the previous round's solution at their ends (the same numbers as a whole-span
   solve: :class:`_StretchedTopp`); the moving average, the sampling and the check are of
   the whole span (every round's law is the one a whole-span round makes), except for
   jerk-fir on a span of ``LOCAL_MIN`` grid points or more, whose rounds after the first are
   windowed (:func:`_windowed_rounds`: only what a round changed is averaged, sampled and
   checked again, and the whole span once more at the end).

It limits C only on the spans where C moves; the summary shows the peaks it leaves on the other
axes there. On a span where C does not move (a 3-axis program on a machine with a C table), and
on a machine without a C axis, it limits every axis the same way: limiting C alone there would
limit nothing but the feed (the corpus's 3D_Chips.ngc on ``vmc_xyc``: a 0.70 s law for 38 s of
TOPP-RA's, X 4e5 times over its jerk; every axis: 507.9 s within every limit).
"""

from __future__ import annotations

import numpy as np

from ..errors import RetimeError
from .core import (Context, SpanLaw, check_duration, check_limits, hermite_law, run_method,
                   slowed_within)
from .geometry import AxisGrid, axis_grid, grid_for
from .spans import Span
from .reach import reach_stretch, reach_terms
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
    moves = np.any(np.isfinite(grid.q1[:, axes]) & (np.abs(grid.q1[:, axes]) > 0))
    if local_factor and moves and s.size >= LOCAL_MIN:
        law, worst = _windowed_rounds(ctx, grid, axes, v_lim, a_lim, tau, half)
        ctx.info["sato_tau_s"] = tau
        if worst is not None:
            law = slowed_within(ctx, law, worst, axes=axes, line=ctx.path.line[span.first])
        return law
    slow = np.ones(s.size)                 # per grid point: factor on the limits of step 1
    held = np.ones(s.size)                 # and on its speed bound, once a round stalls
    worst, before = None, None
    # TOPP-RA solved again, each round, only where the round lowered the limits (the same
    # numbers as the whole span's: _StretchedTopp)
    topp = _StretchedTopp(grid, v_lim, a_lim) if moves else None
    touched = None
    for _ in range(_ROUNDS):
        if topp is None:        # C does not move: the feed
            bounded = grid if np.all(held == 1.0) else AxisGrid(
                grid.s, grid.q, grid.q1, grid.q2, grid.q3, grid.sdot_max / held)
            sd = toppra_velocity(_feed_only(bounded), free, free)
        else:
            sd = topp.solve(slow, held, touched)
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
            touched = np.flatnonzero(factor > 1.0)
            continue
        bad = _bad_samples(values, T, ctx, axes)
        where = s_k[np.clip(bad, 0, s_k.size - 1)]
        idx = np.unique(np.clip(np.searchsorted(s, where), 0, s.size - 1))
        near = np.unique(np.clip(idx[:, None] + np.arange(-half, half + 1)[None, :], 0,
                                 s.size - 1))
        slow[near] *= min(worst[0], 2.0) ** (1 / 3) * 1.02
        touched = near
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


def _bad_samples(values, T, ctx, axes, ratios=False, margin=1.0):
    """Samples over a limit times ``margin`` (and, with ``ratios``, by how much: value /
    limit)."""
    bad, over = [], []
    for order, lim in ((1, ctx.v), (2, ctx.a), (3, ctx.j)):
        r = (np.abs(np.diff(values[:, axes], n=order, axis=0)) / T ** order
             / lim[axes]).max(axis=1)
        k = np.flatnonzero(r > margin)
        bad.append(k + order // 2)
        over.append(r[k])
    if ratios:
        return np.concatenate(bad), np.concatenate(over)
    return np.concatenate(bad)


#: grid points from which a span's rounds of step 3 are windowed (:func:`_windowed_rounds`);
#: below it every round is a whole-span pass (the longest span of the shipped toolpaths has
#: 60,161 points: their laws are the whole-span rounds')
LOCAL_MIN = 64_000
#: windowed rounds at most (each costs what it changes; 30 left wiggler-9's first span, of
#: 39,314 moves, to be slowed 1.08x whole, 60 converge)
_WINDOWED_ROUNDS = 60


def _windowed_rounds(ctx: Context, grid: AxisGrid, axes, v_lim, a_lim, tau: float, half: int):
    """Step 3 with local factors on a long span, each round's cost in proportion to what it
    changed. Returns ``(law, worst)`` (``worst`` None when every limit holds).

    The first round is the whole-span one. After it, TOPP-RA's path velocity differs from the
    previous round's only on some stretches of the grid (it merges with it again wherever the
    lowered limits stop mattering); each such stretch, padded, is a window. A window's speeds
    are lowered by a smooth bump (at most a fraction of a period over the window's duration)
    so that the time it adds is a whole number of servo periods: after it, the law is the
    previous one delayed by whole periods, so its samples, their moving average and their axis
    commands are the previous round's, moved (copied, not recomputed), and only the samples
    the windows reach are sampled, averaged and checked again. Once no sample exceeds a limit,
    every sample of the span is sampled and checked once more from the assembled average.

    The law is not the whole-span rounds' (the bumps; and a whole-span round moves the rest of
    the span by a fraction of a period, which shifts every sample and leaves new excesses of
    1-3 % elsewhere, the next round's work): measured, a CAM polyline of 3,000 moves 12.48 s
    windowed against 12.83 s whole-span (slowed whole after 30 rounds), the gentle wave with
    three bumps of tests/test_retime_fir_windows.py 14.125 against 14.127 s. Hence the
    threshold ``LOCAL_MIN``, above every shipped toolpath's spans."""
    T = ctx.period
    s = grid.s
    N = s.size
    w = max(int(round(tau / T)), 1)
    pad = max(4 * half, 25)
    slow, held, lam = np.ones(N), np.ones(N), np.ones(N)
    raw, before, state = None, None, None
    topp = _StretchedTopp(grid, v_lim, a_lim)
    touched = None               # the grid points whose limits the last round lowered
    rounds = 0
    final = False
    while True:
        if rounds == _WINDOWED_ROUNDS:
            break
        rounds += 1
        new = topp.solve(slow, held, touched)
        if raw is None:
            state = _whole(ctx, s, new, w)
            bad = _excess(state[3], T, ctx, axes)
        else:
            changed = np.flatnonzero(new != raw)
            if changed.size:
                lam, state, bad = _windowed(ctx, s, new, raw, lam, state, bad, w, pad, axes)
        raw = new
        check_duration(state[0][-1], ctx)
        if not bad[0].size:      # the assembled commands, every sample, once more
            state = (*state[:3], ctx.sampler.axes(state[2]))
            bad = _excess(state[3], T, ctx, axes)
            if not bad[0].size:
                final = True
                break
        k, order, ratio = bad
        worst = float(ratio.max())
        where = state[2][np.clip(k + order // 2, 0, state[2].size - 1)]
        idx = np.clip(np.searchsorted(s, where), 0, N - 1)
        near = np.clip(idx[:, None] + np.arange(-half, half + 1)[None, :], 0, N - 1)
        factor = np.ones(N)
        np.maximum.at(factor, near.ravel(), np.repeat(
            np.minimum(ratio, 2.0) ** (1 / 3) * 1.02, near.shape[1]))
        slow *= factor
        if _stalled(before, (worst,), k):
            held *= factor
        before = (worst, k.size)
        touched = np.flatnonzero(factor > 1.0)
    A = state[2][2:-2]
    t_avg = np.arange(A.size) * T
    v = np.gradient(A, t_avg) if A.size > 1 else np.zeros(1)
    v[0] = v[-1] = 0.0
    law = hermite_law(t_avg, A, np.maximum(v, 0.0))
    if final:
        return law, None
    _, _, values = _sampled(law, ctx.sampler)
    return law, check_limits(values, T, ctx.v, ctx.a, ctx.j, axes=axes, margin=1.0)


def _whole(ctx, s, sd, w):
    """``(knots, S, P, Q)`` of the path velocity ``sd``: the knots of its law, its positions at
    the servo period ``S``, their moving average over ``w`` periods with two rest samples at
    each end ``P`` (as :func:`moving_average_law` and :func:`_sampled` make them) and the axis
    commands there ``Q``."""
    T = ctx.period
    law = velocity_law(s, sd)
    n = int(np.ceil(law.duration / T - 1e-9))
    S, _, _ = law.evaluate(np.arange(n + 1) * T)
    padded = np.concatenate([np.full(w - 1, S[0]), S, np.full(w - 1, S[-1])])
    cum = np.concatenate(([0.0], np.cumsum(padded)))
    A = (cum[w:] - cum[:-w]) / w
    P = np.concatenate([[A[0]] * 2, A, [A[-1]] * 2])
    return law.knots, S, P, ctx.sampler.axes(P)


def _excess(values, T, ctx, axes, offset=0, touch=None):
    """Every difference over a limit: ``(k, order, ratio)``, ``k`` the first row of the
    difference (plus ``offset``); with ``touch = (lo, hi)`` only those that use a row in
    ``lo .. hi``. The same figures as :func:`_bad_samples`."""
    ks, orders, ratios = [], [], []
    for order, lim in ((1, ctx.v), (2, ctx.a), (3, ctx.j)):
        r = (np.abs(np.diff(values[:, axes], n=order, axis=0)) / T ** order
             / lim[axes]).max(axis=1)
        k = np.flatnonzero(r > 1.0)
        if touch is not None:
            k = k[(k + offset + order >= touch[0]) & (k + offset <= touch[1])]
        ks.append(k + offset)
        orders.append(np.full(k.size, order))
        ratios.append(r[k])
    return np.concatenate(ks), np.concatenate(orders), np.concatenate(ratios)


def _ranges(starts, ends):
    """``arange(starts[j], ends[j] + 1)`` for every j, concatenated, and each element's j."""
    lens = ends - starts + 1
    which = np.repeat(np.arange(lens.size), lens)
    idx = np.arange(int(lens.sum())) + np.repeat(starts - (np.cumsum(lens) - lens), lens)
    return idx, which


def _whole_periods(s, sd, knots_old, ga, gb, T):
    """Per grid point, the factor (1 outside the windows ``ga[j] .. gb[j]``, a bump
    ``1 - eps_j sin^2`` inside) on the path velocity ``sd`` that makes each window last its
    duration in ``knots_old`` plus a whole number of periods ``T``; None when a window would
    need more than half its speed (a window shorter than a period: not seen on the corpus)."""
    idx, which = _ranges(ga, gb)
    inner = np.ones(idx.size, dtype=bool)          # points that start an interval
    inner[np.cumsum(gb - ga + 1) - 1] = False
    ds = np.where(inner, s[np.minimum(idx + 1, s.size - 1)] - s[idx], 0.0)
    bump = np.sin(np.pi * (s[idx] - s[ga][which]) / (s[gb] - s[ga])[which]) ** 2
    seg = sd[idx]

    def durations(eps, slope=False):
        v = seg * (1 - eps[which] * bump)
        nxt = np.append(v[1:], 0.0)
        d = np.where(inner, 2 * ds / np.maximum(v + nxt, 1e-300), 0.0)
        if not slope:
            return np.bincount(which, d, minlength=ga.size)
        vb = seg * bump
        dd = np.where(inner, d * (vb + np.append(vb[1:], 0.0)) / np.maximum(v + nxt, 1e-300),
                      0.0)
        return np.bincount(which, d, minlength=ga.size), np.bincount(which, dd,
                                                                     minlength=ga.size)

    d0 = durations(np.zeros(ga.size))
    d_old = knots_old[gb] - knots_old[ga]
    target = d_old + np.ceil((d0 - d_old) / T) * T
    todo = target - d0 > 1e-12 * np.maximum(d0, T)
    eps = np.zeros(ga.size)
    for _ in range(12):      # Newton on a convex increasing d(eps): from its right after one
        d, dd = durations(eps, slope=True)
        eps = np.where(todo, eps - (d - target) / np.maximum(dd, 1e-300), 0.0)
        if np.any(eps < 0) or np.any(eps > 0.5):
            return None
    hi = eps
    factor = np.ones(s.size)
    factor[idx] = 1 - np.where(todo, hi, 0.0)[which] * bump
    return factor


def _merged(ranges, gap):
    """``[start, end, off]`` ranges in order, those closer than ``gap`` joined (the later's
    ``off``)."""
    out = []
    for r in ranges:
        if out and r[0] <= out[-1][1] + gap:
            out[-1] = [out[-1][0], max(out[-1][1], r[1]), r[2]]
        else:
            out.append(list(r))
    return out


def _windowed(ctx, s, new, raw, lam, state, bad, w, pad, axes):
    """One windowed round (see :func:`_windowed_rounds`): ``(lam, state, bad)`` after TOPP-RA
    moved from ``raw`` to ``new``; the whole-span state when a window cannot be kept to whole
    periods."""
    T = ctx.period
    N = s.size
    knots_old, S_old, P_old, Q_old = state
    changed = np.flatnonzero(new != raw)
    cut = np.flatnonzero(np.diff(changed) > 2 * pad + 2)
    ga = np.maximum(np.concatenate(([changed[0]], changed[cut + 1])) - pad - 1, 0)
    gb = np.minimum(np.concatenate((changed[cut], [changed[-1]])) + pad + 1, N - 1)
    inner = gb < N - 1                 # a window at the span's end has no law after it to keep
    factor = np.ones(N)
    if np.any(inner):
        factor = _whole_periods(s, new * lam, knots_old, ga[inner], gb[inner], T)
        if factor is None:
            return lam, *_whole_bad(ctx, s, new * lam, w, axes)
    lam = lam * factor
    law = velocity_law(s, new * lam)
    t_new = law.knots
    n_old, n_new = S_old.size - 1, int(np.ceil(law.duration / T - 1e-9))
    # the samples each window reaches (new indexing), and by how many periods it delays the rest
    k0 = np.maximum(np.floor(t_new[ga] / T).astype(int) - 1, 0)
    k1 = np.minimum(np.ceil(t_new[gb] / T).astype(int) + 1, n_new)
    shift = (t_new[gb] - knots_old[gb]) / T
    off = np.round(shift).astype(int)
    if np.any(np.abs(shift - off)[inner] > 1e-7):
        return lam, *_whole_bad(ctx, s, new * lam, w, axes)
    ranges = _merged([[a, b, (o if i else None)] for a, b, o, i in zip(k0, k1, off, inner)], 1)
    if ranges[-1][2] is not None and n_new != n_old + ranges[-1][2]:
        ranges[-1][2] = None
    if ranges[-1][2] is None:
        ranges[-1][1] = n_new
    # S: moved by whole periods between the windows, the new law evaluated in them
    S = np.empty(n_new + 1)
    at, o = 0, 0
    for a, b, o_next in ranges:
        S[at:a] = S_old[at - o:a - o]
        at, o = b + 1, o_next
    if at <= n_new:
        S[at:] = S_old[at - o:]
    kk, _ = _ranges(np.array([r[0] for r in ranges]), np.array([r[1] for r in ranges]))
    S[kk] = law.evaluate(kk * T)[0]
    # P (the average, with its rest rows) and Q: recomputed on the rows the windows reach
    rows_n = n_new + w + 4
    rr = _merged([[a + 2, rows_n - 1 if o is None else b + w + 1, o] for a, b, o in ranges], 7)
    P, Q = np.empty(rows_n), np.empty((rows_n, Q_old.shape[1]))
    gaps = []                                  # (first, end, off): new rows from old - off
    at, o = 0, 0
    for a, b, o_next in rr:
        if a > at:
            gaps.append((at, a, o))
        at, o = b + 1, o_next
    if at < rows_n:
        gaps.append((at, rows_n, o))
    for a, b, o in gaps:
        P[a:b], Q[a:b] = P_old[a - o:b - o], Q_old[a - o:b - o]
    r0, r1 = np.array([r[0] for r in rr]), np.array([r[1] for r in rr])
    rows, which = _ranges(r0, r1)
    m = np.clip(rows - 2, 0, n_new + w - 1)
    # the average of S over w periods (held at its ends), as in moving_average_law
    csum = np.concatenate(([0.0], np.cumsum(S - S[0])))
    body = csum[np.minimum(m, n_new) + 1] - csum[np.maximum(m - w + 1, 0)]
    P[rows] = S[0] + (body + np.maximum(m - n_new, 0) * (S[n_new] - S[0])) / w
    for a, b in zip(r0, r1):     # each stretch alone: a rotary axis is unwrapped along it
        Q[a:b + 1] = ctx.sampler.axes(P[a:b + 1])
    # the differences that use a recomputed row, checked; the others are the old ones, moved
    idx, wh = _ranges(np.maximum(r0 - 3, 0), np.minimum(r1 + 3, rows_n - 1))
    V = Q[idx][:, axes]
    found = []
    for order, lim in ((1, ctx.v), (2, ctx.a), (3, ctx.j)):
        r = (np.abs(np.diff(V, n=order, axis=0)) / T ** order / lim[axes]).max(axis=1)
        k = idx[:-order]
        use = ((idx[order:] - k) == order) & (k + order >= r0[wh[:-order]]) \
            & (k <= r1[wh[:-order]]) & (r > 1.0)
        found.append((k[use], np.full(int(use.sum()), order), r[use]))
    g_first = np.array([g[0] - g[2] for g in gaps])
    g_end = np.array([g[1] - g[2] for g in gaps])
    g_off = np.array([g[2] for g in gaps])
    g = np.searchsorted(g_first, bad[0], side="right") - 1
    keep = (g >= 0) & (bad[0] + bad[1] < g_end[np.maximum(g, 0)])
    moved = (bad[0][keep] + g_off[g[keep]], bad[1][keep], bad[2][keep])
    bad = tuple(np.concatenate([moved[i]] + [f[i] for f in found]) for i in range(3))
    return lam, (t_new, S, P, Q), bad


def _whole_bad(ctx, s, sd, w, axes):
    state = _whole(ctx, s, sd, w)
    return state, _excess(state[3], ctx.period, ctx, axes)


class _StretchedTopp:
    """:func:`~trajgen.retime.toppra_.toppra_velocity` on one grid (jerk-fir's limits, its
    factors per point) solved again only on the stretches where the factors changed.

    TOPP-RA's backward pass carries a change to the left until its controllable set meets
    the previous one again, the forward pass to the right until the velocity does; a stretch
    around the changed points, solved from the previous round's set at its end and velocity
    at its start, is therefore the whole grid's solution there when its set at its start and
    its velocity at its end are the previous round's (same terms, same arithmetic: the same
    numbers); a stretch that does not meet them grows until it does (at worst, the grid)."""

    margin = 32

    def __init__(self, grid: AxisGrid, v, a):
        s = grid.s
        L = float(s[-1] - s[0])
        keep = np.concatenate(([True], np.diff(s) > 1e-12 * max(L, 1.0)))
        if not keep[-1]:
            keep[np.flatnonzero(keep)[-1]] = False
            keep[-1] = True
        self.grid, self.v, self.a = grid, v, a
        self.kept = np.flatnonzero(keep)
        self.back = np.cumsum(keep) - 1
        q1, q2 = grid.q1, grid.q2
        self.moving = np.flatnonzero(((np.abs(q1) + np.abs(q2)).max(axis=0) > 0)
                                     & np.isfinite(a))
        self.K = self.x = None

    def _inputs(self, idx, slow, held):
        """toppra_velocity's inputs at the kept points ``idx``."""
        g, pts = self.grid, self.kept[idx]
        k = slow[pts][:, None] ** 2
        q1, q2 = g.q1[pts] * k, g.q2[pts] * k
        with np.errstate(divide="ignore"):
            xmax = np.min((self.v[None, :] / np.abs(q1)) ** 2, axis=1, initial=np.inf)
        xmax = np.minimum(xmax, (g.sdot_max[pts] / held[pts]) ** 2)
        m = self.moving
        return g.s[pts], q1[:, m], q2[:, m], xmax, self.a[m]

    def solve(self, slow, held, touched):
        """Path velocity at every grid point (toppra_velocity's) with the limits lowered by
        ``slow`` and the speed bound by ``held``; ``touched``: the grid points where they
        changed since the last call (None: solve the whole grid)."""
        n = self.kept.size
        if self.K is None or touched is None:
            X, terms = reach_terms(*self._inputs(np.arange(n), slow, held))
            X[0] = X[-1] = 0.0
            self.K, self.x = reach_stretch(X, terms, 0.0, 0.0)
        elif touched.size:
            pts = np.unique(self.back[touched])
            cut = np.flatnonzero(np.diff(pts) > 2 * self.margin)
            wins = [[max(a - self.margin, 0), min(b + self.margin, n - 1)] for a, b in zip(
                np.concatenate(([pts[0]], pts[cut + 1])), np.concatenate((pts[cut], [pts[-1]])))]
            solved = {}
            while True:
                todo = [w for w in wins if tuple(w) not in solved]
                if not todo:
                    break
                for (ga, gb), (K, x) in zip(todo, self._stretches(todo, slow, held)):
                    solved[(ga, gb)] = (K, x)
                grown = []
                for ga, gb in wins:
                    K, x = solved[(ga, gb)]
                    left = ga > 0 and K[0] != self.K[ga]
                    right = gb < n - 1 and x[-1] != self.x[gb]
                    step = max(gb - ga, self.margin)
                    grown.append([max(ga - step, 0) if left else ga,
                                  min(gb + step, n - 1) if right else gb])
                wins = []
                for w in grown:               # stretches that grew into each other: one
                    if wins and w[0] <= wins[-1][1] + 1:
                        wins[-1][1] = max(wins[-1][1], w[1])
                    else:
                        wins.append(w)
            K, x = self.K.copy(), self.x.copy()
            for ga, gb in wins:
                K[ga:gb + 1], x[ga:gb + 1] = solved[(ga, gb)]
            self.K, self.x = K, x
        if np.any(~np.isfinite(self.x)):
            raise RetimeError("TOPP-RA found no parameterization of the span")
        sd = np.sqrt(np.maximum(self.x, 0.0))[self.back]
        sd[0] = sd[-1] = 0.0
        return sd

    def _stretches(self, wins, slow, held):
        """(K, x) on each stretch ``[ga, gb]`` from the previous round's K at ``gb`` and x at
        ``ga``: the terms of all of them in one vectorised pass (each with the point after
        it, whose own terms are not used)."""
        n = self.kept.size
        ga = np.array([w[0] for w in wins])
        gb = np.array([w[1] for w in wins])
        hi = np.minimum(gb + 1, n - 1)
        idx, _ = _ranges(ga, hi)
        with np.errstate(all="ignore"):     # the terms across two stretches are not used
            X, terms = reach_terms(*self._inputs(idx, slow, held))
        if np.any(gb == n - 1):
            X[np.flatnonzero(idx == n - 1)] = 0.0
        if np.any(ga == 0):
            X[np.flatnonzero(idx == 0)] = 0.0
        out, at = [], 0
        for a, b, h in zip(ga, gb, hi):
            M = b - a + 1
            sl = slice(at, at + M)
            part = tuple(t[at:at + M - 1] for t in terms)
            out.append(reach_stretch(np.ascontiguousarray(X[sl]),
                                     tuple(np.ascontiguousarray(t) for t in part),
                                     self.K[b] if b < n - 1 else 0.0,
                                     self.x[a] if a > 0 else 0.0))
            at += h - a + 1
        return out
