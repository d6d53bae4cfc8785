"""Minimum time under the velocity, acceleration and jerk limits of every machine axis and the
programmed feed: a CasADi NLP solved by IPOPT on each span.

Variables on the span's s grid: the path velocity ``sd_i`` and acceleration ``sdd_i`` at the
grid points, a constant path jerk ``u_i`` and the duration ``h_i`` of each interval (time
steps as variables keep the problem finite at rest, where ``2 ds / (sqrt(b_i) + sqrt(b_i+1))``
is not). Each interval is integrated exactly::

    s_i+1  = s_i + sd_i h + sdd_i h^2 / 2 + u_i h^3 / 6
    sd_i+1 = sd_i + sdd_i h + u_i h^2 / 2
    sdd_i+1 = sdd_i + u_i h

and every axis is kept inside its limits at the grid points and in the middle of each interval,
with the path derivatives of :mod:`trajgen.retime.geometry`::

    |q' sd| <= v,   |q' sdd + q'' sd^2| <= a,   |q' u + 3 q'' sd sdd + q''' sd^3| <= j

(the jerk for the interval before and after each point), ``0 <= sd <= feed`` (the feed also
at a quarter, half and three quarters of each interval; the speed never negative inside an
interval because its Bernstein coefficients are not), from rest to rest. The objective is the total time.

The start point is the TOPP-RA solution, under the speed at which each axis's jerk from the
path's third derivative alone (``|q'''| sd^3``) stays within its limit, made jerk-limited by a
moving average of its path position over ``2 a / j`` (the slowest axis's), from which each
interval's state follows. The jerk before each grid point is taken with the path derivatives
of the segment before it (a quintic blend's third derivative peaks at its ends).
Long spans are solved in windows of ``window`` intervals that overlap by a third: each window
starts from the state the previous one reached and ends no faster than the start point (at rest
when that cannot be reached), and only its first two thirds are kept, so the cost grows
linearly with the program and the problem in memory stays the same size. The result is sampled at the servo period and checked; grid
intervals near a sample over a limit by more than 1 % are split and the span solved again.

Where it pays, and a law that never fails: every span also gets its ``jerk-fir`` law
(:mod:`trajgen.retime.jerk_fir`: TOPP-RA, a moving average and local slowing, every limit kept
at the servo period). On a span longer than three windows the NLP is solved only on the
stretches where that law loses more than 2 % of TOPP-RA's velocity/acceleration-only time (a
lower bound of every jerk-limited law; summed over a third of a window around each interval),
each from and to the state the jerk-fir law has at its ends, exactly, and joined to it in time.
A deterministic budget bounds the cost: at most one IPOPT window per 4,000 ms of the span's
jerk-fir law (``_BUDGET``; at least 8, ``_LEAST``: a span up to about 1,100 intervals is solved
whole), none where that law is over 8 % slower than the bound on a span of at most 100 windows
(``_ALWAYS``, ``_FAR_MAX``: the Sato X-C circle and ellipse; stellabee1.ngc's span of 390k
intervals would take 2,900 windows); over it, only where jerk-fir loses twice, four times ...
as much, and of those the stretches that win the most time per window (the 8,000-move CAM
polyline: 14 windows instead of 47, cycle 83.97 s instead of 83.85 s; jerk-fir's 85.06 s).
The spliced law is checked at the servo period; a stretch near a sample over a limit keeps its
jerk-fir law. Where the stretches cover most of the span and the whole span fits the budget,
all of it is solved. The jerk-fir law is the span's answer wherever the NLP cannot do better:
IPOPT does not converge on a window (a warning names the line; on a stretch, that stretch keeps it),
the law stays over a limit after refinement, or the NLP's local optimum is not faster.
``info["fir_spans"]`` counts those spans, ``info["fir_stretches"]`` the stretches given back,
``info["nlp_windows"]`` the windows the stretches cost, ``info["nlp_share"]`` the share of
each long span the NLP solved."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from ..errors import LimitError
from .core import (LIMIT_MARGIN, Context, SpanLaw, check_duration, check_limits, on_grid,
                   run_method, sample_law, slowed_within)
from .geometry import AxisGrid, axis_grid, grid_for, resolve_features
from .sato import _bad_samples, moving_average_law
from .spans import Span
from .toppra_ import toppra_velocity, velocity_law

__all__ = ["retime_jerk_optimal"]

_ROUNDS = 6
_TIGHT = 0.985        # solve a hair inside the limits: the check allows 1 % over
_OVERLAP = 1 / 3      # of a window, solved again by the next one
_TOL = (1e-7, 1e-5, 5)  # IPOPT's tol, acceptable_tol, acceptable_iter
_PAYS = 0.02          # where jerk-fir is within 2 % of TOPP-RA's v/a-only time, it is kept
_BUDGET = 4000        # ms of a long span's jerk-fir law per NLP window it may solve,
_LEAST = 8            # (at least 8: a span of up to 1,130 intervals is solved whole)
_ALWAYS = 0.08        # unless that law is over 8 % slower than the bound on the span
_FAR_MAX = 100        # and the span at most 100 windows long (stellabee1.ngc: one of 390k)
_FIR_GRID_DT = 0.002  # the start point's grid step (jerk-fir's default), s of motion


def retime_jerk_optimal(path, machine, period: float, **options):
    """Time law: jerk-limited minimum time (CasADi + IPOPT); see the module docstring."""
    return run_method(path, machine, period, "jerk-optimal", _solve_span, **options)


def _solve_span(ctx: Context, span: Span) -> SpanLaw:
    dt = ctx.options.get("grid_dt", 0.02)
    window = int(ctx.options.get("window", 200))
    fir, fir_warnings = _fir_law(ctx, span)
    s = grid_for(ctx.path, span, ctx.machine, dt=dt, drop_stubs=True)
    s = resolve_features(ctx.path, span, ctx.sampler, s, ctx.v, ctx.a, ctx.j)
    scale = np.ones((3, ctx.v.size))   # per quantity (v, a, j) and axis: limits tightened
    law, added = None, None
    splice = True       # first the NLP only where it pays (jerk-fir elsewhere), then all of it
    for rounds in range(_ROUNDS + 3):
        s = _padded(s, window)
        grid = _with_left(axis_grid(ctx.path, span, ctx.sampler, s), ctx, span)
        mids = axis_grid(ctx.path, span, ctx.sampler, 0.5 * (s[:-1] + s[1:]))
        if splice:      # checked there: a stretch over a limit keeps its jerk-fir law
            spliced = _solve_where_it_pays(ctx, grid, mids, scale, fir)
            splice = False
            if spliced is not None:
                ctx.info["grid_points"] = ctx.info.get("grid_points", 0) + s.size
                if spliced is fir or spliced.duration >= fir.duration:
                    return _fallback(ctx, span, (fir, fir_warnings), None)
                # stretches of the law are jerk-fir's: so its warnings
                ctx.info.setdefault("warnings", []).extend(fir_warnings)
                return spliced
        new = None
        if law is not None and added is not None and s.size - 1 > window:
            new = _solve_locally(ctx, grid, mids, scale, law, added, window)
        law = new if new is not None else _solve_grid(ctx, grid, mids, scale)
        if law is None:
            return _fallback(ctx, span, (fir, fir_warnings), "IPOPT did not converge on a window")
        t, s_k, axes = sample_law(on_grid(law, ctx.period), ctx)
        worst = check_limits(axes, ctx.period, ctx.v, ctx.a, ctx.j)
        if worst is None:
            ctx.info["grid_points"] = ctx.info.get("grid_points", 0) + s.size
            if law.duration >= fir.duration:  # the NLP does not do better
                return _fallback(ctx, span, (fir, fir_warnings), None)
            return law
        if rounds < _ROUNDS and s.size < 200_000:
            refined = _refine(s, s_k, axes, ctx)
            added = np.setdiff1d(refined, s)
            s = refined
        else:
            # refinement has not found it: tighten that axis's limit on that quantity by what
            # it exceeds, and solve the whole span again
            scale[worst[3] - 1, worst[1]] /= worst[0] * 1.005
            added = None
    # refinement and tightening could not: the same law slowed uniformly until it keeps them,
    # or the start point where that is shorter
    ctx.info["grid_points"] = ctx.info.get("grid_points", 0) + s.size
    try:
        slowed = slowed_within(ctx, law, worst, line=ctx.path.line[span.first])
    except LimitError:
        slowed = None
    if slowed is None or slowed.duration > fir.duration:
        return _fallback(ctx, span, (fir, fir_warnings),
                         "its law stays over a limit after refinement")
    return slowed


def _fallback(ctx: Context, span: Span, fir: tuple, why: str | None) -> SpanLaw:
    """The span's jerk-fir law ``fir`` (law, its warnings) instead of the NLP's (``why`` the
    NLP failed, or None: its law is slower), counted in the info (``fir_spans``) and, on a
    failure, a warning naming the line."""
    fir, warnings = fir
    ctx.info["fir_spans"] = ctx.info.get("fir_spans", 0) + 1
    ctx.info.setdefault("warnings", []).extend(warnings)
    if why is not None:
        ctx.info.setdefault("warnings", []).append(
            f"line {ctx.path.line[span.first]}: jerk-optimal: {why}; the span's jerk-fir law "
            f"is used (every limit kept, a longer cycle)")
    return fir


def _solve_where_it_pays(ctx: Context, grid: AxisGrid, mids: AxisGrid, scale,
                         fir: SpanLaw) -> SpanLaw | None:
    """The NLP only on the stretches of a long span where the jerk-fir law ``fir`` loses more
    than ``_PAYS`` of TOPP-RA's v/a-only time (a lower bound of every jerk-limited law), from
    and to the state ``fir`` has there, exactly; ``fir`` itself elsewhere. At most one window
    per ``_BUDGET`` samples of ``fir`` (at least one): the stretches that win the most time
    per window first. The result is checked at the servo period; a stretch near a sample over
    a limit keeps its jerk-fir law. None when the span is short, or when the stretches cover
    most of it and the whole span fits the budget (the whole span is solved then)."""
    n = grid.s.size - 1
    window = int(ctx.options.get("window", 200))
    if n <= 3 * window:
        return None
    sd0, sdd0, u0, h0 = _state_on_grid(fir, grid.s)
    bound = np.diff(velocity_law(grid.s, toppra_velocity(grid, ctx.v, ctx.a)).knots)
    # the time fir loses over about a third of a window around each interval
    width = max(window // 3, 1)
    kernel = np.ones(width)
    lost = np.convolve(h0 - bound, kernel, mode="same")
    base = np.convolve(bound, kernel, mode="same")
    keep = _kept(window)
    budget = max(int(fir.duration * 1e3) // _BUDGET, _LEAST)
    stretches = _stretches(lost > _PAYS * base, n, window)
    if not stretches:
        return fir
    if fir.duration > (1 + _ALWAYS) * bound.sum() and n <= _FAR_MAX * window:
        budget = n                         # jerk-fir far from the bound on a span not too long
    if sum(hi - lo for lo, hi in stretches) > 0.7 * n and _windows(n, window, keep) <= budget:
        return None
    # over budget: only where fir loses more (the share doubled until they fit), then the
    # stretches that win the most (fir's time over the bound) per window
    pays = _PAYS
    while sum(_windows(hi - lo, window, keep) for lo, hi in stretches) > budget and pays < 64:
        pays *= 2
        stretches = _stretches(lost > pays * base, n, window) or stretches
    stretches = _best(stretches, h0 - bound, window, budget)
    ctx.info["nlp_windows"] = ctx.info.get("nlp_windows", 0) + sum(
        _windows(hi - lo, window, keep) for lo, hi in stretches)
    solved = []                                   # (lo, hi, t_lo, t_hi, the NLP's law)
    start_time = time.perf_counter()
    try:
        for lo, hi in stretches:
            t_lo = _time_at(fir, grid.s[lo]) if lo > 0 else 0.0
            t_hi = _time_at(fir, grid.s[hi]) if hi < n else fir.duration
            _, v_lo, a_lo = fir.evaluate(np.array([t_lo]))
            _, v_hi, a_hi = fir.evaluate(np.array([t_hi]))
            state = _chain(ctx, grid, mids, scale, (sd0, sdd0, u0, h0), lo, hi, window, keep,
                           (float(v_lo[0]), float(a_lo[0])) if lo > 0 else (0.0, 0.0),
                           (float(v_hi[0]), float(a_hi[0])) if hi < n else None)
            if state is None:                    # this stretch keeps its jerk-fir law
                _stretch_kept(ctx, grid, lo, "IPOPT did not converge on a window")
                continue
            solved.append((lo, hi, t_lo, t_hi, _law_from_state(grid.s[lo:hi + 1], *state)))
    finally:
        ctx.info["solver_time_s"] = ctx.info.get("solver_time_s", 0.0) + \
            time.perf_counter() - start_time
    while solved:
        law, at = _spliced(fir, solved)
        t, _, axes = sample_law(on_grid(law, ctx.period), ctx)
        bad = _over(axes, ctx)
        if bad.size == 0:
            ctx.info["nlp_share"] = ctx.info.get("nlp_share", []) + [
                sum(hi - lo for lo, hi, *_ in solved) / n]
            return law
        # the stretches near a sample over a limit (three periods each side) keep jerk-fir's
        scale_t = law.duration / on_grid(law, ctx.period).duration
        when = t[np.clip(bad, 0, t.size - 1)] * scale_t
        over = {k for k, (t0, t1) in enumerate(at)
                if np.any((when >= t0 - 3 * ctx.period) & (when <= t1 + 3 * ctx.period))}
        if not over:           # away from every stretch: the jerk-fir law alone (checked)
            break
        for k in sorted(over):
            _stretch_kept(ctx, grid, solved[k][0], "its law exceeds a limit at the servo period")
        solved = [sol for k, sol in enumerate(solved) if k not in over]
    return fir


def _stretches(pays: np.ndarray, n: int, window: int) -> list:
    """The stretches (first, end interval) around the intervals where ``pays``: a sixth of a
    window of margin each side, at least a window long, those closer than that joined."""
    at = np.flatnonzero(pays)
    if at.size == 0:
        return []
    width = max(window // 3, 1)
    margin = window // 6
    gaps = np.flatnonzero(np.diff(at) > 2 * margin + width)
    stretches = []
    for cluster in np.split(at, gaps + 1):
        lo = max(int(cluster[0]) - margin, 0)
        hi = min(int(cluster[-1]) + 1 + margin, n)
        if hi - lo < window:                     # one window (one solver for all of them)
            lo = int(np.clip((lo + hi) // 2 - window // 2, 0, n - window))
            hi = lo + window
        if stretches and lo <= stretches[-1][1] + margin:
            stretches[-1] = (stretches[-1][0], max(hi, stretches[-1][1]))
        else:
            stretches.append((lo, hi))
    return stretches


def _best(stretches: list, lost: np.ndarray, window: int, budget: int) -> list:
    """Of ``stretches`` (first, end interval), those that win the most time per window they
    cost (``lost``: what the start point takes over the bound on each interval, s) and fit in
    ``budget`` windows together, in path order."""
    keep = _kept(window)
    gain = np.array([np.sum(lost[lo:hi]) for lo, hi in stretches])
    cost = np.array([_windows(hi - lo, window, keep) for lo, hi in stretches])
    chosen, spent = [], 0
    for k in np.argsort(-gain / cost, kind="stable"):
        if spent + cost[k] <= budget:
            chosen.append(int(k))
            spent += int(cost[k])
    return [stretches[k] for k in sorted(chosen)]


def _windows(intervals: int, window: int, keep: int) -> int:
    """The windows a chain over ``intervals`` intervals solves."""
    return 1 if intervals <= window else 1 + int(np.ceil((intervals - window) / keep))


def _stretch_kept(ctx: Context, grid: AxisGrid, lo: int, why: str) -> None:
    """Count and say that the stretch from grid interval ``lo`` keeps its jerk-fir law."""
    seg = ctx.path.segment_of(np.array([grid.s[lo]]))[0]
    ctx.info["fir_stretches"] = ctx.info.get("fir_stretches", 0) + 1
    ctx.info.setdefault("warnings", []).append(
        f"line {ctx.path.line[seg]}: jerk-optimal: {why}; the jerk-fir law is used on that "
        f"stretch (every limit kept, a longer cycle)")


def _spliced(fir: SpanLaw, solved):
    """``fir`` with the NLP's laws of the stretches ``solved`` (lo, hi, t_lo, t_hi, law: fir's
    times at the stretch's ends) in their place, and each stretch's (start, end) time in it."""
    pieces, at, at_time, clock = [], [], 0.0, 0.0
    for *_, t_lo, t_hi, sol in solved:
        cut = _cut(fir, at_time, t_lo)
        clock += cut.duration
        pieces += [cut, sol]
        at.append((clock, clock + sol.duration))
        clock += sol.duration
        at_time = t_hi
    pieces.append(_cut(fir, at_time, fir.duration))
    return _joined(pieces), at


def _over(axes: np.ndarray, ctx: Context) -> np.ndarray:
    """Indices of the samples ``axes`` (rows at the servo period) where a difference exceeds
    a limit by more than the check's margin."""
    every = np.arange(axes.shape[1])
    return np.unique(_bad_samples(axes, ctx.period, ctx, every, margin=LIMIT_MARGIN))


