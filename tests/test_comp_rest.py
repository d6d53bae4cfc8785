"""The default compensation ends at rest: the machine holds the file's last sample after it, so
a command that ends moving stops in one period (a jerk step the headroom loop used to buy off
by stretching the law 6.1x on this program)."""

import numpy as np
import pytest

import trajgen
from trajgen.stages.check import REST

PROGRAM = "G21 G90\nG0 X0 Y0 C0\nG1 X8 Y2 C20 F1200\nG1 X2 Y6 C-10\nG1 X0 Y0 C0\nM2"


def _peaks_with_rest(values: np.ndarray, period: float) -> list[np.ndarray]:
    """|d^k u / dt^k| per axis (k = 1..3) by differences, the file held at rest on both
    sides (as the final check sees it)."""
    held = np.concatenate([np.repeat(values[:1], REST, 0), values,
                           np.repeat(values[-1:], REST, 0)])
    return [np.max(np.abs(np.diff(held, k, axis=0)), axis=0) / period ** k for k in (1, 2, 3)]


@pytest.mark.slow
def test_the_default_compensation_ends_at_rest_without_stretching_the_law():
    machine = trajgen.default_machine()
    r = trajgen.convert(PROGRAM, period=0.002)
    assert r.summary["compensate"] == "optimal"
    # the law is not slowed for the stop (it was 6.1x with a free last window)
    assert r.summary["time_scale"] < 1.5
    values = r.trajectory.values
    limits = machine.limit_arrays()
    peaks = _peaks_with_rest(values, 0.002)
    for order, (peak, limit) in enumerate(zip(peaks, limits), start=1):
        assert np.all(peak <= limit * 1.01), (order, peak / limit)
    # the last samples are at rest: their steps are tiny against one period at v_max
    tail = np.abs(np.diff(values[-4:], axis=0)) / 0.002
    assert np.all(tail <= 1e-3 * limits[0])


def test_the_last_window_keeps_the_start_commands_end():
    """``optimise`` on a toy problem whose reference is still moving at the end (so that a
    free last window would move its end to lead it): the last three commands are u0's."""
    from compensation.optimal import optimise

    n, period = 400, 1e-3
    t = np.arange(n) * period
    ref = np.column_stack([np.sin(2 * np.pi * t), np.cos(2 * np.pi * t)]) * 5.0
    lag = np.vstack([ref[:1], ref[:-1]])                   # a one-sample delay model
    models = [(np.array([0.0, 1.0]), np.array([1.0, 0.0]))] * 2
    pj = np.repeat(np.eye(3)[None, :, :2], n, axis=0)      # tool point = (x, y, 0)
    tj = np.zeros((n, 2))
    limits = (np.full(2, 1e3), np.full(2, 1e5), np.full(2, 1e8))

    def predict(u):
        return np.vstack([u[:1], u[:-1]])

    u = optimise(lag, predict, models, ref, pj, tj, limits, period, window=100,
                 tolerance=1e-9, passes=1)
    assert not np.allclose(u, lag)                         # it did change the command
    np.testing.assert_array_equal(u[-3:], lag[-3:])
