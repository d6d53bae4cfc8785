"""Trajectory: axis commands sampled at the servo period, whole or as a stream of chunks."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Iterator

import numpy as np

__all__ = ["Trajectory", "TrajectoryStream", "differences", "PeakTracker"]


def differences(values: np.ndarray, period: float, order: int) -> np.ndarray:
    """``order``-th backward differences of ``values`` (n, m) divided by ``period**order``."""
    return np.diff(values, n=order, axis=0) / period ** order


class PeakTracker:
    """Running min, max and peak |v|, |a|, |j| (by differences) over chunks of samples.

    Feed it the chunks in order; the last three rows of each chunk are kept so that the
    differences across chunk boundaries count too.
    """

    def __init__(self, names, period: float):
        self.names = tuple(names)
        self.period = period
        m = len(self.names)
        self.tail = np.zeros((0, m))
        self.tail_t = np.zeros(0)
        self.lo = np.full(m, np.inf)
        self.hi = np.full(m, -np.inf)
        self.peak = {q: np.zeros(m) for q in "vaj"}
        self.where = {q: np.zeros(m) for q in "vaj"}
        self.count = 0

    def update(self, t: np.ndarray, values: np.ndarray) -> None:
        if not len(t):
            return
        self.lo = np.minimum(self.lo, values.min(axis=0))
        self.hi = np.maximum(self.hi, values.max(axis=0))
        block = np.vstack([self.tail, values])
        times = np.concatenate([self.tail_t, t])
        for order, q in ((1, "v"), (2, "a"), (3, "j")):
            d = np.abs(differences(block, self.period, order))
            if d.shape[0] == 0:
                continue
            skip = max(len(self.tail) - order, 0)  # rows already counted in the last chunk
            d = d[skip:]
            if d.shape[0] == 0:
                continue
            k = np.argmax(d, axis=0)
            best = d[k, np.arange(d.shape[1])]
            better = best > self.peak[q]
            self.peak[q] = np.where(better, best, self.peak[q])
            self.where[q] = np.where(better, times[skip + k], self.where[q])
        self.tail = block[-3:]
        self.tail_t = times[-3:]
        self.count += len(t)

    def result(self) -> dict:
        out = {}
        for i, name in enumerate(self.names):
            entry = {"min": float(self.lo[i]) if self.count else 0.0,
                     "max": float(self.hi[i]) if self.count else 0.0}
            for q in "vaj":
                entry[q] = float(self.peak[q][i])
                entry[f"{q}_t"] = float(self.where[q][i])
            out[name] = entry
        return out


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Commands at a fixed servo period.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Time of each sample, s (``t[k] = k * period``).
    values : ndarray, shape (n, m)
        One column per machine axis, internal units (mm or rad).
    names : tuple of str
        Column names (``"X"``, ``"C"``, ``"L1"``...).
    units : tuple of str
        ``"mm"`` or ``"rad"`` per column (files write rad columns in deg).
    metadata : dict
        Source, machine, methods, period... written into file headers, in insertion order.
    """

    t: np.ndarray
    values: np.ndarray
    names: tuple[str, ...]
    units: tuple[str, ...]
    metadata: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.values.ndim != 2 or self.values.shape != (self.t.shape[0], len(self.names)):
            raise ValueError(f"values {self.values.shape} do not match t {self.t.shape} "
                             f"and {len(self.names)} names")
        if len(self.units) != len(self.names):
            raise ValueError("one unit per column")

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def n_samples(self) -> int:
        return len(self)

    @property
    def period(self) -> float:
        """Servo period, s."""
        if "period_s" in self.metadata:
            return float(self.metadata["period_s"])
        return float(self.t[1] - self.t[0]) if len(self) > 1 else 0.0

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if len(self) else 0.0

    def column(self, name: str) -> np.ndarray:
        return self.values[:, self.names.index(name)]

    def derivative(self, order: int) -> np.ndarray:
        """Velocity (1), acceleration (2) or jerk (3) by differences at the period, (n-k, m)."""
        return differences(self.values, self.period, order)

    def chunks(self, rows: int = 100_000) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        for start in range(0, len(self), rows):
            yield self.t[start:start + rows], self.values[start:start + rows]

    def peaks(self) -> dict:
        """Per column: min, max, and the largest |v|, |a|, |j| with the time where it occurs.

        Values in internal units (mm or rad per s^k).
        """
        tracker = PeakTracker(self.names, self.period)
        tracker.update(self.t, self.values)
        return tracker.result()


@dataclass(frozen=True, eq=False)
class TrajectoryStream:
    """A trajectory too long to hold: its chunks are computed when they are read.

    ``make(start, stop)`` returns ``(t, values)`` of samples ``start .. stop-1``.
    """

    n_samples: int
    names: tuple[str, ...]
    units: tuple[str, ...]
    make: Callable[[int, int], tuple[np.ndarray, np.ndarray]]
    metadata: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return self.n_samples

    @property
    def period(self) -> float:
        return float(self.metadata.get("period_s", 0.0))

    def chunks(self, rows: int = 100_000) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        for start in range(0, self.n_samples, rows):
            yield self.make(start, min(start + rows, self.n_samples))

    def materialise(self) -> Trajectory:
        parts = list(self.chunks(1 << 20))
        t = np.concatenate([p[0] for p in parts]) if parts else np.zeros(0)
        v = np.vstack([p[1] for p in parts]) if parts else np.zeros((0, len(self.names)))
        return Trajectory(t=t, values=v, names=self.names, units=self.units,
                          metadata=dict(self.metadata))
