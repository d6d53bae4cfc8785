"""Jerk-limited and fast: TOPP-RA's time-optimal v/a law made jerk-limited by a moving average
(a FIR filter on the path position), every axis limited.

Sato's process (:mod:`trajgen.retime.sato`) with every machine axis limited instead of C
alone, and the path speed also bounded by ``cbrt(j / |q'''|)`` (the jerk of the path's own
curvature at constant speed):

1. the time-optimal path velocity under every axis's velocity and acceleration limits and the
   programmed feed (TOPP-RA's reachability passes, :mod:`trajgen.retime.reach`);
2. its path position averaged over ``tau = 2 a / j`` (the slowest moving axis's): every jump of
   the path acceleration (at most ``2 a`` on an axis) becomes a ramp no steeper than ``j``;
3. the commands sampled at the servo period and checked against every axis's v, a, j; around
   a sample over a limit the limits of step 1 are lowered (over 6 grid points; option
   ``fir_reach_s``: over that many seconds of motion), and 1-2 done again; a span that still exceeds a limit after the rounds is slowed
   uniformly in time until it does not (:func:`trajgen.retime.core.slowed_within`).

A span of one straight move (in joint space too) is moved by Ruckig instead, time-optimal
under the limits (the feed as each axis's velocity limit). Each round is a few linear passes
(no solver): TOPP-RA again only around the points whose limits it lowered, and the moving
average, sampling and check over the span; on a span of ``sato.LOCAL_MIN`` grid points or
more (the corpus's largest programs), after the first round, only over what the round changed
(:func:`trajgen.retime.sato._windowed_rounds`). The cost is linear in the program. The cycle time is TOPP-RA's plus about ``tau`` per stop and what step 3 lowers.
"""

from __future__ import annotations

import numpy as np

from ..path import SEG_LINE
from .core import Context, SpanLaw, rapid_law, run_method
from .sato import fir_span
from .spans import Span

__all__ = ["retime_jerk_fir"]


def retime_jerk_fir(path, machine, period: float, **options):
    """Time law: TOPP-RA, a moving average and local slowing, every axis's v, a, j kept."""
    return run_method(path, machine, period, "jerk-fir", _solve_span, **options)


def _solve_span(ctx: Context, span: Span) -> SpanLaw:
    line = _straight_move(ctx, span)
    if line is not None:     # one straight move: Ruckig's time-optimal jerk-limited law
        return line
    # step 3 lowers the limits over 6 grid points around a sample over one (measured on CAM
    # polylines: 7 % faster cycles than over the whole stretch the average mixes, same cost)
    return fir_span(ctx, span, np.arange(ctx.v.size), jerk_bound=True,
                    reach_s=ctx.options.get("fir_reach_s"), local_factor=True)


def _straight_move(ctx: Context, span: Span) -> SpanLaw | None:
    """A span of one line that is also straight in joint space (checked at its middle), moved
    by Ruckig like a rapid with the feed as each axis's velocity limit (time-optimal under v,
    a, j, where the moving average would add ``2 a / j``: drilling, plunges, short moves);
    None otherwise."""
    k = span.first
    path = ctx.path
    if span.last != k or path.kind[k] != SEG_LINE or not np.isfinite(path.feed[k]):
        return None
    a0, a1 = ctx.sampler.start_axes[k], ctx.sampler.end_axes[k]
    mid = ctx.sampler.axes(np.array([span.s0 + 0.5 * span.length]), np.array([k]))[0]
    if np.any(np.abs(mid - 0.5 * (a0 + a1)) > 1e-9 * (1.0 + np.abs(mid))):
        return None
    rate = np.abs(a1 - a0) / span.length            # axis travel per unit of s
    v_max = np.where(rate > 0, np.minimum(ctx.v, path.feed[k] * rate), ctx.v)
    return rapid_law(ctx, span, v_max)
