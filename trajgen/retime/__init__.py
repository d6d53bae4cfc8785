"""Time laws s(t) along an unchanged path, one method a module, picked by name.

Every method takes the same inputs and returns the same :class:`TimeLaw`::

    law = retime(path, machine, period, method="feed")

- ``feed``: the programmed feed, no limits (the reference that shows what the limits cost)

A time law is a piecewise cubic polynomial in time; it is evaluated on the servo grid
``t_k = k * period`` in chunks, so that a long program never has to sit in memory whole.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field

import numpy as np

__all__ = ["TimeLaw", "retime", "METHODS"]

#: method name -> "module:function"
METHODS = {
    "feed": "trajgen.retime.feed:retime_feed",
    "toppra": "trajgen.retime.toppra_:retime_toppra",
    "sato": "trajgen.retime.sato:retime_sato",
    "jerk-optimal": "trajgen.retime.jerk_opt:retime_jerk_optimal",
    "jerk-fir": "trajgen.retime.jerk_fir:retime_jerk_fir",
}


@dataclass(frozen=True, eq=False)
class TimeLaw:
    """Path parameter against time: ``s = c0 + c1 tau + c2 tau^2 + c3 tau^3`` per interval.

    Attributes
    ----------
    knots : ndarray (K,)
        Interval boundaries in time, s; ``knots[0] = 0``, ``knots[-1]`` the cycle time.
        Zero-length intervals are allowed (they are skipped).
    coeffs : ndarray (K-1, 4)
        Polynomial coefficients of each interval in local time ``tau = t - knots[k]``.
    period : float
        Servo period, s: the law is sampled at ``k * period``, k = 0 .. n_samples-1, the last
        sample at or just after the end (where the path is at rest at its end).
    method : str
        Name of the method that made it.
    info : dict
        Method figures (solve time, iterations, warnings), for the summary.
    """

    knots: np.ndarray
    coeffs: np.ndarray
    period: float
    method: str
    info: dict = field(default_factory=dict)
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def duration(self) -> float:
        """Cycle time, s."""
        return float(self.knots[-1])

    @property
    def n_samples(self) -> int:
        return int(np.ceil(self.duration / self.period - 1e-9)) + 1

    def sample_times(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        stop = self.n_samples if stop is None else min(stop, self.n_samples)
        return np.arange(start, stop) * self.period

    def evaluate(self, t: np.ndarray):
        """(s, s_dot, s_ddot) at times ``t`` (held at the end after the cycle time)."""
        t = np.asarray(t, dtype=float)
        tc = np.clip(t, 0.0, self.duration)
        k = np.clip(np.searchsorted(self.knots, tc, side="right") - 1, 0, len(self.coeffs) - 1)
        tau = tc - self.knots[k]
        c = self.coeffs[k]
        s = c[:, 0] + tau * (c[:, 1] + tau * (c[:, 2] + tau * c[:, 3]))
        v = c[:, 1] + tau * (2 * c[:, 2] + 3 * tau * c[:, 3])
        a = 2 * c[:, 2] + 6 * tau * c[:, 3]
        after = t > self.duration
        v[after] = 0.0
        a[after] = 0.0
        return s, v, a

    def _full(self):
        if not self._cache:
            t = self.sample_times()
            s, v, a = self.evaluate(t)
            self._cache.update(t=t, s=s, s_dot=v, s_ddot=a)
        return self._cache

    @property
    def t(self) -> np.ndarray:
        return self._full()["t"]

    @property
    def s(self) -> np.ndarray:
        return self._full()["s"]

    @property
    def s_dot(self) -> np.ndarray:
        return self._full()["s_dot"]

    @property
    def s_ddot(self) -> np.ndarray:
        return self._full()["s_ddot"]


def piecewise_linear(times: np.ndarray, s: np.ndarray, period: float, method: str,
                     info: dict | None = None) -> TimeLaw:
    """A law through the points ``(times, s)`` with straight pieces between them."""
    dt = np.diff(times)
    slope = np.where(dt > 0, np.diff(s) / np.where(dt > 0, dt, 1.0), 0.0)
    coeffs = np.zeros((len(dt), 4))
    coeffs[:, 0] = s[:-1]
    coeffs[:, 1] = slope
    return TimeLaw(knots=np.asarray(times, dtype=float), coeffs=coeffs, period=period,
                   method=method, info=dict(info or {}))


def retime(path, machine, period: float, method: str = "feed", **options) -> TimeLaw:
    """Retime ``path`` for ``machine`` at the servo ``period`` with the named method."""
    if method not in METHODS:
        raise ValueError(f"unknown retime method {method!r} (known: {', '.join(METHODS)})")
    module, func = METHODS[method].split(":")
    return getattr(importlib.import_module(module), func)(path, machine, period, **options)
