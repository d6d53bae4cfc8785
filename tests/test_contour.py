"""Contour error: Wen's bounded search against the exact distance, and both against closed
forms."""

from __future__ import annotations

import numpy as np
import pytest

import trajgen
from compensation.contour import exact_contour_error, tracking_error, wen_contour_error
from trajgen.simulate import reference_polyline

PERIOD = 1e-3


def circle_case(radius=50.0, speed=50.0, lag=0.01, offset=lambda th: 0.01 * np.sin(3 * th)):
    """Reference points on a circle at ``speed`` mm/s; actual points ``lag`` s late and off the
    circle radially by ``offset(theta)`` mm."""
    t = np.arange(int(2 * np.pi * radius / speed / PERIOD)) * PERIOD
    th = speed * t / radius
    ref = np.column_stack([radius * np.cos(th), radius * np.sin(th), np.zeros_like(th)])
    th_a = speed * np.maximum(t - lag, 0) / radius
    r_a = radius + offset(th_a)
    act = np.column_stack([r_a * np.cos(th_a), r_a * np.sin(th_a), np.zeros_like(th_a)])
    return ref, act, np.abs(offset(th_a))


def test_exact_contour_error_of_a_circle_is_the_radial_offset():
    program = "G21 G90 G17 G0 X50 Y0 Z0 C0\nG3 X50 Y0 I-50 J0 F3000\nM2"
    m = trajgen.default_machine()
    path = trajgen.build_path(trajgen.parse(program))
    poly = reference_polyline(path, m)
    assert np.max(np.abs(np.hypot(poly[:, 0], poly[:, 1]) - 50.0)) < 1e-12   # on the arc
    _, act, truth = circle_case()
    err = exact_contour_error(act, poly)
    assert np.max(np.abs(err.size - truth)) < 1.1e-6          # the chords: within 1 nm
    # the vector points from the path to the actual point
    radial = act[:, :2] / np.linalg.norm(act[:, :2], axis=1, keepdims=True)
    along = np.sum(err.vector[:, :2] * radial, axis=1)
    big = truth > 1e-3
    assert np.allclose(np.abs(along[big]), err.size[big], rtol=1e-6)


def test_wen_agrees_with_the_exact_error_on_a_smooth_path():
    ref, act, truth = circle_case()
    wen = wen_contour_error(act, ref)
    program = "G21 G90 G17 G0 X50 Y0 Z0 C0\nG3 X50 Y0 I-50 J0 F3000\nM2"
    poly = reference_polyline(trajgen.build_path(trajgen.parse(program)),
                              trajgen.default_machine())
    exact = exact_contour_error(act, poly)
    assert np.all(np.abs(wen.size - exact.size) <= np.maximum(0.01 * exact.size, 1e-5))
    # the search is bounded by the tracking error: the lag is 0.5 mm = 10 reference points
    assert np.max(tracking_error(act, ref)) == pytest.approx(0.5, rel=0.05)
    assert np.max(np.abs(wen.nearest - np.arange(ref.shape[0]))) <= 11


def test_wen_overestimates_at_a_sharp_corner_where_the_tangent_misleads():
    # reference along x to the corner (10, 0), then along y, 0.05 mm a sample; the actual
    # points 5 um inside the corner on both legs: exact 5 um everywhere; at the corner Wen's
    # tangent is the diagonal of its neighbours, and the error across it is 5 sqrt(2) um
    leg = np.linspace(0, 10, 201)
    ref = np.concatenate([np.column_stack([leg, np.zeros(201)]),
                          np.column_stack([np.full(200, 10.0), leg[1:]])])
    ref = np.column_stack([ref, np.zeros(ref.shape[0])])
    act = ref + np.array([-0.005, 0.005, 0.0])
    exact = exact_contour_error(act, ref)
    wen = wen_contour_error(act, ref)
    inner = slice(1, -1)                   # (beyond the path's two ends, both see its end)
    assert np.allclose(exact.size[inner], 0.005, rtol=1e-9)
    corner = 200
    assert wen.size[corner] == pytest.approx(0.005 * np.sqrt(2), rel=1e-6)
    index = np.arange(ref.shape[0])
    away = (np.abs(index - corner) > 2) & (index > 0) & (index < index[-1])
    assert np.allclose(wen.size[away], 0.005, rtol=1e-9)


def test_a_stationary_reference_is_a_point():
    ref = np.tile([[1.0, 2.0, 3.0]], (50, 1))
    act = ref + np.array([0.0, 0.003, 0.004])
    for err in (wen_contour_error(act, ref), exact_contour_error(act, ref)):
        assert np.allclose(err.size, 0.005)