def _chain(ctx, grid, mids, scale, guess, lo, hi, window, keep, start, end):
    """The NLP on intervals lo .. hi-1 in windows of ``window`` intervals, from the state
    ``start`` (sd, sdd) to exactly ``end`` (None: at rest); the state arrays (sd, sdd, u, h)
    over lo .. hi, or None when a window fails."""
    sd0, sdd0, u0, h0 = guess
    sd, sdd = sd0[lo:hi + 1].copy(), sdd0[lo:hi + 1].copy()
    u, h = u0[lo:hi].copy(), h0[lo:hi].copy()
    sd[0], sdd[0] = start
    a = lo
    while True:
        final = a + window >= hi
        if final:
            a = hi - window
        b = a + window
        i = a - lo
        sol = _nlp(ctx, grid, mids, scale, a, b, (sd[i], sdd[i]),
                   end if final else (sd0[b], sdd0[b]),
                   (sd0[a:b + 1], sdd0[a:b + 1], u0[a:b], h0[a:b]),
                   exact_end=final and end is not None)
        if sol is None:
            return None
        _take(sol, (sd, sdd, u, h), i, window if final else keep)
        if final:
            return sd, sdd, u, h
        a += keep


def _take(sol, state, i: int, upto: int) -> None:
    """Copy a window's solution into ``state`` (sd, sdd, u, h) from interval ``i`` on: its
    first ``upto`` intervals and their end points."""
    sd, sdd, u, h = state
    sd[i:i + upto + 1], sdd[i:i + upto + 1] = sol[0][:upto + 1], sol[1][:upto + 1]
    u[i:i + upto], h[i:i + upto] = sol[2][:upto], sol[3][:upto]


