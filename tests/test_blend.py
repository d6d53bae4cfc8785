"""Corner blending (G64 by default): within the tolerance of the corner, continuous in
curvature, on the linear and the rotary axes; G61 stops exactly; long polylines do not stop."""

from __future__ import annotations

import time

import numpy as np
import pytest

import trajgen
from trajgen.errors import MachineConfigError
from trajgen.machine import machine_from_dict
from trajgen.path import SEG_BLEND
from trajgen.retime.blend import blend_path
from trajgen.retime.spans import split_spans

from conftest import MACHINES

VMC = MACHINES / "vmc_xyc.toml"


def path_of(text):
    return trajgen.build_path(trajgen.parse(text))


def min_distance(points, corner):
    return float(np.linalg.norm(points - corner[None, :], axis=1).min())


def dense(path, n=200_001):
    s = np.linspace(0.0, path.total_length, n)
    return s, path.evaluate(s, 2)


def test_machine_default_blends_g64_without_p_within_the_tolerance():
    p = path_of("G21 G90 G64 G1 X0 Y0 F3000\nX50\nY50\nX0\nM2")
    b, warnings = blend_path(p, default_tol=0.01, default_tol_rot=1e-4)
    assert not warnings
    assert np.count_nonzero(b.kind == SEG_BLEND) == 2
    _, (q, _, _) = dense(b)
    for corner in ([50.0, 0.0], [50.0, 50.0]):
        d = min_distance(q[:, :2], np.array(corner))
        assert 0.005 < d <= 0.01             # cut, within the tolerance, not needlessly close
    assert len(split_spans(b)) == 1          # no stop at the corners


def test_program_p_and_option_override_the_default_and_g61_stops():
    text = "G21 G90 G1 X0 Y0 F3000\nG64 P0.05\nX50\nY50\nM2"
    corner = np.array([50.0, 0.0])
    b, _ = blend_path(path_of(text), default_tol=0.01)
    assert 0.03 < min_distance(dense(b)[1][0][:, :2], corner) <= 0.05
    b, _ = blend_path(path_of(text), 0.2, default_tol=0.01)
    assert 0.1 < min_distance(dense(b)[1][0][:, :2], corner) <= 0.2
    exact = path_of(text.replace("G64 P0.05", "G61"))
    b, _ = blend_path(exact, default_tol=0.01)
    assert b is exact and len(split_spans(b)) == 2
    # no default, no P: today's exact corners
    plain = path_of("G21 G90 G1 X0 Y0 F3000\nX50\nY50\nM2")
    assert blend_path(plain)[0] is plain


def test_curvature_is_continuous_across_every_join():
    rng = np.random.default_rng(3)
    pts = np.cumsum(rng.uniform(0.5, 2.0, (40, 2)) * rng.choice([-1, 1], (40, 2)), axis=0)
    lines = ["G21 G90 G1 X0 Y0 F2000"] + [f"X{x:.4f} Y{y:.4f}" for x, y in pts]
    lines += ["G2 X{:.4f} Y{:.4f} R20".format(pts[-1, 0] + 5, pts[-1, 1]), "G1 Y0", "M2"]
    p = path_of("\n".join(lines))
    b, _ = blend_path(p, 0.005)
    k = np.flatnonzero(~b.stop_after[:-1])
    s = b.s0[k + 1]
    left = b.evaluate(s, 2, segment=k)
    right = b.evaluate(s, 2, segment=k + 1)
    for order in range(3):
        assert np.abs(left[order] - right[order]).max() < 1e-6, order
    # within the tolerance everywhere, at the same s
    ss = np.linspace(0.0, p.total_length, 400_001)
    dev = np.linalg.norm(b.evaluate(ss, 0)[0][:, :3] - p.evaluate(ss, 0)[0][:, :3], axis=1)
    assert dev.max() <= 0.005
    assert b.total_length == pytest.approx(p.total_length, abs=1e-9)


def test_rotary_axes_blend_within_their_own_tolerance():
    text = "G21 G90 G1 X0 Y0 A0 C0 F1000\nX20 A10 C5\nX40 A0 C20\nY20 A-10 C30\nM2"
    p = path_of(text)
    tol_rot = np.radians(0.01)
    b, _ = blend_path(p, 0.05, tol_rot)
    assert np.count_nonzero(b.kind == SEG_BLEND) == 2
    ss = np.linspace(0.0, p.total_length, 200_001)
    qb, qp = b.evaluate(ss, 0)[0], p.evaluate(ss, 0)[0]
    assert np.abs(qb[:, 3:] - qp[:, 3:]).max() <= tol_rot
    assert np.linalg.norm(qb[:, :3] - qp[:, :3], axis=1).max() <= 0.05
    # continuous second derivative of A and C (the tool axis turns smoothly)
    k = np.flatnonzero(~b.stop_after[:-1])
    left = b.evaluate(b.s0[k + 1], 2, segment=k)[2]
    right = b.evaluate(b.s0[k + 1], 2, segment=k + 1)[2]
    assert np.abs(left - right).max() < 1e-6


def test_a_long_cam_polyline_does_not_stop_at_every_vertex():
    n = 50_000
    th = np.linspace(0.0, 40 * np.pi, n)
    r = 30 + 10 * np.sin(7 * th / 40)
    body = "\n".join(f"X{x:.4f} Y{y:.4f}" for x, y in zip(r * np.cos(th), r * np.sin(th)))
    p = path_of("G21 G90 G1 X30 Y0 F3000\n" + body + "\nM2")
    assert len(split_spans(p)) > n // 2          # unblended: a stop at every vertex
    t0 = time.perf_counter()
    b, _ = blend_path(p, default_tol=0.01)
    elapsed = time.perf_counter() - t0
    assert len(split_spans(b)) == 1
    assert elapsed < 60.0           # linear: about 1 s on this machine (unloaded)


def test_machine_file_path_section():
    table = {"name": "m", "kinematics": {"type": "xyc", "rotation_center": [0, 0]},
             "axes": {a: {"units": u, "v_max": 1, "a_max": 1, "j_max": 1}
                      for a, u in (("X", "mm"), ("Y", "mm"), ("Z", "mm"), ("C", "deg"))}}
    m = machine_from_dict(table)
    assert m.blend_tol == 0.01 and m.blend_tol_rot == pytest.approx(np.radians(0.01))
    m = machine_from_dict({**table, "path": {"blend_tol": 0.002, "blend_tol_rot": 0.1}})
    assert m.blend_tol == 0.002 and m.blend_tol_rot == pytest.approx(np.radians(0.1))
    with pytest.raises(MachineConfigError, match="path.blend_tol"):
        machine_from_dict({**table, "path": {"blend_tol": -1}})


def test_convert_blends_by_default_and_keeps_the_limits():
    from trajgen.retime.core import check_limits

    th = np.linspace(0.0, 2 * np.pi, 201)[1:]      # a circle of R 50 as 200 chords
    text = "G21 G90 G1 X50 Y0 F6000\n" + "\n".join(
        f"X{50 * np.cos(t):.4f} Y{50 * np.sin(t):.4f}" for t in th) + "\nM2"
    blended = trajgen.convert(text, VMC, retime="toppra", allow_limit_exceed=True)
    exact = trajgen.convert(text, VMC, retime="toppra", blend_tol=0.0,
                            allow_limit_exceed=True)
    assert blended.summary["duration_s"] < 0.5 * exact.summary["duration_s"]
    v, a, j = blended.machine.limit_arrays()
    assert check_limits(blended.trajectory.values, 1e-3, v, a, j, orders=(1, 2)) is None
