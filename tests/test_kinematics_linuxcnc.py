"""Parallel machines in any orientation: LinuxCNC's sim pentapod (base joints in a vertical
plane) and sim hexapod, and the base-plane rule that tells the assembly branches apart."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import kinematics
from kinematics import KinematicsConfigError, KinematicsError
from kinematics.limbs import _cond
from kinematics.orientation import tool_axis
from trajgen.errors import MachineConfigError
from trajgen.machine import load_machine

from conftest import MACHINES

RNG = np.random.default_rng(16)

# pentakins.base.N.x|y|z and pentakins.effector.N.r|z of configs/sim/axis/pentapod/kinematics.hal
PENTA_BASE = np.array([[-418, 500, -140], [418, 500, -140], [0, 500, -310], [418, 500, 510],
                       [-418, 500, 510]], float)
PENTA_RING_Z = np.array([87, 114.5, 140.5, 232.5, 258.5])


def pentakins_lengths(xyz, roll, pitch):
    """pentakins's InvKins, written from its source: e = R^T (base - TCP), R = Ry(b) Rx(a)."""
    # pmRpyMatConvert with yaw 0 is Ry(p) Rx(r): scipy's extrinsic "xy"
    R = Rotation.from_euler("xy", np.column_stack([roll, pitch])).as_matrix()
    e = np.einsum("nji,nlj->nli", R, PENTA_BASE[None] - xyz[:, None, :])
    return np.sqrt((e[..., 2] - PENTA_RING_Z) ** 2 + (np.hypot(e[..., 0], e[..., 1]) - 80.3) ** 2)


def pentapod_poses(n, rng=RNG):
    return np.column_stack([rng.uniform(-100, 100, (n, 3)), rng.uniform(-np.pi, np.pi, n),
                            np.radians(21.2) * np.sqrt(rng.uniform(0, 1, n))])


def hexapod_poses(n, rng=RNG):
    return np.column_stack([rng.uniform(-127, 127, (n, 2)), rng.uniform(355.6, 660.4, n),
                            np.radians(15) * rng.uniform(-1, 1, (n, 3))])


@pytest.mark.parametrize("name", ["linuxcnc_pentapod", "linuxcnc_hexapod"])
def test_forward_of_the_home_lengths_is_the_home_pose(name):
    k = load_machine(MACHINES / f"{name}.toml").kinematics
    L = k.inverse(k.home[None])
    np.testing.assert_allclose(k.forward(L), k.home[None], atol=1e-9)
    off = k.home + np.r_[3.0, -2.0, 4.0, np.zeros(k.n_pose - 3)]   # from a guess 5 mm away
    np.testing.assert_allclose(k.forward(L, guess=off[None])[:, :3], k.home[None, :3], atol=1e-9)


def test_home_lengths_as_linuxcnc_computes_them():
    pent = load_machine(MACHINES / "linuxcnc_pentapod.toml").kinematics
    np.testing.assert_allclose(pent.inverse([[0, 0, 0, 0, 0]])[0],
                               [614.846892, 625.522143, 615.709623, 635.227480, 624.307577],
                               atol=1e-6)
    hexa = load_machine(MACHINES / "linuxcnc_hexapod.toml").kinematics
    # hexapod.ini: [JOINT_n] HOME = 29.7466 in at [TRAJ] HOME = 0 0 20 0 0 0 in
    np.testing.assert_allclose(hexa.inverse(hexa.home[None])[0] / 25.4, 29.7466, atol=1e-3)


@pytest.mark.parametrize("name,poses,cond_bound,lengths", [
    ("linuxcnc_pentapod", pentapod_poses, 2.5e4, (408.8, 869.0)),
    ("linuxcnc_hexapod", hexapod_poses, 1.2e3, (440.8, 1083.8)),
])
def test_round_trips_over_the_workspace(name, poses, cond_bound, lengths):
    """Random poses of the workspace: forward from guesses 1 mm / 0.01 rad off, to 1e-9 mm;
    the workspace bounds the comments of the machine files state."""
    k = load_machine(MACHINES / f"{name}.toml").kinematics
    P = poses(200_000, np.random.default_rng(0))
    L = k.inverse(P)
    assert lengths[0] <= L.min() and L.max() <= lengths[1]
    start = k.start_rotation(P)
    _, J = k.limbs.jacobian(P[:, :3], k.model.matrix(start), k.model.tangent(start))
    assert _cond(J, np.linalg.inv(J)).max() < cond_bound
    P = P[:20_000]
    L = L[:20_000]
    back = k.forward(L, guess=P + RNG.normal(0, [1, 1, 1] + [0.01] * (P.shape[1] - 3), P.shape))
    assert np.abs(back[:, :3] - P[:, :3]).max() < 1e-9
    if k.n_pose == 5:
        assert np.abs(tool_axis(back[:, 3], back[:, 4]) - tool_axis(P[:, 3], P[:, 4])).max() < 1e-10
    else:
        assert np.abs(back[:, 3:] - P[:, 3:]).max() < 1e-10
    assert np.abs(k.inverse(back) - L).max() < 1e-9


