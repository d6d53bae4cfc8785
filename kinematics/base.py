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
from pathlib import Path
from typing import ClassVar

import numpy as np

from .errors import KinematicsConfigError, KinematicsError
from .fields import KinematicsTable, parse

__all__ = ["Kinematics", "KinematicsConfigError", "from_config", "model_class", "table_type",
           "REGISTRY", "as_poses"]


class Kinematics(ABC):
    """Base class of the machine models."""

    type: str = ""
    axis_names: tuple[str, ...] = ()
    axis_units: tuple[str, ...] = ()
    pose_names: tuple[str, ...] = ()
    pose_units: tuple[str, ...] = ()
    program_words: dict[str, str] = {}
    #: the typed ``[kinematics]`` table of this class (a pydantic model, file units mm and deg)
    Config: ClassVar[type[KinematicsTable]] = KinematicsTable

    @classmethod
    def config(cls, table: dict) -> KinematicsTable:
        """``table`` validated as :attr:`Config` (raises :class:`KinematicsConfigError`)."""
        kind = table.get("type") if isinstance(table, dict) else None
        return parse(cls.Config, table, f"{kind or cls.type} kinematics")

    @classmethod
    def from_config(cls, table: dict, base_dir: Path | str | None = None) -> "Kinematics":
        """The model of a ``[kinematics]`` table: validated by :meth:`config`, built by
        :meth:`from_model`. ``base_dir``: the folder relative file names (a URDF) are read
        from, default the working folder."""
        return cls.from_model(cls.config(table), base_dir=base_dir)

    @classmethod
    def from_model(cls, config: KinematicsTable, base_dir: Path | str | None = None
                   ) -> "Kinematics":
        """The model of a validated config (file units converted: deg -> rad)."""
        raise NotImplementedError(f"{cls.__name__} has no config")

    #: True when :meth:`inverse` maps each pose alone, bit for bit whatever else is in the
    #: call (no guess, no unwrapping along the poses, no blocked products): the axes of a
    #: grid may then be computed in parts and merged
    pointwise: bool = False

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


def model_class(kind: str) -> type[Kinematics]:
    """The class of kinematics type ``kind`` (imported on first use)."""
    module, cls = REGISTRY[kind].split(":")
    return getattr(importlib.import_module(module), cls)


def table_type(table) -> str:
    """The registered ``type`` of a ``[kinematics]`` table, or :class:`KinematicsConfigError`."""
    if not isinstance(table, dict):
        raise KinematicsConfigError("", "must be a table")
    kind = table.get("type")
    if not isinstance(kind, str) or kind not in REGISTRY:
        known = ", ".join(f'"{k}"' for k in REGISTRY)
        raise KinematicsConfigError("type", f"unknown kinematics {kind!r} (known: {known})")
    return kind


def from_config(table: dict, base_dir: Path | str | None = None) -> Kinematics:
    """Build a model from its ``[kinematics]`` table (file units: mm and deg), validated by
    the typed config of its class (``model_class(type).Config``). ``base_dir``: the folder
    relative file names (a URDF) are read from, default the working folder.

    Raises
    ------
    KinematicsConfigError
        Unknown type or a geometry value that is missing or out of range.
    """
    kind = table_type(table)
    if "_base_dir" in table:    # the older form of base_dir, inside the table
        table = dict(table)
        base_dir = table.pop("_base_dir") or base_dir
    return model_class(kind).from_config(table, base_dir=base_dir)
