"""Tracking-error estimate from a servo model (Wen's precompensation and correction factor).

The steady-state expansion of the error ``e = r - y`` (``1 - G(s)`` at s = 0, of the loop from
command to the actual position, with the delay where it acts on it)::

    e_est = c1 r' + c2 r''

gives type I ``v / (Kpp R)``, type II ``(1 - Kvff) a / (Kpp Kpi)``, and an in-loop delay's
``- L v`` (:meth:`compensation.servo.ServoModel.error_coefficients`). Wen's correction factor
``k = TE_act / TE_est`` compares the estimate with the error a run really had: by least squares
per axis, or time-varying (least squares in a moving window, smoothed).
"""

from __future__ import annotations

import numpy as np

__all__ = ["estimate", "correction_factor"]


def estimate(r: np.ndarray, model, period: float) -> np.ndarray:
    """``e_est`` (n,) for the command ``r`` (n,) of one axis (derivatives by central
    differences at ``period``)."""
    c = model.error_coefficients(3, actual=True)
    v = np.gradient(r, period)
    a = np.gradient(v, period)
    return c[1] * v + c[2] * a


def correction_factor(te_act: np.ndarray, te_est: np.ndarray, window: int | None = None,
                      limits: tuple[float, float] = (0.0, 3.0)):
    """Wen's ``k = TE_act / TE_est``: a least-squares ratio over the run, or with ``window``
    (samples) a time-varying one (least squares in a centred moving window, then the same
    moving average), clipped to ``limits``. Samples where the estimate is zero carry no
    information; where all are, ``k = 1``."""
    act = np.asarray(te_act, float)
    est = np.asarray(te_est, float)
    if window is None:
        den = float(np.dot(est, est))
        return float(np.clip(np.dot(act, est) / den, *limits)) if den > 0 else 1.0
    from scipy.ndimage import uniform_filter1d

    num = uniform_filter1d(act * est, window, mode="nearest")
    den = uniform_filter1d(est * est, window, mode="nearest")
    total = float(np.dot(est, est))
    fallback = float(np.dot(act, est) / total) if total > 0 else 1.0
    k = np.where(den > 1e-12 * max(float(den.max()), 1e-300), num / np.where(den > 0, den, 1),
                 fallback)
    return np.clip(uniform_filter1d(k, window, mode="nearest"), *limits)
