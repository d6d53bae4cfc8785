"""Time-optimal under the velocity and acceleration limits of every machine axis (TOPP-RA).

TOPP-RA gets the machine-axis path of each span, q(s) with q'(s) and q''(s) at the grid points
(:mod:`trajgen.retime.geometry`), the axis velocity limits and the programmed feed as one bound
on s_dot^2 per grid point, and the axis acceleration limits. Its answer is a path velocity at
each grid point with constant path acceleration between them. The reachability passes are
solved in closed form (:mod:`trajgen.retime.reach`: the same answer as the toppra library's
LP per grid point, about 25 times faster, and never "no parameterization": rest is always
reachable).

TOPP-RA only enforces the limits at its grid points, so a coarse grid overshoots between them:
the grid is first chosen from the feed (a point about every 2 ms of motion), then the result
is sampled at the servo period (two phases), and every grid interval near a sample that
exceeds a velocity or acceleration limit by more than 1 % is split in two, until none does
(at most 12 rounds; then the limits are tightened by the overshoot and the span solved again).
Jerk is not limited by this method (its acceleration switches are steps).
"""

from __future__ import annotations

import numpy as np

from ..errors import RetimeError
from .core import (Context, SpanLaw, check_limits, on_grid, run_method, sample_law,
                   slowed_within)
from .geometry import AxisGrid, cleaned, grid_for, merged, raw_axis_grid
from .reach import reach_velocity
from .spans import Span

__all__ = ["retime_toppra", "toppra_span", "toppra_velocity"]

_ROUNDS = 12
#: grid points from which a refinement computes the axis derivatives of its new points only
#: on any machine (a 5-axis table unwraps C along the points given, so its last digits may
#: differ): above every shipped toolpath's grid (at most 60,161 points), like jerk-fir's
#: windowed rounds. With a kinematics that maps each point alone (``pointwise``: XYZ, XYC) the
#: rows of the other points are the same numbers, so there it is done on every grid (bit for
#: bit the same law; stellabee1.ngc on vmc_xyc: 12 refinements a span)
_LOCAL_MIN = 64_000


def retime_toppra(path, machine, period: float, **options):
    """Time law: TOPP-RA on every span, Ruckig rapids; see the module docstring."""
    return run_method(path, machine, period, "toppra", _solve_span, **options)


def _solve_span(ctx: Context, span: Span) -> SpanLaw:
    s = grid_for(ctx.path, span, ctx.machine, dt=ctx.options.get("grid_dt", 0.002),
                 drop_stubs=True)
    law, _ = toppra_span(ctx, span, s)
    return law


def toppra_span(ctx: Context, span: Span, s: np.ndarray, scale: float = 1.0):
    """TOPP-RA on ``span`` from the grid ``s``, refined until the sampled command is within
    the velocity and acceleration limits. Returns ``(SpanLaw, AxisGrid)``."""
    tighten = np.ones(ctx.v.size)
    raw = None
    in_parts = ctx.machine.kinematics.pointwise
    for _ in range(_ROUNDS + 4):
        if raw is None or (raw[0].s.size < _LOCAL_MIN and not in_parts):
            raw = raw_axis_grid(ctx.path, span, ctx.sampler, s)
        elif raw[0].s.size != s.size:    # refined: the new points' rows only, merged
            fresh = s[~np.isin(s, raw[0].s)]
            raw = merged(raw, raw_axis_grid(ctx.path, span, ctx.sampler, fresh))
        grid = cleaned(raw)
        sd = toppra_velocity(grid, ctx.v * tighten * scale, ctx.a * tighten * scale ** 2)
        law = velocity_law(s, sd)
        worst, where = _violations(ctx, law)
        if worst is None:
            ctx.info.setdefault("grid_points", 0)
            ctx.info["grid_points"] += s.size
            return law, grid
        ratio, axis = worst[0], worst[1]
        if where is not None and s.size < 400_000 and _ < _ROUNDS:
            s = _refine(s, where)
        else:
            tighten[axis] /= ratio
    # refinement and tightening could not: the same law slowed uniformly until it keeps them
    return slowed_within(ctx, law, worst, orders=(1, 2), line=ctx.path.line[span.first]), grid


