"""convert(): parse -> path -> retime -> kinematics -> compensate -> (write).

Example
-------
>>> import trajgen
>>> result = trajgen.convert("G21 G90 G1 X10 Y5 C0 F600\\nG1 X20 M2")   # default machine
>>> result.summary["moves"], round(result.summary["duration_s"], 3)
(2, 1.0)
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path as FsPath

import numpy as np

from . import io as tio
from .errors import GCodeError
from .gcode import AXES, Program, parse
from .machine import Machine, default_machine, load_machine
from .path import Path, build_path
from .retime import METHODS as RETIME_METHODS
from .retime import TimeLaw
from .errors import ProgramTooLongError
from .sampling import stream
from .trajectory import PeakTracker, Trajectory

__all__ = ["convert", "ConvertResult", "resolve_machine", "resolve_program", "check_axes"]

FORMAT_VERSION = "1"


def resolve_machine(machine) -> Machine:
    """A :class:`Machine` from None (the default), a path, or a Machine."""
    if machine is None:
        return default_machine()
    if isinstance(machine, Machine):
        return machine
    return load_machine(machine)


def resolve_program(program) -> Program:
    """A :class:`Program` from a Program, a path or program text."""
    return program if isinstance(program, Program) else parse(program)


def check_axes(program: Program, machine: Machine) -> None:
    """Refuse a program that moves an axis the machine has no pose coordinate for."""
    mapped = set(machine.program_words)
    if not len(program):
        return
    used = (program.start != 0) | (program.end != 0)
    for j, word in enumerate(AXES):
        if word in mapped or not used[:, j].any():
            continue
        row = int(np.argmax(used[:, j]))
        raise GCodeError(int(program.line[row]), 1,
                         f"axis {word} is not on this machine ({machine.source}: the "
                         f"{machine.kinematics.type} kinematics takes "
                         f"{' '.join(sorted(mapped, key=AXES.index))})", program.source)


@dataclass(eq=False)
class ConvertResult:
    """The output of :func:`convert`: the commands, a summary and warnings.

    ``commands`` is a :class:`Trajectory`, or a :class:`TrajectoryStream` for programs longer
    than ``MATERIALISE_SAMPLES`` (written chunk by chunk with flat memory); ``trajectory``
    always gives the whole :class:`Trajectory`.
    """

    commands: object
    summary: dict
    warnings: list[str]
    program: Program
    path: Path
    time_law: TimeLaw
    machine: Machine
    metadata: dict = field(default_factory=dict)

    @property
    def trajectory(self) -> Trajectory:
        if not isinstance(self.commands, Trajectory):
            self.commands = self.commands.materialise()
        return self.commands

    def write(self, path, format: str | None = None, **options) -> FsPath:
        """Write the commands; ``path`` may be a folder (the file is named after the source).

        Returns the path of the file written.
        """
        target = FsPath(path)
        fmt = format or "csv"
        if target.is_dir() or str(path).endswith(("/", "\\")):
            source = self.program.source or ""
            stem = "program" if source.startswith("<") or not source else FsPath(source).stem
            target = target / (stem + tio.extension(fmt))
        elif format is None:
            return tio.write(self.commands, target, None, **options)
        return tio.write(self.commands, target, fmt, **options)


#: programs with more samples than this are streamed instead of held in memory
MATERIALISE_SAMPLES = 2_000_000
#: refuse to make command files longer than this by default (about 28 h at 1 kHz)
MAX_SAMPLES = 100_000_000


def summarize(program: Program, path: Path, peaks: dict, names, units, law: TimeLaw,
              machine: Machine, solve_s: float) -> dict:
    """Moves, path length, duration, per-axis ranges and peak v/a/j (in file units)."""
    feed = path.kind != 0
    lin = ~path.rotary_only
    axes = {}
    for name, unit in zip(names, units):
        f = 180.0 / np.pi if unit == "rad" else 1.0
        p = peaks[name]
        lim = machine.axes[name]
        axes[name] = {
            "units": "deg" if unit == "rad" else unit,
            "min": p["min"] * f, "max": p["max"] * f,
            "v_peak": p["v"] * f, "v_peak_t": p["v_t"], "v_max": lim.v_max * f,
            "a_peak": p["a"] * f, "a_peak_t": p["a_t"], "a_max": lim.a_max * f,
            "j_peak": p["j"] * f, "j_peak_t": p["j_t"], "j_max": lim.j_max * f,
        }
    return {
        "moves": len(program),
        "segments": len(path),
        "path_length_mm": float(path.length[feed & lin].sum()),
        "rapid_length_mm": float(path.length[~feed & lin].sum()),
        "duration_s": round(float(law.duration), 9),
        "samples": law.n_samples,
        "retime": law.method,
        "solve_time_s": solve_s,
        "axes": axes,
    }


def convert(program, machine=None, *, period: float = 1e-3, retime: str = "feed",
            compensate: str = "none", chord_tol: float = 0.5e-3, limits: dict | None = None,
            blend_tol: float | None = None, blend_tol_rot: float | None = None,
            max_samples: int = MAX_SAMPLES, **retime_options) -> ConvertResult:
    """Convert a program into machine-axis commands at the servo period.

    Parameters
    ----------
    program : Program, path or str
        The toolpath (a parsed program, a file, or program text).
    machine : Machine, path or None
        The machine (default: the Sato XYC apparatus, ``data/machines/sato_xyc.toml``).
    period : float
        Servo period, s (default 1 ms).
    retime : str
        Time-law method: ``"feed"`` (the programmed feed, no limits), ``"sato"`` (Sato's
        jerk-limited acceleration process on C), ``"toppra"`` (time-optimal under every axis's
        velocity and acceleration limits) or ``"jerk-optimal"`` (minimum time under every
        axis's velocity, acceleration and jerk limits, CasADi + IPOPT).
    compensate : str
        Pre-warp strategy: ``"none"``.
    chord_tol : float
        Arc sampling tolerance, mm.
    limits : dict, optional
        Axis limit overrides in file units, ``{"C.j_max": 3600.0}``.
    blend_tol, blend_tol_rot : float, optional
        Corner blending tolerance (mm, and rad for the rotary axes) for the limited methods;
        overrides the program's G64 P. Without one, corners are exact stops.
    max_samples : int
        Refuse programs whose command file would have more samples than this.

    Returns
    -------
    ConvertResult
        ``.trajectory`` (the commands), ``.summary``, ``.warnings``; ``.write(path)``.

    Raises
    ------
    GCodeError, MachineConfigError, KinematicsError, LimitError, ProgramTooLongError
        One-line user errors; see :mod:`trajgen.errors`.
    """
    from compensation.prewarp import STRATEGIES, prewarp

    from .retime import retime as run_retime

    if retime not in RETIME_METHODS:
        raise ValueError(f"unknown retime method {retime!r} (known: {', '.join(RETIME_METHODS)})")
    if compensate not in STRATEGIES:
        raise ValueError(f"unknown compensation {compensate!r} (known: {', '.join(STRATEGIES)})")
    if not (np.isfinite(period) and period > 0):
        raise ValueError(f"period must be a positive number of seconds, got {period!r}")
    mach = resolve_machine(machine)
    if limits:
        mach = mach.with_limits(limits)
    prog = resolve_program(program)
    check_axes(prog, mach)
    geometry = build_path(prog, chord_tol=chord_tol)
    if len(geometry) == 0:
        raise GCodeError(1, 1, "the program has no motion", prog.source)
    t0 = time.perf_counter()
    if retime != "feed":
        retime_options.update(blend_tol=blend_tol, blend_tol_rot=blend_tol_rot)
    law = run_retime(geometry, mach, period, retime, **retime_options)
    solve_s = time.perf_counter() - t0
    geometry = law.info.get("path", geometry)  # the blended path when corners were blended
    if law.n_samples > max_samples:
        raise ProgramTooLongError(prog.source or "<program>", law.n_samples, law.duration,
                                  period, max_samples)
    from . import __version__

    meta = {
        "format": tio.FORMAT_LINE,
        "trajgen_version": __version__,
        "source": FsPath(prog.source).name if prog.source else "<program>",
        "source_sha256": prog.sha256,
        "machine": mach.name,
        "machine_file": mach.source,
        "machine_sha256": mach.sha256,
        "kinematics": mach.kinematics.type,
        "period_s": float(period),
        "retime": retime,
        "blend_tol_mm": "program (G64 P)" if blend_tol is None else float(blend_tol),
        "compensate": compensate,
        "limits": mach.describe_limits(),
        "samples": law.n_samples,
        "duration_s": round(float(law.duration), 9),
    }
    commands = stream(geometry, law, mach, meta)
    if law.n_samples <= MATERIALISE_SAMPLES or compensate != "none":
        whole = commands.materialise()
        values = prewarp(whole.t, whole.values, compensate, {"machine": mach, "period": period})
        commands = Trajectory(t=whole.t, values=values, names=whole.names, units=whole.units,
                              metadata=meta)
    from .retime.core import check_stroke

    tracker = PeakTracker(commands.names, period)
    done = 0
    for t, values in commands.chunks(1 << 20):
        check_stroke(mach, values, offset=done)
        tracker.update(t, values)
        done += len(t)
    summary = summarize(prog, geometry, tracker.result(), commands.names, commands.units, law,
                        mach, solve_s)
    summary["method"] = {k: v for k, v in law.info.items()
                         if isinstance(v, (int, float, str)) and not isinstance(v, bool)}
    warnings = list(prog.notes) + list(law.info.get("warnings", []))
    return ConvertResult(commands=commands, summary=summary, warnings=warnings,
                         program=prog, path=geometry, time_law=law, machine=mach, metadata=meta)
