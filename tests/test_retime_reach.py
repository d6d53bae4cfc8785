"""The closed-form reachability passes (trajgen.retime.reach) against the toppra library's
LP-based TOPP-RA on the same grid and limits, and the limits they keep."""

from __future__ import annotations

import re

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


def test_the_slowed_fallback_keeps_every_limit():
    """A law over its limits, stretched uniformly in time by slowed_within, keeps them."""
    import trajgen
    from trajgen.retime.core import (Context, check_limits, on_grid, sample_law,
                                     slowed_within)
    from trajgen.retime.spans import split_spans
    from trajgen.retime.toppra_ import velocity_law
    from trajgen.sampling import Sampler

    m = trajgen.default_machine()
    path = trajgen.build_path(trajgen.parse("G21 G90 G1 X0 Y0 C0 F6000\nG2 X20 Y0 R10 C90\nM2"))
    v, a, j = m.limit_arrays()
    ctx = Context(path, m, Sampler(path, m), 1e-3, v, a, j)
    span = split_spans(path)[0]
    s = np.linspace(span.s0, span.s1, 200)
    law = velocity_law(s, np.full(200, 100.0) * np.sin(np.linspace(0, np.pi, 200)))
    _, _, values = sample_law(on_grid(law, 1e-3), ctx)
    worst = check_limits(values, 1e-3, v, a, j)
    assert worst is not None and worst[0] > 2
    slow = slowed_within(ctx, law, worst, line=7)
    _, _, values = sample_law(on_grid(slow, 1e-3), ctx)
    assert check_limits(values, 1e-3, v, a, j) is None
    assert slow.duration > law.duration
    # the warning names where, what was over and by how much, and the factor
    name = m.axis_names[worst[1]]
    quantity = {1: "velocity", 2: "acceleration", 3: "jerk"}[worst[3]]
    assert ctx.info["warnings"][0].startswith(f"line 7: the solver: a span's law reached "
                                              f"{name} {quantity} {worst[0]:.4g}x its limit")
    c = float(re.search(r"slowed ([0-9.]+)x", ctx.info["warnings"][0]).group(1))
    assert slow.duration == pytest.approx(law.duration * c, rel=1e-3)


def test_the_compiled_passes_and_the_python_ones_agree():
    from trajgen.retime import reach

    rng = np.random.default_rng(5)
    n = 2000
    grid = np.cumsum(rng.uniform(0.01, 0.1, n))
    q1 = rng.normal(size=(n, 3))
    q2 = rng.normal(size=(n, 3)) * 5
    xmax = rng.uniform(1.0, 50.0, n)
    a = np.array([3.0, 5.0, 2.0])
    fast = reach_velocity(grid, q1, q2, xmax, a)
    saved = list(reach._PASSES)
    reach._PASSES[:] = [None]            # as without numba
    try:
        slow = reach_velocity(grid, q1, q2, xmax, a)
    finally:
        reach._PASSES[:] = saved
    assert np.array_equal(fast, slow)
    assert fast.max() > 0
