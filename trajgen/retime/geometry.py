"""The machine-axis path of a span on an s grid: q(s) and its derivatives by s.

The retimers see the path as the machine axes (through the inverse kinematics), because the
limits are the machine's: ``q'(s)``, ``q''(s)``, ``q'''(s)`` by central differences of the exact
geometry (five-point stencils, kept inside the segment of each grid point so that they never
straddle a join where the curvature changes), and the programmed path speed as an upper bound
``s_dot_max(s)``. Axis velocity, acceleration and jerk along the path are then::

    q_dot   = q' s_dot
    q_ddot  = q' s_ddot + q'' s_dot^2
    q_dddot = q' s_dddot + 3 q'' s_dot s_ddot + q''' s_dot^3
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..path import SEG_BLEND, Path
from .spans import Span

__all__ = ["AxisGrid", "axis_grid", "raw_axis_grid", "cleaned", "merged", "grid_for",
           "resolve_features"]


@dataclass(frozen=True)
class AxisGrid:
    """Machine-axis derivatives by s at grid points of one span (internal units)."""

    s: np.ndarray          # (N,) path parameter
    q: np.ndarray          # (N, m) machine axes
    q1: np.ndarray         # (N, m) d q / d s
    q2: np.ndarray         # (N, m)
    q3: np.ndarray         # (N, m)
    sdot_max: np.ndarray   # (N,) programmed path-speed limit, s units / s
    left: tuple | None = None   # (q1, q2, q3) from the segment before each point, if asked

    def __len__(self) -> int:
        return int(self.s.shape[0])


def grid_for(path: Path, span: Span, machine, dt: float, n_min: int = 16,
             n_max: int = 200_000, drop_stubs: bool = False) -> np.ndarray:
    """An s grid over ``span``: about one point per ``dt`` seconds at the programmed feed,
    every segment end included (``drop_stubs``: but a stub's, see ``_stubs``, so that no
    interval is under 1 % of the shortest step), at least ``n_min`` points."""
    seg = np.arange(span.first, span.last + 1)
    feed = np.nan_to_num(path.feed[seg], nan=0.0)
    if path.original is not None and np.any(np.isnan(path.feed[seg])):
        s_probe = np.linspace(span.s0, span.s1, 64)
        feed = np.full(seg.size, np.nanmax(path.feed_at(s_probe)))
    step = np.where(feed > 0, feed * dt, path.length[seg] / n_min)
    least = float(np.min(step)) * 1e-2
    stubs = _stubs(path, seg, least) if drop_stubs else np.zeros(seg.size, dtype=bool)
    pieces = []
    for k, st in zip(seg, step):
        if stubs[k - seg[0]]:
            continue
        n = int(np.clip(np.ceil(path.length[k] / max(st, 1e-12)), 2, n_max))
        pieces.append(path.s0[k] + path.length[k] * np.arange(n) / n)
    pieces.append([span.s1])
    s = np.unique(np.concatenate(pieces))
    if path.original is not None:  # a blended span: the programmed segments' ends (feed steps)
        ends = path.original.s0
        ends = ends[(ends > span.s0) & (ends < span.s1)]
        # not where a point is already (a blend's middle, up to rounding): no sliver interval
        at = np.clip(np.searchsorted(s, ends), 1, s.size - 1)
        near = np.minimum(np.abs(ends - s[at - 1]), np.abs(s[at] - ends))
        s = np.unique(np.concatenate([s, ends[near >= least]]))
    if s.size < n_min:
        s = np.linspace(span.s0, span.s1, n_min)
    return s


def axis_grid(path: Path, span: Span, sampler, s: np.ndarray, before: float = 0.0) -> AxisGrid:
    """Machine axes and their first three derivatives by s at the points ``s`` of ``span``.

    ``before`` > 0 takes them from the segment that holds ``s - before``: the limits from the
    left at a join, where the third derivative jumps (a quintic blend's peaks at its ends)."""
    return cleaned(raw_axis_grid(path, span, sampler, s, before))


def raw_axis_grid(path: Path, span: Span, sampler, s: np.ndarray, before: float = 0.0):
    """:func:`axis_grid` before its differencing noise is set to zero: ``(grid, floors)``,
    ``floors`` the three (N, m) rounding floors of the derivatives. Every row is of its own
    point only (the rotary axes as the kinematics unwraps them along ``s``), so the rows of
    two grids merge (:func:`merged`) into the rows of the grid of both."""
    seg = np.clip(path.segment_of(np.maximum(s - before, span.s0)), span.first, span.last)
    lo = path.s0[seg]
    hi = path.s0[seg] + path.length[seg]
    h = np.minimum(1e-3 * np.maximum(path.length[seg], 1e-9), 0.01)  # mm or rad
    h = np.minimum(h, (hi - lo) / 8)
    centre = np.clip(s, lo + 2 * h, hi - 2 * h)
    Q = {k: sampler.axes(centre + k * h, seg) for k in (-2, -1, 0, 1, 2)}
    hh = h[:, None]
    q1 = (Q[-2] - 8 * Q[-1] + 8 * Q[1] - Q[2]) / (12 * hh)
    q2 = (-Q[-2] + 16 * Q[-1] - 30 * Q[0] + 16 * Q[1] - Q[2]) / (12 * hh ** 2)
    q3 = (-Q[-2] + 2 * Q[-1] - 2 * Q[1] + Q[2]) / (2 * hh ** 3)
    # differencing noise on a straight stretch: exact zeros instead. The rounding of the axes
    # (about eps |q|, and eps |s| |q'| from rounding s) divided by h^order is the noise floor;
    # a curvature that small (radius > 10 km) is not worth a limit, and noise rows like it
    # make TOPP-RA's LP lose its way. Per axis: a rotary axis in rad next to linear axes at
    # hundreds of mm would otherwise lose its real jerk (a blend's C at 0.015 rad/mm^3)
    rounding = 4 * np.finfo(float).eps * (np.abs(Q[0]) + np.abs(s)[:, None] * np.abs(q1))
    floors = tuple(rounding / hh ** order for order in (1, 2, 3))
    q = sampler.axes(s, seg)
    (_, dp) = path.evaluate(s, 1, segment=seg)
    rotary = path.rotary_only[seg]
    speed = np.where(rotary, np.linalg.norm(dp[:, 3:], axis=1), np.linalg.norm(dp[:, :3], axis=1))
    # at a segment end the feed is the lower of the two segments' (each grid interval then
    # lies inside one segment's limit)
    s_before = np.maximum(s - 1e-9 * np.maximum(np.abs(s), 1.0), span.s0)
    before = np.clip(path.segment_of(s_before), span.first, span.last)
    feed = np.fmin(path.feed_at(s, seg), path.feed_at(s_before, before))
    sdot_max = np.where(np.isfinite(feed) & (speed > 0), feed / np.maximum(speed, 1e-300), np.inf)
    return AxisGrid(s=s, q=q, q1=q1, q2=q2, q3=q3, sdot_max=sdot_max), floors


def cleaned(raw) -> AxisGrid:
    """The grid of :func:`raw_axis_grid` with its differencing noise set to zero (below the
    rounding floor, or below 1e-7 of the axis's largest value on the grid)."""
    grid, floors = raw
    out = []
    for d, floor in zip((grid.q1, grid.q2, grid.q3), floors):
        d = d.copy()
        scale = np.abs(d).max(axis=0, keepdims=True)
        d[(np.abs(d) < 1e-7 * scale) | (np.abs(d) < floor)] = 0.0
        out.append(d)
    return AxisGrid(grid.s, grid.q, *out, grid.sdot_max)


def merged(a, b):
    """The rows of two :func:`raw_axis_grid` answers on disjoint points, in the order of s."""
    (ga, fa), (gb, fb) = a, b
    order = np.argsort(np.concatenate([ga.s, gb.s]), kind="stable")

    def cat(x, y):
        return np.concatenate([x, y])[order]

    grid = AxisGrid(cat(ga.s, gb.s), cat(ga.q, gb.q), cat(ga.q1, gb.q1), cat(ga.q2, gb.q2),
                    cat(ga.q3, gb.q3), cat(ga.sdot_max, gb.sdot_max))
    return grid, tuple(cat(x, y) for x, y in zip(fa, fb))


def resolve_features(path: Path, span: Span, sampler, s: np.ndarray, v, a, j,
                     share: float = 0.1, probe: int = 8) -> np.ndarray:
    """``s`` with points added where the path's curvature changes faster than the grid shows.

    A limit is enforced at grid points (and mid-interval), so a bump of ``q''`` or ``q'''``
    narrower than an interval (a blend's tight stretch, a short arc between lines) is missed.
    Each interval is probed at ``probe`` points; where the axis acceleration or jerk demand at
    the fastest speed the limits allow there (``min(feed, v/|q'|, sqrt(a/|q''|),
    cbrt(j/|q'''|))``) varies by more than ``share`` of its limit across the interval, the
    interval is split evenly into as many pieces as it takes (at most ``probe``).
    """
    if s.size < 2:
        return s
    t = np.linspace(0.0, 1.0, probe + 1)[:-1]
    fine = np.concatenate([(s[:-1, None] + np.diff(s)[:, None] * t[None, :]).ravel(), s[-1:]])
    g = axis_grid(path, span, sampler, fine)
    tiny = 1e-300
    speed = np.minimum(g.sdot_max, np.min(v / np.maximum(np.abs(g.q1), tiny), axis=1))
    speed = np.minimum(speed, np.min(np.sqrt(a / np.maximum(np.abs(g.q2), tiny)), axis=1))
    speed = np.minimum(speed, np.min(np.cbrt(j / np.maximum(np.abs(g.q3), tiny)), axis=1))
    speed = np.minimum(speed, 1e12)[:, None]
    acc = g.q2 * speed ** 2 / a
    jerk = g.q3 * speed ** 3 / j
    step = np.maximum(np.abs(np.diff(acc, axis=0)), np.abs(np.diff(jerk, axis=0))).max(axis=1)
    variation = np.add.reduceat(step, np.arange(0, step.size, probe))
    pieces = np.clip(np.ceil(variation / share), 1, probe).astype(int)
    split = np.flatnonzero(pieces > 1)
    if not split.size:
        return s
    extra = [s[i] + (s[i + 1] - s[i]) * np.arange(1, p) / p for i, p in zip(split, pieces[split])]
    return np.unique(np.concatenate([s, *extra]))


def _stubs(path: Path, seg: np.ndarray, least: float) -> np.ndarray:
    """Which of the segments ``seg`` (not the first) are stubs: lines or arcs shorter than
    ``least`` (between two blends, where blends capped at half a segment leave a fraction of
    a micrometre). Their points in a grid make intervals a thousand times shorter than their
    neighbours, and the minimum-time NLP on such a grid needs hundreds of IPOPT iterations
    per window instead of tens. Without them the interval over a stub holds the end of the
    blend before it (whose jerk the solver reads from the left at the next point) and the
    stub, which carries nothing of its own. A blend, however short, keeps its points."""
    stub = (path.kind[seg] != SEG_BLEND) & (path.length[seg] < least)
    stub[0] = False
    return stub
