"""Serial robots (6- or 7-joint arms) from a URDF, for five-axis machining: type ``robot``.

The pose is the tool tip in the workpiece frame (mm) and the unit tool axis from the tip toward
the spindle, ``(x, y, z, i, j, k)``: five constraints, so a 6-joint arm keeps one free degree
(the rotation about the tool axis), a 7-joint arm two. The workpiece frame is the robot's base
frame moved by ``workpiece_origin`` (mm). The tool: ``tool_tip`` (mm) and ``tool_axis`` (unit,
tip toward spindle) in the URDF's ``tool_frame``.

Program words (``tool_axis_words``, stated per machine file): ``"tilt-azimuth"`` (A = azimuth,
B = tilt: axis ``(sin B cos A, sin B sin A, cos B)``, as on the PMM) or ``"trt-ac"`` /
``"trt-bc"`` (the A or B and C words of a virtual table-table machine with conventional
directions, :class:`kinematics.trt.TRT`).

Forward kinematics is a product of the joint transforms vectorised over samples (pinocchio reads
the URDF; the chain is evaluated in numpy, every joint a constant placement times a rotation
about a constant axis), checked against pinocchio by the tests.

Inverse kinematics, damped least squares (Levenberg-Marquardt) on ``[tip error (mm), 100 mm x
axis error]``, vectorised over samples: the step is the least-norm joint step, so the free
rotation about the tool axis is chosen by least joint motion from the seed, which carries it
along the path (continuity); a joint within 20 deg of a URDF limit is pushed away from it
through the task's null space (the free rotation takes it, the tool does not move). The damping
adapts per sample (x 1/3 after a step that lowers the
error, x 10 and the step refused after one that does not). Seeds: the first sample from the
``home`` configuration of the machine file (or the guess), then, if that fails, from restarts
(home with the base joint turned toward the target, then with the wrist turned by +-90 deg);
every ``COARSE``-th sample in order from the one before; every other sample in one vectorised
solve from the joint-space interpolation of the coarse solutions around it. A solution outside
the URDF's joint limits, a sample that does not converge, or one that leaves the seed's branch
raises :class:`KinematicsError` with the sample, the pose and the reason (out of reach, joint
limit, singular).
"""

from __future__ import annotations

import importlib.metadata
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field, ValidationInfo, field_validator

from .base import Kinematics, KinematicsConfigError, as_poses
from .errors import KinematicsError
from .fields import KinematicsTable, Number, Vec3
from .orientation import tool_axis

__all__ = ["Robot", "RobotConfig", "resolve_urdf"]

MM = 1000.0
COARSE = 32              # every COARSE-th sample is solved in order from the one before
AXIS_SCALE = 100.0       # mm per unit of tool-axis error in the residual
TOL_MM = 1e-10           # tip tolerance; the axis to TOL_MM / AXIS_SCALE
MAX_ITER = 60
MAX_STEP = 0.3           # rad per joint per step
WORDS = ("tilt-azimuth", "trt-ac", "trt-bc")
TOOL_FRAME = "tool0"                 # the UR family's flange frame
TOOL_AXIS = (0.0, 0.0, -1.0)         # the tool axis in the tool frame, toward the spindle
LIMIT_MARGIN = np.radians(20.0)   # joints nearer their limit are pushed away (null space)
LIMIT_TOL = 1e-10                 # rad: the push counts as done below this


def resolve_urdf(name: str, base_dir: Path) -> Path:
    """A URDF path: ``"example-robot-data:ur_description/urdf/ur5_robot.urdf"`` inside that
    installed package's robots, else relative to the machine file's folder."""
    if name.startswith("example-robot-data:"):
        try:
            dist = importlib.metadata.distribution("example-robot-data")
        except importlib.metadata.PackageNotFoundError:
            raise KinematicsConfigError("file", "example-robot-data is not installed "
                                                "(pip install example-robot-data)") from None
        rest = name.split(":", 1)[1]
        return Path(dist.locate_file(f"cmeel.prefix/share/example-robot-data/robots/{rest}"))
    path = Path(name)
    return path if path.is_absolute() else base_dir / path


def _skew(k):
    return np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]], dtype=float)


def _cross(a, b, out):
    """a x b for (n, 3) arrays into ``out`` (np.cross costs more than the product here)."""
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]


