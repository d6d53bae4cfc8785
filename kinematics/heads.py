"""Five-axis machines with rotary axes in the spindle head: ``head-head`` and ``head-table``.

Axes ``X Y Z`` move the spindle head; the head carries a tilting axis (B about y, or A about x)
whose pivot lies ``pivot_length`` above the spindle nose along the tool axis. ``[X, Y, Z]`` is
where the spindle nose is at zero angles (the pivot is ``(0, 0, pivot_length)`` above it), so
at zero angles the tip is ``tool_length`` below ``[X, Y, Z]``, as on :class:`kinematics.trt.TRT`.
The pose is the tool tip in the workpiece frame (mm) and the unit tool axis from the tip toward
the spindle in that frame, ``(x, y, z, i, j, k)`` (RTCP). With ``beta = tilt_sign * B`` (or A),
``gamma = c_sign * C`` and ``T = Ry`` (B) or ``Rx`` (A), ``d = pivot_length + tool_length``:

``head-head`` (gantry and bridge mills; LinuxCNC's ``5axiskins``, Sinumerik TRAORI type 24):
the C axis turns the whole head about z; the tilt pivot sits at ``joint_offset`` from the C axis
in the head's frame (Sinumerik ``$MC_TRAFO5_JOINT_OFFSET``, the vector from the first rotary
axis to the second; zero on 5axiskins). The workpiece frame is the machine frame::

    a   = Rz(gamma) T(beta) (0, 0, 1)                                   tool axis
    tip = [X, Y, Z] + (0, 0, pivot_length) - joint_offset + Rz(gamma) joint_offset - d a

``head-table`` (LinuxCNC's ``maxkins``, Sinumerik TRAORI type 56): the head tilts, the C table
turns the workpiece; the workpiece origin sits on the C axis at ``table_offset`` in machine
coordinates (Sinumerik ``$MC_TRAFO5_PART_OFFSET`` / ``..._JOINT_OFFSET_PART``; zero on
maxkins)::

    a   = T(beta) (0, 0, 1)                                             machine frame
    tip (machine) = [X, Y, Z] + (0, 0, pivot_length) - d a = Rz(gamma) tip + table_offset
    tool axis (workpiece) = Rz(gamma)^T a

The offsets are named after Sinumerik's machine data and LinuxCNC's pins; which vector of a
given control maps onto which field (and its sign) is for the user to check against the
machine's own data, as with any TRAORI commissioning.

Conventional directions (ISO 841, the default): the head's axes turn by the right-hand rule
(``tilt_sign = c_sign = +1`` on a head), a table's C the other way (``c_sign = -1``, as on
:mod:`kinematics.trt`). LinuxCNC's demos: 5axiskins has ``tilt_sign = -1``, ``c_sign = +1``;
maxkins (``conventional-directions = 0``, its default) ``tilt_sign = -1``, ``c_sign = -1``.

Solutions: every tool axis off the C axis has two, ``(B, C)`` and ``(-B, C + 180 deg)``. The
rule (as :class:`~kinematics.trt.TRT`): with a per-sample ``guess`` of machine axes each sample
takes the branch nearest its guess (the program's own angles, ``tool_axis_words = "machine"``);
otherwise the first sample takes the branch nearest the guess given, else the preferred one
(``preferred_branch``: the tilt angle ``"positive"``, the default, or ``"negative"``), and each
later sample the branch nearest the previous sample; C is unwrapped.

The pole: where the tool axis lies along the C axis, C is undefined and holds its last value;
a path through the pole stays on its branch by continuity (B passes through zero, C does not
move). A path beside the pole needs C to turn fast: the turn stays continuous, spread over the
samples the tool axis takes to pass the pole, and the retimer keeps C within its limits. Where
no branch can follow (C would turn more than ``pole_step_max`` between two samples whose tool
axes differ by less than ``pole_axis_step``: a corner at the pole, or a pass too close to it
for the sampling) the inverse raises :class:`KinematicsError` with the sample.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, ValidationInfo, field_validator

from .base import KinematicsConfigError, as_poses
from .errors import KinematicsError
from .fields import Number, Positive, Sign, Vec3
from .orientation import rx, ry, rz
from .trt import TRT, _SINGULAR, FiveAxisConfig

__all__ = ["Head5", "HeadConfig"]

LAYOUTS = ("head-head", "head-table")
#: the pole crossing rule's defaults, deg (see the module docstring)
POLE_STEP_MAX = 45.0
POLE_AXIS_STEP = 1.0
#: the offset each layout takes (the other one's is refused)
OFFSET_KEY = {"head-head": "joint_offset", "head-table": "table_offset"}


class HeadConfig(FiveAxisConfig):
    """``[kinematics]`` of :class:`Head5` (``head-head``, ``head-table``)."""

    type: Literal[LAYOUTS]
    tilt: Literal["A", "B"] = Field("B", description="the tilting head axis, about x (A) or "
                                                     "y (B)")
    pivot_length: Number = Field(0.0, description="tilt pivot to spindle nose along the tool "
                                                  "axis, mm")
    joint_offset: Vec3 | None = Field(None, description="head-head only: C axis to tilt "
                                                        "pivot in the head's frame at C = 0, "
                                                        "mm (Sinumerik TRAFO5_JOINT_OFFSET)")
    table_offset: Vec3 | None = Field(None, description="head-table only: workpiece origin on "
                                                        "the C axis, machine coordinates, mm "
                                                        "(Sinumerik TRAFO5_PART_OFFSET)")
    tilt_sign: Sign = Field(1, description="+1: the tilt turns by the right-hand rule")
    c_sign: Sign | None = Field(None, description="+1: C turns by the right-hand rule "
                                                  "(default +1 on head-head, -1 on head-table)")
    preferred_branch: Literal["positive", "negative"] = Field(
        "positive", description="the tilt's sign on a first sample without a guess")
    pole_step_max: Positive = Field(POLE_STEP_MAX, description="largest C step between two "
                                                               "samples near the pole, deg")
    pole_axis_step: Positive = Field(POLE_AXIS_STEP, description="tool-axis change below "
                                                                 "which a C step counts as a "
                                                                 "jump, deg")

    @field_validator("joint_offset", "table_offset")
    @classmethod
    def _offset_of_the_layout(cls, value, info: ValidationInfo):
        layout = info.data.get("type")
        if value is not None and layout in OFFSET_KEY and OFFSET_KEY[layout] != info.field_name:
            raise ValueError(f"unknown field for {layout} (it takes {OFFSET_KEY[layout]})")
        return value

    def offset(self) -> tuple[float, float, float]:
        """The layout's offset, mm (zero when not given)."""
        value = getattr(self, OFFSET_KEY[self.type])
        return (0.0, 0.0, 0.0) if value is None else value


