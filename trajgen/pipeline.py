"""convert(): the stages of :mod:`trajgen.stages` in turn.

    plan -> blend -> retime -> (smooth) -> sample -> compensate (in the headroom loop)
    -> check -> write

Example
-------
>>> import trajgen
>>> result = trajgen.convert("G21 G90 G1 X10 Y5 C0 F600\\nG1 X20 M2", retime="feed",
...                          allow_limit_exceed=True)
>>> result.summary["moves"], round(result.summary["duration_s"], 3)
(2, 1.0)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path as FsPath

import numpy as np

from . import io as tio
from .gcode import Program
from .machine import Machine
from .options import MAX_SAMPLES, ConvertOptions, build, options_from_kwargs
from .path import Path
from .resolve import format_limits, parse_limits, resolve_machine, resolve_program
from .retime import TimeLaw
from compensation.strategies import STRATEGIES

from .stages.check import check_commands, limit_error
from .stages.compensate import compensate, learned, resolve_strategy
from .stages.headroom import SIZED_SHARE, reserve, reserve_jerk
from .stages.plan import check_axes
from .stages.reference import check_samples, reference, retimed
from .stages.sample import sample
from .trajectory import Trajectory

__all__ = ["convert", "ConvertResult", "ConvertOptions", "resolve_machine", "resolve_program",
           "check_axes", "promised_limits", "parse_limits", "format_limits"]

FORMAT_VERSION = "1"
#: programs with more samples than this are streamed instead of held in memory
MATERIALISE_SAMPLES = 2_000_000


@dataclass(eq=False)
class ConvertResult:
    """The output of :func:`convert`: the commands, a summary and warnings.

    ``commands`` is a :class:`Trajectory`, or a :class:`TrajectoryStream` for programs longer
    than ``MATERIALISE_SAMPLES`` (written chunk by chunk with flat memory); ``trajectory``
    always gives the whole :class:`Trajectory`. ``time_law`` and ``path`` are the reference
    (uncompensated) law and the blended path; ``options`` the options as the run resolved
    them (the header records them); ``exceeded`` the limits the file exceeds (empty unless
    ``allow_limit_exceed``).
    """

    commands: object
    summary: dict
    warnings: list[str]
    program: Program
    path: Path
    time_law: TimeLaw
    machine: Machine
    metadata: dict = field(default_factory=dict)
    options: ConvertOptions | None = None
    exceeded: list = field(default_factory=list)

    @property
    def trajectory(self) -> Trajectory:
        if not isinstance(self.commands, Trajectory):
            self.commands = self.commands.materialise()
        return self.commands

    def write(self, path, format: str | None = None, **options) -> FsPath:
        """Write the commands; ``path`` may be a folder (the file is named after the source).

        Returns the path of the file written.
        """
        url = tio.is_url(path)          # an fsspec URL (s3://...) stays a str
        target = str(path) if url else FsPath(path)
        fmt = format or "csv"
        if (not url and target.is_dir()) or str(path).endswith(("/", "\\")):
            source = self.program.source or ""
            stem = "program" if source.startswith("<") or not source else FsPath(source).stem
            target = tio.url_join(target, stem + tio.extension(fmt))
        elif format is None:
            return tio.write(self.commands, target, None, **options)
        return tio.write(self.commands, target, fmt, **options)


def promised_limits(retime: str, machine: Machine):
    """Deprecated: ``(axes, orders)`` of the limits a time law keeps (None: none); read
    ``trajgen.retime.METHODS[retime].keeps(machine)`` instead."""
    from .retime import method_spec

    kept = method_spec(retime).keeps(machine)
    if not kept:
        return None
    axes = sorted({machine.axis_names.index(a) for a, _ in kept})
    orders = tuple(sorted({o for _, o in kept}))
    return (None if len(axes) == len(machine.axis_names) else axes), orders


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


def _header(prog: Program, mach: Machine, options: ConvertOptions, law: TimeLaw) -> dict:
    from . import __version__

    recorded = options.to_metadata()
    first = {k: recorded.pop(k) for k in ("period_s", "retime", "blend_tol_mm", "compensate")}
    return {
        "format": tio.FORMAT_LINE,
        "trajgen_version": __version__,
        "source": FsPath(prog.source).name if prog.source else "<program>",
        "source_sha256": prog.sha256,
        "machine": mach.name,
        "machine_file": mach.source,
        "machine_sha256": mach.sha256,
        "kinematics": mach.kinematics.type,
        **first,
        "limits": mach.describe_limits(),
        "samples": law.n_samples,
        # the file's own duration, that of its last sample (the law ends at or before it)
        "duration_s": round((law.n_samples - 1) * float(law.period), 9),
        **recorded,
    }


def pauses(prog: Program, path: Path, law: TimeLaw) -> str:
    """The program's M0 / M1 / M60 pauses as the command file records them:
    ``"M0 after line 9 at 6.225 s (sample 6225); ..."`` ("" when it has none). Each is an exact
    stop: the machine is at rest at that sample, where the operator's cycle start resumes."""
    code = getattr(prog, "pause", None)
    if code is None or not np.any(code >= 0):
        return ""
    out = []
    for move in np.flatnonzero(code >= 0):
        segs = np.flatnonzero(path.move == move)
        if not segs.size:
            continue
        end = float(path.s0[segs[-1]] + path.length[segs[-1]])
        lo, hi = 0, law.n_samples - 1          # the first sample at the stop (s is monotone)
        while lo < hi:
            mid = (lo + hi) // 2
            if law.evaluate(np.array([mid * law.period]))[0][0] >= end - 1e-9:
                hi = mid
            else:
                lo = mid + 1
        sample = lo
        out.append(f"M{int(code[move])} after line {int(prog.line[move])} at "
                   f"{sample * law.period:.6g} s (sample {sample})")
    return "; ".join(out)


