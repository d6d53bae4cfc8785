"""A smoother time law for compensated commands: the law run through moving averages.

A pre-warped command is the inverse of the servo loop applied to the reference: about
``r + c1 r' + c2 r'' + c3 r'''`` for a loop of relative degree three. A jerk-limited law has
steps in its jerk, so the compensated command's jerk would hold ``c1`` times an impulse: no
command that makes the axis follow such a law exactly keeps the jerk limit. Averaging the path
parameter ``s(t)`` over ``widths`` (one moving average each, run one after the other: a FIR
filter, as in Biagiotti & Melchiorri's trajectory generators) makes each average one more
derivative of ``s`` bounded, and keeps the tool on the programmed path (only the time law
changes, never the geometry). The cycle time grows by the sum of the widths, once per program.

The averages are over whole servo samples; the result is a :class:`TimeLaw` through the
averaged samples (a cubic spline, at rest at both ends), so sampling it at the servo period
gives the averaged values exactly.
"""

from __future__ import annotations

import numpy as np

from . import TimeLaw

__all__ = ["smoothed", "widths_for"]


def widths_for(coefficients, period: float, headroom: float = 0.25) -> tuple[float, ...]:
    """Moving-average widths (s) for a loop whose error expansion is
    ``c1 r' + c2 r'' + c3 r'''`` (``coefficients`` = the largest ``|c1|, |c2|, |c3|`` over the
    axes): the k-th average bounds the k-th extra derivative so that ``|c_k|`` times it stays
    within ``headroom`` of the limit the law keeps (``width_k = (|c_k| / headroom)^(1/k)``, at
    least one servo period)."""
    out = []
    for k, c in enumerate(coefficients, start=1):
        c = abs(float(c))
        if c > 0:
            out.append(max((c / headroom) ** (1.0 / k), period))
    return tuple(out)


def smoothed(law: TimeLaw, widths, lead: float = 0.0) -> TimeLaw:
    """``law`` averaged over each of ``widths`` (s) in turn, after ``lead`` s at rest (room
    for a zero-phase pre-warp to start moving before the path does); see the module
    docstring.

    Each span between two stops of the law (samples where ``s_dot`` is 0: exact stops,
    reversals) is averaged on its own and the stop is held for the widths' sum: averaging
    across a stop would carry the axes through a corner of the path at speed."""
    from scipy.ndimage import uniform_filter1d
    from scipy.interpolate import CubicSpline

    period = law.period
    counts = [c for c in (max(int(round(w / period)), 1) for w in widths) if c > 1]
    rest = int(round(lead / period))
    if not counts and not rest:
        return law
    s, s_dot = law.s, law.s_dot
    extra = sum(c - 1 for c in counts)
    moving = np.abs(s_dot) > 1e-12 * max(float(np.max(np.abs(s_dot))), 1e-300)
    # spans: maximal runs of moving samples, each with the stop sample on either side
    edges = np.flatnonzero(np.diff(np.concatenate([[False], moving, [False]]).astype(np.int8)))
    pieces = [np.full(rest + 1, s[0])]
    last = 0
    for a, b in zip(edges[0::2], edges[1::2]):
        lo, hi = max(a - 1, 0), min(b, s.size - 1)
        if lo > last:
            pieces.append(s[last + 1:lo + 1])            # at rest between spans
        span = np.concatenate([s[lo:hi + 1], np.full(extra, s[hi])])
        for c in counts:
            # a causal average of the last c samples (origin moves the centred window back)
            span = uniform_filter1d(span, c, mode="nearest", origin=(c - 1) // 2)
        span[0] = s[lo]
        pieces.append(span[1:])
        last = hi
    if last < s.size - 1:
        pieces.append(s[last + 1:])
    s = np.concatenate(pieces)
    t = np.arange(s.size) * period
    spline = CubicSpline(t, s, bc_type="clamped")
    coeffs = spline.c[::-1].T.copy()       # ascending powers per interval
    info = dict(law.info)
    info["smoothing_widths_s"] = [round(c * period, 6) for c in counts]
    info["lead_s"] = round(rest * period, 6)
    return TimeLaw(knots=t, coeffs=coeffs, period=period, method=law.method, info=info)
