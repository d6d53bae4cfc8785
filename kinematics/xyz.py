"""A three-axis Cartesian machine (LinuxCNC's trivkins on X Y Z): the axes are the pose."""

from __future__ import annotations

from typing import Literal

import numpy as np

from .base import Kinematics, as_poses
from .fields import KinematicsTable

__all__ = ["XYZ", "XYZConfig"]


class XYZConfig(KinematicsTable):
    """``[kinematics]`` of :class:`XYZ`: no geometry."""

    type: Literal["xyz"]


class XYZ(Kinematics):
    """Machine axes X Y Z (mm) equal to the tool point x y z."""

    type = "xyz"
    pointwise = True            # closed form, pose by pose
    axis_names = ("X", "Y", "Z")
    axis_units = ("mm", "mm", "mm")
    pose_names = ("x", "y", "z")
    pose_units = ("mm", "mm", "mm")
    program_words = {"X": "x", "Y": "y", "Z": "z"}

    Config = XYZConfig

    @classmethod
    def from_model(cls, config: XYZConfig, base_dir=None) -> "XYZ":
        return cls()

    def inverse(self, poses, guess=None) -> np.ndarray:
        return as_poses(poses, 3).copy()

    def forward(self, axes, guess=None) -> np.ndarray:
        return as_poses(axes, 3).copy()

    def jacobian(self, poses, step: float = 0.0) -> np.ndarray:
        return np.broadcast_to(np.eye(3), (as_poses(poses, 3).shape[0], 3, 3)).copy()
