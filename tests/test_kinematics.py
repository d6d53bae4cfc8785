"""Kinematics: round trips, hand-computed poses, Jacobians, failures with their sample index."""

from __future__ import annotations

import math

import numpy as np
import pytest

import kinematics
from kinematics import KinematicsError
from kinematics.orientation import (left_jacobian, matrix_to_rotvec, rotvec_from_tt,
                                    rotvec_to_matrix, rpy_from_matrix, rpy_matrix, tool_axis,
                                    tt_from_axis, tt_from_matrix, tt_from_rotvec, tt_matrix)
from kinematics.trt import TRT
from trajgen.machine import load_machine

from conftest import MACHINES

RNG = np.random.default_rng(12)
N = 10_000


def machine(name):
    return load_machine(MACHINES / f"{name}.toml")


def pmm_poses(n, tilt_deg=30.0, rng=RNG):
    return np.column_stack([rng.uniform(-150, 150, n), rng.uniform(-150, 150, n),
                            rng.uniform(-1300, -1000, n), rng.uniform(-np.pi, np.pi, n),
                            np.radians(tilt_deg) * np.sqrt(rng.uniform(0, 1, n))])


def hexapod_poses(n, rng=RNG):
    return np.column_stack([rng.uniform(-100, 100, (n, 2)), rng.uniform(700, 900, n),
                            np.radians(15) * rng.uniform(-1, 1, (n, 3))])


# ---------------------------------------------------------------- orientation


def test_orientation_conventions_against_scipy():
    from scipy.spatial.transform import Rotation

    phi, theta, sigma = RNG.uniform(-3, 3, 500), RNG.uniform(0.01, 3.1, 500), RNG.uniform(-3, 3, 500)
    R = tt_matrix(phi, theta, sigma)
    ref = Rotation.from_euler("ZYZ", np.column_stack([phi, theta, sigma - phi])).as_matrix()
    np.testing.assert_allclose(R, ref, atol=1e-14)
    p2, t2, s2 = tt_from_matrix(R)
    np.testing.assert_allclose(tt_matrix(p2, t2, s2), R, atol=1e-12)
    np.testing.assert_allclose(R[:, :, 2], tool_axis(phi, theta), atol=1e-14)
    a, b, c = RNG.uniform(-3, 3, 500), RNG.uniform(-1.5, 1.5, 500), RNG.uniform(-3, 3, 500)
    np.testing.assert_allclose(rpy_matrix(a, b, c),
                               Rotation.from_euler("xyz", np.column_stack([a, b, c])).as_matrix(),
                               atol=1e-14)
    np.testing.assert_allclose(np.column_stack(rpy_from_matrix(rpy_matrix(a, b, c))),
                               np.column_stack([a, b, c]), atol=1e-12)
    r = RNG.normal(0, 1, (500, 3))
    np.testing.assert_allclose(rotvec_to_matrix(r), Rotation.from_rotvec(r).as_matrix(), atol=1e-14)
    np.testing.assert_allclose(rotvec_to_matrix(matrix_to_rotvec(rotvec_to_matrix(r))),
                               rotvec_to_matrix(r), atol=1e-12)


def test_torsion_free_rotation_vector_is_regular_at_zero_tilt():
    phi = RNG.uniform(-3, 3, 200)
    theta = np.concatenate([np.zeros(100), RNG.uniform(0, 0.6, 100)])
    r = rotvec_from_tt(phi, theta)
    assert np.all(r[:, 2] == 0)
    np.testing.assert_allclose(rotvec_to_matrix(r), tt_matrix(phi, theta, 0.0), atol=1e-14)
    p2, t2 = tt_from_rotvec(r)
    np.testing.assert_allclose(t2, theta, atol=1e-15)
    ok = theta > 0
    np.testing.assert_allclose(np.angle(np.exp(1j * (p2[ok] - phi[ok]))), 0, atol=1e-12)
    p3, t3 = tt_from_axis(tool_axis(phi, theta))
    np.testing.assert_allclose(t3, theta, atol=1e-7)


