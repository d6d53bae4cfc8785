"""Head-head and head-table five-axis kinematics: round trips, LinuxCNC's 5axiskins and maxkins
conventions written from their sources, both branches, and the pole of the C axis."""

from __future__ import annotations

import numpy as np
import pytest

import kinematics
from kinematics import KinematicsConfigError, KinematicsError
from kinematics.heads import Head5
from kinematics.orientation import tool_axis
from trajgen.errors import MachineConfigError
from trajgen.machine import load_machine, machine_from_dict

from conftest import MACHINES

RNG = np.random.default_rng(5)
LAYOUTS = [(layout, tilt, sign) for layout in ("head-head", "head-table") for tilt in "AB"
           for sign in (1, -1)]


def random_axes(n, tilt=(-1.5, 1.5)):
    return np.column_stack([RNG.uniform(-300, 300, (n, 3)), RNG.uniform(*tilt, n),
                            RNG.uniform(-9, 9, n)])


@pytest.mark.parametrize("layout,tilt,sign", LAYOUTS)
def test_round_trips_on_random_poses(layout, tilt, sign):
    k = Head5(layout, tilt, pivot_length=180.0, tool_length=75.0, joint_offset=(12, -7, 30),
              table_offset=(40, -25, -150), tilt_sign=sign, c_sign=-sign)
    axes = random_axes(20_000)
    poses = k.forward(axes)
    np.testing.assert_allclose(np.linalg.norm(poses[:, 3:], axis=1), 1.0, atol=1e-14)
    back = k.inverse(poses, guess=axes)                 # the branch nearest the given angles
    np.testing.assert_allclose(back, axes, atol=1e-9)
    other = k.inverse(poses, guess=axes + [0, 0, 0, 0, np.pi])   # ... and the other branch
    np.testing.assert_allclose(k.forward(other), poses, atol=1e-9)
    mask = np.abs(np.sin(axes[:, 3])) > 1e-3
    np.testing.assert_allclose(other[mask, 3], -axes[mask, 3], atol=1e-9)
    np.testing.assert_allclose(np.angle(np.exp(1j * (other[mask, 4] - axes[mask, 4] - np.pi))),
                               0.0, atol=1e-9)


def test_tip_and_axis_by_hand():
    # head-head, right-hand B: at B = 90 deg, C = 0 the tool axis is +x, the tip d = 250 mm
    # from the pivot toward -x; the pivot is pivot_length = 200 above [X, Y, Z]
    k = Head5("head-head", "B", pivot_length=200.0, tool_length=50.0)
    pose = k.forward([[10.0, 20.0, 30.0, np.pi / 2, 0.0]])[0]
    np.testing.assert_allclose(pose, [10 - 250, 20, 230, 1, 0, 0], atol=1e-12)
    # head-table: C = 90 deg turns the table clockwise (c_sign = -1): a workpiece point on +x
    # comes to machine -y; at B = 0 the tool tip is tool_length below [X, Y, Z]
    k = Head5("head-table", "B", pivot_length=200.0, tool_length=50.0)
    axes = k.inverse([[100.0, 0.0, 0.0, 0.0, 0.0, 1.0]], guess=[[0, 0, 0, 0, np.pi / 2]])[0]
    np.testing.assert_allclose(axes, [0, -100, 50, 0, np.pi / 2], atol=1e-12)


def fiveaxiskins_joints(tip, b_deg, c_deg, pivot, w):
    """5axiskins.c kinematicsInverse: r = s2r(pivot + w, c, 180 - b), joints = tip - r -
    (0, 0, pivot)."""
    t, p = np.radians(c_deg), np.radians(180.0 - b_deg)
    r = (pivot + w) * np.column_stack([np.sin(p) * np.cos(t), np.sin(p) * np.sin(t), np.cos(p)])
    out = tip - r
    out[:, 2] -= pivot
    return out


def maxkins_joints(tip, b_deg, c_deg, pivot, tool, con=-1.0):
    """maxkins.c max_inverse (joints 0-2, u = v = w = 0)."""
    zb = (pivot + tool) * np.cos(np.radians(b_deg))
    xb = (pivot + tool) * np.sin(np.radians(b_deg))
    r = np.hypot(tip[:, 0], tip[:, 1])
    theta = np.arctan2(tip[:, 1], tip[:, 0]) - np.radians(c_deg)
    return np.column_stack([r * np.cos(theta) + con * xb, r * np.sin(theta),
                            tip[:, 2] + zb - pivot - tool])


def test_linuxcnc_5axiskins_convention():
    m = load_machine(MACHINES / "head_head.toml")
    k = m.kinematics
    n = 5000
    b, c = RNG.uniform(-100, 100, n), RNG.uniform(-360, 360, n)
    axes = np.column_stack([RNG.uniform(-500, 500, (n, 3)), np.radians(b), np.radians(c)])
    poses = k.forward(axes)
    ref = fiveaxiskins_joints(poses[:, :3], b, c, k.pivot_length, k.tool_length)
    np.testing.assert_allclose(axes[:, :3], ref, atol=1e-9)
    # the program's B C words are the machine's angles (5axiskins passes them through)
    words = np.column_stack([poses[:, :3], np.zeros(n), np.radians(b), np.radians(c)])
    np.testing.assert_allclose(m.axes_of(words), axes, atol=1e-9)