def _time_at(law: SpanLaw, s: float) -> float:
    """The time at which ``law`` reaches the path position ``s`` (bisection in its piece)."""
    s_k, _, _ = law.evaluate(law.knots)
    i = int(np.clip(np.searchsorted(s_k, s, side="right") - 1, 0, law.coeffs.shape[0] - 1))
    c = law.coeffs[i]
    lo, hi = 0.0, float(law.knots[i + 1] - law.knots[i])
    for _ in range(64):
        mid = 0.5 * (lo + hi)
        if c[0] + mid * (c[1] + mid * (c[2] + mid * c[3])) < s:
            lo = mid
        else:
            hi = mid
    return float(law.knots[i]) + 0.5 * (lo + hi)


def _cut(law: SpanLaw, t0: float, t1: float) -> SpanLaw:
    """``law`` between the times ``t0`` and ``t1``, its local time from 0 at ``t0``."""
    K, C = law.knots, law.coeffs
    if t1 <= t0:
        return SpanLaw(np.array([0.0]), np.zeros((0, 4)))
    i0 = int(np.clip(np.searchsorted(K, t0, side="right") - 1, 0, C.shape[0] - 1))
    i1 = int(np.clip(np.searchsorted(K, t1, side="left") - 1, i0, C.shape[0] - 1))
    knots = np.concatenate(([t0], K[i0 + 1:i1 + 1], [t1])) - t0
    coeffs = C[i0:i1 + 1].copy()
    tau = t0 - K[i0]                        # the first piece re-expanded about t0
    c0, c1, c2, c3 = coeffs[0]
    coeffs[0] = (c0 + tau * (c1 + tau * (c2 + tau * c3)), c1 + tau * (2 * c2 + 3 * tau * c3),
                 c2 + 3 * tau * c3, c3)
    return SpanLaw(knots, coeffs)


