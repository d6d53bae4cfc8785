"""Table-rotary-tilting five-axis machines: ``trt-ac`` (A tilts, C turns on it) and ``trt-bc``.

Axes ``X Y Z`` move the spindle; the tilting table turns about the machine x axis (A) or y axis
(B) through the machine origin, and carries the rotary table (C) whose axis sits at
``pivot = (0, dy, dz)`` (AC) or ``(dx, 0, dz)`` (BC) from the tilt axis, in the tilting table's
frame. The workpiece frame is fixed to the C table with its origin on the C axis at the pivot.
With ``s = -1`` when ``conventional_directions`` (the table turns opposite to the ISO
tool-relative direction, as on most machines) and ``s = +1`` otherwise::

    tip (machine) = T(s A) (pivot + Rz(s C) tip (workpiece))       T = Rx (AC) or Ry (BC)
    [X, Y, Z]     = tip (machine) + (0, 0, tool_length)            (Z carries the spindle nose)
    tool axis (workpiece) = Rz(s C)^T T(s A)^T (0, 0, 1)

The pose is the tool tip in the workpiece frame (mm) and the unit tool axis (from the tip toward
the spindle) in the workpiece frame: ``(x, y, z, i, j, k)``. Inverse and forward are closed form.

Rotary solutions: every tool axis but the vertical one has two, ``(A, C)`` and
``(-A, C + 180 deg)``. The rule: with a per-sample ``guess`` of machine axes each sample takes
the branch nearest its guess; otherwise the first sample takes the branch nearest the given
guess (or A >= 0), and each later sample the branch nearest the previous sample. C is then
unwrapped so that it never jumps by 360 deg between samples. Where the tool axis is vertical
(A = 0, C undefined) C holds its previous value.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, StrictBool

from .base import Kinematics, KinematicsConfigError, as_poses
from .errors import KinematicsError
from .fields import KinematicsTable, Number, Range, Vec3
from .orientation import rx, ry, rz, tool_axis

__all__ = ["TRT", "TRTConfig", "FiveAxisConfig"]


class FiveAxisConfig(KinematicsTable):
    """The fields every five-axis layout shares (table-table and the head layouts)."""

    tool_length: Number = Field(0.0, description="tool length, mm (tip to the spindle nose)")
    tilt_limits: Range | None = Field(None, description="[min, max] of the tilt axis, deg; "
                                                        "poses needing more are refused")
    tool_axis_words: Literal["machine", "tilt-torsion"] = Field(
        "machine", description='how the program gives the tool axis: "machine" (the angle '
                               'words are this machine\'s rotary axes) or "tilt-torsion" '
                               "(A = azimuth, B = tilt)")

    def tilt_limits_rad(self) -> np.ndarray | None:
        """``tilt_limits`` in rad, or None."""
        return None if self.tilt_limits is None else np.radians(np.array(self.tilt_limits))


class TRTConfig(FiveAxisConfig):
    """``[kinematics]`` of :class:`TRT` (``trt-ac``, ``trt-bc``)."""

    type: Literal["trt-ac", "trt-bc"]
    pivot: Vec3 = Field((0.0, 0.0, 0.0), description="offset of the C axis from the tilt axis "
                                                     "in the tilting table's frame, mm (x "
                                                     "ignored for AC, y for BC)")
    conventional_directions: StrictBool = Field(
        True, description="the table turns opposite to the ISO tool-relative direction")

_SINGULAR = 1e-9  # sin(A) below this: the tool axis is vertical and C is undefined


class TRT(Kinematics):
    """Table-table five-axis machine, ``kind`` "ac" or "bc" (see the module docstring).

    Parameters
    ----------
    kind : "ac" or "bc"
    pivot : (3,) offset of the C axis from the tilt axis, mm (x ignored for AC, y for BC)
    tool_length : mm, from the tool tip to the Z reference point
    conventional_directions : bool
    tilt_limits : (2,) optional tilt range, rad (poses needing more raise KinematicsError)
    tool_axis_words : how program words give the tool axis: "machine" (the A/B and C words are
        this machine's angles) or "tilt-torsion" (A = azimuth phi, B = tilt theta)
    """

    pose_names = ("x", "y", "z", "i", "j", "k")
    pose_units = ("mm", "mm", "mm", "1", "1", "1")

    def __init__(self, kind: str = "ac", pivot=(0.0, 0.0, 0.0), tool_length: float = 0.0,
                 conventional_directions: bool = True, tilt_limits=None,
                 tool_axis_words: str = "machine"):
        if kind not in ("ac", "bc"):
            raise KinematicsConfigError("type", 'must be "trt-ac" or "trt-bc"')
        self.kind = kind
        self.type = f"trt-{kind}"
        tilt = "A" if kind == "ac" else "B"
        self.axis_names = ("X", "Y", "Z", tilt, "C")
        self.axis_units = ("mm", "mm", "mm", "rad", "rad")
        self.pivot = np.asarray(pivot, dtype=float).copy()
        self.pivot[0 if kind == "ac" else 1] = 0.0
        self.tool_length = float(tool_length)
        self.sign = -1.0 if conventional_directions else 1.0
        self.tilt_limits = None if tilt_limits is None else np.asarray(tilt_limits, float)
        self.tool_axis_words = tool_axis_words
        self.program_words = {"X": "x", "Y": "y", "Z": "z"}

    Config = TRTConfig

    @classmethod
    def from_model(cls, config: TRTConfig, base_dir=None) -> "TRT":
        return cls(config.type.split("-")[1], config.pivot, config.tool_length,
                   config.conventional_directions, config.tilt_limits_rad(),
                   config.tool_axis_words)

    # ---------------------------------------------------------------- rotations
    def _tilt(self, angle):
        return rx(self.sign * angle) if self.kind == "ac" else ry(self.sign * angle)

    def _rot(self, tilt, c):
        """Rotation from the workpiece frame to the machine frame, (n, 3, 3)."""
        return self._tilt(tilt) @ rz(self.sign * c)

    def axis_of(self, tilt, c) -> np.ndarray:
        """Tool axis in the workpiece frame for machine angles, (n, 3)."""
        return self._rot(tilt, c)[:, 2, :]  # row 3 of R = R^T (0, 0, 1)

    def _branches(self, v: np.ndarray):
        """The two (tilt, C) solutions for unit tool axes v (n, 3), and the singular mask."""
        t = np.arccos(np.clip(v[:, 2], -1.0, 1.0))          # |tilt|
        if self.kind == "ac":
            # v = (sin sC sin sA, cos sC sin sA, cos sA) with the signed angles sA, sC
            c = np.arctan2(v[:, 0], v[:, 1])
        else:
            # v = (-sin sB cos sC, sin sB sin sC, cos sB)
            c = np.arctan2(v[:, 1], -v[:, 0])
        singular = np.sin(t) < _SINGULAR
        s = self.sign
        first = (s * t, s * c)
        second = (-s * t, s * (c + np.pi))
        return first, second, singular

    # ---------------------------------------------------------------- inverse
    def inverse(self, poses, guess=None) -> np.ndarray:
        p = as_poses(poses, 6)
        n = p.shape[0]
        v = p[:, 3:]
        norm = np.linalg.norm(v, axis=1)
        bad = np.abs(norm - 1.0) > 1e-6
        if bad.any():
            k = int(np.argmax(bad))
            raise KinematicsError(k, f"tool axis is not a unit vector (|v| = {norm[k]:.9g})")
        v = v / norm[:, None]
        (t1, c1), (t2, c2), singular = self._branches(v)
        per_sample = guess is not None and np.ndim(guess) == 2
        if per_sample:
            g = as_poses(guess, 5)
            ref_t, ref_c = g[:, 3], g[:, 4]
            d1 = np.abs(t1 - ref_t) + np.abs(_wrap(c1 - ref_c))
            d2 = np.abs(t2 - ref_t) + np.abs(_wrap(c2 - ref_c))
            pick2 = d2 < d1
            tilt = np.where(pick2, t2, t1)
            c = np.where(pick2, c2, c1)
            c = np.where(singular, ref_c, ref_c + _wrap(c - ref_c))
        else:
            tilt, c = self._continuous_branch(t1, c1, t2, c2, singular, guess)
        self._check_tilt(tilt)
        return self._axes(p[:, :3], tilt, c)

    def _continuous_branch(self, t1, c1, t2, c2, singular, guess):
        """Branch nearest the previous sample (vectorised: the cost of staying on a branch or
        switching does not depend on which branch the previous sample took)."""
        n = t1.size
        # where C is undefined, both branches hold the last defined C, so the branch decision
        # after a pass through the vertical compares with the C before it
        idx = np.maximum.accumulate(np.where(~singular, np.arange(n), -1))
        held = idx >= 0
        c1 = np.where(singular & held, c1[np.maximum(idx, 0)], c1)
        c2 = np.where(singular & held, c2[np.maximum(idx, 0)], c2)
        stay = np.zeros(n)
        switch = np.zeros(n)
        stay[1:] = np.abs(t1[1:] - t1[:-1]) + np.abs(_wrap(c1[1:] - c1[:-1]))
        switch[1:] = np.abs(t1[1:] - t2[:-1]) + np.abs(_wrap(c1[1:] - c2[:-1]))
        flip = (switch < stay) & ~singular
        if guess is not None:
            g = np.asarray(guess, dtype=float).reshape(-1)
            g_t, g_c = g[3], g[4]
        else:
            g_t, g_c = 0.0, 0.0
        d1 = abs(t1[0] - g_t) + abs(_wrap(c1[0] - g_c))
        d2 = abs(t2[0] - g_t) + abs(_wrap(c2[0] - g_c))
        first_is_2 = (d2 < d1) if guess is not None else (self.sign * t1[0] < 0)
        branch2 = (np.cumsum(flip) % 2 == 1) ^ bool(first_is_2)
        tilt = np.where(branch2, t2, t1)
        c = np.where(branch2, c2, c1)
        # C where undefined before any defined sample: the guess's; then unwrapped
        c = np.where(held, c, g_c)
        c = np.unwrap(c)
        c += 2 * np.pi * np.round((g_c - c[0]) / (2 * np.pi))
        return tilt, c

    def _check_tilt(self, tilt):
        if self.tilt_limits is None:
            return
        lo, hi = self.tilt_limits
        bad = (tilt < lo - 1e-12) | (tilt > hi + 1e-12)
        if bad.any():
            k = int(np.argmax(bad))
            raise KinematicsError(k, f"pose outside the workspace: {self.axis_names[3]} = "
                                     f"{np.degrees(tilt[k]):.6g} deg, allowed "
                                     f"{np.degrees(lo):g} .. {np.degrees(hi):g} deg")

    def _axes(self, tip, tilt, c):
        R = self._rot(tilt, c)
        machine_tip = np.einsum("nij,j->ni", self._tilt(tilt), self.pivot) + \
            np.einsum("nij,nj->ni", R, tip)
        out = np.empty((tip.shape[0], 5))
        out[:, :3] = machine_tip
        out[:, 2] += self.tool_length
        out[:, 3] = tilt
        out[:, 4] = c
        return out

    # ---------------------------------------------------------------- forward
    def forward(self, axes, guess=None) -> np.ndarray:
        q = as_poses(axes, 5)
        tilt, c = q[:, 3], q[:, 4]
        machine_tip = q[:, :3].copy()
        machine_tip[:, 2] -= self.tool_length
        T = self._tilt(tilt)
        local = np.einsum("nji,nj->ni", T, machine_tip) - self.pivot  # T^T tip - pivot
        tip = np.einsum("nji,nj->ni", rz(self.sign * c), local)
        return np.column_stack([tip, self.axis_of(tilt, c)])

    def jacobian(self, poses, step: float = 1e-7, guess=None) -> np.ndarray:
        """d axes / d pose (n, 5, 6) by central differences along the pose (the tool axis
        components are perturbed and renormalised), on each sample's branch: the one nearest
        ``guess`` (n, 5) when given, else the one with ``s * tilt >= 0``."""
        p = as_poses(poses, 6)
        if guess is None:
            (t1, c1), _, _ = self._branches(p[:, 3:] / np.linalg.norm(p[:, 3:], axis=1,
                                                                       keepdims=True))
            guess = np.column_stack([np.zeros((p.shape[0], 3)), t1, c1])
        base = self.inverse(p, guess=guess)
        jac = np.empty((p.shape[0], 5, 6))
        for j in range(6):
            dp = np.zeros(6)
            dp[j] = step
            hi, lo = p + dp, p - dp
            for arr in (hi, lo):
                arr[:, 3:] /= np.linalg.norm(arr[:, 3:], axis=1, keepdims=True)
            jac[:, :, j] = (self.inverse(hi, guess=base) - self.inverse(lo, guess=base)) / (2 * step)
        return jac

    # ---------------------------------------------------------------- program words
    def _program_to_pose(self, words: np.ndarray) -> np.ndarray:
        """Program X Y Z A B C (mm, rad) -> poses: the tip, and the tool axis from the angle
        words (this machine's angles, or tilt-and-torsion angles)."""
        words = np.asarray(words, dtype=float)
        tilt_col = 3 if self.kind == "ac" else 4
        if self.tool_axis_words == "machine":
            v = self.axis_of(words[:, tilt_col], words[:, 5])
        else:
            v = tool_axis(words[:, 3], words[:, 4])
        return np.column_stack([words[:, :3], v])

    def program_hint(self, words: np.ndarray) -> np.ndarray | None:
        """Machine axes a program's angle words ask for (the branch to follow), or None."""
        if self.tool_axis_words != "machine":
            return None
        words = np.asarray(words, dtype=float)
        tilt_col = 3 if self.kind == "ac" else 4
        hint = np.zeros((words.shape[0], 5))
        hint[:, 3] = words[:, tilt_col]
        hint[:, 4] = words[:, 5]
        return hint

    def check_program_mapping(self, mapping: dict) -> None:
        for word, pose in mapping.items():
            if word not in ("X", "Y", "Z") or pose not in ("x", "y", "z"):
                raise KinematicsConfigError(f"program.{word}", "a trt machine maps only X Y Z "
                                            "to x y z; the angle words are set by "
                                            "tool_axis_words")

    def program_to_pose(self, words: np.ndarray, mapping: dict) -> np.ndarray:
        return self._program_to_pose(words)

    def program_words_used(self, mapping: dict) -> tuple[str, ...]:
        angles = ("A" if self.kind == "ac" else "B", "C") if self.tool_axis_words == "machine" \
            else ("A", "B")
        return ("X", "Y", "Z") + angles

    def describe(self) -> dict:
        return {"type": self.type, "pivot_mm": self.pivot.tolist(),
                "tool_length_mm": self.tool_length, "conventional_directions": self.sign < 0}


def _wrap(a):
    return np.angle(np.exp(1j * a))