def test_left_jacobian_against_differences():
    r = RNG.normal(0, 0.8, (50, 3))
    h = 1e-7
    J = left_jacobian(r)
    for k in range(3):
        d = np.zeros(3)
        d[k] = h
        dR = (rotvec_to_matrix(r + d) - rotvec_to_matrix(r - d)) / (2 * h)
        W = dR @ np.transpose(rotvec_to_matrix(r), (0, 2, 1))   # [J_l e_k]x
        w = np.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], axis=1)
        np.testing.assert_allclose(w, J[:, :, k], atol=1e-7)


# ---------------------------------------------------------------- round trips


@pytest.mark.parametrize("name,poses", [
    ("pmm", lambda: pmm_poses(N)),
    ("pmm_ring", lambda: pmm_poses(N, 20.0)),
    ("hexapod", lambda: hexapod_poses(N)),
])
def test_parallel_round_trips(name, poses):
    """Random poses of the workspace, each from a guess off by 1 mm and 0.01 rad."""
    k = machine(name).kinematics
    P = poses()
    L = k.inverse(P)
    noise = [1, 1, 1] + [0.01] * (P.shape[1] - 3)
    back = k.forward(L, guess=P + RNG.normal(0, noise, P.shape))
    assert np.abs(back[:, :3] - P[:, :3]).max() < 1e-9
    if name == "hexapod":
        assert np.abs(np.angle(np.exp(1j * (back[:, 3:] - P[:, 3:])))).max() < 1e-10
    else:  # compare tool axes: the azimuth is undefined at zero tilt
        assert np.abs(back[:, 4] - P[:, 4]).max() < 1e-10
        assert np.abs(tool_axis(back[:, 3], back[:, 4]) - tool_axis(P[:, 3], P[:, 4])).max() < 1e-10
    assert np.abs(k.inverse(back) - L).max() < 1e-9


def trajectory(name, n=20000):
    t = np.arange(n) * 1e-3
    if name == "hexapod":
        return np.column_stack([60 * np.sin(t), 40 * np.cos(0.7 * t) - 40, 800 + 50 * np.sin(0.3 * t),
                                np.radians(10) * np.sin(t), np.radians(8) * np.cos(0.4 * t),
                                np.radians(12) * np.sin(0.2 * t)])
    tilt = 12 if name == "pmm_ring" else 25
    return np.column_stack([60 * np.sin(t), 40 * np.cos(0.7 * t) - 40, -1150 + 50 * np.sin(0.3 * t),
                            0.9 * t, np.radians(tilt) * (1 - np.cos(t)) / 2])  # from zero tilt


@pytest.mark.parametrize("name", ["pmm", "pmm_ring", "hexapod"])
def test_forward_along_a_trajectory_from_home(name):
    """No guess: the first sample from home, the others along the samples."""
    k = machine(name).kinematics
    P = trajectory(name)
    back = k.forward(k.inverse(P))
    assert np.abs(back[:, :3] - P[:, :3]).max() < 1e-9
    if name == "hexapod":
        assert np.abs(back[:, 3:] - P[:, 3:]).max() < 1e-10
    else:
        assert np.abs(back[:, 4] - P[:, 4]).max() < 1e-10
        defined = P[:, 4] > 1e-3   # the azimuth is continuous (unwrapped) wherever defined
        assert np.abs(back[defined, 3] - P[defined, 3]).max() < 1e-7


def test_trt_round_trips_and_branches():
    for kind in ("ac", "bc"):
        k = machine(f"trt_{kind}").kinematics
        n = N
        lo = -1.5 if kind == "ac" else -1.5
        axes = np.column_stack([RNG.uniform(-300, 300, (n, 3)), RNG.uniform(lo, 0.5, n),
                                RNG.uniform(-12, 12, n)])
        poses = k.forward(axes)
        back = k.inverse(poses, guess=axes)          # branch nearest the programmed angles
        np.testing.assert_allclose(back, axes, atol=1e-9)
        again = k.forward(back)
        assert np.abs(again[:, :3] - poses[:, :3]).max() < 1e-9
        assert np.abs(again[:, 3:] - poses[:, 3:]).max() < 1e-10


