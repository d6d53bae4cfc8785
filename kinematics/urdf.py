"""Any serial machine given as a URDF, through pinocchio.

The URDF holds two chains from the machine base: one to the tool tip frame (through the axes
that move the spindle) and one to the workpiece frame (through the axes that move the table).
The pose is the tool tip in the workpiece frame (mm), then, with ``orientation = true``, the
tool axis (the tool frame's z axis) in the workpiece frame, then the ``given`` joints, whose
values the pose carries directly (the C of a rotary table under a vertical spindle: the tool
point alone does not fix it).

Forward kinematics is pinocchio's frame placement. Inverse kinematics is a damped Newton
(Levenberg-Marquardt, damping 1e-9) on the relative Jacobian of the tool frame in the workpiece
frame, built from pinocchio's frame Jacobians, from the previous sample's solution (the first
from ``guess`` or zero), to 1e-12 mm. Pinocchio evaluates one configuration per call, so both
directions loop over samples in Python: this is the generic, slower path (tens of microseconds a
sample); the shipped machines have closed forms in :mod:`kinematics.xyc` and
:mod:`kinematics.trt` and the tests check that the two agree.

Units: URDF files are in metres and radians; poses and axes here are in mm and rad.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field, StrictBool

from .base import Kinematics, KinematicsConfigError, as_poses
from .errors import KinematicsError
from .fields import KinematicsTable

__all__ = ["URDF", "URDFConfig"]

MM = 1000.0
TOOL_FRAME, WORKPIECE_FRAME = "tool_tip", "workpiece"    # the frames' default names


class URDFConfig(KinematicsTable):
    """``[kinematics]`` of :class:`URDF`."""

    type: Literal["urdf"]
    file: str = Field(description="the URDF file, relative to the machine file's folder")
    axes: list[str] = Field(min_length=1, description="the joint names, in machine-axis order")
    tool_frame: str = Field(TOOL_FRAME, description="the frame of the tool tip")
    workpiece_frame: str = Field(WORKPIECE_FRAME, description="the frame of the workpiece")
    orientation: StrictBool = Field(False, description="the pose carries the tool axis")
    given: list[str] = Field(default_factory=list, description="joints whose values the pose "
                                                               "carries directly")



class URDF(Kinematics):
    """A machine from a URDF file (see the module docstring).

    Parameters
    ----------
    path : URDF file
    axes : joint names, in machine-axis order
    tool_frame, workpiece_frame : frame names
    orientation : whether the pose carries the tool axis
    given : joints whose values the pose carries directly
    program : program word -> pose name (default: X Y Z -> x y z, given joints by name)
    """

    type = "urdf"

    def __init__(self, path, axes, tool_frame=TOOL_FRAME, workpiece_frame=WORKPIECE_FRAME,
                 orientation=False, given=(), program=None):
        import pinocchio as pin  # only this model needs pinocchio

        self._pin = pin
        self.path = Path(path)
        try:
            self.model = pin.buildModelFromUrdf(str(self.path))
        except (ValueError, RuntimeError) as exc:
            raise KinematicsConfigError("file", f"cannot read {self.path.name}: {exc}") from None
        self.data = self.model.createData()
        self.axis_names = tuple(axes)
        self.idx = []
        units = []
        for name in self.axis_names:
            if not self.model.existJointName(name):
                raise KinematicsConfigError("axes", f"no joint {name!r} in {self.path.name}")
            joint = self.model.joints[self.model.getJointId(name)]
            if joint.nq != 1:
                raise KinematicsConfigError("axes", f"joint {name!r} is not a 1-DoF joint")
            self.idx.append(joint.idx_q)
            units.append("rad" if joint.shortname().startswith("JointModelR") else "mm")
        self.axis_units = tuple(units)
        self.idx = np.array(self.idx)
        for frame in (tool_frame, workpiece_frame):
            if not self.model.existFrame(frame):
                raise KinematicsConfigError("tool_frame", f"no frame {frame!r} in {self.path.name}")
        self.tool = self.model.getFrameId(tool_frame)
        self.workpiece = self.model.getFrameId(workpiece_frame)
        self.orientation = bool(orientation)
        self.given = tuple(given)
        for g in self.given:
            if g not in self.axis_names:
                raise KinematicsConfigError("given", f"{g!r} is not one of the axes")
        self.given_idx = np.array([self.axis_names.index(g) for g in self.given], dtype=int)
        self.free_idx = np.array([i for i in range(len(self.axis_names))
                                  if i not in set(self.given_idx.tolist())], dtype=int)
        names = ["x", "y", "z"] + (["i", "j", "k"] if self.orientation else [])
        names += [g.lower() for g in self.given]
        self.pose_names = tuple(names)
        self.pose_units = ("mm",) * 3 + (("1",) * 3 if self.orientation else ()) + \
            tuple(self.axis_units[i] for i in self.given_idx)
        self.program_words = program or {"X": "x", "Y": "y", "Z": "z",
                                         **{g: g.lower() for g in self.given}}

    Config = URDFConfig

    @classmethod
    def from_model(cls, config: URDFConfig, base_dir=None) -> "URDF":
        path = Path(config.file)
        if not path.is_absolute():
            path = Path(base_dir or ".") / path
        if not path.is_file():
            raise KinematicsConfigError("file", f"not found: {path}")
        return cls(path, config.axes, config.tool_frame, config.workpiece_frame,
                   config.orientation, config.given)

    # ---------------------------------------------------------------- one configuration
    def _q(self, axes_row):
        q = self._pin.neutral(self.model)
        vals = np.asarray(axes_row, dtype=float)
        units = np.array([1.0 / MM if u == "mm" else 1.0 for u in self.axis_units])
        q[self.idx] = vals * units
        return q

    def _relative(self, q):
        """(tool tip in the workpiece frame, mm; tool axis in it; R_w; p_t - p_w in m)."""
        pin = self._pin
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        ow = self.data.oMf[self.workpiece]
        ot = self.data.oMf[self.tool]
        x = ot.translation - ow.translation
        tip = ow.rotation.T @ x * MM
        axis = ow.rotation.T @ ot.rotation[:, 2]
        return tip, axis, ow.rotation, x, ot.rotation[:, 2]

    def _pose_row(self, q, axes_row):
        tip, axis, *_ = self._relative(q)
        parts = [tip] + ([axis] if self.orientation else []) + \
            [np.asarray(axes_row, float)[self.given_idx]]
        return np.concatenate(parts)

    # ---------------------------------------------------------------- forward / inverse
    def forward(self, axes, guess=None) -> np.ndarray:
        a = as_poses(axes, len(self.axis_names))
        return np.array([self._pose_row(self._q(row), row) for row in a])

    def inverse(self, poses, guess=None, tol=1e-12, max_iter=50) -> np.ndarray:
        p = as_poses(poses, len(self.pose_names))
        n, m = p.shape[0], len(self.axis_names)
        out = np.empty((n, m))
        if guess is not None and np.ndim(guess) == 2:
            guesses = as_poses(guess, m)
        else:
            first = np.zeros(m) if guess is None else np.asarray(guess, float).reshape(-1)
            guesses = None
        current = None
        for k in range(n):
            start = guesses[k] if guesses is not None else (first if current is None else current)
            current = self._solve_row(p[k], np.array(start, float), k, tol, max_iter)
            out[k] = current
        return out

    def _solve_row(self, pose, axes_row, sample, tol, max_iter):
        pin = self._pin
        n_given = len(self.given)
        if n_given:
            axes_row[self.given_idx] = pose[len(pose) - n_given:]
        target_tip = pose[:3]
        target_axis = pose[3:6] if self.orientation else None
        free = self.free_idx
        units = np.array([MM if u == "mm" else 1.0 for u in self.axis_units])
        for _ in range(max_iter):
            q = self._q(axes_row)
            tip, axis, Rw, x, zt = self._relative(q)
            res = [tip - target_tip]
            if self.orientation:
                res.append(axis - target_axis)
            res = np.concatenate(res)
            if np.max(np.abs(res)) <= tol:
                return axes_row
            pin.computeJointJacobians(self.model, self.data, q)
            frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
            Jt = pin.getFrameJacobian(self.model, self.data, self.tool, frame)
            Jw = pin.getFrameJacobian(self.model, self.data, self.workpiece, frame)
            skew_x = np.array([[0, -x[2], x[1]], [x[2], 0, -x[0]], [-x[1], x[0], 0]])
            rows = [Rw.T @ ((Jt[:3] - Jw[:3]) + skew_x @ Jw[3:]) * MM]
            if self.orientation:
                skew_z = np.array([[0, -zt[2], zt[1]], [zt[2], 0, -zt[0]], [-zt[1], zt[0], 0]])
                rows.append(-Rw.T @ skew_z @ (Jt[3:] - Jw[3:]))
            J = np.vstack(rows)[:, self._v_index()]  # d residual / d q (joint units)
            J = J / units[None, :]                    # per mm / rad of the machine axes
            Jf = J[:, free]
            lam = 1e-9
            step = np.linalg.solve(Jf.T @ Jf + lam * np.eye(len(free)), -Jf.T @ res)
            linear = np.array([self.axis_units[i] == "mm" for i in free])
            limit = np.where(linear, 50.0, 0.5)  # mm, rad per step
            scale = min(1.0, float(np.min(limit / np.maximum(np.abs(step), 1e-300))))
            axes_row[free] += scale * step
        raise KinematicsError(sample, f"URDF inverse kinematics did not converge in {max_iter} "
                                      "iterations (pose out of reach?)")

    def _v_index(self):
        return np.array([self.model.joints[self.model.getJointId(n)].idx_v
                         for n in self.axis_names])

    def describe(self) -> dict:
        return {"type": self.type, "file": self.path.name, "axes": list(self.axis_names)}
