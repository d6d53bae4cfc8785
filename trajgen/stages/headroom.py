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
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..machine import Machine
from ..retime import TimeLaw
from .check import REST

__all__ = ["reserve", "peak_ratios", "Headroom", "MAX_ROUNDS", "MARGIN"]

MAX_ROUNDS = 6
MARGIN = 1.02


@dataclass
class Headroom:
    """The loop's result: the law used, its commands, the factor and every round's
    ``(factor, {order: ratio})``."""

    law: TimeLaw
    whole: object
    values: np.ndarray
    scale: float
    rounds: list = field(default_factory=list)


def peak_ratios(values: np.ndarray, period: float, machine: Machine,
                promised: frozenset) -> dict[int, float]:
    """``{order: largest |d^k u| / limit}`` over the promised (axis, order) pairs, by
    differences at ``period`` (internal units)."""
    v, a, j = machine.limit_arrays()
    limits = {1: v, 2: a, 3: j}
    names = machine.axis_names
    # at rest before the first sample and after the last, as the final check sees the file
    values = np.concatenate([np.repeat(values[:1], REST, 0), values,
                             np.repeat(values[-1:], REST, 0)])
    out = {}
    for order in (1, 2, 3):
        cols = [i for i, n in enumerate(names) if (n, order) in promised]
        if not cols or values.shape[0] <= order:
            continue
        d = np.max(np.abs(np.diff(values[:, cols], n=order, axis=0)), axis=0) / period ** order
        out[order] = float(np.max(d / limits[order][cols]))
    return out


def reserve(law_at: Callable[[float], TimeLaw], machine: Machine, promised: frozenset,
            run: Callable[[TimeLaw], tuple[object, np.ndarray]], scale: float = 1.0,
            adjust: bool = True) -> Headroom:
    """Run ``run(law) -> (whole, values)`` on ``law_at(scale)`` (the retimer's law stretched
    by ``scale``, then averaged: :meth:`trajgen.stages.reference.Reference.law_at`), and
    while a promised limit is exceeded (and ``adjust``), on a law stretched further; see the
    module docstring. At most :data:`MAX_ROUNDS` rounds."""
    rounds = []
    for _ in range(MAX_ROUNDS if adjust else 1):
        current = law_at(scale)
        whole, values = run(current)
        ratios = peak_ratios(values, current.period, machine, promised)
        rounds.append((scale, ratios))
        over = {k: r for k, r in ratios.items() if r > 1.0}
        if not over or not adjust:
            break
        scale *= max((r * MARGIN) ** (1.0 / k) for k, r in over.items())
    return Headroom(current, whole, values, rounds[-1][0], rounds)
