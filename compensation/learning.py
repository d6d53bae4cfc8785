"""Iterative learning control across runs: the next command from the last run's error.

A run with command ``u_k`` left the error ``e_k = r - y_k`` (reference minus the measured
position, aligned in time by the feedback delay). The next command::

    u_k+1 = u_k + gain Q[ G^-1 e_k ]

with ``G^-1`` the stable inverse of the axis's identified model
(:func:`compensation.inversion.stable_inverse`: a model-inverting learning filter converges in
a few runs even with a model 20 % off) and ``Q`` a zero-phase low-pass (Butterworth, run
forward and backward) that keeps the learning to the band where the model is trusted. Both are
offline filters over the whole run, vectorised over samples.
"""

from __future__ import annotations

import numpy as np

from .inversion import CUTOFF_HZ, stable_inverse, zero_phase_lowpass

__all__ = ["learn_step", "aligned_error"]


def aligned_error(reference: np.ndarray, feedback: np.ndarray, delay_cycles: int) -> np.ndarray:
    """``r - y`` with the feedback moved ``delay_cycles`` earlier (the last value held)."""
    y = np.asarray(feedback, float)
    if delay_cycles > 0:
        y = np.concatenate([y[delay_cycles:], np.repeat(y[-1:], delay_cycles, axis=0)])
    return np.asarray(reference, float) - y


def learn_step(u: np.ndarray, error: np.ndarray, model_dt: tuple, period: float,
               gain: float = 1.0, cutoff_hz: float | None = CUTOFF_HZ) -> np.ndarray:
    """One learning update for one axis: ``u + gain Q[G^-1 e]`` (see the module docstring).

    Parameters
    ----------
    u, error : (n,) the last command and its aligned error, axis units.
    model_dt : (num, den) the axis's discrete model at ``period``.
    gain : learning gain (1: the whole inverse-predicted correction).
    cutoff_hz : the zero-phase low-pass ``Q`` (None: no filter).
    """
    e = np.asarray(error, float)
    correction = zero_phase_lowpass(stable_inverse(e - e[0], *model_dt) + e[0], period,
                                    cutoff_hz)
    return np.asarray(u, float) + gain * correction