def convert(program, machine=None, options: ConvertOptions | None = None, *, run_log=None,
            learn_from=None, progress=None, **kwargs) -> ConvertResult:
    """Convert a program into machine-axis commands at the servo period.

    By default the program is retimed by ``trajgen.retime.DEFAULT_METHOD`` (jerk-limited,
    every axis's v, a, j kept), mapped, and pre-warped with the machine's servo models by
    ``compensation.strategies.DEFAULT_STRATEGY`` when the machine file has them (none
    otherwise, the summary says why); the law is slowed as far as the correction needs to
    stay within the limits the method keeps (:mod:`trajgen.stages.headroom`). Every command
    file is checked against every axis's v, a, j and stroke at the servo period.

    Parameters
    ----------
    program : Program, path or str
        The toolpath (a parsed program, a file, or program text).
    machine : Machine, path or None
        The machine (default: the Sato XYC apparatus, ``data/machines/sato_xyc.toml``).
    options : ConvertOptions, optional
        All options as one object; keyword arguments (the fields of
        :class:`~trajgen.options.ConvertOptions`, below) replace some of them.
    run_log : path or Log, optional
        A measured run's log for ``corrected`` (its actual tracking error).
    learn_from : path or Log, optional
        A run log of these commands (made with the same options): the output is the next
        iteration of learning control, ``u + Q[G^-1 e]``, instead of a strategy's command.
    period : float
        Servo period, s (default 1 ms).
    retime : str
        Time-law method, a name of ``trajgen.retime.METHODS``: ``"jerk-fir"`` (default),
        ``"jerk-optimal"``, ``"toppra"``, ``"sato"`` or ``"feed"``; ``retime_options`` (or the
        method's options as keywords, e.g. ``grid_dt=0.01``) are validated by its options model.
    compensate : str
        ``"auto"`` (default: see above) or a name of ``compensation.strategies.STRATEGIES``
        (``"none"``, ``"static"``, ``"corrected"``, ``"inverse"``, ``"optimal"``);
        ``compensate_options`` by its options model.
    allow_limit_exceed : bool
        Write a file that exceeds a limit (the method does not keep it: ``feed``, TOPP-RA's
        jerk, Sato's axes other than C), with a warning and the exceeded limits in the header
        and the summary, instead of raising ``LimitError``.
    timing_limits : dict, optional
        Limits for the retimer only (``{"C.j_max": 1200.0}``, file units); the commands are
        still checked against the machine's.
    time_scale : float
        Start the headroom loop from the law this many times slower (>= 1; the header
        records the factor used).
    smooth : bool or sequence of float, optional
        Average the time law for compensation (``True``: widths from the servo models; or
        the widths in s), after 0.25 s at rest: on by default when compensating.
    chord_tol : float
        Arc sampling tolerance, mm.
    limits : dict, optional
        Axis limit overrides in file units, ``{"C.j_max": 3600.0}``.
    blend_tol, blend_tol_rot : float, optional
        Corner blending tolerance (mm, and rad for the rotary axes) for the methods that
        blend; overrides the program's G64 P. Without either, the machine file's ``[path]``
        ``blend_tol`` / ``blend_tol_rot``; G61 / G61.1 / G9 corners are exact stops.
    max_samples : int
        Refuse programs whose command file would have more samples than this.
    allow_limit_scale : bool
        Deprecated and without effect: the headroom is always reserved.
    progress : callable, optional
        ``progress(stage, done, total)`` (:mod:`trajgen.progress`), called at the start and
        the end of the retiming and of the compensation.

    Returns
    -------
    ConvertResult
        ``.trajectory`` (the commands), ``.summary``, ``.warnings``; ``.write(path)``.

    Raises
    ------
    GCodeError, MachineConfigError, KinematicsError, LimitError, ProgramTooLongError,
    OptionsError
        One-line user errors; see :mod:`trajgen.errors`.
    """
    opts = options_from_kwargs(options, **kwargs)
    mach = resolve_machine(machine)
    if opts.limits:
        mach = mach.with_limits(opts.limits)
    strategy, reason = resolve_strategy(mach, opts.compensate)
    if learn_from is not None:
        strategy, reason = "none", "learned from a run log"
    compensating = strategy != "none" or learn_from is not None
    if compensating and opts.compensate == "auto":
        from compensation.strategies import DEFAULT_OPTIONS

        opts = build(**{**opts.model_dump(), "compensate": strategy,
                        "compensate_options": {**DEFAULT_OPTIONS, **opts.compensate_options}})
    report = progress or (lambda stage, done, total: None)
    report("retime", 0, 1)
    ref = reference(program, mach, opts, compensating)
    report("retime", 1, 1)
    geometry, prog = ref.path, ref.program
    promised = ref.method.keeps(mach, ref.method.options.model_validate(opts.retime_options))
    rounds = []
    scale = opts.time_scale
    reserved_jerk = {}          # the jerk limits the headroom's retime used (file units)

    def header(current: TimeLaw) -> dict:
        used = opts.model_dump()
        if strategy != opts.compensate:
            used["compensate_options"] = {}       # another strategy's (learning: none)
        final = build(**{**used, "compensate": strategy, "smooth": ref.widths,
                         "time_scale": scale})
        meta = _header(prog, mach, final, current)
        marks = pauses(prog, geometry, current)
        if marks:
            meta["pauses"] = marks
        if learn_from is not None:
            meta["compensate"] = "learned"
        return meta, final

    if compensating:
        report("compensate", 0, 1)

        def one_round(current: TimeLaw, name: str = strategy):
            whole = sample(geometry, current, mach, {}, whole=True)
            if learn_from is not None:
                return whole, learned(whole, mach, opts.period, learn_from)
            fields = STRATEGIES[name].options.model_fields
            own = {k: v for k, v in opts.compensate_options.items() if k in fields}
            return whole, compensate(whole, geometry, current, mach, name, own, run_log)

        adjust = learn_from is None and bool(promised)
        sizer = STRATEGIES[strategy].headroom_by if learn_from is None else None
        sizing = (lambda c: one_round(c, sizer)) if sizer is not None else one_round
        measured = None
        if adjust and scale == 1.0 and not opts.timing_limits:
            # jerk reserved by retiming on reduced jerk limits before any stretch
            def timed(limits: dict) -> ConvertOptions:
                return build(**{**opts.model_dump(), "timing_limits": limits})

            def timed_on(limits: dict):
                slower = retimed(ref, mach, timed(limits))
                check_samples(prog, slower.law_at(1.0), opts.max_samples)
                return slower

            jerk = reserve_jerk(ref, timed_on, mach, promised, sizing,
                                share=SIZED_SHARE if sizer is not None else 1.0)
            if jerk.timing_limits:
                ref, reserved_jerk = jerk.ref, jerk.timing_limits
                opts = timed(jerk.timing_limits)
            rounds = [(1.0, {3: max(r.values())}) for _, r in jerk.rounds if r]
            measured = jerk.measured
        if sizer is not None and adjust and scale == 1.0:
            # the headroom sized by the cheaper strategy the costly one starts from
            first = reserve(ref.law_at, mach, promised, sizing, measured=measured)
            scale, rounds, measured = first.scale, rounds + first.rounds, None
        room = reserve(ref.law_at, mach, promised, one_round, scale=scale, adjust=adjust,
                       measured=measured)
        law, scale, rounds = room.law, room.scale, rounds + room.rounds
        report("compensate", 1, 1)
        meta, final = header(law)
        commands = Trajectory(t=room.whole.t, values=room.values, names=room.whole.names,
                              units=room.whole.units, metadata=meta)
    else:
        law = ref.law_at(scale)
        meta, final = header(law)
        commands = sample(geometry, law, mach, meta, materialise_samples=MATERIALISE_SAMPLES)
    peaks, exceeded = check_commands(commands, mach, law, geometry, promised)
    warnings = list(prog.notes) + list(ref.warnings)
    if exceeded:
        worst = exceeded[0]
        if not opts.allow_limit_exceed:
            raise limit_error(worst, _hint(worst, ref.method.name, strategy, learn_from,
                                           rounds))
        meta["limits_exceeded"] = "; ".join(e.text() for e in exceeded)
        commands.metadata["limits_exceeded"] = meta["limits_exceeded"]
        warnings += [f"limit exceeded (allow_limit_exceed): {e.text()}" for e in exceeded]
    summary = summarize(prog, geometry, peaks, commands.names, commands.units, law, mach,
                        ref.solve_s)
    summary["method"] = {k: v for k, v in law.info.items()
                         if isinstance(v, (int, float, str)) and not isinstance(v, bool)}
    if reserved_jerk or (rounds and scale != 1.0):
        reserved = []
        if reserved_jerk:
            reserved.append("timed on " + ", ".join(
                f"{k}={v:g}" for k, v in sorted(reserved_jerk.items())))
        if scale != 1.0:
            reserved.append(f"the law {scale:.4g} times slower")
        warnings.append(f"headroom for the {strategy} correction: {'; '.join(reserved)}")
    summary.update(compensate=meta["compensate"], compensate_reason=reason,
                   time_scale=scale, headroom_rounds=len(rounds),
                   timing_limits=dict(opts.timing_limits),
                   limits_exceeded=[e.as_dict() for e in exceeded])
    return ConvertResult(commands=commands, summary=summary, warnings=warnings,
                         program=prog, path=geometry, time_law=law, machine=mach,
                         metadata=meta, options=final, exceeded=exceeded)


def _hint(worst, method: str, strategy: str, learn_from, rounds) -> str:
    if not worst.promised:
        return (f"the {method} time law does not keep it; allow_limit_exceed=True "
                f"(--allow-limit-exceed) writes the file anyway, listing what it exceeds")
    if learn_from is not None:
        return "the learned commands exceed it"
    if rounds:
        return (f"the {strategy} compensation exceeds it on a law {rounds[-1][0]:.4g} times "
                f"slower after {len(rounds)} rounds")
    return f"the {method} time law exceeds it"
