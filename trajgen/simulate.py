"""simulate(): a command file through the machine's digital twin, against its program.

The twin (:mod:`compensation.twin`) turns the axis commands into actual axis positions; the
machine's forward kinematics turns those into tool points in the workpiece frame; the program,
converted again with the options the command file records, gives the reference point of every
instant and the path itself. Then (:mod:`compensation.contour`):

- tracking error: each axis's command against its actual position, and the tool point against
  the reference point of the same instant;
- contour error, two ways: Wen's bounded search with its tangent-line estimate, and the exact
  distance to the path (a polyline that follows lines, arcs and blends within 1 nm).

``metrics.json`` holds the figures (6 significant digits, so that a golden file survives
rounding noise), plots and ``index.html`` show them (:mod:`trajgen.report`), and ``--log``
writes the controller's log: t, and per axis the command, the feedback the controller reads,
its following error, the drive's following error and the velocity.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path as FsPath

import numpy as np

from .errors import MachineConfigError, SimulationError
from . import io as tio
from .io import LOG_FORMAT, read  # noqa: F401 - LOG_FORMAT: the old import path
from .machine import Machine
from .options import ConvertOptions
from .path import Path
from .resolve import resolve_machine
from .stages.compensate import POLYLINE_STEP, POLYLINE_TOL, reference_polyline
from .stages.reference import reference as build_reference
from .trajectory import Trajectory, differences

__all__ = ["simulate", "SimulationResult", "reference_polyline", "write_log", "LOG_FORMAT"]

_DEG = 180.0 / np.pi


@dataclass(eq=False)
class SimulationResult:
    """The twin's run (``twin``), the tool points and errors per sample, and ``metrics``."""

    metrics: dict
    twin: object
    time: np.ndarray
    reference_points: np.ndarray      # (n, 3) mm, the reference of each instant
    actual_points: np.ndarray         # (n, 3) mm
    contour: object                   # compensation.contour.ContourError (exact)
    contour_wen: object
    polyline: np.ndarray
    machine: Machine
    report_dir: FsPath | None = None
    log: FsPath | None = None
    reference: object = None          # the ConvertResult of the reference program (its law)


def _instant_points(path: Path, law, machine: Machine) -> np.ndarray:
    t = law.sample_times(0, law.n_samples)
    s, _, _ = law.evaluate(t)
    (q,) = path.evaluate(s, 0)
    return machine.poses(q)


@dataclass(eq=False)
class _Ref:
    program: object
    path: Path
    time_law: object


def _sig(x: float) -> float:
    return float(f"{float(x):.6g}")


def _peaks(traj: Trajectory) -> dict:
    out = {}
    period = float(traj.t[1] - traj.t[0]) if traj.t.size > 1 else 1.0
    for i, (name, unit) in enumerate(zip(traj.names, traj.units)):
        f = _DEG if unit == "rad" else 1.0
        col = traj.values[:, i:i + 1]
        peaks = {}
        for order, key in ((1, "v"), (2, "a"), (3, "j")):
            d = differences(col, period, order)
            peaks[f"{key}_peak"] = _sig(np.max(np.abs(d)) * f) if d.size else 0.0
        peaks["unit"] = "deg" if unit == "rad" else "mm"
        out[name] = peaks
    return out


def _resolve_commands(commands) -> Trajectory:
    if isinstance(commands, Trajectory):
        return commands
    if hasattr(commands, "materialise"):
        return commands.materialise()
    return read(commands)