class Head5(TRT):
    """Head-head or head-table five-axis machine (see the module docstring).

    Parameters
    ----------
    layout : "head-head" or "head-table"
    tilt : "A" or "B", the tilting head axis
    pivot_length : mm, tilt pivot to spindle nose along the tool axis
    tool_length : mm, spindle nose to tool tip
    joint_offset : (3,) mm, head-head: C axis to tilt pivot, head frame at C = 0
    table_offset : (3,) mm, head-table: workpiece origin on the C axis, machine coordinates
    tilt_sign, c_sign : +1 or -1, rotation directions (see the module docstring)
    tilt_limits : (2,) rad, optional
    tool_axis_words : "machine" or "tilt-torsion" (as :class:`~kinematics.trt.TRT`)
    preferred_branch : "positive" or "negative" tilt for a first sample without a guess
    pole_step_max, pole_axis_step : rad, the pole crossing rule
    """

    def __init__(self, layout="head-head", tilt="B", pivot_length=0.0, tool_length=0.0,
                 joint_offset=(0.0, 0.0, 0.0), table_offset=(0.0, 0.0, 0.0), tilt_sign=1,
                 c_sign=None, tilt_limits=None, tool_axis_words="machine",
                 preferred_branch="positive", pole_step_max=np.radians(POLE_STEP_MAX),
                 pole_axis_step=np.radians(POLE_AXIS_STEP)):
        if layout not in LAYOUTS:
            raise KinematicsConfigError("type", f"must be one of {', '.join(LAYOUTS)}")
        if tilt not in ("A", "B"):
            raise KinematicsConfigError("tilt", 'must be "A" or "B"')
        self.layout = layout
        self.type = layout
        self.kind = "ac" if tilt == "A" else "bc"       # TRT's program-word columns
        self.axis_names = ("X", "Y", "Z", tilt, "C")
        self.axis_units = ("mm", "mm", "mm", "rad", "rad")
        self.pivot_length = float(pivot_length)
        self.tool_length = float(tool_length)
        self.joint_offset = np.asarray(joint_offset, dtype=float)
        self.table_offset = np.asarray(table_offset, dtype=float)
        self.tilt_sign = float(tilt_sign)
        self.c_sign = float(c_sign if c_sign is not None else
                            (1.0 if layout == "head-head" else -1.0))
        self.sign = 1.0 if preferred_branch == "positive" else -1.0
        self.preferred_branch = preferred_branch
        self.tilt_limits = None if tilt_limits is None else np.asarray(tilt_limits, float)
        self.tool_axis_words = tool_axis_words
        self.pole_step_max = float(pole_step_max)
        self.pole_axis_step = float(pole_axis_step)
        self.program_words = {"X": "x", "Y": "y", "Z": "z"}

    Config = HeadConfig

    @classmethod
    def from_model(cls, config: HeadConfig, base_dir=None) -> "Head5":
        offset = config.offset()
        head_head = config.type == "head-head"
        return cls(config.type, config.tilt, config.pivot_length, config.tool_length,
                   joint_offset=offset if head_head else (0.0, 0.0, 0.0),
                   table_offset=(0.0, 0.0, 0.0) if head_head else offset,
                   tilt_sign=config.tilt_sign, c_sign=config.c_sign,
                   tilt_limits=config.tilt_limits_rad(), tool_axis_words=config.tool_axis_words,
                   preferred_branch=config.preferred_branch,
                   pole_step_max=np.radians(config.pole_step_max),
                   pole_axis_step=np.radians(config.pole_axis_step))

    # ---------------------------------------------------------------- geometry
    def _head_axis(self, tilt) -> np.ndarray:
        """Tool axis of the tilted head before any C rotation, (n, 3)."""
        beta = self.tilt_sign * np.asarray(tilt, dtype=float)
        R = rx(beta) if self.kind == "ac" else ry(beta)
        return R[:, :, 2]

    def axis_of(self, tilt, c) -> np.ndarray:
        """Tool axis in the workpiece frame for machine angles, (n, 3)."""
        a = self._head_axis(tilt)
        gamma = self.c_sign * np.asarray(c, dtype=float)
        if self.layout == "head-head":
            return np.einsum("nij,nj->ni", rz(gamma), a)
        return np.einsum("nji,nj->ni", rz(gamma), a)           # Rz(gamma)^T a

    def _branches(self, v: np.ndarray):
        """The two (tilt, C) solutions for unit tool axes v (n, 3), and the singular mask."""
        t = np.arccos(np.clip(v[:, 2], -1.0, 1.0))              # |beta|
        x, y = v[:, 0], v[:, 1]
        if self.layout == "head-head":   # B: (s cos g, s sin g, c); A: (s sin g, -s cos g, c)
            gamma = np.arctan2(y, x) if self.kind == "bc" else np.arctan2(x, -y)
        else:                            # B: (s cos g, -s sin g, c); A: (-s sin g, -s cos g, c)
            gamma = np.arctan2(-y, x) if self.kind == "bc" else np.arctan2(-x, -y)
        singular = np.sin(t) < _SINGULAR
        first = (t / self.tilt_sign, gamma / self.c_sign)
        second = (-t / self.tilt_sign, (gamma + np.pi) / self.c_sign)
        if self.sign < 0:
            first, second = second, first
        return first, second, singular

    def _axes(self, tip, tilt, c):
        a = self._head_axis(tilt)
        R = rz(self.c_sign * c)
        d = self.pivot_length + self.tool_length
        out = np.empty((tip.shape[0], 5))
        if self.layout == "head-head":
            j = self.joint_offset
            out[:, :3] = tip + d * np.einsum("nij,nj->ni", R, a) + j - np.einsum("nij,j->ni", R, j)
        else:
            out[:, :3] = np.einsum("nij,nj->ni", R, tip) + self.table_offset + d * a
        out[:, 2] -= self.pivot_length
        out[:, 3] = tilt
        out[:, 4] = c
        return out

    def forward(self, axes, guess=None) -> np.ndarray:
        q = as_poses(axes, 5)
        tilt, c = q[:, 3], q[:, 4]
        a = self._head_axis(tilt)
        R = rz(self.c_sign * c)
        d = self.pivot_length + self.tool_length
        base = q[:, :3].copy()
        base[:, 2] += self.pivot_length
        if self.layout == "head-head":
            a = np.einsum("nij,nj->ni", R, a)
            j = self.joint_offset
            tip = base - j + np.einsum("nij,j->ni", R, j) - d * a
            return np.column_stack([tip, a])
        machine_tip = base - d * a - self.table_offset
        tip = np.einsum("nji,nj->ni", R, machine_tip)
        return np.column_stack([tip, np.einsum("nji,nj->ni", R, a)])

    # ---------------------------------------------------------------- the pole
    def inverse(self, poses, guess=None) -> np.ndarray:
        axes = super().inverse(poses, guess)
        if not (guess is not None and np.ndim(guess) == 2) and axes.shape[0] > 1:
            self._check_pole(np.asarray(poses, dtype=float)[:, 3:], axes[:, 4])
        return axes

    def _check_pole(self, v, c):
        """Raise where C turns more than pole_step_max between samples whose tool axes differ
        by less than pole_axis_step: a pole crossing no branch can follow."""
        v = v / np.linalg.norm(v, axis=1, keepdims=True)
        turn = np.abs(np.diff(c))
        moved = np.arccos(np.clip(np.einsum("ni,ni->n", v[1:], v[:-1]), -1.0, 1.0))
        bad = (turn > self.pole_step_max) & (moved < self.pole_axis_step)
        if bad.any():
            k = int(np.argmax(bad)) + 1
            tilt = np.degrees(np.arccos(np.clip(abs(v[k, 2]), -1.0, 1.0)))
            raise KinematicsError(k, f"the tool axis passes {tilt:.3g} deg from the C axis "
                                     f"(the pole): C would turn {np.degrees(turn[k - 1]):.1f} "
                                     f"deg from the sample before while the tool axis turns "
                                     f"{np.degrees(moved[k - 1]):.3g} deg; no branch follows "
                                     "(program the crossing in machine angles, or keep the "
                                     "tool axis farther from the C axis)")

    def describe(self) -> dict:
        return {"type": self.type, "tilt": self.axis_names[3],
                "pivot_length_mm": self.pivot_length, "tool_length_mm": self.tool_length,
                "joint_offset_mm": self.joint_offset.tolist(),
                "table_offset_mm": self.table_offset.tolist(), "tilt_sign": self.tilt_sign,
                "c_sign": self.c_sign, "preferred_branch": self.preferred_branch}
