"""The closed-form reachability passes (trajgen.retime.reach) against the toppra library's
LP-based TOPP-RA on the same grid and limits, and the limits they keep."""

from __future__ import annotations

import numpy as np
import pytest

from trajgen.retime.reach import reach_velocity


def library_toppra(path, grid, v, a):
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    cons = [constraint.JointVelocityConstraint(np.column_stack([-v, v])),
            constraint.JointAccelerationConstraint(np.column_stack([-a, a]))]
    inst = algo.TOPPRA(cons, path, gridpoints=grid, solver_wrapper="seidel")
    _, sd, _ = inst.compute_parameterization(0.0, 0.0)
    return sd


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_same_velocity_as_the_toppra_library(seed):
    import toppra

    rng = np.random.default_rng(seed)
    way = np.cumsum(rng.normal(size=(8, 3)), axis=0)
    path = toppra.SplineInterpolator(np.linspace(0, 1, 8), way)
    grid = np.linspace(0, 1, 301)
    v, a = np.array([1.0, 2.0, 1.5]), np.array([3.0, 2.0, 4.0])
    q1, q2 = path(grid, 1), path(grid, 2)
    xmax = np.min((v / np.abs(q1)) ** 2, axis=1)
    x = reach_velocity(grid, q1, q2, xmax, a)
    sd = np.sqrt(x)
    ref = library_toppra(path, grid, v, a)
    assert np.max(np.abs(sd - ref)) < 1e-5 * np.max(ref)
    # the limits hold at every grid point (collocation: u on the interval after each point)
    u = np.diff(x) / (2 * np.diff(grid))
    for k in (0, 1):     # at the start and (first-order interpolation) the end of each
        acc = q1[k:k + 300] * u[:, None] + q2[k:k + 300] * x[k:k + 300, None]
        assert np.all(np.abs(acc) <= a * (1 + 1e-9)), k
    assert np.all(np.abs(q1 * sd[:, None]) <= v * (1 + 1e-9))


def test_an_axis_that_only_curves_and_the_feed_alone():
    grid = np.linspace(0.0, 1.0, 101)
    q1 = np.column_stack([np.ones(101), np.zeros(101)])
    q2 = np.column_stack([np.zeros(101), np.full(101, 2.0)])   # |q2 x| <= a on axis 2
    x = reach_velocity(grid, q1, q2, np.full(101, 100.0), np.array([10.0, 1.0]))
    assert x.max() == pytest.approx(0.5)
    assert x[0] == 0.0 and x[-1] == 0.0
    free = reach_velocity(grid, np.zeros((101, 0)), np.zeros((101, 0)), np.full(101, 4.0),
                          np.zeros(0))
    assert free[1:-1] == pytest.approx(4.0)
