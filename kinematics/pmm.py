"""Parallel machining module (PMM, Wen et al.): n limbs, limb lengths by closed form, forward
kinematics by Newton on all samples at once.

Pose for five limbs: ``(x, y, z, phi, theta)``, the tool centre point (TCP) in the base frame
(mm) and the tool axis in tilt-and-torsion angles with zero torsion (rad); the tool frame's z
axis points from the TCP toward the spindle. Limbs are ``ups`` or ``ring`` (see
:mod:`kinematics.limbs`); axes ``L1 .. Ln`` are the limb lengths in mm.

Forward kinematics iterates on the TCP and a rotation vector ``theta (-sin phi, cos phi, 0)``
(torsion-free rotations have no z component), which stays regular at theta = 0, with the
analytic Jacobian of :mod:`kinematics.limbs` and step limiting (50 mm, 0.25 rad), until every
|length residual| <= 1e-10 mm (at most 50 iterations). Starting points: with ``guess`` of shape
(n, 5) every sample starts from its own guess (the previous sample's solution, or the commanded
pose when reading back actual positions); otherwise the first sample starts from the home pose
(or the one guess given), every 32nd sample from the same, and every sample from the solution of
the nearest of those before it, moved by one linearised step. The TCP must stay on the home pose's
side of the least-squares plane of the base joints (any orientation of the machine: a
horizontal pentapod's base stands in a vertical plane); a solution on the other side is the
mirrored assembly branch and is reported, as are samples that do not converge and Jacobians whose condition number passes
``cond_max`` (default 1e8).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, field_validator

from .base import KinematicsConfigError, as_poses
from .fields import vector
from .limbs import Limb, LimbMachine, LimbMachineConfig, limb_set
from .orientation import (left_jacobian, rotvec_from_tt, rotvec_to_matrix, rotvec_to_matrix_rows,
                          tool_axis, tt_from_axis, tt_from_rotvec, wrap)

__all__ = ["PMM", "PMMConfig", "tt_rotation", "TOOL_AXIS_WORDS"]

TOOL_AXIS_WORDS = ("tilt-azimuth", "roll-pitch")


class PMMConfig(LimbMachineConfig):
    """``[kinematics]`` of :class:`PMM`."""

    type: Literal["pmm"]
    home: vector(5) = Field(description="home pose [x, y, z, phi, theta]: TCP mm, tool axis "
                                        "in tilt-and-azimuth deg")
    limbs: list[Limb] = Field(description="the five limbs, [[kinematics.limbs]] tables")
    tool_axis_words: Literal[TOOL_AXIS_WORDS] = Field(
        "tilt-azimuth", description='how A and B give the tool axis: "tilt-azimuth" (through '
                                    '[kinematics.program]) or "roll-pitch" (LinuxCNC\'s '
                                    "pentakins: Ry(B) Rx(A) (0, 0, 1))")

    @field_validator("limbs")
    @classmethod
    def _five(cls, limbs):
        if len(limbs) != 5:
            raise ValueError(f"a 5-DoF PMM needs 5 limbs, got {len(limbs)}")
        return limbs


class _TorsionFree:
    """Rotation parameters: a rotation vector with zero z component (the x, y are iterated)."""

    @staticmethod
    def matrix(r):
        return rotvec_to_matrix(r)

    @staticmethod
    def tangent(r):
        return left_jacobian(r)[:, :, :2]

    @staticmethod
    def retract(r, step):
        out = r.copy()
        out[:, :2] += step
        return out

    @staticmethod
    def distance_rows(d):
        return np.sqrt(np.einsum("in,in->n", d, d))

    @staticmethod
    def to_rows(r):
        return np.ascontiguousarray(r.T)

    @staticmethod
    def from_rows(rows, r):
        return np.ascontiguousarray(rows.T)

    @staticmethod
    def matrix_rows(rows, out):
        rotvec_to_matrix_rows(rows if rows[2].any() else rows[:2], out)

    @staticmethod
    def retract_rows(rows, step):
        rows[:2] += step


def tt_rotation(phi, theta) -> np.ndarray:
    """``Rz(phi) Ry(theta) Rz(-phi)`` in closed form, shape (n, 3, 3)."""
    c, s = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(phi), np.sin(phi)
    R = np.empty(np.shape(phi) + (3, 3))
    R[..., 0, 0] = cp * cp * c + sp * sp
    R[..., 0, 1] = cp * sp * (c - 1)
    R[..., 0, 2] = cp * s
    R[..., 1, 0] = R[..., 0, 1]
    R[..., 1, 1] = sp * sp * c + cp * cp
    R[..., 1, 2] = sp * s
    R[..., 2, 0] = -cp * s
    R[..., 2, 1] = -sp * s
    R[..., 2, 2] = c
    return R


class PMM(LimbMachine):
    """Parallel machining module with n limbs and a torsion-free 5-DoF pose.

    Parameters
    ----------
    limbs : LimbSet
    home : (5,) home pose (x, y, z mm, phi, theta rad)
    strokes : (L, 2) limb length ranges, mm
    workspace : dict, optional
        ``x``, ``y``, ``z`` ranges (mm) and ``tilt_max`` (rad) that poses must stay within.
    side : "below", "above" or None
        Optional check for a horizontal base: the side of the base joints' plane where the TCP
        belongs. The branch is always judged against the least-squares plane of the base
        joints and the home pose's side of it (:func:`kinematics.limbs.base_plane`).
    cond_max : float
        Largest condition number of the limb Jacobian before a pose counts as singular.
    """

    type = "pmm"
    pose_units = ("mm", "mm", "mm", "rad", "rad")
    pose_names = ("x", "y", "z", "phi", "theta")
    program_words = {"X": "x", "Y": "y", "Z": "z", "A": "phi", "B": "theta"}
    model = _TorsionFree
    n_pose = 5

    Config = PMMConfig

    @classmethod
    def from_model(cls, config: PMMConfig, base_dir=None) -> "PMM":
        limbs, strokes = limb_set(config.limbs)
        model = cls(limbs, config.home_internal(), strokes, config.workspace.internal(),
                    config.side, config.cond_max, base_field="limbs")
        model.tool_axis_words = config.tool_axis_words
        return model

    #: how the program's A and B words give the tool axis: "tilt-azimuth" (through the
    #: [kinematics.program] mapping, A = phi and B = theta by default) or "roll-pitch"
    #: (LinuxCNC's pentakins: tool axis = Ry(B) Rx(A) (0, 0, 1))
    tool_axis_words = "tilt-azimuth"

    def program_to_pose(self, words: np.ndarray, mapping: dict) -> np.ndarray:
        if self.tool_axis_words == "tilt-azimuth":
            return super().program_to_pose(words, mapping)
        words = np.asarray(words, dtype=float)
        a, b = words[:, 3], words[:, 4]
        ca = np.cos(a)
        phi, theta = tt_from_axis(np.column_stack([np.sin(b) * ca, -np.sin(a), ca * np.cos(b)]))
        by_pose = {pose: word for word, pose in mapping.items()}
        xyz = words[:, ["XYZ".index(by_pose[c]) for c in "xyz"]]
        return np.column_stack([xyz, phi, theta])

    def check_program_mapping(self, mapping: dict) -> None:
        super().check_program_mapping(mapping)
        if self.tool_axis_words == "roll-pitch":
            for word, pose in mapping.items():
                if (word in "XYZ") != (pose in "xyz"):
                    raise KinematicsConfigError(f"program.{word}", "with tool_axis_words = "
                                                '"roll-pitch" A and B are roll and pitch; map '
                                                "only X Y Z to x y z")

    def rotation(self, poses):
        return tt_rotation(poses[:, 3], poses[:, 4])

    def rotation_rows(self, poses, out):
        """:func:`tt_rotation` written into ``out`` (9, n), one contiguous row an entry."""
        c, s = np.cos(poses[:, 4]), np.sin(poses[:, 4])
        cp, sp = np.cos(poses[:, 3]), np.sin(poses[:, 3])
        cc, ss = cp * cp, sp * sp
        np.multiply(cc, c, out=out[0])
        out[0] += ss
        np.multiply(cp * sp, c - 1, out=out[1])
        np.multiply(cp, s, out=out[2])
        out[3] = out[1]
        np.multiply(ss, c, out=out[4])
        out[4] += cc
        np.multiply(sp, s, out=out[5])
        np.negative(out[2], out=out[6])
        np.negative(out[5], out=out[7])
        out[8] = c

    def check_pose_angles(self, poses):
        self.check_angle(poses[:, 4], "tilt_max", "tilt")

    def start_rotation(self, poses):
        return rotvec_from_tt(poses[:, 3], poses[:, 4])

    def angles(self, r, reference, per_sample: bool):
        phi, theta = tt_from_rotvec(r)
        if per_sample:
            phi = _nearest(phi, reference[:, 3], theta)
        else:
            phi = _continuous(phi, theta, float(reference[0, 3]))
        return np.column_stack([phi, theta])

    def jacobian(self, poses, step: float = 0.0) -> np.ndarray:
        """d lengths / d pose, (n, L, 5): columns x, y, z (mm) and phi, theta (rad)."""
        p = as_poses(poses, 5)
        phi, theta = p[:, 3], p[:, 4]
        dr = np.zeros((p.shape[0], 3, 2))           # d rotation vector / d (phi, theta)
        dr[:, 0, 0] = -theta * np.cos(phi)
        dr[:, 1, 0] = -theta * np.sin(phi)
        dr[:, 0, 1] = -np.sin(phi)
        dr[:, 1, 1] = np.cos(phi)
        dw = np.einsum("nij,njk->nik", left_jacobian(rotvec_from_tt(phi, theta)), dr)
        return self.limbs.jacobian(p[:, :3], tt_rotation(phi, theta), dw)[1]

    def tool_axis(self, poses) -> np.ndarray:
        p = as_poses(poses, 5)
        return tool_axis(p[:, 3], p[:, 4])

    def describe(self) -> dict:
        return {"type": self.type, "limbs": len(self.limbs), "home": self.home.tolist(),
                "base_plane_normal": self.plane_normal.tolist(),
                "tool_axis_words": self.tool_axis_words}


def _nearest(angle, ref, theta, eps=1e-12):
    """``angle`` shifted by turns to lie nearest ``ref``; ``ref`` where theta = 0 (undefined)."""
    out = ref + wrap(angle - ref)
    return np.where(np.abs(theta) > eps, out, ref)


def _continuous(angle, theta, first, eps=1e-12):
    """``angle`` unwrapped along the samples, starting nearest ``first``; held where theta = 0."""
    defined = np.abs(theta) > eps
    idx = np.maximum.accumulate(np.where(defined, np.arange(angle.size), -1))
    held = np.where(idx >= 0, angle[np.maximum(idx, 0)], first)
    out = np.unwrap(held)
    return out + 2 * np.pi * np.round((first - out[0]) / (2 * np.pi))
