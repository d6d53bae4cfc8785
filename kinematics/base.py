"""The protocol every machine model follows, and the registry that builds them by name.

A model maps poses (what the program describes, in the workpiece frame) to machine axes and
back, vectorised over samples, in internal units: mm for lengths, rad for angles.

- ``axis_names``, ``axis_units``: machine axes (``("X", "Y", "Z", "C")``, units ``"mm"``/``"rad"``)
- ``pose_names``, ``pose_units``: pose coordinates (``("x", "y", "z", "c")``)
- ``program_words``: the default program word that carries each pose coordinate
- ``inverse(poses[n, k], guess=None) -> axes[n, m]``
- ``forward(axes[n, m], guess=None) -> poses[n, k]``
- ``jacobian(poses[n, k]) -> [n, m, k]``: d axes / d pose

Models are picked by the ``type`` of their ``[kinematics]`` table (Klipper-style: one file a
model, imported by name only when used).
"""

from __future__ import annotations

import importlib
from abc import ABC, abstractmethod

import numpy as np

from .errors import KinematicsError

__all__ = ["Kinematics", "KinematicsConfigError", "from_config", "REGISTRY", "as_poses"]


class KinematicsConfigError(ValueError):
    """A ``[kinematics]`` table that does not describe a valid machine.

    ``field`` is the dotted path inside the table (``"limbs.2.base"``).
    """

    def __init__(self, field: str, msg: str):
        self.field = field
        self.msg = msg
        super().__init__(f"{field}: {msg}" if field else msg)


class Kinematics(ABC):
    """Base class of the machine models."""

    type: str = ""
    axis_names: tuple[str, ...] = ()
    axis_units: tuple[str, ...] = ()
    pose_names: tuple[str, ...] = ()
    pose_units: tuple[str, ...] = ()
    program_words: dict[str, str] = {}

    @abstractmethod
    def inverse(self, poses: np.ndarray, guess: np.ndarray | None = None) -> np.ndarray:
        """Machine axes (n, m) for poses (n, k)."""

    @abstractmethod
    def forward(self, axes: np.ndarray, guess: np.ndarray | None = None) -> np.ndarray:
        """Poses (n, k) for machine axes (n, m)."""

    def jacobian(self, poses: np.ndarray, step: float = 1e-6) -> np.ndarray:
        """d axes / d pose, shape (n, m, k); central differences unless a model overrides it."""
        poses = as_poses(poses, len(self.pose_names))
        n, k = poses.shape
        jac = np.empty((n, len(self.axis_names), k))
        for j in range(k):
            dp = np.zeros(k)
            dp[j] = step
            jac[:, :, j] = (self.inverse(poses + dp) - self.inverse(poses - dp)) / (2 * step)
        return jac

    def describe(self) -> dict:
        """The geometry, for output-file headers (internal units)."""
        return {"type": self.type}

    # ---------------------------------------------------------------- program words
    def program_to_pose(self, words: np.ndarray, mapping: dict) -> np.ndarray:
        """Program coordinates (n, 6: X Y Z mm, A B C rad) -> poses (n, k).

        ``mapping`` is program word -> pose name; the default takes each pose coordinate
        straight from its word (a model whose pose is not a selection of words overrides this).
        """
        words = np.asarray(words, dtype=float)
        by_pose = {pose: word for word, pose in mapping.items()}
        return words[:, [PROGRAM_WORDS.index(by_pose[name]) for name in self.pose_names]]

    def program_hint(self, words: np.ndarray) -> np.ndarray | None:
        """Machine axes that the program's words ask for (to pick rotary branches), or None."""
        return None

    def program_words_used(self, mapping: dict) -> tuple[str, ...]:
        """The program words this machine takes."""
        return tuple(w for w in PROGRAM_WORDS if w in mapping)

    def check_program_mapping(self, mapping: dict) -> None:
        """Raise KinematicsConfigError unless every pose coordinate has one program word."""
        for word, pose in mapping.items():
            if word not in PROGRAM_WORDS:
                raise KinematicsConfigError(f"program.{word}", f"not a program word "
                                                              f"({' '.join(PROGRAM_WORDS)})")
            if pose not in self.pose_names:
                raise KinematicsConfigError(f"program.{word}", f"{pose!r} is not a pose "
                                            f"coordinate ({', '.join(self.pose_names)})")
        for pose in self.pose_names:
            words = [w for w, p in mapping.items() if p == pose]
            if len(words) != 1:
                raise KinematicsConfigError("program", f"pose coordinate {pose!r} needs exactly "
                                                       f"one program word, has {len(words)}")


def as_poses(values, width: int) -> np.ndarray:
    """``values`` as a float array of shape (n, width), or a clear error."""
    arr = np.asarray(values, dtype=float)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != width:
        raise KinematicsError(None, f"expected an array of shape (n, {width}), got {arr.shape}")
    if np.isfinite(arr @ np.ones(width)).all():   # one product finds any NaN or inf
        return arr
    bad = ~np.all(np.isfinite(arr), axis=1)
    if bad.any():
        raise KinematicsError(int(np.argmax(bad)), "value is not finite (NaN or infinite)")
    return arr


PROGRAM_WORDS = "XYZABC"

#: kinematics type -> "module:Class"
REGISTRY = {
    "xyz": "kinematics.xyz:XYZ",
    "xyc": "kinematics.xyc:XYC",
    "trt-ac": "kinematics.trt:TRT",
    "trt-bc": "kinematics.trt:TRT",
    "head-head": "kinematics.heads:Head5",
    "head-table": "kinematics.heads:Head5",
    "pmm": "kinematics.pmm:PMM",
    "hexapod": "kinematics.hexapod:Hexapod",
    "urdf": "kinematics.urdf:URDF",
    "robot": "kinematics.robot:Robot",
}


def from_config(table: dict) -> Kinematics:
    """Build a model from its ``[kinematics]`` table (file units: mm and deg).

    Raises
    ------
    KinematicsConfigError
        Unknown type or a geometry value that is missing or out of range.
    """
    if not isinstance(table, dict):
        raise KinematicsConfigError("", "must be a table")
    kind = table.get("type")
    if not isinstance(kind, str) or kind not in REGISTRY:
        known = ", ".join(f'"{k}"' for k in REGISTRY)
        raise KinematicsConfigError("type", f"unknown kinematics {kind!r} (known: {known})")
    module, cls = REGISTRY[kind].split(":")
    model = getattr(importlib.import_module(module), cls)
    return model.from_config(table)


def number(table: dict, key: str, default=None, *, positive: bool = False) -> float:
    """A finite number from ``table`` (``default`` when absent; required when None)."""
    if key not in table:
        if default is None:
            raise KinematicsConfigError(key, "missing")
        return float(default)
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise KinematicsConfigError(key, "must be a finite number")
    if positive and value <= 0:
        raise KinematicsConfigError(key, "must be > 0")
    return float(value)


def vector(table: dict, key: str, size: int, default=None) -> np.ndarray:
    """A list of ``size`` finite numbers from ``table``."""
    if key not in table:
        if default is None:
            raise KinematicsConfigError(key, "missing")
        return np.asarray(default, dtype=float)
    value = table[key]
    if (not isinstance(value, (list, tuple)) or len(value) != size or
            not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
        raise KinematicsConfigError(key, f"must be a list of {size} numbers")
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise KinematicsConfigError(key, "must be finite")
    return arr
