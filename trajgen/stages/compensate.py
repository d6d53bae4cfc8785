"""Stage 5: the pre-warp (the strategy of the registry), or one step of learning control."""

from __future__ import annotations

import numpy as np

from ..errors import CompensationError, SimulationError, TrajgenError
from ..machine import Machine
from ..path import Path
from ..retime import TimeLaw
from ..trajectory import Trajectory

__all__ = ["resolve_strategy", "compensate", "learned", "reference_polyline"]

POLYLINE_TOL = 1e-6        # mm: chord error of the reference polyline
POLYLINE_STEP = 0.05       # mm: longest polyline step (so the KD-tree finds long lines)


def resolve_strategy(machine: Machine, requested: str) -> tuple[str, str]:
    """``(strategy, reason)``: ``requested``, or for ``auto`` the registry's default on a
    machine with servo models and ``none`` on one without (the reason says why)."""
    from compensation.strategies import DEFAULT_STRATEGY

    from ..options import AUTO

    if requested != AUTO:
        return requested, "requested"
    if machine.servo:
        return DEFAULT_STRATEGY, "default: the machine has servo models"
    return "none", "the machine has no servo models"


def reference_polyline(path: Path, machine: Machine, tol: float = POLYLINE_TOL,
                       step: float = POLYLINE_STEP) -> np.ndarray:
    """Tool points (m, 3), mm, along ``path``: every segment end, and inside curved segments
    points close enough that the chords stay within ``tol`` of the geometry
    (``sqrt(8 tol / curvature)`` apart), never more than ``step`` apart."""
    from ..path import SEG_ARC, SEG_BLEND

    pieces = []
    for k in range(len(path)):
        length = float(path.length[k])
        spacing = step
        if path.kind[k] in (SEG_ARC, SEG_BLEND) and not path.rotary_only[k]:
            probe = path.s0[k] + length * np.linspace(0.0, 1.0, 65)
            (_, _, d2) = path.evaluate(probe, 2, segment=np.full(probe.size, k))
            kappa = float(np.max(np.linalg.norm(d2[:, :3], axis=1)))
            if kappa > 0:
                spacing = min(step, np.sqrt(8 * tol / kappa))
        n = 1 if path.rotary_only[k] else max(int(np.ceil(length / spacing)), 1)
        pieces.append(path.s0[k] + length * np.arange(n) / n)
    pieces.append([path.total_length])
    s = np.concatenate(pieces)
    (q,) = path.evaluate(s, 0)
    return machine.poses(q)[:, :3]


def compensate(whole: Trajectory, path: Path, law: TimeLaw, machine: Machine, strategy: str,
               options: dict, run_log=None, polyline: np.ndarray | None = None) -> np.ndarray:
    """The commands (n, m) pre-warped by ``strategy`` with its ``options``; the inputs the
    strategy's spec needs (reference poses, the path's polyline) are made here."""
    from compensation.prewarp import Context, prewarp
    from compensation.strategies import strategy_spec

    spec = strategy_spec(strategy)
    poses = None
    if "poses" in spec.needs:
        s, _, _ = law.evaluate(whole.t)
        (q,) = path.evaluate(s, 0)
        poses = machine.poses(q)
    if "polyline" in spec.needs and polyline is None:
        polyline = reference_polyline(path, machine)
    log = log_columns(run_log, whole) if run_log is not None else None
    context = Context(machine=machine.plant(), period=law.period, poses=poses,
                      polyline=polyline, run_log=log, options=dict(options))
    try:
        return prewarp(whole.t, whole.values, strategy, context)
    except ValueError as exc:
        if isinstance(exc, TrajgenError):
            raise
        raise CompensationError(f"compensate={strategy}: {exc}") from None


def log_columns(run_log, whole: Trajectory) -> dict:
    """A run log's columns by axis, checked against the commands (same samples and axes)."""
    from compensation.identify import Log

    from ..io import read_log

    log = run_log if isinstance(run_log, Log) else read_log(run_log)
    if log.t.size != whole.t.size:
        raise SimulationError(f"{log.source}: {log.t.size} samples, the commands have "
                              f"{whole.t.size}: not a run of this program with these options")
    return {name: cols for name, cols in log.columns.items() if name in whole.names}


def learned(whole: Trajectory, machine: Machine, period: float, learn_from) -> np.ndarray:
    """The next iteration of learning control from the run log ``learn_from`` of these
    commands: ``u + Q[G^-1 e]`` per axis with a servo model (:mod:`compensation.learning`)."""
    from compensation.learning import aligned_error, learn_step
    from compensation.prewarp import axis_models, loop_target

    log = log_columns(learn_from, whole)
    models = axis_models(machine.plant())
    target = loop_target(whole.values, machine.plant(), period)  # the feedback: the loop's side
    out = np.array(whole.values, float)
    for i, name in enumerate(whole.names):
        if name not in models or name not in log or "feedback" not in log[name]:
            continue
        model = models[name].model
        u = log[name]["command"] if "command" in log[name] else target[:, i]
        e = aligned_error(target[:, i], log[name]["feedback"], model.delay_cycles(period))
        out[:, i] = learn_step(u, e, model.discrete(period), period)
    return out
