"""What every retimer shares: spans, rapids by Ruckig, stitching span laws into one time law,
and the check of the sampled commands against the axis limits.

A method supplies ``solve_span(grid, span, context) -> SpanLaw`` for the feed spans; this
module cuts the path, as given, into spans, moves the rapids with Ruckig, adds the dwells, and
joins everything into one :class:`TimeLaw`. Corner blending is a stage before retiming
(:func:`trajgen.retime.blend.blend_path`), not part of it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import LimitError, RetimeError
from ..path import Path
from . import TimeLaw
from .spans import Span, split_spans

__all__ = ["SpanLaw", "Context", "run_method", "hermite_law", "check_limits", "LIMIT_MARGIN",
           "rapid_law", "sample_law", "check_duration", "on_grid", "violation_error",
           "slowed_within"]

#: sampled commands may exceed a limit by this factor (the issue's 1 %)
LIMIT_MARGIN = 1.01


@dataclass
class SpanLaw:
    """s(t) over one span, local time from 0: ``s = c0 + c1 tau + c2 tau^2 + c3 tau^3``."""

    knots: np.ndarray    # (K,) local times, knots[0] = 0
    coeffs: np.ndarray   # (K-1, 4), s in absolute path units

    @property
    def duration(self) -> float:
        return float(self.knots[-1])

    def evaluate(self, t):
        law = TimeLaw(self.knots, self.coeffs, 1.0, "")
        return law.evaluate(t)


@dataclass
class Context:
    """Everything a span solver may need."""

    path: Path
    machine: object
    sampler: object
    period: float
    v: np.ndarray                   # axis limits, internal units
    a: np.ndarray
    j: np.ndarray
    options: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    max_samples: int | None = None  # refuse a rapid or span longer than this many periods
    method: str = "the solver"      # the method's name, for its messages


def hermite_law(t: np.ndarray, s: np.ndarray, v: np.ndarray) -> SpanLaw:
    """Piecewise cubic through ``(t, s)`` with slopes ``v`` (a C1 law)."""
    dt = np.diff(t)
    ds = np.diff(s)
    c = np.zeros((dt.size, 4))
    c[:, 0] = s[:-1]
    c[:, 1] = v[:-1]
    c[:, 2] = (3 * ds / dt - 2 * v[:-1] - v[1:]) / dt
    c[:, 3] = (v[:-1] + v[1:] - 2 * ds / dt) / dt ** 2
    return SpanLaw(np.asarray(t, float) - t[0], c)


def rapid_law(ctx: Context, span: Span, v_max: np.ndarray | None = None) -> SpanLaw:
    """A rapid: Ruckig's time-optimal, jerk-limited, phase-synchronised move of all axes from
    rest to rest (the axes go straight in joint space). One target per call, no waypoints
    (Community Ruckig would send those to a network service); the stroke is checked here
    because Ruckig ignores position limits. ``v_max`` replaces the axis velocity limits (a
    feed move that is straight in joint space: the feed as a limit on each axis)."""
    import ruckig

    k = span.first
    a0 = ctx.sampler.start_axes[k]
    a1 = ctx.sampler.end_axes[k]
    check_stroke(ctx.machine, np.vstack([a0, a1]), ctx.path.line[k])
    m = a0.size
    delta = a1 - a0
    if not np.any(np.abs(delta) > 0):
        return SpanLaw(np.array([0.0, 0.0]), np.array([[span.s1, 0.0, 0.0, 0.0]]))
    vel_lim = ctx.v if v_max is None else v_max
    least = float(np.max(np.abs(delta) / vel_lim))  # s: no axis goes faster than its v_max
    check_duration(least, ctx, f"line {ctx.path.line[k]}: the rapid")
    inp = ruckig.InputParameter(m)
    inp.current_position = a0.tolist()
    inp.current_velocity = [0.0] * m
    inp.current_acceleration = [0.0] * m
    inp.target_position = a1.tolist()
    inp.target_velocity = [0.0] * m
    inp.target_acceleration = [0.0] * m
    inp.max_velocity = vel_lim.tolist()
    inp.max_acceleration = ctx.a.tolist()
    inp.max_jerk = ctx.j.tolist()
    inp.synchronization = ruckig.Synchronization.Phase
    otg = ruckig.Ruckig(m)
    traj = ruckig.Trajectory(m)
    try:
        result = otg.calculate(inp, traj)
    except ValueError as exc:  # a code the binding's Result enum lacks (-101: too long)
        result = str(exc).split(" ")[0]
    if result not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise RetimeError(f"line {ctx.path.line[k]}: Ruckig could not plan the rapid "
                          f"(result {result}; it takes at least {least:.4g} s)")
    duration = traj.duration
    n = max(int(np.ceil(duration / (ctx.period / 4))), 2) + 1
    t = np.linspace(0.0, duration, n)
    pos = np.empty((n, m))
    vel = np.empty((n, m))
    for i, ti in enumerate(t):  # per sample of one short rapid: Ruckig evaluates one time
        p, v, _ = traj.at_time(ti)
        pos[i], vel[i] = p, v
    j = int(np.argmax(np.abs(delta)))
    frac = (pos[:, j] - a0[j]) / delta[j]
    dfrac = vel[:, j] / delta[j]
    frac[0], frac[-1], dfrac[0], dfrac[-1] = 0.0, 1.0, 0.0, 0.0
    law = hermite_law(t, span.s0 + frac * span.length, dfrac * span.length)
    # the C1 curve through Ruckig's samples can overshoot its jerk between them by a few %:
    # checked at the servo period like every other law
    _, _, values = sample_law(on_grid(law, ctx.period), ctx)
    worst = check_limits(values, ctx.period, ctx.v, ctx.a, ctx.j)
    return law if worst is None else slowed_within(ctx, law, worst, line=ctx.path.line[k])


def check_stroke(machine, axes: np.ndarray, line=None, offset: int = 0,
                 lines: np.ndarray | None = None) -> None:
    """LimitError for the first sample outside an axis's stroke (min/max in the file).

    ``line`` names the rapid the samples belong to; ``lines`` (one per row) marks ``axes`` as
    the path's segment ends, checked before any sample exists."""
    for i, name in enumerate(machine.axis_names):
        lim = machine.axes[name]
        for bound, bad in ((lim.min, axes[:, i] < (lim.min if lim.min is not None else -np.inf)),
                           (lim.max, axes[:, i] > (lim.max if lim.max is not None else np.inf))):
            if bound is not None and bad.any():
                k = int(np.argmax(bad))
                f = lim.scale
                if lines is not None:
                    where, sample = f"the path at line {lines[k]}", None
                else:
                    where = f"the rapid of line {line}" if line is not None else "the path"
                    sample = offset + k
                raise LimitError(name, sample, "position", axes[k, i] * f, bound * f,
                                 lim.units, f"{where} leaves the stroke")