def _joined(pieces) -> SpanLaw:
    """Span laws one after the other in time."""
    knots, coeffs, clock = [np.array([0.0])], [], 0.0
    for p in pieces:
        if p.coeffs.shape[0] == 0:
            continue
        knots.append(clock + p.knots[1:])
        coeffs.append(p.coeffs)
        clock += p.duration
    return SpanLaw(np.concatenate(knots), np.vstack(coeffs))


def _solve_locally(ctx, grid, mids, scale, law, added, window):
    """Re-solve only the windows around the points ``added`` by a refinement, each between
    the states the previous solution ``law`` has at its ends (so the rest of the span, and
    its cost, stay as they were). None when a window cannot be solved that way."""
    sd, sdd, u, h = _state_on_grid(law, grid.s)
    n = grid.s.size - 1
    at = np.unique(np.clip(np.searchsorted(grid.s, added) - 1, 0, n - 1))
    # clusters of refined intervals closer than a third of a window go into one window
    gaps = np.flatnonzero(np.diff(at) > window // 3)
    bounds = np.split(at, gaps + 1)
    keep = _kept(window)
    start_time = time.perf_counter()
    try:
        for cluster in bounds:
            lo, hi = int(cluster[0]), int(cluster[-1]) + 1
            if hi - lo <= window * 2 // 3:  # one window, the refined stretch in its middle
                first = int(np.clip((lo + hi) // 2 - window // 2, 0, n - window))
                last = first
            else:                            # a chain of windows over a longer stretch
                first = max(lo - window // 6, 0)
                last = min(max(hi + window // 6, first + window), n) - window
            a = first
            while True:
                a = min(a, last)
                b = a + window
                final = a == last
                guess = (sd[a:b + 1], sdd[a:b + 1], u[a:b], h[a:b])
                end = None if b == n else (sd[b], sdd[b])
                sol = _nlp(ctx, grid, mids, scale, a, b, (sd[a], sdd[a]), end, guess,
                           exact_end=final)
                if sol is None:
                    return None
                _take(sol, (sd, sdd, u, h), a, window if final else keep)
                if final:
                    break
                a += keep
    finally:
        ctx.info["solver_time_s"] = ctx.info.get("solver_time_s", 0.0) + \
            time.perf_counter() - start_time
    return _law_from_state(grid.s, sd, sdd, u, h)


def _kept(window: int) -> int:
    """Intervals of a window kept before the next one starts."""
    return max(window - int(round(window * _OVERLAP)), 1)


def _state_on_grid(law: SpanLaw, s: np.ndarray):
    """The path velocity and acceleration of ``law`` at the points ``s``, the time steps
    between them and the constant jerk of each step (exact where ``s`` are its knots)."""
    t = law.knots
    s_t, _, _ = law.evaluate(t)
    ti = np.interp(s, s_t, t)
    _, sd, sdd = law.evaluate(ti)
    sd, sdd = np.maximum(sd, 0.0), sdd.copy()
    sd[0] = sd[-1] = 0.0
    sdd[0] = sdd[-1] = 0.0
    h = np.maximum(np.diff(ti), 1e-6)
    return sd, sdd, np.diff(sdd) / h, h


def _law_from_state(s, sd, sdd, u, h) -> SpanLaw:
    coeffs = np.column_stack([s[:-1], sd[:-1], sdd[:-1] / 2, u / 6])
    return SpanLaw(np.concatenate(([0.0], np.cumsum(h))), coeffs)


def _with_left(grid: AxisGrid, ctx: Context, span: Span) -> AxisGrid:
    """``grid`` with ``left``: the first three derivatives by s at each point from the
    segment of the interval before it (where a join lies on a point, the jerk before it is
    the earlier segment's)."""
    back = np.concatenate(([0.0], 0.5 * np.diff(grid.s)))
    left = axis_grid(ctx.path, span, ctx.sampler, grid.s, before=back)
    return replace(grid, left=(left.q1, left.q2, left.q3))


def _refine(s, s_k, axes, ctx):
    bad = []
    for order, lim in ((1, ctx.v), (2, ctx.a), (3, ctx.j)):
        d = np.abs(np.diff(axes, n=order, axis=0)) / ctx.period ** order
        bad.append(np.flatnonzero(np.any(d > lim * 1.005, axis=1)) + order // 2)
    where = s_k[np.clip(np.concatenate(bad), 0, s_k.size - 1)]
    idx = np.clip(np.searchsorted(s, where) - 1, 0, s.size - 2)
    near = np.unique(np.clip(idx[:, None] + np.arange(-2, 3)[None, :], 0, s.size - 2))
    return np.unique(np.concatenate([s, 0.5 * (s[near] + s[near + 1])]))


def _padded(s: np.ndarray, window: int) -> np.ndarray:
    """``s`` with its longest intervals halved until the interval count is a size the solver
    cache already holds (``window`` / 2^k, or any count above ``window``): building an IPOPT
    solver costs about as much as solving it, and the windows of a long span all share one."""
    n = s.size - 1
    if n >= window:
        return s
    size = window
    while size // 2 >= max(n, 16):
        size //= 2
    add = size - n
    while add > 0:
        widest = np.argsort(-np.diff(s), kind="stable")[:min(add, s.size - 1)]
        s = np.unique(np.concatenate([s, 0.5 * (s[widest] + s[widest + 1])]))
        add = size - (s.size - 1)
    return s


def _fir_law(ctx: Context, span: Span) -> tuple[SpanLaw, list]:
    """The span's ``jerk-fir`` law (TOPP-RA, a moving average, local slowing; every axis's v,
    a and j kept at the servo period) and its warnings: the law of the stretches where the NLP
    does not pay, and of the span where the NLP cannot do better (IPOPT fails, or its law is
    slower or over a limit)."""
    from .jerk_fir import _solve_span as fir_solve

    local = replace(ctx, options={"grid_dt": _FIR_GRID_DT}, info={"warnings": []},
                    method="jerk-fir")
    return fir_solve(local, span), local.info["warnings"]


def _warm_start(ctx: Context, grid: AxisGrid, mids: AxisGrid, scale):
    """Jerk-limited start point: TOPP-RA under the speed each axis's jerk allows where the
    path's third derivative alone asks for it (``|q'''| sd^3 <= j``), then a moving average
    over 2 a / j. Without that bound the start point runs a rotary axis through a blend at a
    speed its jerk cannot reach: the windows after it start infeasible."""
    j_lim = ctx.j * scale[2] * _TIGHT
    q3 = np.maximum(np.abs(grid.q3), np.abs(grid.left[2]) if grid.left is not None else 0.0)
    q3[:-1] = np.maximum(q3[:-1], np.abs(mids.q3))
    q3[1:] = np.maximum(q3[1:], np.abs(mids.q3))
    with np.errstate(divide="ignore"):
        jerk_speed = np.min(np.cbrt(j_lim[None, :] / q3), axis=1, initial=np.inf)
    capped = replace(grid, sdot_max=np.minimum(grid.sdot_max, jerk_speed))
    sd = toppra_velocity(capped, ctx.v * scale[0] * _TIGHT, ctx.a * scale[1] * _TIGHT)
    law = velocity_law(grid.s, sd)
    check_duration(law.duration, ctx)
    moving = np.flatnonzero(np.abs(grid.q1).max(axis=0) > 0)
    tau = float(np.max(2 * ctx.a[moving] / ctx.j[moving])) if moving.size else ctx.period
    smooth = moving_average_law(law, ctx.period, tau)
    # the smoothed law's time, velocity and acceleration at the grid points (measured on the
    # X-C circle: IPOPT from here ends at 22.45 s, from the jerk-fir law at 22.83 s)
    return _state_on_grid(smooth, grid.s)



def _solve_grid(ctx: Context, grid: AxisGrid, mids: AxisGrid, scale) -> SpanLaw | None:
    """The NLP over the whole span in windows from :func:`_warm_start`; None when IPOPT fails
    on a window."""
    sd0, sdd0, u0, h0 = _warm_start(ctx, grid, mids, scale)
    n = grid.s.size - 1
    window = int(ctx.options.get("window", 200))
    keep = _kept(window)
    sd, sdd, u, h = sd0.copy(), sdd0.copy(), u0.copy(), h0.copy()
    start = 0
    solver_time = 0.0
    while start < n:
        if n - start <= window:  # the last window: a full one (one solver for every window),
            start = max(n - window, 0)  # from a state already solved
        stop = min(start + window, n)
        last = stop == n
        t0 = time.perf_counter()
        guess = (sd0[start:stop + 1], sdd0[start:stop + 1], u0[start:stop], h0[start:stop])
        sol = _nlp(ctx, grid, mids, scale, start, stop, (sd[start], sdd[start]),
                   None if last else (sd0[stop], sdd0[stop]), guess)
        if sol is None and not last:  # the start point's state out of reach: stop there
            sol = _nlp(ctx, grid, mids, scale, start, stop, (sd[start], sdd[start]), None, guess)
        solver_time += time.perf_counter() - t0
        if sol is None:
            ctx.info["solver_time_s"] = ctx.info.get("solver_time_s", 0.0) + solver_time
            return None
        upto = stop if last else start + keep
        _take(sol, (sd, sdd, u, h), start, upto - start)
        start = upto
    ctx.info["solver_time_s"] = ctx.info.get("solver_time_s", 0.0) + solver_time
    return _law_from_state(grid.s, sd, sdd, u, h)


def _nlp(ctx, grid, mids, scale, a, b, start_state, end_state, guess, exact_end=False):
    """Minimum time over grid intervals a .. b-1 (see the module docstring); ``end_state``
    None ends at rest, else bounds the end (or fixes it, ``exact_end``)."""
    n = b - a
    pts = slice(a, b + 1)
    active = np.flatnonzero(np.abs(grid.q1[pts]).max(axis=0) + np.abs(grid.q2[pts]).max(axis=0)
                            + np.abs(grid.q3[pts]).max(axis=0) > 0)
    v_ref = max(float(np.max(guess[0])), 1e-3)
    t_ref = max(float(np.mean(guess[3])), 1e-4)
    solver, n_g = _solver(n, active.size, int(ctx.options.get("max_iter", 400)))
    lims = np.concatenate([ctx.v[active], ctx.a[active], ctx.j[active]]) * \
        scale[:, active].ravel() * _TIGHT
    # at the grid points the axis velocity limits are bounds on sd (not constraints)
    with np.errstate(divide="ignore"):
        v_axes = np.min(lims[None, :active.size] / np.abs(grid.q1[pts][:, active]), axis=1,
                        initial=np.inf)
    sdmax = np.minimum(grid.sdot_max[pts], 1e12) / v_ref
    sdmax_pts = np.minimum(sdmax, v_axes / v_ref)
    ints = slice(a, b)
    params = np.concatenate([np.diff(grid.s[a:b + 1]), grid.q1[pts][:, active].T.ravel(),
                             grid.q2[pts][:, active].T.ravel(), grid.q3[pts][:, active].T.ravel(),
                             *(d[a + 1:b + 1][:, active].T.ravel() for d in grid.left),
                             mids.q1[ints][:, active].T.ravel(), mids.q2[ints][:, active].T.ravel(),
                             mids.q3[ints][:, active].T.ravel(),
                             lims, np.minimum(sdmax[:-1], sdmax[1:]), [v_ref, t_ref]])
    lbx = np.concatenate([np.zeros(n + 1), np.full(n + 1, -np.inf), np.full(n, -np.inf),
                          np.full(n, 1e-6 / t_ref)])
    ubx = np.concatenate([sdmax_pts, np.full(n + 1, np.inf), np.full(n, np.inf),
                          np.full(n, np.inf)])
    lbx[0] = ubx[0] = start_state[0] / v_ref
    lbx[n + 1] = ubx[n + 1] = start_state[1] * t_ref / v_ref
    if end_state is None:      # the end of the span (or a stop): at rest
        lbx[n] = ubx[n] = 0.0
        lbx[2 * n + 1] = ubx[2 * n + 1] = 0.0
    elif exact_end:            # a window inside a solved span: its end state as it was
        lbx[n] = ubx[n] = end_state[0] / v_ref
        lbx[2 * n + 1] = ubx[2 * n + 1] = end_state[1] * t_ref / v_ref
    else:                      # a window's end: no faster than the start point, accelerating
        ubx[n] = min(ubx[n], end_state[0] / v_ref)  # toward it at most as hard as it does
        lo, hi = sorted((0.0, end_state[1] * t_ref / v_ref))
        lbx[2 * n + 1], ubx[2 * n + 1] = lo, hi
    xg = np.concatenate([guess[0] / v_ref, guess[1] * t_ref / v_ref,
                         guess[2] * t_ref ** 2 / v_ref, guess[3] / t_ref])
    xg = np.clip(xg, lbx, ubx)
    lbg, ubg = n_g
    res = solver(x0=xg, p=params, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    status = solver.stats().get("return_status", "")
    if status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
        return None
    sol = np.asarray(res["x"]).ravel()
    return (sol[:n + 1] * v_ref, sol[n + 1:2 * n + 2] * v_ref / t_ref,
            sol[2 * n + 2:3 * n + 2] * v_ref / t_ref ** 2, sol[3 * n + 2:] * t_ref)


_SOLVERS: dict = {}


def _solver(n: int, m: int, max_iter: int):
    """The IPOPT solver for ``n`` intervals and ``m`` moving axes, built once and reused
    (the path, its derivatives and the limits are parameters), with its constraint bounds."""
    key = (n, m, max_iter)
    if key in _SOLVERS:
        return _SOLVERS[key]
    import casadi as ca

    x = ca.SX.sym("x", n + 1)
    y = ca.SX.sym("y", n + 1)
    z = ca.SX.sym("z", n)
    w = ca.SX.sym("w", n)
    p = ca.SX.sym("p", n + 3 * m * (n + 1) + 6 * m * n + 3 * m + n + 2)
    ds = p[:n]
    at = n
    q1 = ca.reshape(p[at:at + m * (n + 1)], n + 1, m)
    at += m * (n + 1)
    q2 = ca.reshape(p[at:at + m * (n + 1)], n + 1, m)
    at += m * (n + 1)
    q3 = ca.reshape(p[at:at + m * (n + 1)], n + 1, m)
    at += m * (n + 1)
    left = []                                       # from the left at points 1 .. n
    for _ in range(3):
        left.append(ca.reshape(p[at:at + m * n], n, m))
        at += m * n
    m1 = ca.reshape(p[at:at + m * n], n, m)        # path derivatives mid-interval
    at += m * n
    m2 = ca.reshape(p[at:at + m * n], n, m)
    at += m * n
    m3 = ca.reshape(p[at:at + m * n], n, m)
    at += m * n
    lim = p[at:at + 3 * m]
    mid_max = p[at + 3 * m:at + 3 * m + n]
    v_ref, t_ref = p[-2], p[-1]
    # scaled unknowns: sd = v_ref x, sdd = v_ref / t_ref y, u = v_ref / t_ref^2 z, h = t_ref w
    sd, sdd = v_ref * x, v_ref / t_ref * y
    u, h = v_ref / t_ref ** 2 * z, t_ref * w
    g, lbg, ubg = [], [], []

    def add(expr, lo, hi):
        g.append(expr)
        lbg.append(np.full(expr.shape[0], lo, dtype=float))
        ubg.append(np.full(expr.shape[0], hi, dtype=float))

    i0, i1 = slice(0, n), slice(1, n + 1)
    add((sd[i0] * h + sdd[i0] * h ** 2 / 2 + u * h ** 3 / 6 - ds) / ds, 0.0, 0.0)
    add((sd[i0] + sdd[i0] * h + u * h ** 2 / 2 - sd[i1]) / v_ref, 0.0, 0.0)
    add((sdd[i0] + u * h - sdd[i1]) * (t_ref / v_ref), 0.0, 0.0)
    # inside each interval the speed is quadratic in time; its middle Bernstein coefficient
    # (the end speeds are bounded already) not negative keeps it from ever reversing,
    add((sd[i0] + sdd[i0] * h / 2) / v_ref, 0.0, np.inf)
    for f in (0.25, 0.5, 0.75):  # and at three inner points it stays under the feed
        inner = (sd[i0] + sdd[i0] * f * h + u * (f * h) ** 2 / 2) / v_ref
        add(inner - mid_max, -np.inf, 0.0)
    sd_m = sd[i0] + sdd[i0] * h / 2 + u * h ** 2 / 8                 # state mid-interval
    sdd_m = sdd[i0] + u * h / 2
    for k in range(m):
        v_lim, a_lim, j_lim = lim[k], lim[m + k], lim[2 * m + k]
        add((q1[:, k] * sdd + q2[:, k] * sd ** 2) / a_lim, -1.0, 1.0)
        common = 3 * q2[:, k] * sd * sdd + q3[:, k] * sd ** 3
        add((q1[:n, k] * u + common[:n]) / j_lim, -1.0, 1.0)   # jerk after each point
        before = left[0][:, k] * u + 3 * left[1][:, k] * sd[i1] * sdd[i1] + \
            left[2][:, k] * sd[i1] ** 3
        add(before / j_lim, -1.0, 1.0)   # and before it (the earlier segment's derivatives)
        # and in the middle of each interval, where the path has moved on
        add(m1[:, k] * sd_m / v_lim, -1.0, 1.0)
        add((m1[:, k] * sdd_m + m2[:, k] * sd_m ** 2) / a_lim, -1.0, 1.0)
        add((m1[:, k] * u + 3 * m2[:, k] * sd_m * sdd_m + m3[:, k] * sd_m ** 3) / j_lim,
            -1.0, 1.0)
    nlp = {"x": ca.vertcat(x, y, z, w), "p": p, "f": ca.sum1(w), "g": ca.vertcat(*g)}
    opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes",
            "ipopt.max_iter": max_iter, "ipopt.tol": _TOL[0],
            "ipopt.acceptable_tol": _TOL[1], "ipopt.acceptable_iter": _TOL[2],
            # the start point is feasible and close: begin with a small barrier there (measured
            # on CAM polylines: about 30 % fewer iterations than adaptive mu from scratch)
            "ipopt.mu_strategy": "monotone", "ipopt.mu_init": 1e-3,
            "ipopt.warm_start_init_point": "yes",
            # MUMPS ordered by AMD rather than its automatic choice: the X-C circle's 96 spans
            # solved in 70 % of the time, each to the same objective (1e-14 relative)
            "ipopt.mumps_pivot_order": 0}
    solver = ca.nlpsol("jerk_optimal", "ipopt", nlp, opts)
    if len(_SOLVERS) > 16:
        _SOLVERS.clear()
    _SOLVERS[key] = (solver, (np.concatenate(lbg), np.concatenate(ubg)))
    return _SOLVERS[key]