def test_trt_branch_continuity_and_c_unwrap():
    k = TRT("ac", (0, 20, -50), 100.0, True)
    t = np.linspace(0, 1, 2001)
    A = np.radians(-30) * np.sin(2 * np.pi * t) - np.radians(5)   # tilt stays negative...
    C = np.radians(720) * t                                         # ... while C turns twice
    axes = np.column_stack([np.zeros((t.size, 3)), A, C])
    poses = k.forward(axes)
    back = k.inverse(poses, guess=axes[0])            # only the first sample is guided
    np.testing.assert_allclose(back[:, 3:], axes[:, 3:], atol=1e-9)
    assert np.max(np.abs(np.diff(back[:, 4]))) < np.radians(5)       # no 360 deg jumps


def test_trt_pass_through_vertical_keeps_c():
    k = TRT("ac", (0, 0, 0), 0.0, True)
    A = np.linspace(np.radians(10), np.radians(-10), 201)   # crosses the vertical tool axis
    axes = np.column_stack([np.zeros((201, 3)), A, np.full(201, 0.7)])
    back = k.inverse(k.forward(axes), guess=axes[0])
    np.testing.assert_allclose(back[:, 3], A, atol=1e-9)
    np.testing.assert_allclose(back[:, 4], 0.7, atol=1e-9)


def test_urdf_agrees_with_closed_forms():
    xyc = machine("sato_xyc").kinematics
    urdf = machine("xyc_urdf").kinematics
    axes = np.column_stack([RNG.uniform(-200, 200, (300, 3)), RNG.uniform(-7, 7, 300)])
    np.testing.assert_allclose(urdf.forward(axes), xyc.forward(axes), atol=1e-9)
    # inverse along a smooth random walk (each sample starts from the previous solution)
    walk = np.cumsum(RNG.normal(0, 0.2, (N, 4)), axis=0) * [1, 1, 1, 0.01]
    poses = xyc.forward(walk)
    np.testing.assert_allclose(urdf.inverse(poses, guess=walk[0]), walk, atol=1e-9)

    from kinematics.urdf import URDF

    trt = TRT("ac", (0, 20, -50), 100.0, True)
    u = URDF(MACHINES / "trt_ac.urdf", ["X", "Y", "Z", "A", "C"], orientation=True)
    # tilts away from the vertical, where a guess off by 0.01 rad could sit on the other branch
    axes = np.column_stack([RNG.uniform(-200, 200, (N, 3)), RNG.uniform(-1.5, -0.05, N),
                            RNG.uniform(-6, 6, N)])
    np.testing.assert_allclose(u.forward(axes), trt.forward(axes), atol=1e-9)
    some = axes[:500]
    np.testing.assert_allclose(u.inverse(trt.forward(some), guess=some + 0.01), some, atol=1e-9)
    walk = np.cumsum(RNG.normal(0, 0.2, (N, 5)), axis=0) * [1, 1, 1, 0.002, 0.01] + \
        [0, 0, 0, -0.6, 0]
    np.testing.assert_allclose(u.inverse(trt.forward(walk), guess=walk[0]), walk, atol=1e-9)


# ---------------------------------------------------------------- hand-computed cases


