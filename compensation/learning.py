"""Iterative learning control across runs: the next command from the last run's error.

A run with command ``u_k`` left the error ``e_k = r - y_k`` (reference minus the measured
position, aligned in time by the feedback delay). The next command::

    u_k+1 = u_k + gain Q[ G^-1 e_k ]

with ``G^-1`` the stable inverse of the axis's identified model
(:func:`compensation.inversion.stable_inverse`: a model-inverting learning filter converges in
a few runs even with a model 20 % off) and ``Q`` a zero-phase low-pass (Butterworth, run
forward and backward) that keeps the learning to the band where the model is trusted. Both are
offline filters over the whole run, vectorised over samples.

The learning gain is below 1 (:data:`LEARNING_GAIN`): learning repeats its correction run
after run, so where the plant answers a correction more strongly than the model predicts it,
the error changes sign and grows. Friction at a reversal, which the model lacks, does so: on
the X-C circle of the default time law (jerk-fir) with the models 15-20 % off, the whole
correction (gain 1) made the X reversal's Coulomb glitch alternate and grow from the second
or third run (contour max 2.42, 1.34, 1.65, 2.32, 3.14 um; the correction there changing sign
run to run, adding reversals of its own); gain 0.8 learns it down to the floor of what the
feedback can see (2.42, 1.16, 0.81, 0.86, 0.79 um; tests/test_learning_fir.py). ``Q`` stays at
pre-warp's band (:data:`compensation.inversion.CUTOFF_HZ`): a 6 Hz ``Q`` with gain 1 also
converged on the circle, but left a toppra command's broadband error unlearned.
"""

from __future__ import annotations

import numpy as np

from .inversion import CUTOFF_HZ, stable_inverse, zero_phase_lowpass

__all__ = ["learn_step", "aligned_error", "LEARNING_GAIN"]

#: the share of the predicted correction applied per run. A band where the plant answers up to
#: 2 / gain = 2.5 times the model's prediction (in phase) still converges, and what the runs
#: cannot learn (the quantisation of the feedback, lost motion outside a semi-closed loop) is
#: averaged over the runs instead of copied into the next command whole (its variance in the
#: command scaled by gain / (2 - gain) = 0.67). 0.8 still cuts the error of a stiff axis 20 %
#: off to 8 % in four runs (tests/test_prewarp.py) and learns a toppra command's 3.7 um to
#: 2.2 um in one (tests/test_cli.py).
LEARNING_GAIN = 0.8


def aligned_error(reference: np.ndarray, feedback: np.ndarray, delay_cycles: int) -> np.ndarray:
    """``r - y`` with the feedback moved ``delay_cycles`` earlier (the last value held)."""
    y = np.asarray(feedback, float)
    if delay_cycles > 0:
        y = np.concatenate([y[delay_cycles:], np.repeat(y[-1:], delay_cycles, axis=0)])
    return np.asarray(reference, float) - y


def learn_step(u: np.ndarray, error: np.ndarray, model_dt: tuple, period: float,
               gain: float = LEARNING_GAIN, cutoff_hz: float | None = CUTOFF_HZ) -> np.ndarray:
    """One learning update for one axis: ``u + gain Q[G^-1 e]`` (see the module docstring).

    Parameters
    ----------
    u, error : (n,) the last command and its aligned error, axis units.
    model_dt : (num, den) the axis's discrete model at ``period``.
    gain : learning gain (1: the whole inverse-predicted correction); default
        :data:`LEARNING_GAIN`.
    cutoff_hz : the zero-phase low-pass ``Q``, Hz (None: no filter).
    """
    e = np.asarray(error, float)
    correction = zero_phase_lowpass(stable_inverse(e - e[0], *model_dt) + e[0], period,
                                    cutoff_hz)
    return np.asarray(u, float) + gain * correction
