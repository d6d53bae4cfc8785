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

from ..path import Path
from .spans import Span

__all__ = ["AxisGrid", "axis_grid", "grid_for"]


@dataclass(frozen=True)
class AxisGrid:
    """Machine-axis derivatives by s at grid points of one span (internal units)."""

    s: np.ndarray          # (N,) path parameter
    q: np.ndarray          # (N, m) machine axes
    q1: np.ndarray         # (N, m) d q / d s
    q2: np.ndarray         # (N, m)
    q3: np.ndarray         # (N, m)
    sdot_max: np.ndarray   # (N,) programmed path-speed limit, s units / s

    def __len__(self) -> int:
        return int(self.s.shape[0])


def grid_for(path: Path, span: Span, machine, dt: float, n_min: int = 16,
             n_max: int = 200_000) -> np.ndarray:
    """An s grid over ``span``: about one point per ``dt`` seconds at the programmed feed,
    every segment end included, at least ``n_min`` points."""
    seg = np.arange(span.first, span.last + 1)
    feed = np.nan_to_num(path.feed[seg], nan=0.0)
    if path.original is not None and np.any(np.isnan(path.feed[seg])):
        s_probe = np.linspace(span.s0, span.s1, 64)
        feed = np.full(seg.size, np.nanmax(path.feed_at(s_probe)))
    step = np.where(feed > 0, feed * dt, path.length[seg] / n_min)
    pieces = []
    for k, st in zip(seg, step):
        n = int(np.clip(np.ceil(path.length[k] / max(st, 1e-12)), 2, n_max))
        pieces.append(path.s0[k] + path.length[k] * np.arange(n) / n)
    pieces.append([span.s1])
    if path.original is not None:  # a blended span: the programmed segments' ends (feed steps)
        ends = path.original.s0
        pieces.append(ends[(ends > span.s0) & (ends < span.s1)])
    s = np.unique(np.concatenate(pieces))
    if s.size < n_min:
        s = np.linspace(span.s0, span.s1, n_min)
    return s


def axis_grid(path: Path, span: Span, sampler, s: np.ndarray) -> AxisGrid:
    """Machine axes and their first three derivatives by s at the points ``s`` of ``span``."""
    seg = np.clip(path.segment_of(s), span.first, span.last)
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
    for d in (q1, q2, q3):  # differencing noise on a straight stretch: exact zeros instead
        scale = np.abs(d).max(axis=0, keepdims=True)
        d[np.abs(d) < 1e-7 * scale] = 0.0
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
    return AxisGrid(s=s, q=q, q1=q1, q2=q2, q3=q3, sdot_max=sdot_max)