def test_trt_hand_computed():
    # AC, conventional directions: A = -90 deg tilts the table so that the workpiece +y axis
    # points up: the tool axis in the workpiece frame is +y
    k = TRT("ac", (0.0, 0.0, 0.0), 0.0, True)
    pose = k.forward([[0.0, 0.0, 0.0, math.radians(-90), 0.0]])[0]
    np.testing.assert_allclose(pose[3:], [0, 1, 0], atol=1e-15)
    # a workpiece point (0, 0, 10) on the C axis is then at machine y = -10 ... wait: with the
    # table tilted by +90 deg about x (s A = +90), z goes to -y
    axes = k.inverse([[0.0, 0.0, 10.0, 0.0, 1.0, 0.0]], guess=[0, 0, 0, math.radians(-90), 0])
    np.testing.assert_allclose(axes[0], [0, -10, 0, math.radians(-90), 0], atol=1e-12)
    # pivot and tool length: A = C = 0, the tip at the workpiece origin is the pivot, and Z adds
    # the tool length
    k2 = TRT("bc", (15.0, 0.0, -40.0), 100.0, True)
    np.testing.assert_allclose(k2.inverse([[0, 0, 0, 0, 0, 1]], guess=[0, 0, 0, 0, 0])[0],
                               [15, 0, 60, 0, 0], atol=1e-12)


def test_pmm_home_pose_lengths():
    k = machine("pmm").kinematics
    L = k.inverse([[0, 0, -1150, 0, 0]])[0]
    a = np.array([-680, 0, 0.0])
    b = np.array([-190, 0, 180.0])
    assert L[0] == pytest.approx(np.linalg.norm(np.array([0, 0, -1150]) + b - a), abs=1e-12)


# ---------------------------------------------------------------- Jacobians


@pytest.mark.parametrize("name,poses", [
    ("pmm", lambda: pmm_poses(200)),
    ("pmm_ring", lambda: pmm_poses(200, 20.0)),
    ("hexapod", lambda: hexapod_poses(200)),
    ("trt_ac", None),
])
def test_jacobians_against_finite_differences(name, poses):
    k = machine(name).kinematics
    if poses is None:
        axes = np.column_stack([RNG.uniform(-100, 100, (200, 3)), RNG.uniform(-1.2, 0.4, 200),
                                RNG.uniform(-3, 3, 200)])
        P = k.forward(axes)
        analytic = k.jacobian(P, guess=axes)
        h = 1e-6
        for j in range(3):  # the tip columns, by central differences
            d = np.zeros(6)
            d[j] = h
            num = (k.inverse(P + d, guess=axes) - k.inverse(P - d, guess=axes)) / (2 * h)
            np.testing.assert_allclose(analytic[:, :, j], num, atol=1e-6)
        return
    P = poses()
    analytic = k.jacobian(P)
    numeric = kinematics.Kinematics.jacobian(k, P, step=1e-6)
    np.testing.assert_allclose(analytic, numeric, atol=2e-5, rtol=1e-6)


def test_pmm_jacobian_against_casadi():
    import casadi as ca

    k = machine("pmm").kinematics
    x = ca.SX.sym("x", 5)
    phi, theta = x[3], x[4]
    c, s, cp, sp = ca.cos(theta), ca.sin(theta), ca.cos(phi), ca.sin(phi)
    R = ca.vertcat(ca.horzcat(cp * cp * c + sp * sp, cp * sp * (c - 1), cp * s),
                   ca.horzcat(cp * sp * (c - 1), sp * sp * c + cp * cp, sp * s),
                   ca.horzcat(-cp * s, -sp * s, c))
    lengths = []
    for a, b in zip(k.limbs.base, k.limbs.platform):
        v = x[:3] + R @ ca.DM(b) - ca.DM(a)
        lengths.append(ca.norm_2(v))
    f = ca.Function("J", [x], [ca.jacobian(ca.vertcat(*lengths), x)])
    P = pmm_poses(100)
    analytic = k.jacobian(P)
    auto = np.array([np.array(f(p)) for p in P])
    np.testing.assert_allclose(analytic, auto, atol=1e-10, rtol=1e-10)


# ---------------------------------------------------------------- failures


