"""Rotary table on an XY table (Sato & Tsutsumi's apparatus): axes X Y Z C, closed form.

The C table is carried by the XY table; the spindle (tool) stands still. The pose is the tool
point in the table (workpiece) frame, ``(x, y, z)``, plus the table angle ``c``. Machine X and Y
are the position of the tool relative to the XY table's origin, so with the C axis at
``rotation_center`` on the XY table and the table turned by ``c``::

    [X, Y] = rotation_center + Rz(sign * c) [x, y],    Z = z,    C = c

``rotation_sign = +1`` turns table points counter-clockwise (seen from +Z) for a positive C;
``-1`` the other way. Forward kinematics is the same relation solved for ``(x, y)``.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from .base import Kinematics, KinematicsConfigError, as_poses
from .fields import KinematicsTable, Sign, Vec2

__all__ = ["XYC", "XYCConfig"]


class XYCConfig(KinematicsTable):
    """``[kinematics]`` of :class:`XYC`."""

    type: Literal["xyc"]
    rotation_center: Vec2 = Field((0.0, 0.0), description="position of the C axis on the XY "
                                                         "table [x, y], mm")
    rotation_sign: Sign = Field(1, description="+1: table points turn counter-clockwise "
                                               "(seen from +Z) for a positive C; -1 the other way")


class XYC(Kinematics):
    """Rotary table (C) on an XY table.

    Parameters
    ----------
    rotation_center : (2,) array_like
        Position of the C axis on the XY table, mm.
    rotation_sign : {+1, -1}
        Direction of the table rotation for a positive C (see the module docstring).
    """

    type = "xyc"
    pointwise = True            # closed form, pose by pose
    axis_names = ("X", "Y", "Z", "C")
    axis_units = ("mm", "mm", "mm", "rad")
    pose_names = ("x", "y", "z", "c")
    pose_units = ("mm", "mm", "mm", "rad")
    program_words = {"X": "x", "Y": "y", "Z": "z", "C": "c"}

    def __init__(self, rotation_center=(0.0, 0.0), rotation_sign: int = 1):
        self.center = np.asarray(rotation_center, dtype=float).reshape(2)
        if rotation_sign not in (1, -1):
            raise KinematicsConfigError("rotation_sign", "must be 1 or -1")
        self.sign = int(rotation_sign)

    Config = XYCConfig

    @classmethod
    def from_model(cls, config: XYCConfig, base_dir=None) -> "XYC":
        return cls(config.rotation_center, config.rotation_sign)

    def inverse(self, poses, guess=None) -> np.ndarray:
        p = as_poses(poses, 4)
        a = self.sign * p[:, 3]
        c, s = np.cos(a), np.sin(a)
        out = np.empty_like(p)
        out[:, 0] = self.center[0] + c * p[:, 0] - s * p[:, 1]
        out[:, 1] = self.center[1] + s * p[:, 0] + c * p[:, 1]
        out[:, 2] = p[:, 2]
        out[:, 3] = p[:, 3]
        return out

    def forward(self, axes, guess=None) -> np.ndarray:
        q = as_poses(axes, 4)
        a = self.sign * q[:, 3]
        c, s = np.cos(a), np.sin(a)
        dx = q[:, 0] - self.center[0]
        dy = q[:, 1] - self.center[1]
        out = np.empty_like(q)
        out[:, 0] = c * dx + s * dy
        out[:, 1] = -s * dx + c * dy
        out[:, 2] = q[:, 2]
        out[:, 3] = q[:, 3]
        return out

    def jacobian(self, poses, step: float = 0.0) -> np.ndarray:
        p = as_poses(poses, 4)
        a = self.sign * p[:, 3]
        c, s = np.cos(a), np.sin(a)
        jac = np.zeros((p.shape[0], 4, 4))
        jac[:, 0, 0], jac[:, 0, 1] = c, -s
        jac[:, 1, 0], jac[:, 1, 1] = s, c
        jac[:, 0, 3] = self.sign * (-s * p[:, 0] - c * p[:, 1])
        jac[:, 1, 3] = self.sign * (c * p[:, 0] - s * p[:, 1])
        jac[:, 2, 2] = 1.0
        jac[:, 3, 3] = 1.0
        return jac

    def describe(self) -> dict:
        return {"type": self.type, "rotation_center_mm": self.center.tolist(),
                "rotation_sign": self.sign}
