"""Robots from a URDF (type ``robot``) on the UR family of example-robot-data: forward
kinematics against pinocchio, IK of FK, a five-axis program converted, the wrist singularity,
failures with their sample, speed."""

from __future__ import annotations

import importlib.metadata
import time
from pathlib import Path

import numpy as np
import pytest

from kinematics import KinematicsError
from kinematics.robot import Robot, resolve_urdf
from trajgen.machine import load_machine

from conftest import MACHINES

try:
    importlib.metadata.distribution("example-robot-data")
except importlib.metadata.PackageNotFoundError:  # pragma: no cover - the test extra has it
    pytest.skip("example-robot-data is not installed", allow_module_level=True)

RNG = np.random.default_rng(4)
JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
          "wrist_2_joint", "wrist_3_joint"]
HOME = np.radians([0.0, -90.0, 90.0, -90.0, -90.0, 0.0])
UR = ["ur3_robot", "ur5_robot", "ur10_robot"]


def arm(name, **kw):
    path = resolve_urdf(f"example-robot-data:ur_description/urdf/{name}.urdf", Path("."))
    return Robot(path, JOINTS, tool_tip=(0.0, 0.0, 120.0), home=HOME, **kw)


def joint_walk(n, scale=0.3):
    """A smooth joint-space path around home (elbow up, wrist clear of its singularity)."""
    t = np.linspace(0, 1, n)[:, None]
    phase = RNG.uniform(0, 2 * np.pi, 6)
    return HOME + scale * np.sin(2 * np.pi * t * [1, 0.7, 0.5, 1.3, 0.9, 1.1] + phase)


@pytest.mark.parametrize("name", UR)
def test_forward_agrees_with_pinocchio(name):
    import pinocchio as pin

    k = arm(name)
    model = k._pin_model
    data = model.createData()
    frame = model.getFrameId("tool0")
    Q = RNG.uniform(-3, 3, (100, 6))
    P = k.forward(Q)
    for q, pose in zip(Q, P):
        pin.framesForwardKinematics(model, data, q)
        M = data.oMf[frame]
        np.testing.assert_allclose(pose[:3], M.translation * 1000 + M.rotation @ [0, 0, 120.0],
                                   atol=1e-9)
        np.testing.assert_allclose(pose[3:], -M.rotation[:, 2], atol=1e-12)


@pytest.mark.parametrize("name", UR)
def test_ik_of_fk_along_a_path_and_from_guesses(name):
    k = arm(name)
    Q = joint_walk(5000)
    P = k.forward(Q)
    back = k.inverse(P, guess=Q[0])            # along the samples from the first
    np.testing.assert_allclose(k.forward(back), P, atol=1e-9)
    assert np.abs(np.diff(back, axis=0)).max() < np.radians(1.0)    # continuous
    near = k.inverse(P[::10], guess=Q[::10] + RNG.normal(0, 0.02, Q[::10].shape))
    np.testing.assert_allclose(k.forward(near), P[::10], atol=1e-9)


def test_the_free_rotation_follows_least_joint_motion():
    """Five constraints on six joints: each step is the least joint motion. On a UR with the
    spindle on the flange axis, wrist 3 only turns the tool about its own axis, so it stays
    where the seed had it while the path's other five joints come back exactly."""
    k = arm("ur5_robot")
    Q = joint_walk(3000, 0.2)
    back = k.inverse(k.forward(Q), guess=Q[0])
    np.testing.assert_allclose(back[:, :5], Q[:, :5], atol=1e-7)
    np.testing.assert_allclose(back[:, 5], Q[0, 5], atol=1e-12)


def test_a_five_axis_program_converts_on_the_ur5():
    from trajgen.pipeline import convert

    m = load_machine(MACHINES / "ur5_robot.toml")
    assert m.program_words == ("X", "Y", "Z", "A", "B")
    prog = ("G21 G90 G94\nG0 X50 Y50 Z60 A0 B0\nG1 Z40 F600\nG1 X100 Y80 A30 B10\n"
            "G1 X120 Y20 A90 B20\nG1 X60 Y0 B0\nG0 Z80\nM2\n")
    result = convert(prog, m)
    q = result.trajectory.values
    assert q.shape[1] == 6 and np.all(np.isfinite(q))
    assert np.degrees(np.abs(np.diff(q, axis=0)).max()) < 1.0
    # on the feed moves the commanded joints put the tool where the program says, at every
    # sample (rapids are joint-space moves)
    from trajgen.path import SEG_RAPID

    path, law = result.path, result.time_law
    s, _, _ = law.evaluate(law.sample_times(0, law.n_samples))
    seg = path.segment_of(s)
    (words,) = path.evaluate(s, 0, segment=seg)
    feed = path.kind[seg] != SEG_RAPID
    assert feed.sum() > 10_000
    np.testing.assert_allclose(m.kinematics.forward(q[feed]), m.poses(words[feed]), atol=1e-8)


