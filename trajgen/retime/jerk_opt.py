"""Minimum time under the velocity, acceleration and jerk limits of every machine axis and the
programmed feed: a CasADi NLP solved by IPOPT on each span.

Variables on the span's s grid: the path velocity ``sd_i`` and acceleration ``sdd_i`` at the
grid points, a constant path jerk ``u_i`` and the duration ``h_i`` of each interval (time
steps as variables keep the problem finite at rest, where ``2 ds / (sqrt(b_i) + sqrt(b_i+1))``
is not). Each interval is integrated exactly::

    s_i+1  = s_i + sd_i h + sdd_i h^2 / 2 + u_i h^3 / 6
    sd_i+1 = sd_i + sdd_i h + u_i h^2 / 2
    sdd_i+1 = sdd_i + u_i h

and every axis is kept inside its limits at the grid points, with the path derivatives of
:mod:`trajgen.retime.geometry`::

    |q' sd| <= v,   |q' sdd + q'' sd^2| <= a,   |q' u + 3 q'' sd sdd + q''' sd^3| <= j

(the jerk for the interval before and after each point), ``0 <= sd <= feed`` (also at a
quarter, half and three quarters of each interval), from rest to rest. The objective is the total time.

The start point is the TOPP-RA solution made jerk-limited by a moving average of its path
position over ``2 a / j`` (the slowest axis's), from which each interval's state follows.
Long spans are solved in windows of ``window`` intervals that overlap by a third: each window
starts from the state the previous one reached and ends no faster than the start point (at rest
when that cannot be reached), and only its first two thirds are kept, so the cost grows
linearly with the program and the problem in memory stays the same size. The result is sampled at the servo period and checked; grid
intervals near a sample over a limit by more than 1 % are split and the span solved again.
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import LimitError
from .core import Context, SpanLaw, check_limits, on_grid, run_method, sample_law
from .geometry import AxisGrid, axis_grid, grid_for
from .sato import moving_average_law
from .spans import Span
from .toppra_ import toppra_velocity, velocity_law

__all__ = ["retime_jerk_optimal"]

_ROUNDS = 6
_TIGHT = 0.985        # solve a hair inside the limits: the check allows 1 % over


def retime_jerk_optimal(path, machine, period: float, **options):
    """Time law: jerk-limited minimum time (CasADi + IPOPT); see the module docstring."""
    return run_method(path, machine, period, "jerk-optimal", _solve_span, **options)


def _solve_span(ctx: Context, span: Span) -> SpanLaw:
    dt = ctx.options.get("grid_dt", 0.01)
    s = grid_for(ctx.path, span, ctx.machine, dt=dt)
    scale = np.ones(ctx.v.size)
    for rounds in range(_ROUNDS + 3):
        grid = axis_grid(ctx.path, span, ctx.sampler, s)
        law = _solve_grid(ctx, grid, scale)
        t, s_k, axes = sample_law(on_grid(law, ctx.period), ctx.sampler, ctx.period)
        worst = check_limits(axes, ctx.period, ctx.v, ctx.a, ctx.j)
        if worst is None:
            ctx.info["grid_points"] = ctx.info.get("grid_points", 0) + s.size
            return law
        if rounds < _ROUNDS and s.size < 200_000:
            s = _refine(s, s_k, axes, ctx)
        else:
            scale[worst[1]] /= worst[0] ** (1 / 3)
    ratio, axis, sample, order, value, limit = worst
    raise LimitError(ctx.machine.axis_names[axis], sample, {1: "velocity", 2: "acceleration",
                                                            3: "jerk"}[order], value, limit,
                     "", "the jerk-limited solution still exceeds it on this span")


def _refine(s, s_k, axes, ctx):
    bad = []
    for order, lim in ((1, ctx.v), (2, ctx.a), (3, ctx.j)):
        d = np.abs(np.diff(axes, n=order, axis=0)) / ctx.period ** order
        bad.append(np.flatnonzero(np.any(d > lim * 1.005, axis=1)) + order // 2)
    where = s_k[np.clip(np.concatenate(bad), 0, s_k.size - 1)]
    idx = np.clip(np.searchsorted(s, where) - 1, 0, s.size - 2)
    near = np.unique(np.clip(idx[:, None] + np.arange(-2, 3)[None, :], 0, s.size - 2))
    return np.unique(np.concatenate([s, 0.5 * (s[near] + s[near + 1])]))


def _warm_start(ctx: Context, grid: AxisGrid, scale):
    """Jerk-limited start point: TOPP-RA, then a moving average over 2 a / j."""
    sd = toppra_velocity(grid, ctx.v * scale * _TIGHT, ctx.a * scale * _TIGHT)
    law = velocity_law(grid.s, sd)
    moving = np.flatnonzero(np.abs(grid.q1).max(axis=0) > 0)
    tau = float(np.max(2 * ctx.a[moving] / ctx.j[moving])) if moving.size else ctx.period
    smooth = moving_average_law(law, ctx.period, tau)
    # the smoothed law's time, velocity and acceleration at the grid points
    t = smooth.knots
    s_t, sd_t, sdd_t = smooth.evaluate(t)
    ti = np.interp(grid.s, s_t, t)
    _, sd_i, sdd_i = smooth.evaluate(ti)
    sd_i[0] = sd_i[-1] = 0.0
    sdd_i[0] = sdd_i[-1] = 0.0
    h = np.maximum(np.diff(ti), 1e-6)
    u = np.diff(sdd_i) / h
    return (np.maximum(sd_i, 0.0), sdd_i, u, h), smooth


def _solve_grid(ctx: Context, grid: AxisGrid, scale) -> SpanLaw:
    (sd0, sdd0, u0, h0), warm = _warm_start(ctx, grid, scale)
    n = grid.s.size - 1
    window = int(ctx.options.get("window", 600))
    keep = max(window * 2 // 3, 1)
    sd, sdd, u, h = sd0.copy(), sdd0.copy(), u0.copy(), h0.copy()
    start = 0
    solver_time = 0.0
    while start < n:
        stop = min(start + window, n)
        last = stop == n
        t0 = time.perf_counter()
        guess = (sd0[start:stop + 1], sdd0[start:stop + 1], u0[start:stop], h0[start:stop])
        sol = _nlp(ctx, grid, scale, start, stop, (sd[start], sdd[start]),
                   None if last else (sd0[stop], sdd0[stop]), guess)
        if sol is None and not last:  # the start point's state out of reach: stop there
            sol = _nlp(ctx, grid, scale, start, stop, (sd[start], sdd[start]), None, guess)
        solver_time += time.perf_counter() - t0
        if sol is None:  # IPOPT failed on a window: the jerk-limited start point for the span
            ctx.info.setdefault("warnings", []).append(
                "IPOPT did not converge on a span; its jerk-limited TOPP-RA start point is used")
            ctx.info["solver_time_s"] = ctx.info.get("solver_time_s", 0.0) + solver_time
            return warm
        upto = stop if last else start + keep
        k = upto - start
        sd[start:upto + 1] = sol[0][:k + 1]
        sdd[start:upto + 1] = sol[1][:k + 1]
        u[start:upto] = sol[2][:k]
        h[start:upto] = sol[3][:k]
        start = upto
    ctx.info["solver_time_s"] = ctx.info.get("solver_time_s", 0.0) + solver_time
    coeffs = np.column_stack([grid.s[:-1], sd[:-1], sdd[:-1] / 2, u / 6])
    return SpanLaw(np.concatenate(([0.0], np.cumsum(h))), coeffs)


def _nlp(ctx, grid, scale, a, b, start_state, end_state, guess):
    """Minimum time over grid intervals a .. b-1 (see the module docstring)."""
    n = b - a
    pts = slice(a, b + 1)
    active = np.flatnonzero(np.abs(grid.q1[pts]).max(axis=0) + np.abs(grid.q2[pts]).max(axis=0)
                            + np.abs(grid.q3[pts]).max(axis=0) > 0)
    v_ref = max(float(np.max(guess[0])), 1e-3)
    t_ref = max(float(np.mean(guess[3])), 1e-4)
    solver, n_g = _solver(n, active.size, int(ctx.options.get("max_iter", 400)))
    lims = np.concatenate([ctx.v[active], ctx.a[active], ctx.j[active]]) * \
        np.concatenate([scale[active]] * 3) * _TIGHT
    sdmax = np.minimum(grid.sdot_max[pts], 1e12) / v_ref
    params = np.concatenate([np.diff(grid.s[a:b + 1]), grid.q1[pts][:, active].T.ravel(),
                             grid.q2[pts][:, active].T.ravel(), grid.q3[pts][:, active].T.ravel(),
                             lims, np.minimum(sdmax[:-1], sdmax[1:]), [v_ref, t_ref]])
    lbx = np.concatenate([np.zeros(n + 1), np.full(n + 1, -np.inf), np.full(n, -np.inf),
                          np.full(n, 1e-6 / t_ref)])
    ubx = np.concatenate([sdmax, np.full(n + 1, np.inf), np.full(n, np.inf),
                          np.full(n, np.inf)])
    lbx[0] = ubx[0] = start_state[0] / v_ref
    lbx[n + 1] = ubx[n + 1] = start_state[1] * t_ref / v_ref
    if end_state is None:      # the end of the span (or a stop): at rest
        lbx[n] = ubx[n] = 0.0
        lbx[2 * n + 1] = ubx[2 * n + 1] = 0.0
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
    p = ca.SX.sym("p", n + 3 * m * (n + 1) + 3 * m + n + 2)
    ds = p[:n]
    q1 = ca.reshape(p[n:n + m * (n + 1)], n + 1, m)
    q2 = ca.reshape(p[n + m * (n + 1):n + 2 * m * (n + 1)], n + 1, m)
    q3 = ca.reshape(p[n + 2 * m * (n + 1):n + 3 * m * (n + 1)], n + 1, m)
    lim = p[n + 3 * m * (n + 1):n + 3 * m * (n + 1) + 3 * m]
    mid_max = p[n + 3 * m * (n + 1) + 3 * m:n + 3 * m * (n + 1) + 3 * m + n]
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
    for f in (0.25, 0.5, 0.75):  # inside each interval the speed is quadratic in time:
        inner = (sd[i0] + sdd[i0] * f * h + u * (f * h) ** 2 / 2) / v_ref
        add(inner, 0.0, np.inf)                   # never reversing,
        add(inner - mid_max, -np.inf, 0.0)        # never over the feed
    for k in range(m):
        v_lim, a_lim, j_lim = lim[k], lim[m + k], lim[2 * m + k]
        add(q1[:, k] * sd / v_lim, -1.0, 1.0)
        add((q1[:, k] * sdd + q2[:, k] * sd ** 2) / a_lim, -1.0, 1.0)
        common = 3 * q2[:, k] * sd * sdd + q3[:, k] * sd ** 3
        add((q1[:n, k] * u + common[:n]) / j_lim, -1.0, 1.0)   # jerk after each point
        add((q1[1:, k] * u + common[1:]) / j_lim, -1.0, 1.0)   # and before it
    nlp = {"x": ca.vertcat(x, y, z, w), "p": p, "f": ca.sum1(w), "g": ca.vertcat(*g)}
    opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes",
            "ipopt.max_iter": max_iter, "ipopt.tol": 1e-7, "ipopt.mu_strategy": "adaptive",
            "ipopt.acceptable_tol": 1e-5, "ipopt.acceptable_iter": 5}
    solver = ca.nlpsol("jerk_optimal", "ipopt", nlp, opts)
    if len(_SOLVERS) > 16:
        _SOLVERS.clear()
    _SOLVERS[key] = (solver, (np.concatenate(lbg), np.concatenate(ubg)))
    return _SOLVERS[key]