def check_duration(seconds: float, ctx: Context, what: str = "a span") -> None:
    """RetimeError when ``what`` takes at least ``seconds`` and that is more than the
    context's ``max_samples`` periods: refused before anything samples it (a far-off arc in
    inverse time would need gigabytes)."""
    if ctx.max_samples is not None and seconds > ctx.max_samples * ctx.period:
        raise RetimeError(f"{what} takes at least {seconds:.4g} s at the axes' limits, more "
                          f"than max_samples {ctx.max_samples:,} at {ctx.period * 1e3:g} ms")


def sample_law(law: SpanLaw, ctx: Context, phase: float = 0.0):
    """Axes sampled every period from ``phase`` over the span law, with a rest sample before
    and after so that the differences see the start and end. A law longer than the context's
    ``max_samples`` is refused before it is sampled (the samples would not fit in memory)."""
    period = ctx.period
    check_duration(law.duration, ctx)
    n = int(np.ceil((law.duration - phase) / period)) + 1
    t = phase + np.arange(max(n, 1)) * period
    t = np.concatenate(([phase - 2 * period, phase - period], t, t[-1] + period * np.arange(1, 3)))
    s, _, _ = law.evaluate(np.clip(t, 0.0, law.duration))
    return t, s, ctx.sampler.axes(s)


#: the names of the limited quantities by order (of the derivative by time)
QUANTITY_NAMES = {1: "velocity", 2: "acceleration", 3: "jerk"}


def check_limits(values: np.ndarray, period: float, v, a, j, orders=(1, 2, 3), axes=None,
                 margin: float = LIMIT_MARGIN):
    """The worst violation ``(ratio, axis, sample, order, value, limit)`` of the limits by
    differences at ``period``, or None when every |v|, |a|, |j| is within limit * margin."""
    lims = {1: np.asarray(v), 2: np.asarray(a), 3: np.asarray(j)}
    cols = np.arange(values.shape[1]) if axes is None else np.asarray(axes)
    worst = None
    for order in orders:
        d = np.abs(np.diff(values[:, cols], n=order, axis=0)) / period ** order
        if d.size == 0:
            continue
        ratio = d / lims[order][cols]
        k, c = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
        if ratio[k, c] > margin and (worst is None or ratio[k, c] > worst[0]):
            worst = (float(ratio[k, c]), int(cols[c]), int(k), order, float(d[k, c]),
                     float(lims[order][cols[c]]))
    return worst


def violation_error(machine, worst, offset: int = 0, hint: str = "") -> LimitError:
    ratio, axis, sample, order, value, limit = worst
    name = machine.axis_names[axis]
    f = machine.axes[name].scale
    quantity = QUANTITY_NAMES[order]
    unit = f"{machine.axes[name].units}/s" + ("" if order == 1 else f"^{order}")
    return LimitError(name, offset + sample, quantity, value * f, limit * f, unit, hint)


