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
from .errors import CompensationError, GCodeError, TrajgenError
from .gcode import AXES, Program, parse
from .machine import Machine, default_machine, load_machine
from .path import Path, build_path
from .retime import METHODS as RETIME_METHODS
from .retime import TimeLaw
from .errors import ProgramTooLongError
from .sampling import stream
from .trajectory import PeakTracker, Trajectory

__all__ = ["convert", "ConvertResult", "resolve_machine", "resolve_program", "check_axes",
           "promised_limits"]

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


def promised_limits(retime: str, machine: Machine):
    """``(axes, orders)`` of the limits a time law keeps: None when it keeps none."""
    if retime == "feed":
        return None
    if retime == "sato":
        return ([machine.axis_names.index("C")] if "C" in machine.axis_names else []), (1, 2, 3)
    return None, ((1, 2) if retime == "toppra" else (1, 2, 3))


def _compensated(whole: Trajectory, path: Path, law: TimeLaw, mach: Machine, period: float,
                 compensate: str, options: dict, run_log, learn_from, retime: str):
    """The compensated (or learned) commands, checked against the limits the time law keeps."""
    from compensation.prewarp import Context, prewarp

    from .retime.core import check_limits

    poses = polyline = None
    if compensate == "optimal":
        from .simulate import reference_polyline

        s, _, _ = law.evaluate(whole.t)
        (q,) = path.evaluate(s, 0)
        poses = mach.poses(q)
        polyline = reference_polyline(path, mach)
    if learn_from is not None:
        values = _learned(whole, mach, period, learn_from)
    else:
        log = _log_columns(run_log, whole) if run_log is not None else None
        context = Context(machine=mach, period=period, poses=poses, polyline=polyline,
                          run_log=log, options=dict(options))
        try:
            values = prewarp(whole.t, whole.values, compensate, context)
        except ValueError as exc:
            if isinstance(exc, TrajgenError):
                raise
            raise CompensationError(f"compensate={compensate}: {exc}") from None
    spec = promised_limits(retime, mach)
    worst = None
    if spec is not None:
        axes, orders = spec
        if axes is None or len(axes):
            v, a, j = mach.limit_arrays()
            worst = check_limits(values, period, v, a, j, orders=orders, axes=axes)
    return values, worst


LIMIT_SCALE_TRIES = 8
LEAD_S = 0.25          # s at rest before the motion of a smoothed law (room for pre-action)


def _check_length(geometry: Path, prog: Program, period: float, max_samples: int) -> None:
    """Refuse before retiming a program whose feed moves alone, at their programmed feed (no
    time law goes faster), need more than ``max_samples``: a retimer would build its grid
    first (a 1e9 mm arc is one line of G-code)."""
    moving = np.isfinite(geometry.feed) & (geometry.feed > 0)
    least = float(np.sum(geometry.length[moving] / geometry.feed[moving]))
    if least / period > max_samples:
        raise ProgramTooLongError(prog.source or "<program>", int(least / period), least,
                                  period, max_samples)


def _check_path_stroke(geometry: Path, mach: Machine) -> None:
    """Refuse before retiming a path whose segment ends leave an axis's stroke: the retimers
    would work for nothing (TOPP-RA for a minute on an X a million metres off). The sampled
    commands, arcs' bulges included, are checked again after."""
    from .retime.core import check_stroke

    ends = mach.axes_of(np.vstack([geometry.q0[:1], geometry.q1]))
    check_stroke(mach, ends, lines=np.concatenate([geometry.line[:1], geometry.line]))


def _smoothed_law(law: TimeLaw, mach: Machine, period: float, smooth) -> TimeLaw:
    """The law averaged for compensation: over the widths ``smooth`` (s), or for ``True``
    widths from the machine's servo models."""
    from compensation.prewarp import axis_models

    from .retime.smoothing import smoothed, widths_for

    if smooth is not True:
        return smoothed(law, tuple(float(w) for w in smooth), lead=LEAD_S)
    models = axis_models(mach)
    if not models:
        return smoothed(law, (), lead=LEAD_S)
    coef = np.max([np.abs(m.model.error_coefficients(4, actual=True)[1:])
                   for m in models.values()], axis=0)
    return smoothed(law, widths_for(coef, period), lead=LEAD_S)


