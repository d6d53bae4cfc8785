"""The retimers' view of a blended path (issue 15): the s grid has no sliver intervals, every
axis keeps its own third derivative inside a blend, the jerk before a grid point is the
segment's before it, and back-to-back blends leave no sub-nanometre segment between them."""

from __future__ import annotations

import numpy as np
import pytest

import trajgen
from trajgen.path import SEG_BLEND
from trajgen.retime.blend import blend_path
from trajgen.retime.geometry import axis_grid, grid_for, resolve_features
from trajgen.retime.spans import split_spans
from trajgen.sampling import Sampler

from conftest import MACHINES, toolpath

SATO = MACHINES / "sato_xyc.toml"


def blended(name):
    """A shipped toolpath blended with its machine's [path] defaults, and the machine."""
    m = trajgen.load_machine(SATO)
    p = trajgen.build_path(trajgen.parse(toolpath(name).read_text()))
    b, warnings = blend_path(p, default_tol=m.blend_tol, default_tol_rot=m.blend_tol_rot)
    assert not warnings
    return p, b, m


def quintic_d3(coef, sigma):
    """Third derivative by sigma of the power-basis quintic ``coef`` [power, coordinate]."""
    k = np.arange(3, 6)
    w = k * (k - 1) * (k - 2)
    return (w[None, :, None] * coef[None, 3:, :] * sigma[:, None, None] ** (k - 3)[None, :, None]
            ).sum(axis=1)


@pytest.mark.parametrize("name", ["sato_ellipse", "sato_xc_circle"])
def test_grid_on_a_blended_polyline_has_no_sliver_interval(name):
    _, path, m = blended(name)
    for span in split_spans(path):
        if span.rapid:
            continue
        s = grid_for(path, span, m, dt=0.02, drop_stubs=True)     # jerk-optimal's grid
        s = resolve_features(path, span, Sampler(path, m), s, *m.limit_arrays())
        h = np.diff(s)
        neighbour = np.maximum(np.r_[h[1:], 0.0], np.r_[0.0, h[:-1]])
        assert np.all(h >= 0.01 * neighbour), (h.min(), neighbour[np.argmin(h / neighbour)])


def test_rotary_jerk_in_a_blend_is_not_taken_for_noise_beside_a_large_linear_axis():
    # Z at 3,000 mm, C turning 1 deg/mm then 2 deg/mm: the blend's C''' (rad/mm^3) is far
    # below the rounding of Z (eps * 3,000 mm / h^3) but well above C's own
    text = "G21 G90 G0 X0 Y0 Z3000 C0\nG1 Z3010 C10 F3000\nZ3020 C30\nM2"
    m = trajgen.default_machine()
    path, _ = blend_path(trajgen.build_path(trajgen.parse(text)), 0.01, 1e-4)
    (k,) = np.flatnonzero(path.kind == SEG_BLEND)
    span = [s for s in split_spans(path) if not s.rapid][0]
    sigma = path.length[k] * np.linspace(0.05, 0.95, 19)
    grid = axis_grid(path, span, Sampler(path, m), path.s0[k] + sigma)
    exact = quintic_d3(path.poly[path.poly_index[k]], sigma)[:, 5]   # pose c: machine C
    assert np.abs(exact).max() > 10.0
    inner = np.abs(exact) > 1e-3 * np.abs(exact).max()
    np.testing.assert_allclose(grid.q3[inner, 3], exact[inner], rtol=1e-3)