def run_method(path: Path, machine, period: float, method: str, solve_span, *,
               max_samples: int | None = None, **options) -> TimeLaw:
    """Split, solve each span (rapids by Ruckig), add the dwells, join into a TimeLaw.

    ``path`` is timed as it is: corner blending is the pipeline's stage before this one
    (:func:`trajgen.retime.blend.blend_path`). The TimeLaw's ``info`` holds the solve time,
    warnings, and what the method reports.
    """
    from ..sampling import Sampler

    for key in ("blend_tol", "blend_tol_rot"):
        if options.pop(key, None) is not None:
            raise TypeError(f"{key}: the retimers take the path as given; blend it first "
                            f"with trajgen.retime.blend.blend_path")
    t0 = time.perf_counter()
    blended, warnings = path, []
    sampler = Sampler(blended, machine)
    v, a, j = machine.limit_arrays()
    ctx = Context(blended, machine, sampler, period, v, a, j, options,
                  {"warnings": warnings}, max_samples, method)
    knots, coeffs = [np.array([0.0])], []
    clock = 0.0
    if blended.dwell_before > 0:
        clock = _hold(knots, coeffs, clock,
                      np.ceil(blended.dwell_before / period - 1e-9) * period, 0.0)
    moved = False
    for span in split_spans(blended):
        try:
            law = rapid_law(ctx, span) if span.rapid else solve_span(ctx, span)
        except RetimeError as exc:
            if str(exc).startswith("line "):
                raise
            raise RetimeError(f"line {blended.line[span.first]}: {method}: {exc}") from None
        law = on_grid(law, period)
        if law.duration > 0 and moved:
            # two periods at rest between two motions: each was checked from and to rest, and
            # a difference over samples of both would add their ends' jerk (or acceleration)
            clock = _hold(knots, coeffs, clock, 2 * period, span.s0)
        if law.duration > 0:
            moved = True
            knots.append(clock + law.knots[1:])
            coeffs.append(law.coeffs)
            clock += law.duration
        dwell = blended.dwell_after[span.last]
        if dwell > 0:
            clock = _hold(knots, coeffs, clock, np.ceil(dwell / period - 1e-9) * period, span.s1)
    if not coeffs:
        coeffs.append(np.array([[blended.total_length, 0, 0, 0]]))
        knots.append(np.array([0.0]))
    info = {**ctx.info, "solve_time_s": time.perf_counter() - t0}
    return TimeLaw(np.concatenate(knots), np.vstack(coeffs), period, method, info)


def on_grid(law: SpanLaw, period: float) -> SpanLaw:
    """``law`` slowed by the factor (at most one period over its duration) that makes its
    duration a whole number of periods: every span then starts on the servo grid, so the
    commands sampled for the output are the ones each method checked (and a slower law stays
    within every limit it met)."""
    d = law.duration
    if d <= 0:
        return law
    n = int(np.ceil(d / period - 1e-9))
    c = n * period / d
    if abs(c - 1.0) < 1e-15:
        return law
    powers = c ** -np.arange(4)
    return SpanLaw(law.knots * c, law.coeffs * powers[None, :])


def slowed_within(ctx: Context, law: SpanLaw, worst, orders=(1, 2, 3), axes=None,
                  line=None) -> SpanLaw:
    """The fallback when a solver cannot meet a limit on a span: ``law`` stretched uniformly in
    time (the same path, every axis's velocity divided by ``c``, acceleration by ``c^2``, jerk
    by ``c^3``) by the least factor that brings the worst sample within the limits, checked
    again at the servo period. Slower, never over a limit; a warning says so."""
    where = f"line {line}: " if line is not None else ""
    name = ctx.machine.axis_names[worst[1]]
    first = f"{name} {QUANTITY_NAMES[worst[3]]} {worst[0]:.4g}x its limit at the servo period"
    c_total = 1.0
    for _ in range(8):
        ratio, order = worst[0], worst[3]
        c = ratio ** (1.0 / order) * 1.002
        c_total *= c
        law = SpanLaw(law.knots * c, law.coeffs * (c ** -np.arange(4))[None, :])
        _, _, values = sample_law(on_grid(law, ctx.period), ctx)
        worst = check_limits(values, ctx.period, ctx.v, ctx.a, ctx.j, orders=orders, axes=axes)
        if worst is None:
            ctx.info.setdefault("warnings", []).append(
                f"{where}{ctx.method}: a span's law reached {first}; slowed "
                f"{c_total:.4f}x there to keep every limit")
            return law
    raise violation_error(ctx.machine, worst,
                          hint=f"{where}even a uniformly slowed law exceeds it")


def _hold(knots, coeffs, clock, duration, s):
    knots.append(np.array([clock + duration]))
    coeffs.append(np.array([[s, 0.0, 0.0, 0.0]]))
    return clock + duration
