"""Geometry: samples on the programmed lines and arcs, analytic derivatives, stops."""

from __future__ import annotations

import math

import numpy as np
import pytest

import trajgen
from trajgen.path import SEG_ARC, SEG_LINE, SEG_RAPID, build_path


def path_of(text: str, **kw):
    return build_path(trajgen.parse(text), **kw)


def test_s_strictly_increasing_and_no_duplicates():
    # the program starts at its first coordinates, so the first G0 has no length either
    p = path_of("G21 G0 X0 Y0\nG1 X10 F100\nX10\nG2 X20 Y0 I5 J0\nG1 Y5\nG4 P1\nG1 Y6\nM2")
    assert np.all(np.diff(p.s) > 0)
    assert len(p) == 4  # zero-length moves and the dwell make no segment
    assert p.line.tolist() == [2, 4, 5, 7]
    assert p.dwell_after[2] == 1.0 and p.stop_after[2]


def test_lines_and_arcs_lie_on_the_programmed_geometry():
    p = path_of("G21 G0 X0 Y0 Z0\nG0 X1\nG3 X11 Y10 I10 J0 F100\nG18 G2 X21 Z0 I5 K0\nM2")
    assert p.kind.tolist() == [SEG_RAPID, SEG_ARC, SEG_ARC]
    arc = p.kind == SEG_ARC
    on_arc = np.isin(p.segment, np.flatnonzero(arc))
    q = p.pose[on_arc]
    seg = p.segment[on_arc]
    first = seg == 1
    assert np.abs(np.hypot(q[first, 0] - 11, q[first, 1]) - 10).max() < 1e-12
    second = seg == 2
    assert np.abs(np.hypot(q[second, 0] - 16, q[second, 2]) - 5).max() < 1e-12


def test_arc_chord_tolerance():
    p = path_of("G21 G0 X10 Y0\nG3 X-10 Y0 I-10 J0 F100\nM2", chord_tol=1e-3)
    q = p.pose[p.segment == 0][:, :2]
    mid = 0.5 * (q[1:] + q[:-1])
    sagitta = 10 - np.hypot(mid[:, 0], mid[:, 1])
    assert sagitta.max() <= 1e-3 + 1e-12
    assert sagitta.max() > 0.5e-3  # not needlessly fine


def test_s_is_arc_length_and_derivatives_match_differences():
    p = path_of("G21 G0 X10 Y0 Z0\nG3 X10 Y0 Z6 I-10 J0 P2 F100\nM2")
    length = math.hypot(2 * 2 * math.pi * 10, 6)
    assert p.total_length == pytest.approx(length)
    s = np.linspace(0.1, length - 0.1, 50)
    h = 1e-4
    q, d1, d2, d3 = p.evaluate(s, 3)
    qp, qm = p.evaluate(s + h, 0)[0], p.evaluate(s - h, 0)[0]
    np.testing.assert_allclose(d1, (qp - qm) / (2 * h), atol=1e-7)
    np.testing.assert_allclose(d2, (qp - 2 * q + qm) / h ** 2, atol=1e-4)
    d2p, d2m = p.evaluate(s + h, 2)[2], p.evaluate(s - h, 2)[2]
    np.testing.assert_allclose(d3, (d2p - d2m) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(d1[:, :3], axis=1), 1.0, atol=1e-12)


def test_rotary_only_moves_measure_s_in_radians():
    p = path_of("G21 G0 X50 C0\nG1 C90 F1800\nM2")
    assert p.rotary_only[0]
    assert p.total_length == pytest.approx(math.pi / 2)
    assert p.feed[0] == pytest.approx(math.radians(1800) / 60)


def test_exact_stops_reversal_dwell_g61_rapid_and_end():
    p = path_of("G21 G0 X0 Y0\nG0 Y1\nG1 X10 F100\nX0\nX5\nG4 P0.1\nX6\nG61 X7\nG64 X8\nM2")
    kinds = p.kind.tolist()
    assert kinds[0] == SEG_RAPID and all(k == SEG_LINE for k in kinds[1:])
    # rapid end, reversal, reversal, dwell, (none), G61 on X7, program end
    assert p.stop_after.tolist() == [True, True, True, True, False, True, True]
    assert p.corner_deg[1] == pytest.approx(180.0)
    assert p.exact_stop[0] and p.exact_stop[-1]


def test_inverse_time_feed_becomes_path_speed():
    p = path_of("G21 G0 X0\nG93 G1 X30 F4\nM2")
    assert p.duration[0] == pytest.approx(15.0)
    assert p.feed[0] == pytest.approx(2.0)
