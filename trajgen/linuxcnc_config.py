"""Machine files from a LinuxCNC configuration: read the INI (and the HAL files it names, or
that are given), map the kinematics module to a trajgen kinematics type, write a machine TOML.

Read: ``[KINS] KINEMATICS`` (module and its ``coordinates=``), ``[TRAJ] COORDINATES``,
``LINEAR_UNITS``, ``ANGULAR_UNITS``, ``HOME``, ``[EMCMOT] SERVO_PERIOD`` (ns), and per joint
``[JOINT_n]`` (else the axis's ``[AXIS_x]``) ``MAX_VELOCITY``, ``MAX_ACCELERATION``,
``MAX_JERK``, ``MIN_LIMIT``, ``MAX_LIMIT``; ``setp`` lines of the HAL files for the geometry
pins of the kinematics module. Every value the configuration does not give is written with an
``# ASSUMPTION`` comment saying what was assumed.

Mapped modules: ``trivkins`` (XYZ -> ``xyz``, XYZC -> ``xyc``), ``xyzac-trt-kins`` ->
``trt-ac``, ``xyzbc-trt-kins`` -> ``trt-bc``, ``5axiskins`` -> ``head-head``, ``maxkins`` ->
``head-table``, ``pentakins`` -> ``pmm`` (ring limbs), ``genhexkins`` -> ``hexapod``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from .errors import InputFileError, MachineConfigError

__all__ = ["read_ini", "read_hal_setp", "import_config", "ImportResult", "MAPPED"]

MAPPED = {"trivkins": "xyz / xyc", "xyzac-trt-kins": "trt-ac", "xyzbc-trt-kins": "trt-bc",
          "5axiskins": "head-head", "maxkins": "head-table", "pentakins": "pmm",
          "genhexkins": "hexapod"}

#: jerk assumed where the INI has no MAX_JERK: this many times MAX_ACCELERATION per second
JERK_PER_ACC = 20.0


def read_ini(path) -> dict[str, dict[str, list[str]]]:
    """Sections -> keys -> values (every value of a repeated key, in order); keys upper-case."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise InputFileError(str(path), f"cannot read: {exc.strerror or exc}") from None
    out: dict[str, dict[str, list[str]]] = {}
    section = None
    for line in text.splitlines():
        line = line.strip()
        if not line or line[0] in "#;":
            continue
        m = re.fullmatch(r"\[([^\]]+)\]", line)
        if m:
            section = out.setdefault(m.group(1).strip().upper(), {})
            continue
        if section is not None and "=" in line:
            key, _, value = line.partition("=")
            section.setdefault(key.strip().upper(), []).append(value.strip())
    return out


def read_hal_setp(paths) -> dict[str, float]:
    """``setp PIN VALUE`` (or ``setp PIN=VALUE``) lines of HAL files: pin -> number."""
    pins: dict[str, float] = {}
    for path in paths:
        try:
            text = Path(path).read_text(encoding="utf-8", errors="replace")
        except OSError as exc:
            raise InputFileError(str(path), f"cannot read: {exc.strerror or exc}") from None
        for line in text.splitlines():
            words = line.split("#", 1)[0].replace("=", " ").split()
            if len(words) >= 3 and words[0] in ("setp", "sets"):
                try:
                    pins[words[1]] = float(words[2])
                except ValueError:
                    continue
    return pins


@dataclass
class ImportResult:
    """The machine file's text, the mapping made and what had to be assumed."""

    toml: str
    module: str
    kinematics: str
    servo_period: float | None
    notes: list[str] = field(default_factory=list)
    assumptions: list[str] = field(default_factory=list)


class _Writer:
    """Collects TOML lines with their comments, and the assumptions made."""

    def __init__(self):
        self.lines: list[str] = []
        self.assumptions: list[str] = []
        self.section = ""
        self.source = ""

    def value(self, key, value, comment="", assumed=""):
        text = f"{key} = {_toml(value)}"
        note = f"ASSUMPTION: {assumed}" if assumed else comment
        if assumed:
            self.assumptions.append(f"{self.section}.{key}: {assumed}")
        self.lines.append(f"{text:<44}# {note}" if note else text)

    def table(self, name):
        self.section = name
        self.lines.append(f"\n[{name}]")


def _toml(value) -> str:
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return repr(round(float(value), 9))


def _first(ini, section, key):
    values = ini.get(section, {}).get(key)
    return values[0] if values else None


def _number(ini, section, key, source):
    text = _first(ini, section, key)
    if text is None:
        return None
    try:
        return float(text.split()[0])
    except (ValueError, IndexError):
        raise MachineConfigError(source, f"[{section}] {key}", f"not a number: {text!r}") \
            from None


