"""Forward kinematics of the parallel machines on its fast path (samples of a trajectory share
their anchors' interpolated Jacobian inverses): round trips within 1e-9 mm over the workspace,
and every failure still names its sample."""

from __future__ import annotations

import numpy as np
import pytest

import kinematics.limbs as limbs
from kinematics import KinematicsError
from kinematics.orientation import tool_axis
from trajgen.machine import load_machine

from conftest import MACHINES

N = 40_000   # samples at 1 kHz: several Newton blocks


def machine(name):
    return load_machine(MACHINES / f"{name}.toml").kinematics


def sweep(name, n=N):
    """A 1 kHz path across the whole workspace box and tilt range (Lissajous figures)."""
    t = np.arange(n) * 1e-3
    if name == "hexapod":
        return np.column_stack([95 * np.sin(0.9 * t), 95 * np.cos(0.7 * t),
                                800 + 95 * np.sin(0.3 * t), np.radians(14) * np.sin(t),
                                np.radians(14) * np.cos(0.4 * t), np.radians(14) * np.sin(0.2 * t)])
    return np.column_stack([145 * np.sin(0.9 * t), 145 * np.cos(0.7 * t),
                            -1150 + 145 * np.sin(0.3 * t), 0.9 * t,
                            np.radians(29.5) * (1 - np.cos(0.5 * t)) / 2])


@pytest.fixture
def computed_inverses(monkeypatch):
    """How many Jacobian inverses forward kinematics computes (the rest are interpolated)."""
    count = []
    original = limbs._inverse_rows

    def spy(J):
        count.append(J.shape[0])
        return original(J)
    monkeypatch.setattr(limbs, "_inverse_rows", spy)
    return count


def close_poses(name, back, P):
    assert np.abs(back[:, :3] - P[:, :3]).max() < 1e-9
    if name == "hexapod":
        assert np.abs(back[:, 3:] - P[:, 3:]).max() < 1e-10
    else:
        assert np.abs(back[:, 4] - P[:, 4]).max() < 1e-10
        assert np.abs(tool_axis(back[:, 3], back[:, 4])
                      - tool_axis(P[:, 3], P[:, 4])).max() < 1e-10


@pytest.mark.parametrize("name", ["pmm", "hexapod"])
@pytest.mark.parametrize("chained", [False, True])
def test_round_trip_on_the_fast_path(name, chained, computed_inverses):
    """FK of IK over the workspace within 1e-9 mm, from the previous sample's pose (guesses)
    or along the samples from home; nearly every inverse is interpolated."""
    k = machine(name)
    P = sweep(name)
    L = k.inverse(P)
    if chained:
        back = k.forward(L)
    else:
        back = k.forward(L, guess=np.vstack([P[:1], P[:-1]]))
    close_poses(name, back, P)
    assert np.abs(k.inverse(back) - L).max() < 1e-9
    assert sum(computed_inverses) < N / 4     # the fast path was taken


def test_fast_path_keeps_the_default_tolerance_tighter():
    """At fk_tol 1e-11 (the default) the poses come out within 1e-10 mm on the fast path."""
    k = machine("pmm")
    P = sweep("pmm", 20_000)
    back = k.forward(k.inverse(P), guess=np.vstack([P[:1], P[:-1]]))
    assert np.abs(back[:, :3] - P[:, :3]).max() < 1e-10


@pytest.mark.parametrize("name", ["pmm", "hexapod"])
def test_non_convergence_names_its_sample(name):
    """Lengths no pose has, in the middle of an anchor group of the second block."""
    k = machine(name)
    P = sweep(name, 20_000)
    L = k.inverse(P)
    lo, hi = k.strokes[:, 0] + 10, k.strokes[:, 1] - 10
    L[12_347] = np.where(np.arange(L.shape[1]) % 2 == 0, lo, hi)
    with pytest.raises(KinematicsError, match="did not converge") as info:
        k.forward(L, guess=np.vstack([P[:1], P[:-1]]))
    assert info.value.sample == 12_347


def test_branch_jump_names_its_sample():
    """A guess 80 mm off at one sample: the solution is the true pose, farther than max_jump."""
    k = machine("hexapod")
    P = sweep("hexapod", 20_000)
    guess = np.vstack([P[:1], P[:-1]])
    guess[9_001, 2] += 80.0
    with pytest.raises(KinematicsError, match="left the assembly branch") as info:
        k.forward(k.inverse(P), guess=guess)
    assert info.value.sample == 9_001


def test_singular_pose_names_its_sample():
    """Upright poses, then from sample 10,003 on poses at the edge of the workspace with a
    worse conditioned Jacobian; cond_max between the two: the first edge sample is named."""
    k = machine("pmm")
    n, s = 20_000, 10_003
    t = np.arange(n) * 1e-3
    P = np.column_stack([5 * np.sin(t), 5 * np.cos(t), -1150 + 5 * np.sin(t),
                         np.zeros(n), np.radians(1) * np.ones(n)])
    P[s:] = [140.0, 140.0, -1290.0, 0.5, np.radians(29)]
    P[s:, 0] += np.sin(t[s:])
    L = k.inverse(P)
    guess = P + [0.05, -0.05, 0.05, 0.0, 1e-4]   # a guess near each pose: no branch jump
    _, _, ok, cond = limbs.newton(L, guess[:, :3], k.start_rotation(guess), k.limbs, k.model)
    assert ok.all()
    upright, edge = cond[:s].max(), cond[s:].min()
    assert upright < edge
    strict = type(k)(k.limbs, k.home, k.strokes, k.workspace, k.side,
                     cond_max=np.sqrt(upright * edge))
    with pytest.raises(KinematicsError, match="condition number") as info:
        strict.forward(L, guess=guess)
    assert info.value.sample == s
