"""Machines: kinematics, axis limits and servo models, loaded from a TOML file.

A machine file::

    name = "Sato XYC apparatus"
    [kinematics]                 # type and geometry, lengths mm, angles deg
    type = "xyc"
    rotation_center = [0.0, 0.0]
    [kinematics.program]         # optional: program word -> pose coordinate
    C = "c"
    [axes.X]                     # one table per machine axis
    units = "mm"                 # "mm" or "deg"
    v_max = 250.0                # units/s
    a_max = 2000.0               # units/s^2
    j_max = 40000.0              # units/s^3
    min = -200.0                 # optional stroke, units
    max = 200.0
    [servo.X]                    # optional servo model (compensation.servo, by ``model``)
    model = "cascade"
    [twin.X]                     # optional drive train of the twin (compensation.twin)
    [compensation.C]             # optional Sato S1/S2 (compensation.sato)

The ``kinematics``, ``servo``, ``twin`` and ``compensation`` tables are typed (pydantic models
next to the class each configures: ``XYCConfig``, ``TRTConfig``, ... by ``type``, see
:mod:`kinematics.config`; ``CascadeConfig`` / ``ThreeLoopConfig`` by ``model``, ``TwinConfig``,
``SatoConfig``); a key left out takes that class's default, an unknown key is an error.

Errors name the file, the field and the problem: ``sato_xyc.toml: axes.C.j_max: must be > 0``.
"""

from __future__ import annotations

import hashlib
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

import kinematics as kin

from ._resources import data_path
from .errors import InputFileError, MachineConfigError

__all__ = ["Machine", "AxisLimits", "load_machine", "default_machine", "machine_from_dict",
           "DEFAULT_MACHINE"]

DEFAULT_MACHINE = "sato_xyc.toml"


class _Axis(BaseModel):
    model_config = ConfigDict(extra="forbid")
    units: Literal["mm", "deg"]
    v_max: float = Field(gt=0, allow_inf_nan=False)
    a_max: float = Field(gt=0, allow_inf_nan=False)
    j_max: float = Field(gt=0, allow_inf_nan=False)
    min: float | None = Field(default=None, allow_inf_nan=False)
    max: float | None = Field(default=None, allow_inf_nan=False)

    @model_validator(mode="after")
    def _stroke(self):
        if self.min is not None and self.max is not None and not self.min < self.max:
            raise ValueError("min must be below max")
        return self


class _PathSection(BaseModel):
    """``[path]``: corner blending (G64) defaults; see :mod:`trajgen.retime.blend`."""
    model_config = ConfigDict(extra="forbid")
    blend_tol: float = Field(default=0.01, ge=0, allow_inf_nan=False)      # mm
    blend_tol_rot: float = Field(default=0.01, ge=0, allow_inf_nan=False)  # deg