def test_failures_name_the_sample():
    k = machine("pmm").kinematics
    P = pmm_poses(20)
    bad = P.copy()
    bad[7, 2] = -1400.0
    with pytest.raises(KinematicsError, match="outside the workspace: z") as info:
        k.inverse(bad)
    assert info.value.sample == 7
    bad = P.copy()
    bad[5, 4] = np.radians(40)
    with pytest.raises(KinematicsError, match="tilt") as info:
        k.inverse(bad)
    assert info.value.sample == 5
    L = k.inverse(P)
    L[11, 2] = 700.0
    with pytest.raises(KinematicsError, match="L3 outside its stroke") as info:
        k.forward(L)
    assert info.value.sample == 11
    L = k.inverse(P)
    L[4] = [760.0, 1390.0, 760.0, 1390.0, 760.0]   # inside the strokes, no pose has them
    with pytest.raises(KinematicsError, match="did not converge") as info:
        k.forward(L, guess=P)
    assert info.value.sample == 4
    with pytest.raises(KinematicsError, match="not finite") as info:
        k.inverse(np.vstack([P[:3], [[0, np.nan, -1150, 0, 0]]]))
    assert info.value.sample == 3


def test_singular_pose_is_reported():
    k = machine("pmm").kinematics
    strict = type(k)(k.limbs, k.home, k.strokes, k.workspace, k.side, cond_max=10.0)
    P = pmm_poses(10)
    with pytest.raises(KinematicsError, match="condition number") as info:
        strict.forward(k.inverse(P), guess=P)
    assert info.value.sample == 0


def test_mirrored_branch_is_detected():
    k = machine("hexapod").kinematics
    P = hexapod_poses(10)
    L = k.inverse(P)
    mirror = P.copy()
    mirror[:, 2] *= -1     # coplanar joints: the reflection through the base has the same lengths
    mirror[:, 3:5] *= -1
    with pytest.raises(KinematicsError, match="mirrored assembly branch") as info:
        k.forward(L, guess=mirror)
    assert info.value.sample == 0


def test_trt_tool_axis_must_be_a_unit_vector_and_tilt_in_range():
    k = machine("trt_ac").kinematics
    with pytest.raises(KinematicsError, match="unit vector") as info:
        k.inverse([[0, 0, 0, 0, 0, 1], [0, 0, 0, 0, 0.5, 0.5]])
    assert info.value.sample == 1
    with pytest.raises(KinematicsError, match="outside the workspace: A") as info:
        k.inverse([[0, 0, 0, 0, 0, 1], [0, 0, 0, 0, 0, -1]])   # needs A = 180 deg
    assert info.value.sample == 1


# ---------------------------------------------------------------- shipped machines


def test_shipped_parallel_machines_cover_their_workspace():
    """The check that pmm.toml, pmm_ring.toml and hexapod.toml state in their comments."""
    rng = np.random.default_rng(0)
    cases = [("pmm", pmm_poses(200_000, 30.0, rng), 3.6e3),
             ("pmm_ring", pmm_poses(200_000, 20.0, rng), 1.2e4),
             ("hexapod", hexapod_poses(200_000, rng), 2e3)]
    from kinematics.limbs import _cond

    for name, P, cond_bound in cases:
        k = machine(name).kinematics
        L = k.inverse(P)                      # raises if a length leaves its stroke
        assert np.all(L > k.strokes[:, 0]) and np.all(L < k.strokes[:, 1])
        start = k.start_rotation(P)
        _, J = k.limbs.jacobian(P[:, :3], k.model.matrix(start), k.model.tangent(start))
        assert _cond(J, np.linalg.inv(J)).max() < cond_bound, name


def test_from_config_errors():
    with pytest.raises(kinematics.KinematicsConfigError, match="unknown kinematics"):
        kinematics.from_config({"type": "delta"})
    with pytest.raises(kinematics.KinematicsConfigError) as info:
        kinematics.from_config({"type": "pmm", "home": [0, 0, -1150, 0, 0],
                                "limbs": [{"kind": "ups", "base": [0, 0]}] * 5})
    assert info.value.field == "limbs[0].base"