class RobotConfig(KinematicsTable):
    """``[kinematics]`` of :class:`Robot`."""

    type: Literal["robot"]
    file: str = Field(description='the URDF file, relative to the machine file\'s folder, or '
                                  '"example-robot-data:<path>" inside that package')
    axes: list[str] = Field(min_length=1, description="the joint names, in machine-axis "
                                                      "order")
    tool_frame: str = Field(TOOL_FRAME, description="the URDF frame the tool is mounted on")
    tool_tip: Vec3 = Field((0.0, 0.0, 0.0), description="tool tip in the tool frame, mm")
    tool_axis: Vec3 = Field(TOOL_AXIS, description="tool axis in the tool frame (normalised)")
    workpiece_origin: Vec3 = Field((0.0, 0.0, 0.0), description="workpiece origin in the "
                                                                "robot's base frame, mm")
    home: list[Number] | None = Field(None, description="joint angles of the first IK seed, "
                                                        "deg, one per axis")
    tool_axis_words: Literal[WORDS] = Field(
        "tilt-azimuth", description="how the program's angle words give the tool axis")

    @field_validator("tool_axis")
    @classmethod
    def _a_direction(cls, axis):
        if not any(axis):
            raise ValueError("must not be zero (a direction)")
        return axis

    @field_validator("home")
    @classmethod
    def _one_per_axis(cls, home, info: ValidationInfo):
        axes = info.data.get("axes")
        if home is not None and axes is not None and len(home) != len(axes):
            raise ValueError(f"must be a list of {len(axes)} numbers")
        return home


