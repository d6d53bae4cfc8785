"""Stable inversion of a discrete servo model over a whole command, offline.

For ``G(z^-1) = z^-d B(z^-1) / A(z^-1)`` (the model at the servo period) the command that makes
the model's output follow ``r`` is found by the zero-phase error tracking controller (ZPETC,
Tomizuka 1987): ``B = B+ B-`` with ``B-`` holding the zeros on or outside the unit circle
(discretisation puts one there for every two degrees of relative degree), and::

    u = z^d  A / B+  [B-(z) / B-(1)^2]  r

The delay ``z^d`` is a shift of ``d`` cycles earlier; ``A / B+`` runs forward (it is stable);
``B-(z)``, the time-reversed ``B-``, runs backward over the whole command. The phase is then
exact at every frequency and the gain exact where ``|B-(e^jw)| = |B-(1)|``: the usual
compromise where an exact inverse would be unstable. Where ``B-`` is empty the inverse is
exact. Vectorised over samples with ``lfilter``.

:func:`feedforward_prefilter` is Sato's feed-forward of eq. 4 times the Butterworth low-pass,
applied before the run as a prefilter on the command of a loop without feed-forward.
"""

from __future__ import annotations

import numpy as np

__all__ = ["zpetc_parts", "stable_inverse", "feedforward_prefilter", "zero_phase_lowpass",
           "CUTOFF_HZ"]

#: default band of a pre-warp correction and of the learning filter, Hz: an exact inverse
#: answers every kink of a command with an impulse in its derivatives; above the loops'
#: bandwidth it buys little accuracy and would break the jerk limit
CUTOFF_HZ = 10.0

_OUTSIDE = 1.0 - 1e-9     # zeros with |z| at or above this go into B-


def zpetc_parts(num: np.ndarray, den: np.ndarray):
    """``(d, b_plus, b_minus, a)`` of a discrete model (ascending powers of z^-1)."""
    num = np.trim_zeros(np.asarray(num, float), "b")
    d = 0
    while d < num.size and abs(num[d]) <= 1e-14 * np.max(np.abs(num)):
        d += 1
    b = num[d:]
    zeros = np.roots(b) if b.size > 1 else np.array([])
    outside = zeros[np.abs(zeros) >= _OUTSIDE]
    inside = zeros[np.abs(zeros) < _OUTSIDE]
    b_minus = np.real(np.poly(outside)) if outside.size else np.array([1.0])
    b_plus = b[0] * (np.real(np.poly(inside)) if inside.size else np.array([1.0]))
    return d, b_plus, b_minus, np.asarray(den, float)


def _settle(poles: np.ndarray, floor: int = 16, cap: int = 200_000) -> int:
    """Samples for the slowest of ``poles`` to decay by 1e-12."""
    if poles.size == 0:
        return floor
    r = float(np.max(np.abs(poles)))
    if r <= 0:
        return floor
    if r >= 1:
        return cap
    return int(min(max(np.ceil(np.log(1e-12) / np.log(r)), floor), cap))


def stable_inverse(r: np.ndarray, num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """The command (n,) or (n, k) that makes the model ``num/den`` follow ``r``; see the
    module docstring. ``r`` starts and ends at rest (its first and last values are held
    before and after it)."""
    from scipy.signal import lfilter

    r = np.asarray(r, float)
    d, b_plus, b_minus, a = zpetc_parts(num, den)
    x = r - r[0]
    pad = _settle(np.roots(b_plus) if b_plus.size > 1 else np.array([])) + b_minus.size + d
    tail = np.repeat(x[-1:], pad, axis=0)
    ext = np.concatenate([x, tail])
    ext = np.concatenate([ext[d:], np.repeat(ext[-1:], d, axis=0)])     # d cycles earlier
    w = lfilter(a, b_plus, ext, axis=0)
    back = lfilter(b_minus, [1.0], w[::-1], axis=0)[::-1]               # B-(z): backward
    gain = np.sum(b_minus) ** 2
    u = back / gain
    return u[: r.shape[0]] + r[0]


def feedforward_prefilter(r: np.ndarray, model, period: float) -> np.ndarray:
    """Sato's feed-forward (eq. 4) times the 3rd-order Butterworth at ``wn``, done before the
    run: the command ``r'`` that makes a cascade loop without feed-forward answer as the loop
    with it, ``r' = (1 + Kff(s) B(s) / Kpp) r`` (discretised by Tustin)."""
    from scipy.signal import cont2discrete, lfilter, lfilter_zi

    wn, kpp, R = model.wn, model.Kpp, model.R
    bw = np.array([1.0, 2 * wn, 2 * wn ** 2, wn ** 3])
    num = np.polyadd(kpp * bw, wn * np.polymul([1.0, 0.0], np.polymul([1.0, wn], [1.0, wn]))
                     / R)
    b, a, _ = cont2discrete((num, kpp * bw), period, method="bilinear")
    b = np.atleast_1d(np.squeeze(b))
    r = np.asarray(r, float)
    zi = lfilter_zi(b, a).reshape((-1,) + (1,) * (r.ndim - 1)) * r[0]
    return lfilter(b, a, r, axis=0, zi=zi)[0]


def zero_phase_lowpass(x: np.ndarray, period: float, cutoff_hz: float | None = CUTOFF_HZ
                       ) -> np.ndarray:
    """``x`` (n,) or (n, m) through a 2nd-order Butterworth at ``cutoff_hz`` run forward and
    backward (no phase); unchanged for a cutoff of None or 0, at or above Nyquist, or fewer
    than 16 samples."""
    from scipy.signal import butter, sosfiltfilt

    nyquist = 0.5 / period
    if not cutoff_hz or cutoff_hz >= nyquist or np.shape(x)[0] < 16:
        return np.asarray(x, float)
    sos = butter(2, cutoff_hz / nyquist, output="sos")
    return sosfiltfilt(sos, x, axis=0, padtype="constant")
