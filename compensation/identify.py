"""Servo parameters from run logs (Wen et al., eqs. 1-3 and 8-18).

A log (:class:`Log`, read by :func:`trajgen.io.read_log` from the CSV ``trajgen simulate
--log`` writes, or any CSV with the same columns) holds ``t`` and per axis
``<axis>_command``, ``<axis>_feedback`` and optionally ``<axis>_fe_controller`` (command
minus the late feedback, as the controller computes it), ``<axis>_fe_drive`` (the drive's own
following error) and ``<axis>_velocity``.

- :func:`ramp`: ``Kpp = v / e`` from the steady error of a type-I loop (``Kpi = 0``) under a
  constant velocity (eq. 15; in encoder counts, ``Kpp = r0 2^20 / e``, eq. 16);
- :func:`accel`: ``Kpi = a / (Kpp e)`` from the steady error of a type-II loop under a constant
  acceleration (eq. 18);
- the set-to-actual coefficient ``actual / set`` when the set value is given;
- :func:`delay`: ``t_delay = (TE_ctrl - TE_act) / v`` by least squares over the moving
  samples, without the samples near reversals and the outliers (the spikes the paper removes),
  or, when only command and feedback are logged, by cross-correlation of their velocities
  (minus the model's own lag ``c1`` when a model is given);
- :func:`fit`: the parameters of a ``cascade`` or ``three-loop`` model fitted to a whole run
  (scipy's ``least_squares`` on the logged feedback, the delay searched in whole cycles), with
  standard errors from the Jacobian.

Each returns :class:`Estimate` values: the value, its standard error and, with a set value, the
coefficient.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import LogError

__all__ = ["Log", "Estimate", "read_log", "ramp", "accel", "delay", "fit", "kpp_from_ramp",
           "kpi_from_accel", "LogError"]


@dataclass
class Estimate:
    """One identified parameter (internal units: 1/s, 1/s^2, s)."""

    name: str
    value: float
    stderr: float = float("nan")
    set_value: float | None = None
    samples: int = 0

    @property
    def coefficient(self) -> float | None:
        """``actual / set`` (Wen's set-versus-actual coefficient), when the set value is known."""
        return None if not self.set_value else self.value / self.set_value


@dataclass
class Log:
    """A run log in internal units (mm, rad, s); ``columns[axis][kind]`` arrays (n,)."""

    t: np.ndarray
    columns: dict
    units: dict = field(default_factory=dict)
    source: str = "<log>"

    @property
    def period(self) -> float:
        return float(np.median(np.diff(self.t))) if self.t.size > 1 else 1e-3

    def column(self, axis: str, kind: str, required: bool = True):
        cols = self.columns.get(axis)
        if cols is None:
            raise LogError(f"{self.source}: no columns for axis {axis} (has "
                           f"{', '.join(self.columns) or 'none'})")
        if kind not in cols:
            if required:
                raise LogError(f"{self.source}: no {axis}_{kind} column")
            return None
        return cols[kind]


def read_log(path, counts_per_unit: dict | None = None) -> Log:
    """Deprecated: :func:`trajgen.io.read_log` (trajgen owns the file formats; this old path
    is the one place compensation imports trajgen, to be removed with it)."""
    import warnings

    from trajgen.io import read_log as read

    warnings.warn("compensation.identify.read_log is deprecated: use trajgen.io.read_log",
                  DeprecationWarning, stacklevel=2)
    return read(path, counts_per_unit)


def kpp_from_ramp(r0: float, error_counts: float, counts_per_rev: float = 2 ** 20) -> float:
    """Eq. 16: ``Kpp = r0 counts_per_rev / e`` (r0 in rev/s, e in counts), 1/s."""
    return r0 * counts_per_rev / error_counts


def kpi_from_accel(r0: float, error_counts: float, kpp: float,
                   counts_per_rev: float = 2 ** 20) -> float:
    """Eq. 18: ``Kpi = r0 counts_per_rev / (Kpp e)`` (r0 in rev/s^2, e in counts), 1/s^2."""
    return r0 * counts_per_rev / (kpp * error_counts)


def _robust(values: np.ndarray):
    """Median and its standard error (1.4826 MAD / sqrt(n))."""
    med = float(np.median(values))
    mad = 1.4826 * float(np.median(np.abs(values - med)))
    return med, mad / np.sqrt(max(values.size, 1))


def _settled(mask: np.ndarray, period: float, settle: float) -> np.ndarray:
    """``mask`` without the first ``settle`` seconds of each of its runs."""
    from scipy.ndimage import binary_erosion

    k = int(round(settle / period))
    if k <= 0:
        return mask
    structure = np.zeros(2 * k + 1, dtype=bool)
    structure[: k + 1] = True               # look back k samples
    return binary_erosion(mask, structure=structure, border_value=0)


def _error(log: Log, axis: str) -> np.ndarray:
    e = log.column(axis, "fe_drive", required=False)
    if e is None:
        e = log.column(axis, "fe_controller", required=False)
    if e is None:
        e = log.column(axis, "command") - log.column(axis, "feedback")
    return e


def _derivatives(log: Log, axis: str):
    r = log.column(axis, "command")
    v = np.gradient(r, log.period)
    return v, np.gradient(v, log.period)


def ramp(log: Log, axis: str, set_value: float | None = None, settle: float = 0.3
         ) -> Estimate:
    """``Kpp`` from the constant-velocity stretches of a type-I run (see the module
    docstring): the median of ``v / e`` over samples at least ``settle`` s into a stretch."""
    v, a = _derivatives(log, axis)
    e = _error(log, axis)
    vmax = float(np.max(np.abs(v)))
    amax = float(np.max(np.abs(a)))
    steady = (np.abs(v) > 0.2 * vmax) & (np.abs(a) <= 1e-3 * max(amax, 1e-300) + 1e-9)
    steady = _settled(steady, log.period, settle) & (np.abs(e) > 0)
    if steady.sum() < 10:
        raise LogError(f"{log.source}: axis {axis}: no steady constant-velocity stretch "
                       f"(ramp test: hold a velocity for more than {settle:g} s)")
    value, se = _robust(v[steady] / e[steady])
    return Estimate("Kpp", value, se, set_value, int(steady.sum()))


def accel(log: Log, axis: str, kpp: float, kvff: float = 0.0,
          set_value: float | None = None, settle: float = 0.5) -> Estimate:
    """``Kpi`` from the constant-acceleration stretches of a type-II run:
    ``Kpi = (1 - Kvff) a / (Kpp e)``."""
    v, a = _derivatives(log, axis)
    jerk = np.gradient(a, log.period)
    e = _error(log, axis)
    amax = float(np.max(np.abs(a)))
    steady = (np.abs(a) > 0.2 * amax) & (np.abs(jerk) <= 1e-3 * max(float(np.max(np.abs(
        jerk))), 1e-300) + 1e-6)
    steady = _settled(steady, log.period, settle) & (np.abs(e) > 0)
    if steady.sum() < 10:
        raise LogError(f"{log.source}: axis {axis}: no steady constant-acceleration stretch "
                       f"(accel test: hold an acceleration for more than {settle:g} s)")
    value, se = _robust((1 - kvff) * a[steady] / (kpp * e[steady]))
    return Estimate("Kpi", value, se, set_value, int(steady.sum()))


def delay(log: Log, axis: str, model=None, reversal_guard: float = 0.05) -> Estimate:
    """The feedback delay, s: from ``TE_ctrl - TE_act = v t`` when both errors are logged,
    else from the cross-correlation of command and feedback velocities."""
    ctrl = log.column(axis, "fe_controller", required=False)
    act = log.column(axis, "fe_drive", required=False)
    v, _ = _derivatives(log, axis)
    if ctrl is not None and act is not None:
        vmax = float(np.max(np.abs(v)))
        moving = np.abs(v) > 0.05 * vmax
        # no samples within the guard of a reversal (the estimate v t needs v constant)
        flips = np.flatnonzero(np.diff(np.sign(v)) != 0)
        guard = int(round(reversal_guard / log.period))
        near = np.zeros(v.size, dtype=bool)
        for f in flips:                 # one slice per reversal, not per sample
            near[max(f - guard, 0):f + guard + 1] = True
        use = moving & ~near
        diff = ctrl - act
        for _ in range(4):              # least squares, then without the outliers
            if use.sum() < 10:
                raise LogError(f"{log.source}: axis {axis}: too few moving samples to "
                               "estimate the delay")
            t_est = float(np.dot(v[use], diff[use]) / np.dot(v[use], v[use]))
            resid = diff - v * t_est
            mad = 1.4826 * float(np.median(np.abs(resid[use] - np.median(resid[use]))))
            keep = use & (np.abs(resid) <= 4 * max(mad, 1e-15))
            if keep.sum() == use.sum():
                break
            use = keep
        dof = max(int(use.sum()) - 1, 1)
        sigma2 = float(np.sum(resid[use] ** 2)) / dof
        se = float(np.sqrt(sigma2 / np.dot(v[use], v[use])))
        return Estimate("delay", t_est, se, None, int(use.sum()))
    from scipy.signal import correlate, correlation_lags

    fb = log.column(axis, "feedback")
    vf = np.gradient(fb, log.period)
    a = v - v.mean()
    b = vf - vf.mean()
    c = correlate(b, a, mode="full", method="fft")
    lags = correlation_lags(b.size, a.size, mode="full")
    k = int(np.argmax(c))
    shift = float(lags[k])
    if 0 < k < c.size - 1:              # parabolic interpolation of the peak
        den = c[k - 1] - 2 * c[k] + c[k + 1]
        if den != 0:
            shift += 0.5 * (c[k - 1] - c[k + 1]) / den
    lag = shift * log.period
    if model is not None:
        lag -= float(model.error_coefficients(2, actual=True)[1])
    return Estimate("delay", lag, log.period / np.sqrt(12), None, int(v.size))


def fit(log: Log, axis: str, model: str, start: dict, free=None, delay_search: int = 3
        ) -> dict:
    """Fit a servo model to a run: the simulated feedback (the model's position, late by the
    delay) against the logged one, by least squares in the logarithms of the free parameters.

    Parameters
    ----------
    model : "cascade" or "three-loop".
    start : dict of the model's parameters (the fixed ones and the start of the free ones).
    free : names to fit (default: ``Kpp`` and ``wn`` for cascade, ``Kpp`` and ``Kpi`` for
        three-loop: the ones a run at the servo period can see).
    delay_search : whole cycles searched either side of the delay's first estimate.

    Returns
    -------
    dict of name -> Estimate (the free parameters and ``delay``), and ``"rms"``: the residual.
    """
    from scipy.optimize import least_squares

    from .servo import from_config

    free = list(free or (["Kpp", "wn"] if model == "cascade" else ["Kpp", "Kpi"]))
    period = log.period
    r = log.column(axis, "command")
    fb = log.column(axis, "feedback")
    base = {k: v for k, v in start.items() if k != "model"}
    for name in free:
        if not base.get(name, 0) > 0:
            raise LogError(f"{log.source}: fit: start value of {name} must be > 0")
    first = delay(log, axis, from_config({"model": model, **base}))
    d0 = max(int(round(first.value / period)), 0)

    def build(x, d):
        params = {**base, **{n: float(np.exp(v)) for n, v in zip(free, x)}, "delay": d * period}
        return from_config({"model": model, **params})

    def residual(x, d):
        try:
            m = build(x, d)
        except ValueError:              # an unstable trial: far from any fit
            return np.full(r.size, 1e3 * (1.0 + float(np.max(np.abs(fb)))))
        y = m.simulate(r, period)
        seen = np.concatenate([np.repeat(y[:1], d), y[:-d]]) if d else y
        return seen - fb

    best = None
    x0 = np.log([base[n] for n in free])
    for d in range(max(d0 - delay_search, 0), d0 + delay_search + 1):
        try:
            res = least_squares(residual, x0, args=(d,), x_scale=1.0, method="lm")
        except ValueError:
            continue
        if best is None or res.cost < best[0].cost:
            best = (res, d)
    if best is None:
        raise LogError(f"{log.source}: fit: no stable model fits the run")
    res, d = best
    n = r.size
    dof = max(n - len(free), 1)
    sigma2 = 2 * res.cost / dof
    try:
        cov = np.linalg.inv(res.jac.T @ res.jac) * sigma2
        se_log = np.sqrt(np.diag(cov))
    except np.linalg.LinAlgError:
        se_log = np.full(len(free), np.inf)
    out = {name: Estimate(name, float(np.exp(v)), float(np.exp(v) * s), None, n)
           for name, v, s in zip(free, res.x, se_log)}
    out["delay"] = Estimate("delay", d * period, period / np.sqrt(12), None, n)
    out["rms"] = float(np.sqrt(2 * res.cost / n))
    return out