def test_pentapod_program_words_are_pentakins_roll_and_pitch():
    m = load_machine(MACHINES / "linuxcnc_pentapod.toml")
    n = 2000
    words = np.zeros((n, 6))
    words[:, :3] = RNG.uniform(-100, 100, (n, 3))
    words[:, 3] = np.radians(RNG.uniform(-15, 15, n))   # A: roll
    words[:, 4] = np.radians(RNG.uniform(-15, 15, n))   # B: pitch
    ours = m.axes_of(words)
    np.testing.assert_allclose(ours, pentakins_lengths(words[:, :3], words[:, 3], words[:, 4]),
                               atol=1e-9)
    assert m.program_words == ("X", "Y", "Z", "A", "B")


def test_pentapod_along_a_trajectory_from_home():
    k = load_machine(MACHINES / "linuxcnc_pentapod.toml").kinematics
    t = np.arange(20_000) * 1e-3
    P = np.column_stack([80 * np.sin(t), 45 * np.cos(0.7 * t) - 45, 90 * np.sin(0.3 * t),
                         0.9 * t, np.radians(20) * (1 - np.cos(t)) / 2])
    back = k.forward(k.inverse(P))
    assert np.abs(back[:, :3] - P[:, :3]).max() < 1e-9


def test_mirrored_branch_is_judged_against_the_vertical_base_plane():
    """Reflecting the pentapod's platform through the plane y = 500 of its base joints keeps
    every ring limb's length; the forward kinematics must refuse that branch."""
    k = load_machine(MACHINES / "linuxcnc_pentapod.toml").kinematics
    np.testing.assert_allclose(np.abs(k.plane_normal), [0, 1, 0], atol=1e-12)
    P = pentapod_poses(10)
    L = k.inverse(P)
    axis = tool_axis(P[:, 3], P[:, 4])
    axis[:, 1] *= -1
    mirror = P.copy()
    mirror[:, 1] = 1000.0 - P[:, 1]
    mirror[:, 3] = np.arctan2(axis[:, 1], axis[:, 0])
    np.testing.assert_allclose(k.limbs.lengths(mirror[:, :3], k.rotation(mirror)), L, atol=1e-9)
    with pytest.raises(KinematicsError, match="mirrored assembly branch") as info:
        k.forward(L, guess=mirror)
    assert info.value.sample == 0


def _pmm_table(base, home=(0, 0, -1000, 0, 0), **extra):
    return {"type": "pmm", "home": list(home), **extra,
            "limbs": [{"kind": "ups", "base": b, "platform": [0, 0, 100]} for b in base]}


def test_configurations_without_a_separating_base_plane_are_refused(tmp_path):
    line = [[x, 0, 0] for x in (-400, -200, 0, 200, 400)]
    with pytest.raises(KinematicsConfigError, match="one line") as info:
        kinematics.from_config(_pmm_table(line))
    assert info.value.field == "limbs"
    ring = [[500 * np.cos(a), 500 * np.sin(a), 0] for a in np.linspace(0, 5, 5)]
    with pytest.raises(KinematicsConfigError, match="home TCP") as info:
        kinematics.from_config(_pmm_table(ring, home=(0, 300, 0, 0, 0)))   # home on the plane
    assert info.value.field == "home"
    with pytest.raises(KinematicsConfigError, match="not above") as info:
        kinematics.from_config(_pmm_table(ring, side="above"))
    assert info.value.field == "side"
    assert kinematics.from_config(_pmm_table(ring, side="below")).plane_normal[2] == -1.0
    # through a machine file: file: kinematics.base: message
    text = (MACHINES / "linuxcnc_hexapod.toml").read_text()
    bad = text.replace("[[-582.9300, 336.5500, 0.0000],", "[[0.0000, 0.0000, 0.0000],", 1)
    bad = bad.replace("[0.0000, -673.1000, 0.0000],\n        [0.0000, -673.1000, 0.0000],",
                      "[0.0000, 0.0000, 0.0000],\n        [0.0000, 0.0000, 0.0000],")
    bad = bad.replace("[582.9300, 336.5500, 0.0000],\n        [582.9300, 336.5500, 0.0000],",
                      "[1.0000, 0.0000, 0.0000],\n        [2.0000, 0.0000, 0.0000],")
    bad = bad.replace("[-582.9300, 336.5500, 0.0000]]", "[3.0000, 0.0000, 0.0000]]")
    path = tmp_path / "line.toml"
    path.write_text(bad)
    with pytest.raises(MachineConfigError) as info:
        load_machine(path)
    assert str(info.value).startswith("line.toml: kinematics.base: the base joints lie on one line")