def toppra_velocity(grid: AxisGrid, v: np.ndarray, a: np.ndarray,
                    scale_points: np.ndarray | None = None) -> np.ndarray:
    """Path velocity s_dot at the grid points, from rest to rest.

    Axes with an infinite limit are not constrained; ``scale_points`` (N,) >= 1 tightens the
    limits at single grid points (velocity and acceleration limits divided by its square)."""
    L = float(grid.s[-1] - grid.s[0])
    k = 1.0 if scale_points is None else np.asarray(scale_points)[:, None] ** 2
    q1, q2 = grid.q1 * k, grid.q2 * k
    with np.errstate(divide="ignore"):
        xmax = np.min((v[None, :] / np.abs(q1)) ** 2, axis=1, initial=np.inf)
    xmax = np.minimum(xmax, grid.sdot_max ** 2)
    # axes that do not move on this span, or are not limited, bound nothing
    moving = np.flatnonzero(((np.abs(q1) + np.abs(q2)).max(axis=0) > 0) & np.isfinite(a))
    # grid points closer than rounding collapse to one; the velocity of a dropped point is
    # its neighbour's
    keep = np.concatenate(([True], np.diff(grid.s) > 1e-12 * max(L, 1.0)))
    if not keep[-1]:                 # the end repeats an earlier point: keep the end instead
        keep[np.flatnonzero(keep)[-1]] = False
        keep[-1] = True
    x = reach_velocity(grid.s[keep], q1[keep][:, moving], q2[keep][:, moving], xmax[keep],
                       a[moving])
    if np.any(~np.isfinite(x)):
        raise RetimeError("TOPP-RA found no parameterization of the span")
    sd = np.sqrt(np.maximum(x, 0.0))
    sd = sd[np.cumsum(keep) - 1]               # back on every grid point
    sd[0] = sd[-1] = 0.0
    return sd


def velocity_law(s: np.ndarray, sd: np.ndarray) -> SpanLaw:
    """s(t) with constant path acceleration between grid points (TOPP-RA's parametrisation)."""
    ds = np.diff(s)
    denom = sd[:-1] + sd[1:]
    dt = np.where(denom > 0, 2 * ds / np.maximum(denom, 1e-300), 0.0)
    acc = np.where(dt > 0, (sd[1:] - sd[:-1]) / np.maximum(dt, 1e-300), 0.0)
    coeffs = np.zeros((ds.size, 4))
    coeffs[:, 0] = s[:-1]
    coeffs[:, 1] = sd[:-1]
    coeffs[:, 2] = acc / 2
    return SpanLaw(np.concatenate(([0.0], np.cumsum(dt))), coeffs)


def _violations(ctx: Context, law: SpanLaw):
    """Worst violation of v or a at the servo period, and the s values where limits fail.

    The law is checked as it will be sampled: stretched to whole periods, from phase 0."""
    worst_all, where = None, []
    for phase in (0.0,):
        t, s, axes = sample_law(on_grid(law, ctx.period), ctx, phase)
        worst = check_limits(axes, ctx.period, ctx.v, ctx.a, ctx.j, orders=(1, 2))
        if worst is None:
            continue
        if worst_all is None or worst[0] > worst_all[0]:
            worst_all = worst
        for order, lim in ((1, ctx.v), (2, ctx.a)):
            d = np.abs(np.diff(axes, n=order, axis=0)) / ctx.period ** order
            bad = np.flatnonzero(np.any(d > lim * 1.005, axis=1))
            where.append(s[np.clip(bad + order // 2, 0, s.size - 1)])
    if worst_all is None:
        return None, None
    return worst_all, (np.concatenate(where) if where else None)


def _refine(s: np.ndarray, where: np.ndarray) -> np.ndarray:
    """Split the grid intervals around ``where`` (and their two neighbours on each side)."""
    idx = np.clip(np.searchsorted(s, where) - 1, 0, s.size - 2)
    near = np.unique(np.clip(idx[:, None] + np.arange(-2, 3)[None, :], 0, s.size - 2))
    mids = 0.5 * (s[near] + s[near + 1])
    return np.unique(np.concatenate([s, mids]))
