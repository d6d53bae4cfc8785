"""Stage 6: every command checked against every axis's v, a, j (by differences at the servo
period, the machine at rest before the first sample and after the last) and stroke, whatever
made it.

:func:`check_commands` returns every exceeded limit (not only the worst) as :class:`Exceeded`
records; the pipeline raises the worst as a ``LimitError`` unless the user asked, by name
(``allow_limit_exceed``), for the file anyway. A stroke left is always an error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import LimitError
from ..machine import Machine
from ..path import Path
from ..retime import QUANTITIES, TimeLaw
from ..retime.core import LIMIT_MARGIN, QUANTITY_NAMES, check_stroke
from ..trajectory import PeakTracker

__all__ = ["Exceeded", "check_commands", "limit_error", "QUANTITY_NAMES"]

#: rows of rest before and after a file (the highest order checked)
REST = 3


@dataclass(frozen=True)
class Exceeded:
    """One exceeded limit: the peak over the file, in the machine file's units."""

    axis: str
    order: int             # 1 v, 2 a, 3 j
    peak: float
    limit: float
    unit: str              # "mm/s^2", "deg/s^3", ...
    sample: int
    line: int | None       # the program line the sample belongs to
    promised: bool         # the retime method promises this limit

    @property
    def quantity(self) -> str:
        return QUANTITY_NAMES[self.order]

    @property
    def key(self) -> str:
        return f"{self.axis}.{QUANTITIES[self.order]}"

    @property
    def ratio(self) -> float:
        return self.peak / self.limit

    def text(self) -> str:
        """``C jerk 4.0e+06 > 3600 deg/s^3 at sample 9823 (line 12)``."""
        line = "" if self.line is None else f", line {self.line}"
        return (f"{self.axis} {self.quantity} {self.peak:.6g} > {self.limit:.6g} {self.unit} "
                f"(x{self.ratio:.3g}) at sample {self.sample}{line}")

    def as_dict(self) -> dict:
        return {"axis": self.axis, "quantity": self.quantity, "peak": self.peak,
                "limit": self.limit, "unit": self.unit, "sample": self.sample,
                "line": self.line, "promised": self.promised}


def _line_of(path: Path, law: TimeLaw, sample: int) -> int | None:
    s, _, _ = law.evaluate(np.array([sample * law.period]))
    k = int(np.clip(np.searchsorted(path.s0, s[0], side="right") - 1, 0, len(path) - 1))
    return int(path.line[k])


def check_commands(commands, machine: Machine, law: TimeLaw, path: Path,
                   promised: frozenset, margin: float = LIMIT_MARGIN):
    """``(peaks, exceeded)``: the per-axis peaks (a :class:`PeakTracker` result, internal
    units) and every axis x quantity whose peak exceeds its limit times ``margin``, the worst
    first. Raises LimitError for a sample outside an axis's stroke."""
    period = law.period
    tracker = PeakTracker(commands.names, period)
    done, last = 0, None
    for t, values in commands.chunks(1 << 20):
        check_stroke(machine, values, offset=done)
        if last is None and len(t):
            # the machine is at rest at the first sample's position before the file...
            tracker.update(t[0] - period * np.arange(REST, 0, -1),
                           np.repeat(values[:1], REST, 0))
        tracker.update(t, values)
        if len(t):
            last = (t[-1], values[-1:])
        done += len(t)
    if last is not None:
        # ... and holds the last one after it: a file that ends moving stops in one period
        tracker.update(last[0] + period * np.arange(1, REST + 1), np.repeat(last[1], REST, 0))
    peaks = tracker.result()
    out = []
    for name in commands.names:
        lim = machine.axes[name]
        f = lim.scale
        for order, key in QUANTITIES.items():
            q = "vaj"[order - 1]
            value, limit = peaks[name][q], getattr(lim, key)
            if value > limit * margin:
                sample = int(np.clip(round(peaks[name][f"{q}_t"] / period), 0, done - 1))
                unit = f"{lim.units}/s" + ("" if order == 1 else f"^{order}")
                out.append(Exceeded(name, order, value * f, limit * f, unit, sample,
                                    _line_of(path, law, sample), (name, order) in promised))
    out.sort(key=lambda e: -e.ratio)
    return peaks, out


def limit_error(worst: Exceeded, hint: str) -> LimitError:
    """The one-line error of an exceeded limit."""
    line = "" if worst.line is None else f"line {worst.line}: "
    return LimitError(worst.axis, worst.sample, worst.quantity, worst.peak, worst.limit,
                      worst.unit, line + hint)