class Robot(Kinematics):
    """A serial arm from a URDF (see the module docstring)."""

    type = "robot"
    pose_names = ("x", "y", "z", "i", "j", "k")
    pose_units = ("mm", "mm", "mm", "1", "1", "1")

    def __init__(self, path, axes, tool_frame=TOOL_FRAME, tool_tip=(0.0, 0.0, 0.0),
                 tool_axis_local=TOOL_AXIS, workpiece_origin=(0.0, 0.0, 0.0), home=None,
                 tool_axis_words="tilt-azimuth"):
        import pinocchio as pin

        self.path = Path(path)
        try:
            model = pin.buildModelFromUrdf(str(self.path))
        except (ValueError, RuntimeError) as exc:
            raise KinematicsConfigError("file", f"cannot read {self.path.name}: {exc}") from None
        if not model.existFrame(tool_frame):
            raise KinematicsConfigError("tool_frame", f"no frame {tool_frame!r} in "
                                                      f"{self.path.name}")
        frame = model.frames[model.getFrameId(tool_frame)]
        chain = []
        j = frame.parentJoint
        while j > 0:
            chain.append(j)
            j = model.parents[j]
        chain.reverse()
        names = [model.names[j] for j in chain]
        self.axis_names = tuple(axes)
        if sorted(self.axis_names) != sorted(names):
            raise KinematicsConfigError("axes", f"must name the joints from the base to "
                                        f"{tool_frame}: {', '.join(names)}")
        self.axis_units = ("rad",) * len(names)
        self.order = np.array([names.index(a) for a in self.axis_names])   # chain -> axes
        self.A0, self.A1, self.A2, self.t, self.axes_local = [], [], [], [], []
        lo, hi = [], []
        for j in chain:
            kind = model.joints[j].shortname()
            axis = {"JointModelRX": (1, 0, 0), "JointModelRY": (0, 1, 0),
                    "JointModelRZ": (0, 0, 1)}.get(kind)
            if axis is None:
                raise KinematicsConfigError("axes", f"joint {model.names[j]!r} is {kind}: only "
                                                    "revolute joints about x, y or z")
            self.axes_local.append(np.array(axis, dtype=float))
            K = _skew(axis)
            Rp = model.jointPlacements[j].rotation
            self.A0.append(Rp)
            self.A1.append(Rp @ K)
            self.A2.append(Rp @ K @ K)
            self.t.append(model.jointPlacements[j].translation * MM)
            idx = model.joints[j].idx_q
            lo.append(model.lowerPositionLimit[idx])
            hi.append(model.upperPositionLimit[idx])
        self.lower, self.upper = np.array(lo), np.array(hi)
        self.tool_rot = frame.placement.rotation
        self.tool_pos = frame.placement.translation * MM
        self.tool_tip = np.asarray(tool_tip, dtype=float)
        ta = np.asarray(tool_axis_local, dtype=float)
        self.tool_axis_local = ta / np.linalg.norm(ta)
        self.origin = np.asarray(workpiece_origin, dtype=float)
        self.home = np.zeros(len(names)) if home is None else np.asarray(home, dtype=float)
        if tool_axis_words not in WORDS:
            raise KinematicsConfigError("tool_axis_words", "must be one of "
                                        + ", ".join(f'"{w}"' for w in WORDS))
        self.tool_axis_words = tool_axis_words
        self.program_words = {"X": "x", "Y": "y", "Z": "z"}
        self._pin_model = model

    Config = RobotConfig

    @classmethod
    def from_model(cls, config: RobotConfig, base_dir=None) -> "Robot":
        path = resolve_urdf(config.file, Path(base_dir or "."))
        if not path.is_file():
            raise KinematicsConfigError("file", f"not found: {path}")
        home = None if config.home is None else np.radians(np.array(config.home, dtype=float))
        return cls(path, config.axes, config.tool_frame, config.tool_tip, config.tool_axis,
                   config.workpiece_origin, home, config.tool_axis_words)

    # ---------------------------------------------------------------- forward
    def _chain(self, q_chain: np.ndarray, jacobian: bool = False):
        """Tip (n, 3), tool axis (n, 3) in the workpiece frame and, with ``jacobian``, their
        derivatives (n, 3, m) per joint (chain order)."""
        n, m = q_chain.shape
        R = np.broadcast_to(np.eye(3), (n, 3, 3))
        p = np.zeros((n, 3))
        origins, axes = [], []
        s, c = np.sin(q_chain), np.cos(q_chain)
        for i in range(m):
            p = p + R @ self.t[i]
            M = self.A0[i] + s[:, i, None, None] * self.A1[i] + \
                (1.0 - c[:, i])[:, None, None] * self.A2[i]
            R = R @ M
            if jacobian:
                origins.append(p)
                axes.append(R @ self.axes_local[i])
        Rt = R @ self.tool_rot
        tip = p + R @ self.tool_pos + Rt @ self.tool_tip - self.origin
        axis = Rt @ self.tool_axis_local
        if not jacobian:
            return tip, axis
        Jp = np.empty((n, 3, m))
        Ja = np.empty((n, 3, m))
        world_tip = tip + self.origin
        for i in range(m):
            _cross(axes[i], world_tip - origins[i], Jp[:, :, i])
            _cross(axes[i], axis, Ja[:, :, i])
        return tip, axis, Jp, Ja

    def forward(self, axes, guess=None) -> np.ndarray:
        q = as_poses(axes, len(self.axis_names))
        tip, axis = self._chain(self._to_chain(q))
        return np.column_stack([tip, axis])

    def _to_chain(self, q):
        out = np.empty_like(q)
        out[:, self.order] = q
        return out

    def _from_chain(self, qc):
        return qc[:, self.order]

    # ---------------------------------------------------------------- inverse
    def _solve(self, target, seed):
        """Vectorised adaptive-damping LM from ``seed`` (n, m, chain order); returns (q,
        converged, smallest singular value of the scaled task Jacobian at the end)."""
        q = np.array(seed, dtype=float)
        n, m = q.shape
        lam = np.full(n, 1e-6)
        err, J = self._residual(q, target)
        cost = np.einsum("ni,ni->n", err, err)
        done = np.zeros(n, dtype=bool)
        for _ in range(MAX_ITER):
            done = self._converged(err) & self._pushed(q, J, lam)
            act = np.flatnonzero(~done)
            if act.size == 0:
                break
            Ja, ea = J[act], err[act]
            A = Ja @ Ja.transpose(0, 2, 1) + lam[act, None, None] * np.eye(6)
            # the least-norm step, plus a step away from near joint limits projected on the
            # task's null space (the free rotation about the tool axis takes it)
            away = self._limit_push(q[act])
            rhs = ea + np.einsum("nij,nj->ni", Ja, away)
            step = away - np.einsum("nij,ni->nj", Ja, np.linalg.solve(A, rhs[..., None])[..., 0])
            big = np.abs(step).max(axis=1)
            step *= np.minimum(1.0, MAX_STEP / np.maximum(big, 1e-300))[:, None]
            trial = q[act] + step
            e_t, J_t = self._residual(trial, target[act])
            c_t = np.einsum("ni,ni->n", e_t, e_t)
            better = (c_t < cost[act]) | self._converged(e_t)   # a null-space step: kept
            good = act[better]
            q[good], err[good], J[good], cost[good] = trial[better], e_t[better], \
                J_t[better], c_t[better]
            lam[good] = np.maximum(lam[good] / 3.0, 1e-12)
            lam[act[~better]] *= 10.0
        done = self._converged(err)
        sv = np.full(n, np.inf)   # the fifth singular value (five task constraints), where failed
        if not done.all():
            sv[~done] = np.linalg.svd(J[~done], compute_uv=False)[:, 4]
        return q, done, sv

    def _limit_push(self, q):
        """Joint step (n, m) that takes joints nearer than LIMIT_MARGIN to a limit back to the
        margin (a Newton step on ``sum max(0, margin - distance)^2``; zero elsewhere). Its
        null-space part is what the solver applies, so each sample ends where it vanishes:
        a function of the pose, the same for every sample, so continuous along the path."""
        near_lo = np.maximum(0.0, LIMIT_MARGIN - (q - self.lower))
        near_hi = np.maximum(0.0, LIMIT_MARGIN - (self.upper - q))
        return near_lo - near_hi

    def _pushed(self, q, J, lam):
        """Whether the null-space part of the limit push is negligible for each sample."""
        away = self._limit_push(q)
        moving = np.flatnonzero(np.abs(away).max(axis=1) > LIMIT_TOL)
        out = np.ones(q.shape[0], dtype=bool)
        if moving.size:
            Jm, z = J[moving], away[moving]
            A = Jm @ Jm.transpose(0, 2, 1) + 1e-12 * np.eye(6)
            null = z - np.einsum("nij,ni->nj", Jm,
                                 np.linalg.solve(A, np.einsum("nij,nj->ni", Jm, z)[..., None])
                                 [..., 0])
            out[moving] = np.abs(null).max(axis=1) <= LIMIT_TOL
        return out

    def _residual(self, q, target):
        tip, axis, Jp, Ja = self._chain(q, jacobian=True)
        err = np.concatenate([tip - target[:, :3], AXIS_SCALE * (axis - target[:, 3:])], axis=1)
        return err, np.concatenate([Jp, AXIS_SCALE * Ja], axis=1)

    @staticmethod
    def _converged(err):
        return np.abs(err).max(axis=1) <= TOL_MM

    def inverse(self, poses, guess=None) -> np.ndarray:
        p = as_poses(poses, 6)
        norm = np.linalg.norm(p[:, 3:], axis=1)
        bad = np.abs(norm - 1.0) > 1e-6
        if bad.any():
            k = int(np.argmax(bad))
            raise KinematicsError(k, f"tool axis is not a unit vector (|v| = {norm[k]:.9g})")
        p = p.copy()
        p[:, 3:] /= norm[:, None]
        n = p.shape[0]
        if guess is not None and np.ndim(guess) == 2:
            seeds = self._to_chain(as_poses(guess, len(self.axis_names)))
            q, ok, sv = self._solve(p, seeds)
            self._check(p, q, ok, sv, seeds, np.arange(n))
            return self._from_chain(q)
        first = self.home if guess is None else np.asarray(guess, float).reshape(-1)
        coarse = np.arange(0, n, COARSE)
        if coarse[-1] != n - 1:
            coarse = np.append(coarse, n - 1)
        qc = np.empty((coarse.size, len(self.axis_names)))
        previous = self._first(p[0], self._to_chain(first[None])[0])
        qc[0] = previous
        for i in range(1, coarse.size):
            k = coarse[i]
            q1, ok, sv = self._solve(p[k:k + 1], previous[None])
            try:
                self._check(p[k:k + 1], q1, ok, sv, previous[None], np.array([k]),
                            max_jump=np.inf)
            except KinematicsError:   # one by one: pass, or report the first that fails
                for j in range(coarse[i - 1] + 1, k + 1):
                    q1, ok, sv = self._solve(p[j:j + 1], previous[None])
                    self._check(p[j:j + 1], q1, ok, sv, previous[None], np.array([j]),
                                max_jump=np.inf)
                    previous = q1[0]
            qc[i] = previous = q1[0]
        # every sample from the joint-space interpolation of the coarse solutions around it
        idx = np.arange(n)
        seg = np.clip(np.searchsorted(coarse, idx, side="right") - 1, 0, coarse.size - 2) \
            if coarse.size > 1 else np.zeros(n, dtype=int)
        if coarse.size > 1:
            w = ((idx - coarse[seg]) / (coarse[seg + 1] - coarse[seg]))[:, None]
            seeds = (1 - w) * qc[seg] + w * qc[seg + 1]
        else:
            seeds = np.repeat(qc[:1], n, axis=0)
        q, ok, sv = self._solve(p, seeds)
        jump = np.abs(q - seeds).max(axis=1)
        within = np.all((q >= self.lower - 1e-12) & (q <= self.upper + 1e-12), axis=1)
        for k in np.flatnonzero(~ok | ~within | (jump > 1.0)):
            # in order from the sample before: sparse samples (segment ends), or a
            # singularity the interpolated seed could not pass
            start = q[k - 1:k] if k > 0 else qc[:1]
            qk, okk, svk = self._solve(p[k:k + 1], start)
            self._check(p[k:k + 1], qk, okk, svk, start, np.array([k]), max_jump=np.inf)
            q[k] = qk[0]
        return self._from_chain(q)

    def _first(self, pose, seed):
        """The first sample from the seed, then from restarts (see the module docstring)."""
        tries = [seed]
        yaw = np.arctan2(pose[1] + self.origin[1], pose[0] + self.origin[0])
        turned = seed.copy()
        turned[0] = yaw
        tries.append(turned)
        for delta in (np.pi / 2, -np.pi / 2):
            t = turned.copy()
            t[-2] += delta
            tries.append(t)
        why = ""
        for t in tries:
            q, ok, sv = self._solve(pose[None], t[None])
            if ok[0] and self._within(q[0]):
                return q[0]
            why = self._reason(pose, q[0], ok[0], sv[0])
        raise KinematicsError(0, f"robot inverse kinematics failed from home and "
                                 f"{len(tries) - 1} restarts: {why}")

    def _within(self, q):
        return np.all(q >= self.lower - 1e-12) and np.all(q <= self.upper + 1e-12)

    def _reason(self, pose, q, ok, sv, jump=0.0):
        where = (f"pose x {pose[0]:.3f} y {pose[1]:.3f} z {pose[2]:.3f} mm, axis "
                 f"({pose[3]:.4f}, {pose[4]:.4f}, {pose[5]:.4f})")
        if not ok:
            if sv < 1e-6:
                return f"{where}: singular (the arm loses a direction of motion here)"
            return f"{where}: out of reach (no configuration within {TOL_MM:g} mm)"
        if not self._within(q):
            j = int(np.argmax((q < self.lower) | (q > self.upper)))
            name = self.axis_names[list(self.order).index(j)]
            return (f"{where}: joint limit, {name} = {np.degrees(q[j]):.3f} deg, allowed "
                    f"{np.degrees(self.lower[j]):g} .. {np.degrees(self.upper[j]):g}")
        return (f"{where}: left the branch of its seed (a joint moved {np.degrees(jump):.1f} "
                "deg: a singularity between the samples)")

    def _check(self, p, q, ok, sv, seeds, samples, max_jump=1.0):
        """Raise for the first sample that did not converge, left the joint limits or jumped
        more than ``max_jump`` (rad) from its seed."""
        jump = np.abs(q - seeds).max(axis=1)
        within = np.all((q >= self.lower - 1e-12) & (q <= self.upper + 1e-12), axis=1)
        bad = ~ok | ~within | (jump > max_jump)
        if bad.any():
            i = int(np.argmax(bad))
            raise KinematicsError(int(samples[i]), self._reason(p[i], q[i], ok[i], sv[i],
                                                                jump[i]))

    # ---------------------------------------------------------------- program words
    def program_to_pose(self, words: np.ndarray, mapping: dict) -> np.ndarray:
        words = np.asarray(words, dtype=float)
        if self.tool_axis_words == "tilt-azimuth":
            v = tool_axis(words[:, 3], words[:, 4])
        else:
            from .trt import TRT

            kind = self.tool_axis_words.split("-")[1]
            v = TRT(kind).axis_of(words[:, 3 if kind == "ac" else 4], words[:, 5])
        return np.column_stack([words[:, :3], v])

    def check_program_mapping(self, mapping: dict) -> None:
        for word, pose in mapping.items():
            if word not in ("X", "Y", "Z") or pose not in ("x", "y", "z"):
                raise KinematicsConfigError(f"program.{word}", "a robot maps only X Y Z to "
                                            "x y z; the angle words are set by tool_axis_words")

    def program_words_used(self, mapping: dict) -> tuple[str, ...]:
        return ("X", "Y", "Z") + {"tilt-azimuth": ("A", "B"), "trt-ac": ("A", "C"),
                                  "trt-bc": ("B", "C")}[self.tool_axis_words]

    def describe(self) -> dict:
        return {"type": self.type, "file": self.path.name, "axes": list(self.axis_names),
                "tool_axis_words": self.tool_axis_words}
