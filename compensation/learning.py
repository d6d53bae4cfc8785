"""Iterative learning control across runs: the next command from the last run's error.

A run with command ``u_k`` left the error ``e_k = r - y_k`` (reference minus the measured
position, aligned in time by the feedback delay). The next command::

    u_k+1 = u_k + gain Q[ G^-1 e_k ]

with ``G^-1`` the stable inverse of the axis's identified model
(:func:`compensation.inversion.stable_inverse`: a model-inverting learning filter converges in
a few runs even with a model 20 % off) and ``Q`` a zero-phase low-pass (Butterworth, run
forward and backward) that keeps the learning to the band where the model is trusted. Both are
offline filters over the whole run, vectorised over samples.

The defaults (:func:`learning_cutoff_hz`, :data:`LEARNING_GAIN`) are narrower and softer than a
one-shot pre-warp's: learning repeats its correction run after run, so any band where the
plant answers otherwise than the model (friction at a reversal, which the model lacks, and a
model 15-20 % off) and any error it cannot remove (encoder quantisation, lost motion outside a
semi-closed loop) comes back into the command every run. With pre-warp's 10 Hz and the whole
correction (gain 1), the X-C circle on the default time law (jerk-fir) diverged after the
second run: at the X reversal the Coulomb glitch's correction changed sign and grew from run
to run (+2.7, -1.3, +1.4 um), adding reversals of its own.
"""

from __future__ import annotations

import numpy as np

from .inversion import stable_inverse, zero_phase_lowpass

__all__ = ["learn_step", "aligned_error", "learning_cutoff_hz", "LEARNING_BANDWIDTH_SHARE",
           "LEARNING_GAIN"]

#: the learning filter Q as a share of the model's closed-loop bandwidth (its -3 dB
#: frequency: 11.7 Hz for the default machine's X model 20 % off, 5.9 Hz learned; 25 Hz for
#: the stiff Table-4 axis). Below it the loop follows its command, and the inverse of a model
#: 20 % off still predicts the correction's sign and most of its size; towards the bandwidth
#: the velocity loop and the friction the model lacks decide the answer, and learning there
#: overcorrects a reversal glitch run after run.
LEARNING_BANDWIDTH_SHARE = 0.5

#: the share of the predicted correction applied per run. Below 1, a model gain up to
#: 2 / gain - 1 too high still converges, and what the runs cannot learn (the quantisation of
#: the feedback, lost motion it does not see) is averaged over the runs instead of being copied
#: into the next command whole (its variance in the command scaled by gain / (2 - gain)).
LEARNING_GAIN = 0.6


def aligned_error(reference: np.ndarray, feedback: np.ndarray, delay_cycles: int) -> np.ndarray:
    """``r - y`` with the feedback moved ``delay_cycles`` earlier (the last value held)."""
    y = np.asarray(feedback, float)
    if delay_cycles > 0:
        y = np.concatenate([y[delay_cycles:], np.repeat(y[-1:], delay_cycles, axis=0)])
    return np.asarray(reference, float) - y


def learn_step(u: np.ndarray, error: np.ndarray, model_dt: tuple, period: float,
               gain: float = LEARNING_GAIN, cutoff_hz: float | None | str = "model"
               ) -> np.ndarray:
    """One learning update for one axis: ``u + gain Q[G^-1 e]`` (see the module docstring).

    Parameters
    ----------
    u, error : (n,) the last command and its aligned error, axis units.
    model_dt : (num, den) the axis's discrete model at ``period``.
    gain : learning gain (1: the whole inverse-predicted correction); default
        :data:`LEARNING_GAIN`.
    cutoff_hz : the zero-phase low-pass ``Q``, Hz (None: no filter; "model", the default:
        :func:`learning_cutoff_hz` of ``model_dt``).
    """
    if isinstance(cutoff_hz, str):
        cutoff_hz = learning_cutoff_hz(model_dt, period)
    e = np.asarray(error, float)
    correction = zero_phase_lowpass(stable_inverse(e - e[0], *model_dt) + e[0], period,
                                    cutoff_hz)
    return np.asarray(u, float) + gain * correction


def learning_cutoff_hz(model_dt: tuple, period: float) -> float:
    """The default band of ``Q``, Hz: :data:`LEARNING_BANDWIDTH_SHARE` of the discrete model's
    -3 dB frequency (its gain first below 1/sqrt 2; Nyquist if it never falls so low)."""
    from scipy.signal import freqz

    nyquist = 0.5 / period
    f = np.geomspace(1e-3, nyquist, 4000)
    _, h = freqz(*model_dt, worN=f, fs=1.0 / period)
    below = np.flatnonzero(np.abs(h) < 1.0 / np.sqrt(2.0))
    return LEARNING_BANDWIDTH_SHARE * float(f[below[0]] if below.size else nyquist)