def import_config(ini_path, hal_paths=(), name: str | None = None) -> ImportResult:
    """Read a LinuxCNC configuration and build the machine file (see the module docstring).

    ``hal_paths``: HAL files to read ``setp`` geometry from, besides the INI's own ``[HAL]
    HALFILE`` entries found next to it (``LIB:`` ones are LinuxCNC's and skipped).

    Raises
    ------
    InputFileError
        A file that cannot be read.
    MachineConfigError
        ``CONFIG.ini: [SECTION] KEY: message``: no kinematics, an unmapped module, a value that
        is not a number.
    """
    ini_path = Path(ini_path)
    source = ini_path.name
    ini = read_ini(ini_path)
    hal_files = [Path(p) for p in hal_paths]
    for entry in ini.get("HAL", {}).get("HALFILE", []):
        candidate = ini_path.parent / entry.split()[0]
        if not entry.startswith("LIB:") and candidate.is_file() and candidate not in hal_files:
            hal_files.append(candidate)
    pins = read_hal_setp(hal_files)
    kins = _first(ini, "KINS", "KINEMATICS")
    if not kins:
        raise MachineConfigError(source, "[KINS] KINEMATICS", "missing: no kinematics module")
    words = kins.split()
    module = words[0]
    params = dict(w.split("=", 1) for w in words[1:] if "=" in w)
    if module not in MAPPED:
        raise MachineConfigError(source, "[KINS] KINEMATICS", f"{module!r} is not mapped "
                                 f"(mapped: {', '.join(MAPPED)})")
    units = (_first(ini, "TRAJ", "LINEAR_UNITS") or "").lower()
    w = _Writer()
    w.section = ""
    notes = []
    if units in ("mm", "metric", "millimeter", "millimeters", "1"):
        scale, unit_note = 1.0, f"[TRAJ] LINEAR_UNITS = {units}"
    elif units in ("inch", "in", "imperial", "inches"):
        scale, unit_note = 25.4, f"[TRAJ] LINEAR_UNITS = {units}: converted to mm (x 25.4)"
    else:
        scale, unit_note = 1.0, ""
        w.assumptions.append(f"units: [TRAJ] LINEAR_UNITS {units or 'missing'}, taken as mm")
    angular = (_first(ini, "TRAJ", "ANGULAR_UNITS") or "degree").lower()
    ang_scale = 180.0 / math.pi if angular.startswith("rad") else 1.0
    period_ns = _number(ini, "EMCMOT", "SERVO_PERIOD", source)
    period = None if period_ns is None else period_ns * 1e-9
    coords = (params.get("coordinates") or _first(ini, "TRAJ", "COORDINATES") or "").upper()
    coords = [c for c in coords if c in "XYZABCUVW"]
    njoints = int(_number(ini, "KINS", "JOINTS", source) or len(coords) or 0)

    kin_lines = _Writer()
    kin_lines.section = "kinematics"
    kin_lines.source = source
    kin_lines.lines.append("[kinematics]")
    axes = _map_kinematics(module, params, pins, coords, ini, source, scale, kin_lines, notes)
    kind = kin_lines.kind

    header = [f"# Imported by `trajgen machine import` from {source} (LinuxCNC {module} -> "
              f"trajgen {kind}).",
              "# Every value marked ASSUMPTION was not in the configuration: check it."]
    if unit_note:
        header.append(f"# Units: {unit_note}.")
    if period is not None:
        header.append(f"# Servo period: {period:g} s ([EMCMOT] SERVO_PERIOD = {period_ns:.0f} "
                      f"ns): convert with --period {period:g}.")
    else:
        w.assumptions.append("servo period: no [EMCMOT] SERVO_PERIOD (convert's --period "
                             "default 1 ms applies)")
    if hal_files:
        header.append("# HAL files read: " + ", ".join(p.name for p in hal_files) + ".")
    title = name or _first(ini, "EMC", "MACHINE") or ini_path.stem
    head = [*header, f"name = {_toml(title)}",
            f"description = {_toml(f'from LinuxCNC {source} ({module})')}", ""]
    w.lines = []
    for axis_name, joint, rotary in axes:
        _axis_table(w, ini, source, axis_name, joint, coords, rotary, scale, ang_scale)
    assumptions = kin_lines.assumptions + w.assumptions
    text = "\n".join(head + kin_lines.lines + w.lines) + "\n"
    if kind in ("pmm", "hexapod"):
        notes.append("no workspace written: the [AXIS_*] limits of a parallel machine are pose "
                     "limits that its geometry may not reach; add [kinematics.workspace]")
    if njoints and len(axes) != njoints and module != "trivkins":
        notes.append(f"[KINS] JOINTS = {njoints}; the machine file has {len(axes)} axes "
                     f"({', '.join(a for a, _, _ in axes)})")
    return ImportResult(text, module, kind, period, notes, assumptions)