def _tightened(timing: Machine, worst, current: dict | None) -> dict:
    """``current`` timing limits with the violated quantity (v, a or j) of every axis cut by
    the excess, 5 % more: one axis alone cut leaves the retimer a harder problem than all
    (the axes' shares of a path's motion are coupled)."""
    ratio, _, _, order, _, _ = worst
    quantity = ("v_max", "a_max", "j_max")[order - 1]
    out = dict(current or {})
    for name in timing.axis_names:
        value = timing.axes[name].in_file_units()[quantity]
        if np.isfinite(value):
            out[f"{name}.{quantity}"] = value / (ratio * 1.05)
    return out


def format_limits(limits: dict | None) -> str:
    """``"C.j_max=1200;X.a_max=1800"`` (sorted, 6 significant digits), "" for none."""
    return ";".join(f"{k}={v:.6g}" for k, v in sorted((limits or {}).items()))


def parse_limits(text: str) -> dict:
    """The inverse of :func:`format_limits`."""
    out = {}
    for item in filter(None, str(text or "").split(";")):
        key, _, value = item.partition("=")
        out[key.strip()] = float(value)
    return out


def _log_columns(run_log, whole: Trajectory) -> dict:
    """A run log's columns by axis, checked against the commands (same samples and axes)."""
    from compensation.identify import Log, read_log

    from .errors import SimulationError

    log = run_log if isinstance(run_log, Log) else read_log(run_log)
    if log.t.size != whole.t.size:
        raise SimulationError(f"{log.source}: {log.t.size} samples, the commands have "
                              f"{whole.t.size}: not a run of this program with these options")
    return {name: cols for name, cols in log.columns.items() if name in whole.names}


def _learned(whole: Trajectory, mach: Machine, period: float, learn_from) -> np.ndarray:
    from compensation.learning import aligned_error, learn_step
    from compensation.prewarp import axis_models, loop_target

    log = _log_columns(learn_from, whole)
    models = axis_models(mach)
    target = loop_target(whole.values, mach, period)    # the feedback sees the loop's side
    out = np.array(whole.values, float)
    for i, name in enumerate(whole.names):
        if name not in models or name not in log or "feedback" not in log[name]:
            continue
        model = models[name].model
        u = log[name]["command"] if "command" in log[name] else target[:, i]
        e = aligned_error(target[:, i], log[name]["feedback"], model.delay_cycles(period))
        out[:, i] = learn_step(u, e, model.discrete(period), period)
    return out


