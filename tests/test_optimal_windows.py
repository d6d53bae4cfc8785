"""The optimal pre-warp's windows where the time law itself is over a limit: left alone."""

from __future__ import annotations

import numpy as np
from scipy.signal import lfilter

from compensation.optimal import optimise

PERIOD = 1e-3
LAG = ([0.1, 0.0], [1.0, -0.9])         # y_k = 0.9 y_(k-1) + 0.1 u_k: a lagging axis


def _kinked_law(n: int = 600, kink: int = 400):
    """One axis at 20 mm/s that turns to 30 mm/s in one sample at ``kink``: its acceleration
    there is 1e4 mm/s^2 and its jerk 1e7 mm/s^3 at the servo period, far over the limits
    below; everywhere else it moves steadily (a first window starts it from rest smoothly)."""
    t = np.arange(n) * PERIOD
    ramp = np.clip(t / 0.1, 0.0, 1.0)
    speed = 20.0 * ramp ** 3 * (10 - 15 * ramp + 6 * ramp ** 2) + np.where(
        np.arange(n) >= kink, 10.0, 0.0)
    q = np.concatenate([[0.0], np.cumsum(speed[1:]) * PERIOD])
    return q[:, None]


def _run(q, limits, law=None):
    def predict(u):
        return lfilter(LAG[0], LAG[1], u - u[0], axis=0) + u[0]

    n = q.shape[0]
    pj = np.zeros((n, 3, 1))
    pj[:, 0, 0] = 1.0                   # the contour error is the axis's own error
    info = {}
    u = optimise(q.copy(), predict, [LAG], q, pj, np.zeros((n, 1)), limits, PERIOD,
                 tolerance=1e-6, passes=1, law=law, info=info)
    return u, info


def test_a_window_where_the_law_exceeds_a_limit_is_left_as_it_was():
    q = _kinked_law()
    limits = (np.array([100.0]), np.array([5e3]), np.array([5e5]))   # mm/s, /s^2, /s^3
    u, info = _run(q, limits)
    # the windows are 150 samples from sample 3, 100 apart: [303, 453) holds the kink, and
    # its first 50 samples belong to no other window that is solved
    assert info["optimal_windows_over_the_law"] == 1, info
    assert info["optimal_windows_solved"] >= 3, info
    assert np.array_equal(u[353:403], q[353:403])
    assert np.max(np.abs(u[:300] - q[:300])) > 1e-3      # the others pre-warped (mm)
    # with limits the kink keeps, the same window is solved and moves those samples
    loose = tuple(x * 1e4 for x in limits)
    u_loose, info_loose = _run(q, loose)
    assert info_loose["optimal_windows_over_the_law"] == 0, info_loose
    assert np.max(np.abs(u_loose[353:403] - q[353:403])) > 1e-3


def test_the_law_not_the_target_decides_which_windows_are_left():
    """``law``: the time law's commands (the pre-warp's target adds Sato's S1/S2 to them)."""
    q = _kinked_law()
    limits = (np.array([100.0]), np.array([5e3]), np.array([5e5]))
    smooth = _kinked_law(kink=10 ** 6)           # the same motion without the kink
    _, info = _run(q, limits, law=smooth)
    assert info["optimal_windows_over_the_law"] == 0, info
