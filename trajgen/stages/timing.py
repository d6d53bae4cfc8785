"""Stage 3: the time law: the method on the timing limits, then (when compensating) the law
averaged for the pre-warp and stretched by the headroom factor."""

from __future__ import annotations

import time

import numpy as np

from ..machine import Machine
from ..path import Path
from ..retime import TimeLaw, retime, stretched

__all__ = ["time_law", "smooth", "stretch", "LEAD_S"]

LEAD_S = 0.25          # s at rest before the motion of a smoothed law (room for pre-action)


def time_law(path: Path, machine: Machine, period: float, method: str, options: dict,
             max_samples: int) -> tuple[TimeLaw, float]:
    """``(law, seconds)``: ``path`` retimed by ``method`` with its ``options`` on
    ``machine``'s limits (the timing limits), and the solve time."""
    t0 = time.perf_counter()
    law = retime(path, machine, period, method, max_samples=max_samples, **options)
    return law, time.perf_counter() - t0


def smooth(law: TimeLaw, machine: Machine, period: float, widths) -> TimeLaw:
    """The law averaged for compensation (:mod:`trajgen.retime.smoothing`) over ``widths``
    (s), or for ``True`` widths from the machine's servo models, after ``LEAD_S`` at rest."""
    from ..retime.smoothing import smoothed

    if widths is True:
        widths = servo_widths(machine, period)
    return smoothed(law, tuple(float(w) for w in widths), lead=LEAD_S)


def servo_widths(machine: Machine, period: float) -> tuple[float, ...]:
    """Moving-average widths (s) from the servo models' error coefficients (none without)."""
    from compensation.prewarp import axis_models

    from ..retime.smoothing import widths_for

    models = axis_models(machine.plant())
    if not models:
        return ()
    coef = np.max([np.abs(m.model.error_coefficients(4, actual=True)[1:])
                   for m in models.values()], axis=0)
    return widths_for(coef, period)


def stretch(law: TimeLaw, factor: float) -> TimeLaw:
    """``law`` run ``factor`` times slower (:func:`trajgen.retime.stretched`)."""
    return stretched(law, factor)