def convert(program, machine=None, *, period: float = 1e-3, retime: str = "feed",
            compensate: str = "none", chord_tol: float = 0.5e-3, limits: dict | None = None,
            blend_tol: float | None = None, blend_tol_rot: float | None = None,
            max_samples: int = MAX_SAMPLES, compensate_options: dict | None = None,
            run_log=None, learn_from=None, allow_limit_scale: bool = False,
            smooth: bool | None = None, timing_limits: dict | None = None,
            **retime_options) -> ConvertResult:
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
        Pre-warp strategy (:mod:`compensation.prewarp`): ``"none"``, ``"static"``,
        ``"corrected"``, ``"inverse"`` or ``"optimal"``; the machine's servo models are the
        compensator's. The compensated commands must keep the limits the time law keeps
        (every axis's v, a, j for ``jerk-optimal``; v, a for ``toppra``; C for ``sato``; none
        for ``feed``): a ``LimitError`` otherwise.
    compensate_options : dict, optional
        Strategy options (``inverse_method``, ``k_window``, ``optimal_window``,
        ``optimal_tolerance``, ``optimal_mu``, ``optimal_passes``).
    run_log : path or Log, optional
        A measured run's log for ``corrected`` (its actual tracking error).
    learn_from : path or Log, optional
        A run log of these commands: the output is the next iteration of learning control,
        ``u + Q[G^-1 e]`` (:mod:`compensation.learning`), instead of a strategy's command.
    allow_limit_scale : bool
        When the compensated commands exceed a limit, retime on a tighter limit of that axis
        and quantity (by the ratio of the excess, 5 % more; up to 8 tries) instead of raising;
        the tightened limits are recorded in the metadata (``timing_limits``).
    smooth : bool or sequence of float, optional
        Average the time law for compensation (:mod:`trajgen.retime.smoothing`; ``True``:
        widths from the servo models, or the widths in s), after 0.25 s at rest: on by default
        when compensating, so that the pre-warped command can keep the jerk limit.
    timing_limits : dict, optional
        Limits for the retimer only (``{"C.j_max": 1200.0}``, file units); the commands are
        still checked against the machine's.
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
    compensating = compensate != "none" or learn_from is not None
    tries = int(retime_options.pop("_tries", 0))      # slowed laws so far (allow_limit_scale)
    if smooth is None:
        smooth = compensating
    # the retimer may run on tighter limits (``timing_limits``, or found by
    # ``allow_limit_scale``) than the machine's, against which the commands are checked
    timing = mach.with_limits(timing_limits) if timing_limits else mach
    prog = resolve_program(program)
    check_axes(prog, mach)
    geometry = build_path(prog, chord_tol=chord_tol)
    if len(geometry) == 0:
        raise GCodeError(1, 1, "the program has no motion", prog.source)
    _check_path_stroke(geometry, mach)
    _check_length(geometry, prog, period, max_samples)
    t0 = time.perf_counter()
    blend_warnings = []
    if retime != "feed":   # G64 by default: corners blended within the machine's [path] tol
        from .retime.blend import blend_path

        geometry, blend_warnings = blend_path(geometry, blend_tol, blend_tol_rot,
                                              default_tol=mach.blend_tol,
                                              default_tol_rot=mach.blend_tol_rot)
        retime_options.update(max_samples=max_samples)
    law = run_retime(geometry, timing, period, retime, **retime_options)
    solve_s = time.perf_counter() - t0
    geometry = law.info.get("path", geometry)  # the blended path when corners were blended
    if smooth is not False:
        law = _smoothed_law(law, mach, period, smooth)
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
    if smooth is not False:      # recorded only when used: plain outputs keep their header
        meta["smooth"] = ",".join(f"{w:g}" for w in law.info.get("smoothing_widths_s", [])) \
            or "0"
    if timing_limits:
        meta["timing_limits"] = format_limits(timing_limits)
    commands = stream(geometry, law, mach, meta)
    if law.n_samples <= MATERIALISE_SAMPLES or compensate != "none" or learn_from is not None:
        whole = commands.materialise()
        values = whole.values
        if compensating:
            from .retime.core import violation_error

            values, worst = _compensated(whole, geometry, law, mach, period, compensate,
                                         compensate_options or {}, run_log, learn_from, retime)
            if worst is not None:
                what = "learned commands" if learn_from is not None else \
                    f"{compensate} compensation"
                if not allow_limit_scale or tries >= LIMIT_SCALE_TRIES:
                    hint = (f"the {what} exceeds it even on a time law slowed {tries} times"
                            if allow_limit_scale else
                            f"the {what} exceeds it; --allow-limit-scale slows the time law")
                    raise violation_error(mach, worst, hint=hint)
                for key in ("blend_tol", "blend_tol_rot", "max_samples"):
                    retime_options.pop(key, None)
                return convert(prog, mach, period=period, retime=retime,
                               compensate=compensate, chord_tol=chord_tol,
                               blend_tol=blend_tol, blend_tol_rot=blend_tol_rot,
                               max_samples=max_samples, compensate_options=compensate_options,
                               run_log=run_log, learn_from=learn_from, smooth=smooth,
                               allow_limit_scale=True,
                               timing_limits=_tightened(timing, worst, timing_limits),
                               _tries=tries + 1, **retime_options)
            meta["compensate"] = compensate if learn_from is None else "learned"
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
    warnings = list(prog.notes) + blend_warnings + list(law.info.get("warnings", []))
    return ConvertResult(commands=commands, summary=summary, warnings=warnings,
                         program=prog, path=geometry, time_law=law, machine=mach, metadata=meta)