def _pin(pins, name, out: _Writer, scale=1.0, default=None):
    """A HAL pin's value times ``scale``, with its comment; a missing pin takes ``default``
    (recorded as an assumption) or, without one, is an error."""
    if name in pins:
        return pins[name] * scale, f"{name} (HAL)"
    if default is None:
        raise MachineConfigError(out.source, "HAL", f"{name} is not set in the HAL files "
                                 "(give the configuration's .hal with --hal)")
    out.assumptions.append(f"{name} not in the HAL files: the module's default {default:g}")
    return default * scale, f"ASSUMPTION: {name} not in the HAL files: the module's default"


def _map_kinematics(module, params, pins, coords, ini, source, scale, out: _Writer, notes):
    """Write the [kinematics] table; returns [(axis name, joint index, rotary)]."""
    def home_values(n):
        text = _first(ini, "TRAJ", "HOME")
        if text:
            vals = [float(v) for v in text.split()[:n]]
            return vals + [0.0] * (n - len(vals)), "[TRAJ] HOME"
        return [0.0] * n, ""

    if module == "trivkins":
        letters = coords or list("XYZ")
        if len(set(letters)) < len(letters):
            notes.append(f"coordinates {''.join(letters)}: a gantry; each axis takes the "
                         "limits of its first joint")
        if set(letters) <= set("XYZ"):
            out.kind = "xyz"
            out.value("type", "xyz", f"trivkins coordinates={''.join(letters)}")
            return [(c, letters.index(c), False) for c in "XYZ"]
        if set(letters) <= set("XYZC"):
            out.kind = "xyc"
            out.value("type", "xyc", f"trivkins coordinates={''.join(letters)}")
            out.value("rotation_center", [0.0, 0.0], assumed="the C axis at X0 Y0 (trivkins "
                      "has no rotary geometry)")
            out.value("rotation_sign", 1, assumed="C turns table points counter-clockwise")
            return [(c, letters.index(c), c == "C") for c in "XYZC"]
        raise MachineConfigError(source, "[KINS] KINEMATICS", f"trivkins with coordinates "
                                 f"{''.join(letters)}: only XYZ and XYZC are mapped")
    if module in ("xyzac-trt-kins", "xyzbc-trt-kins"):
        ac = module.startswith("xyzac")
        out.kind = "trt-ac" if ac else "trt-bc"
        out.value("type", out.kind, module)
        a, b = ("y", "z") if ac else ("x", "z")
        da, ca = _pin(pins, f"{module}.{a}-offset", out, scale, 0.0)
        db, cb = _pin(pins, f"{module}.{b}-offset", out, scale, 0.0)
        pivot = [0.0, -da, -db] if ac else [-da, 0.0, -db]
        out.value("pivot", pivot, f"minus {module}.{a}/{b}-offset (LinuxCNC gives the tilt "
                  "axis from the C axis)" + (" ASSUMPTION: not in the HAL files"
                                             if "ASSUMPTION" in ca + cb else ""))
        tl, ct = _pin(pins, f"{module}.tool-offset", out, scale, 0.0)
        out.value("tool_length", tl, ct)
        rot = [pins.get(f"{module}.{c}-rot-point", 0.0) for c in "xyz"]
        if any(rot):
            notes.append(f"{module}.x/y/z-rot-point = {rot} not modelled: trajgen's tilt axis "
                         "passes through the machine origin (X Y Z come out shifted by it)")
        conv = pins.get(f"{module}.conventional-directions", 0.0) != 0
        out.value("conventional_directions", conv, f"{module}.conventional-directions")
        out.value("tool_axis_words", "machine", "the program's angles are the machine's")
        return [(c, coords.index(c) if c in coords else i, c in "ABC")
                for i, c in enumerate(("X", "Y", "Z", "A" if ac else "B", "C"))]
    if module in ("5axiskins", "maxkins"):
        head = module == "5axiskins"
        out.kind = "head-head" if head else "head-table"
        out.value("type", out.kind, module)
        out.value("tilt", "B", f"{module} tilts B")
        pl, cp = _pin(pins, f"{module}.pivot-length", out, scale, 250.0 if head else 0.666)
        out.value("pivot_length", pl, cp)
        if head:
            out.value("tool_length", 0.0, "ASSUMPTION: 5axiskins takes the tool as W; 0 here")
            out.assumptions.append("tool_length: 0")
            out.value("tilt_sign", -1, "5axiskins turns B against the right-hand rule")
            out.value("c_sign", 1, "5axiskins")
        else:
            tl, ct = _pin(pins, "maxkins.tool-length", out, scale, 0.0)
            out.value("tool_length", tl, ct)
            conv = pins.get("maxkins.conventional-directions", 0.0) != 0
            out.value("tilt_sign", 1 if conv else -1, "maxkins.conventional-directions")
            out.value("c_sign", -1, "maxkins: the table turns clockwise for +C")
        out.value("tool_axis_words", "machine", "the program's B C are the machine's")
        return [(c, coords.index(c) if c in coords else i, c in "BC")
                for i, c in enumerate("XYZBC")]
    if module == "pentakins":
        out.kind = "pmm"
        out.value("type", "pmm", "pentakins: five struts on rings around the tool axis")
        home, src = home_values(5)
        home = [v * scale for v in home[:3]] + [0.0, 0.0]
        out.value("home", home, src, assumed="" if src else "X0 Y0 Z0 A0 B0 (no [TRAJ] HOME)")
        out.value("tool_axis_words", "roll-pitch", "pentakins: A B are roll and pitch")
        out.value("cond_max", 1e6, assumed="singular beyond a limb-Jacobian condition of 1e6")
        for i in range(5):
            base = [_pin(pins, f"pentakins.base.{i}.{c}", out, scale)[0] for c in "xyz"]
            r = _pin(pins, f"pentakins.effector.{i}.r", out, scale)[0]
            z = _pin(pins, f"pentakins.effector.{i}.z", out, scale)[0]
            out.lines += ["", f"[[kinematics.limbs]]   # L{i + 1}: pentakins strut {i} (HAL)",
                          'kind = "ring"', f"base = {_toml(base)}", f"radius = {_toml(r)}",
                          f"height = {_toml(z)}"]
        return [(f"L{i + 1}", i, False) for i in range(5)]
    out.kind = "hexapod"                                          # genhexkins
    out.value("type", "hexapod", "genhexkins")
    home, src = home_values(6)
    home = [v * scale for v in home[:3]] + home[3:]
    out.value("home", home, src, assumed="" if src else "X0 Y0 Z0 A0 B0 C0 (no [TRAJ] HOME)")
    for key in ("base", "platform"):
        pts = [[_pin(pins, f"genhexkins.{key}.{i}.{c}", out, scale)[0] for c in "xyz"]
               for i in range(6)]
        out.value(key, pts, f"genhexkins.{key}.N.x|y|z (HAL)")
    return [(f"L{i + 1}", i, False) for i in range(6)]