def simulate(commands, machine, reference, *, out_dir=None, log=None, plots: bool = True,
             **convert_options) -> SimulationResult:
    """Run a command file through the machine's twin and measure it against its program.

    Parameters
    ----------
    commands : Trajectory, ConvertResult or path
        The axis commands (a command CSV/NPZ written by trajgen, or in memory).
    machine : Machine or path
        The machine, with ``[servo.<axis>]`` sections (and ``[twin.<axis>]`` where it has
        nonlinearities).
    reference : Program, path or str
        The program the commands were made from; its path and time law are rebuilt from the
        options the command file's header records (:meth:`ConvertOptions.from_metadata`;
        override them with ``convert_options``) and must give the same number of samples.
        For a :class:`ConvertResult` (without ``convert_options``) its own path and law are
        used.
    out_dir : path, optional
        Report folder: ``metrics.json``, PNG plots and ``index.html``.
    log : path, optional
        The controller's log CSV (see the module docstring).
    plots : bool
        Draw the plots (matplotlib, no display needed) when ``out_dir`` is given.

    Returns
    -------
    SimulationResult
    """
    from compensation.contour import exact_contour_error, tracking_error, wen_contour_error
    from compensation.twin import twin_from_machine

    given = commands if hasattr(commands, "time_law") and hasattr(commands, "options") \
        else None
    if given is not None:
        commands = given.trajectory
    traj = _resolve_commands(commands)
    mach = resolve_machine(machine)
    if not mach.servo:
        raise MachineConfigError(mach.source, "servo", "no [servo.<axis>] sections: the "
                                 "machine has no model to simulate")
    if tuple(traj.names) != tuple(mach.axis_names):
        raise SimulationError(f"the command file has axes {', '.join(traj.names)}, the machine "
                              f"{mach.name} has {', '.join(mach.axis_names)}")
    meta = dict(traj.metadata or {})
    if "period_s" not in meta and traj.t.size > 1:
        meta["period_s"] = float(traj.t[1] - traj.t[0])
    options = ConvertOptions.from_metadata(meta, **convert_options)
    if given is not None and not convert_options:
        # the run in memory: its own path and law are the reference
        ref_path, ref_law, ref_program = given.path, given.time_law, given.program
    else:
        timing_mach = mach.with_limits(options.limits) if options.limits else mach
        built = build_reference(reference, timing_mach, options, compensating=False)
        ref_path, ref_law, ref_program = (built.path, built.law_at(options.time_scale),
                                          built.program)
    if ref_law.n_samples != traj.t.size:
        raise SimulationError(
            f"{ref_program.source or '<program>'}: converted with retime={options.retime} it "
            f"gives {ref_law.n_samples} samples, the command file has {traj.t.size}: it "
            f"was not made from this program with these options")
    ref = _Ref(ref_program, ref_path, ref_law)
    poses = _instant_points(ref.path, ref.time_law, mach)
    run = twin_from_machine(mach.plant()).run(traj.t, traj.values)
    actual_pose = mach.kinematics.forward(run.actual, guess=poses)
    actual = actual_pose[:, :3]
    target = poses[:, :3]
    polyline = reference_polyline(ref.path, mach)
    exact = exact_contour_error(actual, polyline)
    wen = wen_contour_error(actual, target)
    tcp_tracking = tracking_error(actual, target)
    metrics = _metrics(traj, run, exact, wen, tcp_tracking, mach, ref)
    result = SimulationResult(metrics=metrics, twin=run, time=traj.t, reference_points=target,
                              actual_points=actual, contour=exact, contour_wen=wen,
                              polyline=polyline, machine=mach, reference=ref)
    if log is not None:
        result.log = _log(log, run, traj.units, mach)
    if out_dir is not None:
        folder = FsPath(out_dir)
        with tio.atomic_write(folder / "metrics.json") as fh:
            fh.write(json.dumps(metrics, indent=2, sort_keys=True) + "\n")
        if plots:
            from .report import write_report

            write_report(folder, result, traj.units)
        result.report_dir = folder
    return result


def _metrics(traj, run, exact, wen, tcp_tracking, mach, ref) -> dict:
    um = 1000.0
    tracking = {}
    for i, (name, unit) in enumerate(zip(traj.names, traj.units)):
        err = np.abs(run.command[:, i] - run.actual[:, i])
        if unit == "rad":
            tracking[name] = {"tracking_error_max": _sig(err.max() * _DEG), "unit": "deg"}
        else:
            tracking[name] = {"tracking_error_max": _sig(err.max() * um), "unit": "um"}
    diff = np.abs(exact.size - wen.size) * um
    return {
        "machine": mach.name,
        "reference": ref.program.source and FsPath(ref.program.source).name or "<program>",
        "samples": int(traj.t.size),
        "duration_s": _sig(traj.t[-1] - traj.t[0]),
        "retime": ref.time_law.method,
        "contour_error_max_um": _sig(exact.size.max() * um),
        "contour_error_rms_um": _sig(np.sqrt(np.mean(exact.size ** 2)) * um),
        "contour_error_wen_max_um": _sig(wen.size.max() * um),
        "contour_error_wen_rms_um": _sig(np.sqrt(np.mean(wen.size ** 2)) * um),
        "wen_minus_exact_max_um": _sig(diff.max()),
        "tcp_tracking_error_max_um": _sig(tcp_tracking.max() * um),
        "axes": tracking,
        "command_peaks": _peaks(traj),
    }


def _log(path, run, units, machine: Machine) -> FsPath:
    delays = {n: machine.servo[n].get("delay", 0.0) for n in run.names if n in machine.servo}
    return tio.write_log(path, run, units, machine=machine.name, servo_delay_s=delays)


def write_log(path, run, units, machine: Machine) -> FsPath:
    """Deprecated: :func:`trajgen.io.write_log` (io owns the run-log format)."""
    import warnings

    warnings.warn("trajgen.simulate.write_log is deprecated: use trajgen.io.write_log",
                  DeprecationWarning, stacklevel=2)
    return _log(path, run, units, machine)