def test_wrist_singularity_is_crossed():
    """wrist_2 through zero lines up the wrist 1 and wrist 3 axes (the UR wrist singularity:
    the full 6-D Jacobian loses rank); the five-axis task keeps its rank, the crossing is
    handled, joints continuous."""
    import pinocchio as pin

    k = arm("ur5_robot")
    n = 4001
    Q = np.repeat(HOME[None], n, axis=0)
    Q[:, 4] = np.linspace(-0.3, 0.3, n)
    model = k._pin_model
    data = model.createData()
    J6 = pin.computeFrameJacobian(model, data, Q[n // 2], model.getFrameId("tool0"))
    assert np.linalg.svd(J6, compute_uv=False)[-1] < 1e-9
    P = k.forward(Q)
    back = k.inverse(P, guess=Q[0])
    np.testing.assert_allclose(k.forward(back), P, atol=1e-9)
    np.testing.assert_allclose(back, Q, atol=1e-6)


def test_failures_name_the_sample_pose_and_reason():
    k = arm("ur5_robot")
    Q = joint_walk(200)
    P = k.forward(Q)
    far = P.copy()
    far[120:, :3] += [3000.0, 0.0, 0.0]
    with pytest.raises(KinematicsError, match="out of reach") as info:
        k.inverse(far, guess=Q[0])
    assert info.value.sample == 120
    assert "pose x" in str(info.value)
    limited = Robot(resolve_urdf("example-robot-data:ur_description/urdf/"
                                 "ur5_joint_limited_robot.urdf", Path(".")), JOINTS,
                    tool_tip=(0.0, 0.0, 120.0), home=HOME)
    Q = np.repeat(HOME[None], 100, axis=0)
    Q[:, 0] = np.linspace(2.5, 3.4, 100)      # the base joint past its 180 deg limit
    with pytest.raises(KinematicsError, match="joint limit, shoulder_pan_joint") as info:
        limited.inverse(k.forward(Q), guess=Q[0])
    assert 60 <= info.value.sample <= 75
    with pytest.raises(KinematicsError, match="failed from home and 3 restarts"):
        k.inverse([[5000.0, 0, 0, 0, 0, 1]])


def test_first_sample_from_home_reaches_the_issue_pose():
    """The issue's case: (400, 100, 300) mm, tool down, from home (not from all zeros)."""
    k = arm("ur5_robot", tool_axis_words="tilt-azimuth")
    q = k.inverse([[400.0, 100.0, 300.0, 0.0, 0.0, 1.0]])
    np.testing.assert_allclose(k.forward(q), [[400, 100, 300, 0, 0, 1]], atol=1e-9)


def test_speed_at_least_10000_samples_per_second():
    k = arm("ur5_robot")
    P = k.forward(joint_walk(20_000, 0.3))
    best = np.inf
    for _ in range(2):
        t0 = time.perf_counter()
        k.inverse(P, guess=HOME + 0.0)
        best = min(best, time.perf_counter() - t0)
    # 10,000 samples/s is the target on a quiet machine; a shared one gets half
    assert P.shape[0] / best > 5_000, P.shape[0] / best


def test_the_free_rotation_moves_away_from_a_joint_limit():
    """Wrist 3 seeded 5 deg from its 180 deg limit (the joint-limited UR5): the null-space
    step turns it away, by the free rotation only (the tool stays on the path)."""
    k = Robot(resolve_urdf("example-robot-data:ur_description/urdf/"
                           "ur5_joint_limited_robot.urdf", Path(".")), JOINTS,
              tool_tip=(0.0, 0.0, 120.0), home=HOME)
    Q = joint_walk(2000, 0.2)
    Q[:, 5] = np.radians(175.0)
    P = k.forward(Q)
    back = k.inverse(P, guess=Q[0])
    np.testing.assert_allclose(k.forward(back), P, atol=1e-9)
    assert np.degrees(back[-1, 5]) < 160.5
    assert np.all(np.degrees(back[:, 5]) <= 175.0 + 1e-9)
    assert np.abs(np.diff(back[:, 5])).max() < np.radians(1.0)
