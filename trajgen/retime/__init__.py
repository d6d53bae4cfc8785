"""Time laws s(t) along an unchanged path, one method a module, picked by name.

Every method takes the same inputs and returns the same :class:`TimeLaw`::

    law = retime(path, machine, period, method="feed")

The registry :data:`METHODS` maps each name to a :class:`MethodSpec`: where the method lives,
its options model (pydantic, unknown keys refused), whether it is jerk-limited, whether it
takes a blended path, and ``keeps(machine, options)``: the limits it promises (axis name,
quantity) pairs. The pipeline, its final check, the tests and the CLI's choices read these
specs; nothing else names a method. :data:`DEFAULT_METHOD` is the time law of a plain
``convert`` (it must be jerk-limited and keep every axis's v, a and j).

- ``feed``: the programmed feed, no limits (the reference that shows what the limits cost)
- ``toppra``: time-optimal under every axis's velocity and acceleration (not jerk)
- ``sato``: Sato & Tsutsumi's jerk-limited process on C (every axis on a machine without C)
- ``jerk-optimal``: minimum time under every axis's velocity, acceleration and jerk
- ``jerk-fir``: TOPP-RA's law averaged (a FIR filter) and slowed locally where a sample
  exceeds a limit: every axis's velocity, acceleration and jerk, in linear passes

A time law is a piecewise cubic polynomial in time; it is evaluated on the servo grid
``t_k = k * period`` in chunks, so that a long program never has to sit in memory whole.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

__all__ = ["TimeLaw", "retime", "METHODS", "MethodSpec", "DEFAULT_METHOD", "QUANTITIES",
           "method_spec", "stretched"]

#: the limited quantities by derivative order
QUANTITIES = {1: "v_max", 2: "a_max", 3: "j_max"}


class MethodOptions(BaseModel):
    """Options of a retime method (none); subclasses add theirs. Frozen, unknown keys refused."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class GridOptions(MethodOptions):
    grid_dt: float = Field(0.002, gt=0, allow_inf_nan=False,
                           description="path grid step, s of motion at the limits")


class SatoOptions(GridOptions):
    sato_axes: tuple[str, ...] | None = Field(
        None, description="the axes the process limits (default C where it moves, every axis "
                          "on a span where it does not and on a machine without C)")


class JerkFirOptions(GridOptions):
    fir_reach_s: float | None = Field(
        None, gt=0, allow_inf_nan=False,
        description="s of motion around a sample over a limit whose limits are lowered "
                    "(default: 6 grid points)")


class JerkOptimalOptions(MethodOptions):
    grid_dt: float = Field(0.02, gt=0, allow_inf_nan=False)
    window: int = Field(200, ge=8, description="grid intervals per IPOPT window")
    max_iter: int = Field(400, ge=1, description="IPOPT iterations per window")


def _every_axis(orders):
    def keeps(machine, options=None) -> frozenset:
        return frozenset((name, o) for name in machine.axis_names for o in orders)
    return keeps


def _sato_keeps(machine, options=None) -> frozenset:
    names = (getattr(options, "sato_axes", None)
             or (("C",) if "C" in machine.axis_names else machine.axis_names))
    return frozenset((name, o) for name in names for o in (1, 2, 3))


@dataclass(frozen=True)
class MethodSpec:
    """What a retime method is and what it promises.

    Attributes
    ----------
    name : str
    target : str
        ``"module:function"``, called as ``function(path, machine, period, **options)``.
    options : type
        Its options model (a :class:`MethodOptions`).
    jerk_limited : bool
        Its laws have bounded jerk (it may be the default).
    blends : bool
        It takes a corner-blended path (``feed`` runs the program's corners as exact stops).
    keeps : callable (machine, options) -> frozenset of (axis, order)
        The limits it promises on ``machine``: order 1, 2, 3 for v, a, j.
    summary : str
        One line for help texts.
    """

    name: str
    target: str
    options: type
    jerk_limited: bool
    blends: bool
    keeps: Callable
    summary: str

    def promises_all(self, machine, options=None) -> bool:
        """Every axis's v, a and j."""
        return self.keeps(machine, options) >= _every_axis((1, 2, 3))(machine)


#: method name -> its spec (one entry per method)
METHODS: dict[str, MethodSpec] = {
    "feed": MethodSpec("feed", "trajgen.retime.feed:retime_feed", MethodOptions, False, False,
                       lambda machine, options=None: frozenset(),
                       "the programmed feed, no limits"),
    "toppra": MethodSpec("toppra", "trajgen.retime.toppra_:retime_toppra", GridOptions, False,
                         True, _every_axis((1, 2)),
                         "time-optimal under every axis's v and a (TOPP-RA), jerk not limited"),
    "sato": MethodSpec("sato", "trajgen.retime.sato:retime_sato", SatoOptions, True, True,
                       _sato_keeps, "Sato's jerk-limited process on C (its v, a, j only)"),
    "jerk-optimal": MethodSpec("jerk-optimal", "trajgen.retime.jerk_opt:retime_jerk_optimal",
                               JerkOptimalOptions, True, True, _every_axis((1, 2, 3)),
                               "minimum time under every axis's v, a, j (CasADi + IPOPT)"),
    "jerk-fir": MethodSpec("jerk-fir", "trajgen.retime.jerk_fir:retime_jerk_fir",
                           JerkFirOptions, True, True, _every_axis((1, 2, 3)),
                           "TOPP-RA + a moving average + local slowing: every axis's v, a, j"),
}

#: the time law of a plain ``convert`` (jerk-limited, keeps every axis's v, a, j)
DEFAULT_METHOD = "jerk-fir"   # the fastest that keeps every limit (jerk-optimal: the
#                               shortest cycles where it finishes, far slower on real programs)


def method_spec(name: str) -> MethodSpec:
    """The spec of a method, or a ValueError naming the known ones."""
    try:
        return METHODS[name]
    except KeyError:
        raise ValueError(f"unknown retime method {name!r} (known: {', '.join(METHODS)})") \
            from None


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


def stretched(law: TimeLaw, factor: float) -> TimeLaw:
    """``law`` run ``factor`` (>= 1) times slower: s(t / factor). Its velocity, acceleration
    and jerk along the path scale by ``factor**-1, -2, -3``."""
    if factor == 1.0:
        return law
    powers = float(factor) ** -np.arange(4)
    info = {**law.info, "time_scale": float(factor)}
    return TimeLaw(law.knots * factor, law.coeffs * powers[None, :], law.period, law.method,
                   info)


def retime(path, machine, period: float, method: str = "feed", **options) -> TimeLaw:
    """Retime ``path`` for ``machine`` at the servo ``period`` with the named method.

    ``options`` are the method's (validated by its options model) and the retimers' common
    ``max_samples``."""
    spec = method_spec(method)
    common = {k: options.pop(k) for k in ("max_samples",) if k in options}
    opts = spec.options.model_validate(options)
    module, func = spec.target.split(":")
    kwargs = {**opts.model_dump(exclude_none=True), **(common if spec.blends else {})}
    return getattr(importlib.import_module(module), func)(path, machine, period, **kwargs)