class _MachineFile(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str
    description: str = ""
    kinematics: dict
    axes: dict[str, _Axis]
    servo: dict[str, dict] = {}
    twin: dict = {}
    compensation: dict = {}
    path: _PathSection = _PathSection()


def _pydantic_message(err: dict) -> str:
    kind = err.get("type", "")
    ctx = err.get("ctx") or {}
    if kind == "missing":
        return "missing (required)"
    if kind == "greater_than":
        return f"must be > {ctx.get('gt')}"
    if kind in ("float_parsing", "float_type", "int_parsing", "int_type"):
        return "must be a number"
    if kind == "finite_number":
        return "must be a finite number"
    if kind == "literal_error":
        return f"must be one of {ctx.get('expected')}"
    if kind == "extra_forbidden":
        return "unknown field"
    if kind == "string_type":
        return "must be a string"
    if kind in ("dict_type", "model_type"):
        return "must be a table"
    msg = err.get("msg", "invalid")
    return msg.removeprefix("Value error, ")


@dataclass(frozen=True)
class AxisLimits:
    """Limits of one machine axis in internal units (mm or rad per s^k).

    ``units`` is the file's unit (``"mm"`` or ``"deg"``); ``scale`` converts internal values to
    it (1 or 180/pi).
    """

    name: str
    units: str
    v_max: float
    a_max: float
    j_max: float
    min: float | None = None
    max: float | None = None

    @property
    def scale(self) -> float:
        return 180.0 / math.pi if self.units == "deg" else 1.0

    def in_file_units(self) -> dict:
        """The limits as written in the machine file."""
        f = self.scale
        out = {"units": self.units, "v_max": self.v_max * f, "a_max": self.a_max * f,
               "j_max": self.j_max * f}
        if self.min is not None:
            out["min"] = self.min * f
        if self.max is not None:
            out["max"] = self.max * f
        return out


@dataclass(frozen=True, eq=False)
class Machine:
    """A machine: its kinematics, the limits of every axis and the raw servo tables.

    Attributes
    ----------
    name : str
    kinematics : kinematics.Kinematics
    axes : dict of AxisLimits, in the kinematics' axis order
    servo : dict
        ``[servo.<axis>]`` tables as written in the file (built by ``compensation.servo``).
    program_map : dict
        Pose coordinate -> program word (X Y Z A B C).
    source, sha256 : file name and digest of its bytes ("" for a machine built from a dict)
    """

    name: str
    kinematics: kin.Kinematics
    axes: dict
    servo: dict = field(default_factory=dict)
    twin: dict = field(default_factory=dict)
    compensation: dict = field(default_factory=dict)
    program_map: dict = field(default_factory=dict)
    source: str = "<dict>"
    sha256: str = ""
    table: dict = field(default_factory=dict)
    base_dir: object = None
    blend_tol: float = 0.01              # mm: G64 tolerance where the program sets none
    blend_tol_rot: float = math.radians(0.01)   # rad, the same for the rotary axes

    @property
    def axis_names(self) -> tuple[str, ...]:
        return tuple(self.kinematics.axis_names)

    @property
    def program_words(self) -> tuple[str, ...]:
        """The program words (of X Y Z A B C) this machine takes."""
        return self.kinematics.program_words_used(self.program_map)

    def poses(self, q: np.ndarray) -> np.ndarray:
        """Program coordinates (n, 6: mm, rad) -> poses (n, k) of the kinematics."""
        return self.kinematics.program_to_pose(np.asarray(q, dtype=float), self.program_map)

    def axes_of(self, q: np.ndarray) -> np.ndarray:
        """Program coordinates (n, 6) -> machine axes (n, m), on the branch the words ask for."""
        q = np.asarray(q, dtype=float)
        return self.kinematics.inverse(self.poses(q), guess=self.kinematics.program_hint(q))

    def plant(self):
        """The machine as :mod:`compensation` takes it: a :class:`compensation.plant.Plant`
        of plain data (axis names and units, limits, kinematics, the servo, twin and
        compensation tables); built once per machine."""
        cached = self.__dict__.get("_plant")
        if cached is None:
            from compensation.plant import Plant

            v, a, j = self.limit_arrays()
            cached = Plant(axis_names=self.axis_names,
                           axis_units=tuple(self.kinematics.axis_units), v_max=v, a_max=a,
                           j_max=j, kinematics=self.kinematics, servo=self.servo,
                           twin=self.twin, compensation=self.compensation, name=self.name)
            object.__setattr__(self, "_plant", cached)
        return cached

    def limit_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(v_max, a_max, j_max) per axis, internal units, in axis order."""
        lim = [self.axes[a] for a in self.axis_names]
        return (np.array([x.v_max for x in lim]), np.array([x.a_max for x in lim]),
                np.array([x.j_max for x in lim]))

    def with_limits(self, overrides: dict[str, float]) -> "Machine":
        """A copy with limits replaced: ``{"C.j_max": 3600.0}`` in the file's units."""
        table = {k: dict(v) for k, v in self.table.get("axes", {}).items()}
        for key, value in overrides.items():
            axis, _, quantity = key.partition(".")
            if axis not in table:
                raise MachineConfigError(self.source, f"axes.{axis}", "no such axis (in --limit)")
            if quantity not in ("v_max", "a_max", "j_max", "min", "max"):
                raise MachineConfigError(self.source, f"axes.{key}",
                                         "only v_max, a_max, j_max, min and max can be set")
            table[axis][quantity] = value
        new = {**self.table, "axes": table}
        return _build(new, self.source, self.sha256 + "+" + _digest_overrides(overrides),
                      self.base_dir)

    def with_time_scale(self, factor: float) -> "Machine":
        """A copy whose limits are those of a time law ``1/factor`` times slower:
        v x factor, a x factor^2, j x factor^3 (strokes unchanged)."""
        overrides = {}
        for name in self.axis_names:
            lim = self.axes[name].in_file_units()
            overrides[f"{name}.v_max"] = lim["v_max"] * factor
            overrides[f"{name}.a_max"] = lim["a_max"] * factor ** 2
            overrides[f"{name}.j_max"] = lim["j_max"] * factor ** 3
        return self.with_limits(overrides)

    def describe_limits(self) -> str:
        """One line with every axis's limits in file units, for output headers."""
        parts = []
        for a in self.axis_names:
            lim = self.axes[a].in_file_units()
            parts.append(f"{a} v={lim['v_max']:g} a={lim['a_max']:g} j={lim['j_max']:g} "
                         f"{lim['units']}/s^k")
        return "; ".join(parts)


def _digest_overrides(overrides: dict) -> str:
    text = ";".join(f"{k}={overrides[k]!r}" for k in sorted(overrides))
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def load_machine(path) -> Machine:
    """Load and validate a machine file.

    Raises
    ------
    MachineConfigError
        ``file: field: message`` for TOML syntax errors and invalid fields.
    InputFileError
        The file cannot be read.
    """
    path = FsPath(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputFileError(str(path), f"cannot read: {exc.strerror or exc}") from None
    name = path.name
    try:
        table = tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise MachineConfigError(name, "", "not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise MachineConfigError(name, "", f"TOML syntax: {exc}") from None
    return _build(table, name, hashlib.sha256(data).hexdigest(), path.resolve().parent)


def default_machine() -> Machine:
    """The Sato XYC apparatus (``data/machines/sato_xyc.toml``), the default of ``convert``."""
    return load_machine(data_path("machines", DEFAULT_MACHINE))


def machine_from_dict(table: dict, name: str = "<dict>", base_dir=None) -> Machine:
    """Build a machine from a table shaped like the TOML file (``base_dir``: the folder
    relative file names in it, a URDF's, are read from; default the working folder)."""
    text = repr(sorted(table.items(), key=lambda kv: kv[0]))
    return _build(table, name, hashlib.sha256(text.encode()).hexdigest(), base_dir)


def _check_servo(name: str, spec: _MachineFile, model) -> None:
    """Every ``[servo.<axis>]``, ``[twin.<axis>]`` and ``[compensation.<axis>]`` table
    validates as the typed model next to the class it configures
    (:func:`compensation.servo.servo_config` and the model it builds,
    :func:`compensation.twin.twin_config`, :func:`compensation.sato.sato_config`): unknown keys
    refused, the error's field the true path (``servo.C.wn``)."""
    from compensation.sato import sato_config
    from compensation.servo import ServoConfigError, from_config
    from compensation.twin import twin_config

    sections = (("servo", spec.servo, from_config), ("twin", spec.twin, twin_config),
                ("compensation", spec.compensation, sato_config))
    for section, tables, _ in sections:
        for axis, table in tables.items():
            if axis not in model.axis_names:
                raise MachineConfigError(name, f"{section}.{axis}",
                                         f"not an axis of the {model.type} kinematics")
            if not isinstance(table, dict):
                raise MachineConfigError(name, f"{section}.{axis}", "must be a table")
    for axis in spec.twin:
        if axis not in spec.servo:
            raise MachineConfigError(name, f"twin.{axis}", f"needs a [servo.{axis}] model")
    for section, tables, validate in sections:
        for axis, table in tables.items():
            try:
                validate(table)
            except ServoConfigError as exc:
                where = ".".join(x for x in (section, axis, exc.field) if x)
                raise MachineConfigError(name, where, exc.msg) from None


def _build(table: dict, name: str, sha: str, base_dir=None) -> Machine:
    try:
        spec = _MachineFile.model_validate(table)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = ".".join(str(x) for x in err["loc"])
        raise MachineConfigError(name, loc, _pydantic_message(err)) from None
    try:
        model = kin.from_config(spec.kinematics, base_dir=base_dir)
        program_map = dict(model.program_words)
        prog = spec.kinematics.get("program", {})
        if not isinstance(prog, dict):
            raise kin.KinematicsConfigError("program", "must be a table")
        if prog:
            program_map = {**{w: p for w, p in program_map.items()
                              if p not in set(prog.values())}, **prog}
        model.check_program_mapping(program_map)
    except kin.KinematicsConfigError as exc:
        field_ = f"kinematics.{exc.field}" if exc.field else "kinematics"
        raise MachineConfigError(name, field_, exc.msg) from None
    axes = {}
    for axis, unit in zip(model.axis_names, model.axis_units):
        if axis not in spec.axes:
            raise MachineConfigError(name, f"axes.{axis}", f"missing (the {model.type} "
                                     f"kinematics has axes {', '.join(model.axis_names)})")
        a = spec.axes[axis]
        want = "deg" if unit == "rad" else "mm"
        if a.units != want:
            raise MachineConfigError(name, f"axes.{axis}.units", f'must be "{want}" for this axis')
        f = math.pi / 180.0 if want == "deg" else 1.0
        axes[axis] = AxisLimits(axis, a.units, a.v_max * f, a.a_max * f, a.j_max * f,
                                None if a.min is None else a.min * f,
                                None if a.max is None else a.max * f)
    extra = sorted(set(spec.axes) - set(model.axis_names))
    if extra:
        raise MachineConfigError(name, f"axes.{extra[0]}",
                                 f"not an axis of the {model.type} kinematics")
    _check_servo(name, spec, model)
    return Machine(name=spec.name, kinematics=model, axes=axes, servo=spec.servo,
                   twin=spec.twin, compensation=spec.compensation, program_map=program_map,
                   source=name, sha256=sha, table=table, base_dir=base_dir,
                   blend_tol=spec.path.blend_tol,
                   blend_tol_rot=math.radians(spec.path.blend_tol_rot))

