"""The headroom a correction needs, reserved by a bounded loop.

A pre-warped command is the reference plus a correction that grows with the reference's
derivatives (about ``c1 r' + c2 r'' + c3 r'''`` for a servo loop): on a law that uses the full
limits, the correction pushes the command over them. The loop runs the law ``c`` times slower
(``s(t / c)``: velocity, acceleration and jerk along the path fall as ``c^-1, c^-2, c^-3``),
compensates again and measures ``rho_k``, the largest peak / limit of order ``k`` over the
limits the time law promises; while one is above 1 it multiplies ``c`` by
``max_k (rho_k * MARGIN)^(1/k)``. For a linear correction each derivative of the command
scales at least as fast as the reference's (the correction is the reference's derivatives
through the inverse model, whose higher-order terms fall faster), so ``rho_k(c c') <=
rho_k(c) / c'^k``: one step brings every ratio to ``1 / MARGIN`` and the loop ends in its
second round (the test ``tests/test_stages.py`` shows it on the X-C circle). ``MAX_ROUNDS``
bounds it for a correction that is not linear (friction); the final check then reports what
is left, as for any command.

The stretch is applied to the retimer's law before the averaging for compensation
(:mod:`trajgen.retime.smoothing`): the averaged law has jerk spikes of its own at exact stops
(11x the L2 jerk limit at the PMM corner of ``tests/test_prewarp.py``) which do not scale with
a stretch of the averaged law but do, as ``c^-3``, with one of the law averaged.

The loop changes the time law only, never the path; the factor is recorded in the header
(``time_scale``) so that ``simulate`` rebuilds the same law.

Jerk first (:func:`reserve_jerk`): a stretch buys jerk at the price of velocity everywhere
(``c^-3`` for ``c^-1``), while the correction's jerk comes from the corners, where the
reference's own jerk is at its limit. Before the stretch, the law is therefore retimed on the
jerk limits reduced by what the correction adds: when the command peaks at ``rho`` times an
axis's jerk limit (the worst axis), every promised axis is timed on ``j_t * share / (rho *
MARGIN)`` (the correction grows with the reference, so ``(1 + alpha) j_t`` becomes ``<= share
j``; one share for every axis, as the law is one for all of them; ``share`` 1, or
:data:`SIZED_SHARE` when a cheaper strategy sizes a costlier one), only when ``rho > 1`` to
begin with, at most :data:`JERK_ROUNDS` retimes, never below
:data:`JERK_FLOOR` of the limit, and a retime that does not lower the peak is undone. The
limits the law was timed on go into the header (``timing_limits``), so ``simulate`` rebuilds
the law, and the stretch loop above takes what is left (velocity, acceleration, a remaining
jerk excess). On the PMM rabbit (``data/toolpaths/pmm/pmm_rabbit.nc``) the correction needs
twice the limbs' jerk: the stretch alone ended at x1.43 (cycle 22.0 s) and left the optimal
pre-warp no jerk to correct with at the 7 mm arc (contour error cut 84 %); timed on about half
the jerk, x1.01 and 17 s, cut 90 %; the default's 75 % share (:data:`SIZED_SHARE`) times it
on 21,720 of 60,000 mm/s^3: no stretch, 17.4 s, cut 91.9 % max / 96.7 % RMS.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..machine import Machine
from ..retime import TimeLaw
from .check import REST

__all__ = ["reserve", "reserve_jerk", "peak_ratios", "axis_ratios", "Headroom", "JerkReserve",
           "MAX_ROUNDS", "MARGIN", "JERK_ROUNDS", "JERK_FLOOR", "SIZED_SHARE"]

MAX_ROUNDS = 6
MARGIN = 1.02
JERK_ROUNDS = 3
JERK_FLOOR = 0.25      # never time on less than a quarter of an axis's jerk limit
_GAIN = 0.98           # a retime must lower the worst jerk ratio at least this much to stay
#: the share of the jerk limits a sizing strategy's command may use: the rest is left to the
#: costlier strategy it sizes (``optimal`` cancels what the band-limited ``inverse`` leaves,
#: a friction step at a reversal among them, with all the jerk it is given)
SIZED_SHARE = 0.75


@dataclass
class Headroom:
    """The loop's result: the law used, its commands, the factor and every round's
    ``(factor, {order: ratio})``."""

    law: TimeLaw
    whole: object
    values: np.ndarray
    scale: float
    rounds: list = field(default_factory=list)


def axis_ratios(values: np.ndarray, period: float, machine: Machine, promised: frozenset,
                order: int) -> dict[str, float]:
    """``{axis: largest |d^order u| / limit}`` over the axes promised at ``order``, by
    differences at ``period`` (internal units), at rest before and after the file."""
    limit = machine.limit_arrays()[order - 1]
    names = machine.axis_names
    cols = [i for i, n in enumerate(names) if (n, order) in promised]
    if not cols or values.shape[0] + 2 * REST <= order:
        return {}
    # at rest before the first sample and after the last, as the final check sees the file
    values = np.concatenate([np.repeat(values[:1, cols], REST, 0), values[:, cols],
                             np.repeat(values[-1:, cols], REST, 0)])
    d = np.max(np.abs(np.diff(values, n=order, axis=0)), axis=0) / period ** order
    return {names[c]: float(r) for c, r in zip(cols, d / limit[cols])}


def peak_ratios(values: np.ndarray, period: float, machine: Machine,
                promised: frozenset) -> dict[int, float]:
    """``{order: largest |d^k u| / limit}`` over the promised (axis, order) pairs, by
    differences at ``period`` (internal units)."""
    out = {}
    for order in (1, 2, 3):
        ratios = axis_ratios(values, period, machine, promised, order)
        if ratios:
            out[order] = max(ratios.values())
    return out


def reserve(law_at: Callable[[float], TimeLaw], machine: Machine, promised: frozenset,
            run: Callable[[TimeLaw], tuple[object, np.ndarray]], scale: float = 1.0,
            adjust: bool = True, measured: tuple | None = None) -> Headroom:
    """Run ``run(law) -> (whole, values)`` on ``law_at(scale)`` (the retimer's law stretched
    by ``scale``, then averaged: :meth:`trajgen.stages.reference.Reference.law_at`), and
    while a promised limit is exceeded (and ``adjust``), on a law stretched further; see the
    module docstring. At most :data:`MAX_ROUNDS` rounds. ``measured``: the ``(whole,
    values)`` of ``law_at(scale)`` already run (not run again)."""
    rounds = []
    for _ in range(MAX_ROUNDS if adjust else 1):
        current = law_at(scale)
        whole, values = measured if measured is not None else run(current)
        measured = None
        ratios = peak_ratios(values, current.period, machine, promised)
        rounds.append((scale, ratios))
        over = {k: r for k, r in ratios.items() if r > 1.0}
        if not over or not adjust:
            break
        scale *= max((r * MARGIN) ** (1.0 / k) for k, r in over.items())
    return Headroom(current, whole, values, rounds[-1][0], rounds)


@dataclass
class JerkReserve:
    """:func:`reserve_jerk`'s result: the reference retimed (or the one given), the timing
    limits it was timed on (file units, ``{"L1.j_max": ...}``; empty for none), the last
    ``(whole, values)`` run on its unstretched law, and every round's ``(timing limits,
    {axis: jerk ratio})``."""

    ref: object
    timing_limits: dict
    measured: tuple
    rounds: list = field(default_factory=list)


def reserve_jerk(ref, retime: Callable[[dict], object], machine: Machine, promised: frozenset,
                 run: Callable[[TimeLaw], tuple[object, np.ndarray]],
                 share: float = 1.0) -> JerkReserve:
    """Retime ``ref`` (a :class:`~trajgen.stages.reference.Reference`) on jerk limits reduced
    by what the correction adds, when ``run`` (the compensation) takes an axis's command over
    its jerk limit, until the command's jerk is within ``share`` of the limits (1, or
    :data:`SIZED_SHARE` when ``run`` is a cheaper strategy sizing a costlier one);
    ``retime(timing_limits)`` gives the reference retimed on them. See the module docstring."""
    axes = [n for n in machine.axis_names if (n, 3) in promised]
    limit = {n: machine.axes[n].in_file_units()["j_max"] for n in axes}
    timing: dict = {}
    measured = run(ref.law_at(1.0))
    ratios = axis_ratios(measured[1], ref.raw.period, machine, promised, 3)
    rounds = [(dict(timing), ratios)]
    for _ in range(JERK_ROUNDS):
        # reserved only where the correction exceeds a limit, then down to the share
        over = {n: r for n, r in ratios.items() if r > (share if timing else 1.0)}
        if not over:
            break
        worst = max(over.values()) / share
        new = {}
        for n in axes:              # the law is one for every axis: each keeps the same share
            key = f"{n}.j_max"
            reduced = max(timing.get(key, limit[n]) / (worst * MARGIN), JERK_FLOOR * limit[n])
            new[key] = float(f"{reduced:.4g}")       # as the header shows it
        if new == timing:
            break
        candidate = retime(new)
        tried = run(candidate.law_at(1.0))
        tried_ratios = axis_ratios(tried[1], candidate.raw.period, machine, promised, 3)
        rounds.append((dict(new), tried_ratios))
        if max(tried_ratios.values()) > _GAIN * max(ratios.values()):
            break                              # the jerk it costs does not come back: undo
        ref, timing, measured, ratios = candidate, new, tried, tried_ratios
    return JerkReserve(ref, timing, measured, rounds)