def test_jerk_before_a_grid_point_comes_from_the_segment_before_it():
    # a line into a blend: at the blend's start q''' jumps from 0 to the quintic's peak;
    # from the left it is the line's (0), from the right the blend's
    text = "G21 G90 G0 X0 Y0 Z0 C0\nG1 X10 F3000\nY10\nM2"
    m = trajgen.default_machine()
    path, _ = blend_path(trajgen.build_path(trajgen.parse(text)), 0.01)
    (k,) = np.flatnonzero(path.kind == SEG_BLEND)
    span = [s for s in split_spans(path) if not s.rapid][0]
    at = np.array([path.s0[k], path.s0[k + 1]])           # the blend's start and end
    sampler = Sampler(path, m)
    right = axis_grid(path, span, sampler, at)
    left = axis_grid(path, span, sampler, at, before=np.full(2, 1e-3))
    peak = np.abs(quintic_d3(path.poly[path.poly_index[k]], np.array([0.0]))[0, :2]).max()
    assert np.abs(right.q3[0, :2]).max() == pytest.approx(peak, rel=1e-2)
    assert np.abs(left.q3[0, :2]).max() == 0.0            # the line before it
    assert np.abs(left.q3[1, :2]).max() == pytest.approx(peak, rel=1e-2)   # the blend's end
    assert np.abs(right.q3[1, :2]).max() == 0.0


@pytest.mark.parametrize("name", ["sato_xc_circle", "sato_ellipse"])
def test_back_to_back_blends_leave_no_sliver_segment(name):
    original, path, m = blended(name)
    ends = path.s0 + path.length
    # by distance: the pose at each segment's two ends (mm, rad)
    q0 = path.evaluate(path.s0, 0, segment=np.arange(len(path)))[0]
    q1 = path.evaluate(ends, 0, segment=np.arange(len(path)))[0]
    dist = np.linalg.norm(q1[:, :3] - q0[:, :3], axis=1) + np.abs(q1[:, 3:] - q0[:, 3:]).sum(1)
    assert dist.min() > 0.9e-6, (dist.min(), path.line[np.argmin(dist)])
    assert np.count_nonzero(path.kind == SEG_BLEND) == len(original) - 1   # every corner
    # the path is unbroken and continuous in curvature across every join, in s and in pose
    np.testing.assert_allclose(path.s0[1:], ends[:-1], rtol=0, atol=1e-9)
    j = np.arange(len(path) - 1)
    left = path.evaluate(path.s0[1:], 2, segment=j)
    right = path.evaluate(path.s0[1:], 2, segment=j + 1)
    for order in range(3):
        assert np.abs(left[order] - right[order]).max() < 1e-6, order
    # within the tolerance, at the same s (mm on X Y Z, rad on C)
    s = np.linspace(0.0, original.total_length, 400_001)
    qb, qp = path.evaluate(s, 0)[0], original.evaluate(s, 0)[0]
    assert np.linalg.norm(qb[:, :3] - qp[:, :3], axis=1).max() <= m.blend_tol
    assert np.abs(qb[:, 3:] - qp[:, 3:]).max() <= m.blend_tol_rot
    assert path.total_length == pytest.approx(original.total_length, abs=1e-9)


def test_a_stub_a_blend_cannot_take_up_stays_with_every_pair_sharing_that_blend(monkeypatch):
    """Where taking up a stub would push a blend outside the tolerance, the stubs on both
    sides of that blend stay, and so do those of the pairs that share a blend restored: the
    path stays unbroken and continuous (forced here: every third blend that took up a stub on
    the X-C circle is reported outside)."""
    import trajgen.retime.blend as blend

    deviation = blend._deviation

    def some_outside(path, j, c, d_in, d_out, coef, tol, tol_rot):
        ratio = deviation(path, j, c, d_in, d_out, coef, tol, tol_rot)
        if np.any(d_in != d_out):            # the call that checks the blends taking up stubs
            ratio = ratio.copy()
            ratio[::3] = 2.0
        return ratio

    monkeypatch.setattr(blend, "_deviation", some_outside)
    p = trajgen.build_path(trajgen.parse(toolpath("sato_xc_circle").read_text()))
    m = trajgen.load_machine(SATO)
    path, _ = blend_path(p, default_tol=m.blend_tol, default_tol_rot=m.blend_tol_rot)
    ends = path.s0 + path.length
    np.testing.assert_allclose(path.s0[1:], ends[:-1], rtol=0, atol=1e-9)
    j = np.arange(len(path) - 1)
    left = path.evaluate(path.s0[1:], 0, segment=j)[0]
    right = path.evaluate(path.s0[1:], 0, segment=j + 1)[0]
    assert np.abs(left - right).max() < 1e-9
    assert path.total_length == pytest.approx(p.total_length, abs=1e-9)
