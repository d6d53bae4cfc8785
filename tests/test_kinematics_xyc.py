"""XYC kinematics: hand-computed poses, round trips, Jacobian."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kinematics import KinematicsError, from_config
from kinematics.xyc import XYC


def test_hand_computed_pose():
    k = XYC(rotation_center=(10.0, 0.0), rotation_sign=1)
    # table point (50, 0) with the table turned +90 deg sits at +Y of the C axis
    axes = k.inverse([[50.0, 0.0, 2.0, math.pi / 2]])
    assert axes[0] == pytest.approx([10.0, 50.0, 2.0, math.pi / 2])
    k2 = XYC(rotation_sign=-1)
    assert k2.inverse([[50.0, 0.0, 0.0, math.pi / 2]])[0] == pytest.approx(
        [0.0, -50.0, 0.0, math.pi / 2], abs=1e-12)


def test_round_trip_many_poses():
    rng = np.random.default_rng(0)
    poses = np.column_stack([rng.uniform(-200, 200, (10000, 3)), rng.uniform(-20, 20, 10000)])
    k = from_config({"type": "xyc", "rotation_center": [3.0, -7.0], "rotation_sign": -1})
    back = k.forward(k.inverse(poses))
    assert np.abs(back[:, :3] - poses[:, :3]).max() < 1e-9
    assert np.abs(back[:, 3] - poses[:, 3]).max() < 1e-10


def test_jacobian_matches_differences():
    k = XYC((1.0, 2.0), 1)
    rng = np.random.default_rng(1)
    poses = np.column_stack([rng.uniform(-100, 100, (50, 3)), rng.uniform(-3, 3, 50)])
    analytic = k.jacobian(poses)
    numeric = super(XYC, k).jacobian(poses, step=1e-6)
    np.testing.assert_allclose(analytic, numeric, atol=1e-6)


def test_bad_input_is_reported_with_its_sample():
    k = XYC()
    with pytest.raises(KinematicsError) as info:
        k.inverse([[0, 0, 0, 0], [0, np.nan, 0, 0]])
    assert info.value.sample == 1