def _axis_table(w: _Writer, ini, source, name, joint, coords, rotary, scale, ang_scale):
    """One [axes.NAME] table from [JOINT_n], else [AXIS_x]."""
    sections = [f"JOINT_{joint}"]
    if name in "XYZABC" and len(name) == 1:
        sections.append(f"AXIS_{name}")
    w.table(f"axes.{name}")
    w.value("units", "deg" if rotary else "mm")
    f = ang_scale if rotary else scale
    unit = "deg" if rotary else "mm"
    found = {}
    for key in ("MAX_VELOCITY", "MAX_ACCELERATION", "MAX_JERK", "MIN_LIMIT", "MAX_LIMIT"):
        for sec in sections:
            v = _number(ini, sec, key, source)
            if v is not None:
                found[key] = (v * f, f"[{sec}] {key}")
                break
    for key, field_, what in (("MAX_VELOCITY", "v_max", f"{unit}/s"),
                              ("MAX_ACCELERATION", "a_max", f"{unit}/s^2")):
        if key in found and found[key][0] > 0:
            w.value(field_, found[key][0], found[key][1])
        else:
            default = (100.0 if field_ == "v_max" else 1000.0)
            w.value(field_, default, assumed=f"no {key} in [{'] or ['.join(sections)}], "
                                             f"{default:g} {what}")
    if "MAX_JERK" in found and found["MAX_JERK"][0] > 0:
        w.value("j_max", found["MAX_JERK"][0], found["MAX_JERK"][1])
    else:
        acc = found.get("MAX_ACCELERATION", (1000.0, ""))[0] or 1000.0
        w.value("j_max", acc * JERK_PER_ACC, assumed=f"no MAX_JERK: {JERK_PER_ACC:g} x a_max "
                                                     "per s")
    lo, hi = found.get("MIN_LIMIT"), found.get("MAX_LIMIT")
    if lo and hi and lo[0] < hi[0]:
        w.value("min", lo[0], lo[1])
        w.value("max", hi[0], hi[1])
    else:
        w.lines.append("# no stroke: MIN_LIMIT / MAX_LIMIT missing or unbounded (ASSUMPTION)")
        w.assumptions.append(f"axes.{name}: no stroke")