def test_linuxcnc_maxkins_convention():
    m = load_machine(MACHINES / "head_table.toml")
    k = m.kinematics
    n = 5000
    b, c = RNG.uniform(-95, 95, n), RNG.uniform(-360, 360, n)
    tips = RNG.uniform(-200, 200, (n, 3))
    words = np.column_stack([tips, np.zeros(n), np.radians(b), np.radians(c)])
    axes = m.axes_of(words)
    # maxkins's X Y Z are the tool tip at zero angles, ours the spindle nose: tool_length apart
    ref = maxkins_joints(tips, b, c, k.pivot_length, k.tool_length)
    ref[:, 2] += k.tool_length
    np.testing.assert_allclose(axes[:, :3], ref, atol=1e-9)
    np.testing.assert_allclose(axes[:, 3:], words[:, 4:], atol=1e-9)
    np.testing.assert_allclose(k.forward(axes)[:, :3], tips, atol=1e-9)


@pytest.mark.parametrize("layout", ["head-head", "head-table"])
def test_path_through_the_pole_keeps_its_branch(layout):
    """The tool axis sweeps from 10 deg tilt at azimuth 30 deg through the C axis to 10 deg at
    azimuth 210 deg: B passes through zero, C does not move, no 180 deg jump."""
    k = Head5(layout, "B", pivot_length=200.0, tool_length=60.0)
    s = np.linspace(-1, 1, 4001)
    theta = np.radians(10) * s
    v = tool_axis(np.full_like(s, np.radians(30)), theta)   # negative theta: the far side
    poses = np.column_stack([np.zeros((s.size, 3)), v])
    axes = k.inverse(poses)
    assert np.max(np.abs(np.diff(axes[:, 4]))) < 1e-9          # C still
    assert np.all(np.abs(np.diff(axes[:, 3])) < np.radians(0.01))
    assert axes[0, 3] * axes[-1, 3] < 0                        # B through zero
    np.testing.assert_allclose(k.forward(axes), poses, atol=1e-9)


def test_path_beside_the_pole_spreads_the_c_turn():
    """0.5 deg beside the pole C turns by about 180 deg, spread over the samples (the largest
    step is that of the geometry, not a branch jump)."""
    k = Head5("head-head", "B", pivot_length=200.0, tool_length=60.0)
    s = np.linspace(-1, 1, 20001)
    v = np.column_stack([np.radians(10) * s, np.full_like(s, np.radians(0.5)), np.ones_like(s)])
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    axes = k.inverse(np.column_stack([np.zeros((s.size, 3)), v]))
    turn = axes[-1, 4] - axes[0, 4]
    assert abs(abs(np.degrees(turn)) - 174.3) < 1.0
    steps = np.abs(np.diff(axes[:, 4]))
    assert np.degrees(steps.max()) < 0.2
    assert np.degrees(steps.max()) == pytest.approx(np.degrees(1e-4 * np.radians(10)
                                                               / np.radians(0.5)), rel=0.01)


def test_a_corner_at_the_pole_is_refused_with_its_sample():
    """In along azimuth 0, out along azimuth 90 deg: C must turn 90 deg while the tool stands
    on the pole; no branch follows."""
    k = Head5("head-table", "B", pivot_length=200.0, tool_length=60.0)
    theta = np.concatenate([np.linspace(np.radians(5), 0, 50), np.linspace(0, np.radians(5),
                                                                           51)[1:]])
    phi = np.concatenate([np.zeros(50), np.full(50, np.pi / 2)])
    poses = np.column_stack([np.zeros((100, 3)), tool_axis(phi, theta)])
    with pytest.raises(KinematicsError, match="pole") as info:
        k.inverse(poses)
    assert info.value.sample == 50


def test_preferred_branch_for_the_first_sample():
    v = tool_axis(np.radians([40.0]), np.radians([20.0]))
    pose = np.column_stack([np.zeros((1, 3)), v])
    pos = Head5("head-head", "B", preferred_branch="positive").inverse(pose)
    neg = Head5("head-head", "B", preferred_branch="negative").inverse(pose)
    assert pos[0, 3] > 0 > neg[0, 3]


def test_config_errors_name_the_field():
    with pytest.raises(KinematicsConfigError) as info:
        kinematics.from_config({"type": "head-head", "table_offset": [0, 0, 0]})
    assert info.value.field == "table_offset"
    with pytest.raises(KinematicsConfigError) as info:
        kinematics.from_config({"type": "head-table", "tilt_sign": 2})
    assert info.value.field == "tilt_sign"
    table = {"name": "x", "kinematics": {"type": "head-table", "tilt": "C"},
             "axes": {a: {"units": "mm", "v_max": 1, "a_max": 1, "j_max": 1} for a in "XYZ"}}
    with pytest.raises(MachineConfigError, match="kinematics.tilt: must be"):
        machine_from_dict(table, "m.toml")
