"""Hexapod (Stewart platform): six ``ups`` limbs, pose ``(x, y, z, a, b, c)``.

The pose is the tool centre point in the base frame (mm) and the platform orientation in
roll-pitch-yaw angles ``R = Rz(c) Ry(b) Rx(a)`` (rad); axes ``L1 .. L6`` are the limb lengths.
Inverse kinematics is closed form. Forward kinematics is the Newton method of
:mod:`kinematics.limbs` on all samples at once, iterating on the position and a left rotation
increment ``R <- exp([dw]x) R`` (no Euler-angle singularity inside the iteration), with the same
starting points and failure reports as :class:`kinematics.pmm.PMM`; the platform belongs on the
home pose's side of the base joints' plane.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, ValidationInfo, field_validator

from .base import as_poses
from .fields import Range, Vec3, vector
from .limbs import LimbMachine, LimbMachineConfig, UpsLimb, limb_set
from .orientation import (rotvec_to_matrix, rotvec_to_matrix_rows, rpy_from_matrix,
                          rpy_matrix, wrap)

__all__ = ["Hexapod", "HexapodConfig"]

_SIX_POINTS = "must be a list of six [x, y, z] points"


class HexapodConfig(LimbMachineConfig):
    """``[kinematics]`` of :class:`Hexapod`: six ``ups`` limbs, as ``[[kinematics.limbs]]``
    tables or in the compact form, ``base`` and ``platform`` (six points each) and one
    ``stroke`` for all."""

    type: Literal["hexapod"]
    home: vector(6) = Field(description="home pose [x, y, z, a, b, c]: TCP mm, roll-pitch-yaw "
                                        "deg")
    base: list[Vec3] | None = Field(None, description="compact form: the six base joints, "
                                                      "base frame, mm")
    platform: list[Vec3] | None = Field(None, validate_default=True, description=(
        "compact form: the six platform joints, tool frame, mm"))
    stroke: Range | None = Field(None, description="compact form: [min, max] of every limb's "
                                                   "length, mm")
    limbs: list[UpsLimb] | None = Field(None, validate_default=True, description=(
        "the six limbs, [[kinematics.limbs]] tables of kind ups"))

    @field_validator("base", "platform", mode="before")
    @classmethod
    def _six_points(cls, value):
        if value is not None and (not isinstance(value, list) or len(value) != 6):
            raise ValueError(_SIX_POINTS)
        return value

    @field_validator("platform")
    @classmethod
    def _both_lists(cls, value, info: ValidationInfo):
        if value is None and info.data.get("base") is not None:
            raise ValueError(_SIX_POINTS)
        return value

    @field_validator("limbs")
    @classmethod
    def _six_limbs(cls, limbs, info: ValidationInfo):
        compact = info.data.get("base") is not None or info.data.get("platform") is not None
        if compact:
            if limbs is not None:
                raise ValueError("give either [[kinematics.limbs]] or base and platform")
            return limbs
        if limbs is None:
            raise ValueError("missing: a list of [[kinematics.limbs]] tables (or base and "
                             "platform)")
        if len(limbs) != 6:
            raise ValueError(f"a hexapod needs 6 limbs, got {len(limbs)}")
        return limbs

    def limb_tables(self) -> list[UpsLimb]:
        """The six limbs, from either form."""
        if self.limbs is not None:
            return self.limbs
        return [UpsLimb(base=b, platform=p, stroke=self.stroke)
                for b, p in zip(self.base, self.platform)]


class _Multiplicative:
    """Rotation parameters: the matrix itself, updated by a left rotation increment."""

    @staticmethod
    def matrix(R):
        return R

    @staticmethod
    def tangent(R):
        return np.broadcast_to(np.eye(3), (R.shape[0], 3, 3))

    @staticmethod
    def retract(R, step):
        return rotvec_to_matrix(step) @ R

    @staticmethod
    def distance_rows(d):
        return np.sqrt(0.5 * np.einsum("in,in->n", d, d))

    @staticmethod
    def to_rows(R):
        return np.ascontiguousarray(R.reshape(-1, 9).T)

    @staticmethod
    def from_rows(rows, R):
        return rows.T.reshape(-1, 3, 3)

    @staticmethod
    def matrix_rows(rows, out):
        out[:] = rows

    @staticmethod
    def retract_rows(rows, step):
        """``R <- exp([step]x) R`` on rows."""
        E = rotvec_to_matrix_rows(step, np.empty_like(rows))
        old = rows.copy()
        for i in range(3):
            for j in range(3):
                o = rows[3 * i + j]
                np.multiply(E[3 * i], old[j], out=o)
                o += E[3 * i + 1] * old[3 + j]
                o += E[3 * i + 2] * old[6 + j]


class Hexapod(LimbMachine):
    """Six-limb Stewart platform; parameters as :class:`kinematics.pmm.PMM` (the workspace may
    bound ``a_max``, ``b_max``, ``c_max``), home pose ``(x, y, z, a, b, c)``."""

    type = "hexapod"
    pose_names = ("x", "y", "z", "a", "b", "c")
    pose_units = ("mm", "mm", "mm", "rad", "rad", "rad")
    program_words = {"X": "x", "Y": "y", "Z": "z", "A": "a", "B": "b", "C": "c"}
    model = _Multiplicative
    n_pose = 6

    Config = HexapodConfig

    @classmethod
    def from_model(cls, config: HexapodConfig, base_dir=None) -> "Hexapod":
        limbs, strokes = limb_set(config.limb_tables())
        return cls(limbs, config.home_internal(), strokes, config.workspace.internal(),
                   config.side, config.cond_max,
                   base_field="limbs" if config.limbs is not None else "base")

    def rotation(self, poses):
        return rpy_matrix(poses[:, 3], poses[:, 4], poses[:, 5])

    def rotation_rows(self, poses, out):
        """:func:`rpy_matrix` written into ``out`` (9, n), one contiguous row an entry."""
        a, b, c = np.ascontiguousarray(poses[:, 3:6].T)
        ca, sa, cb, sb, cc, sc = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(c), np.sin(c)
        np.multiply(cc, cb, out=out[0])
        t = cc * sb
        np.multiply(t, sa, out=out[1])
        out[1] -= sc * ca
        np.multiply(t, ca, out=out[2])
        out[2] += sc * sa
        np.multiply(sc, cb, out=out[3])
        t = sc * sb
        np.multiply(t, sa, out=out[4])
        out[4] += cc * ca
        np.multiply(t, ca, out=out[5])
        out[5] -= cc * sa
        np.negative(sb, out=out[6])
        np.multiply(cb, sa, out=out[7])
        np.multiply(cb, ca, out=out[8])

    def check_pose_angles(self, poses):
        for j, key in ((3, "a_max"), (4, "b_max"), (5, "c_max")):
            self.check_angle(poses[:, j], key, key[0])

    def start_rotation(self, poses):
        rows = np.empty((9, poses.shape[0]))
        self.rotation_rows(poses, rows)
        return rows.T.reshape(-1, 3, 3)

    def angles(self, R, reference, per_sample: bool):
        angles = np.column_stack(rpy_from_matrix(R))
        if per_sample:
            ref = reference[:, 3:]
            return ref + wrap(angles - ref)
        out = np.unwrap(angles, axis=0)
        first = reference[0, 3:]
        return out + 2 * np.pi * np.round((first - out[0]) / (2 * np.pi))

    def jacobian(self, poses, step: float = 0.0) -> np.ndarray:
        """d lengths / d pose (n, 6, 6): columns x, y, z (mm) and a, b, c (rad)."""
        p = as_poses(poses, 6)
        a, b, c = p[:, 3], p[:, 4], p[:, 5]
        z, o = np.zeros_like(a), np.ones_like(a)
        # angular velocity of Rz(c) Ry(b) Rx(a) per angle rate, in the base frame
        e_a = np.stack([np.cos(b) * np.cos(c), np.cos(b) * np.sin(c), -np.sin(b)], axis=-1)
        e_b = np.stack([-np.sin(c), np.cos(c), z], axis=-1)
        e_c = np.stack([z, z, o], axis=-1)
        dw = np.stack([e_a, e_b, e_c], axis=-1)
        return self.limbs.jacobian(p[:, :3], rpy_matrix(a, b, c), dw)[1]

    def describe(self) -> dict:
        return {"type": self.type, "home": self.home.tolist(),
                "base_plane_normal": self.plane_normal.tolist()}
