"""Stage 1: the program parsed, checked against the machine, and made a path."""

from __future__ import annotations

import numpy as np

from ..errors import GCodeError, ProgramTooLongError
from ..gcode import AXES, Program
from ..machine import Machine
from ..path import Path, build_path
from ..resolve import resolve_program

__all__ = ["plan", "check_axes"]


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


def _check_length(geometry: Path, prog: Program, machine: Machine, ends: np.ndarray,
                  period: float, max_samples: int) -> None:
    """Refuse before retiming a program that needs more than ``max_samples`` even at the least
    time any law could take: a retimer would build its grid first (a 1e9 mm arc is one line
    of G-code). Each segment takes at least its length at the programmed feed and at least
    the travel of each linear axis between its ends (``ends``, machine axes) at that axis's
    v_max; rotary axes are left out (their branch between two ends may differ by a turn).
    Rapids are left to the retimer, which refuses a long one naming its line before sampling."""
    moving = np.isfinite(geometry.feed) & (geometry.feed > 0)
    least = np.zeros(len(geometry))
    least[moving] = geometry.length[moving] / geometry.feed[moving]
    linear = [k for k, name in enumerate(machine.axis_names)
              if machine.axes[name].units == "mm"]
    if linear:
        v = machine.limit_arrays()[0][linear]
        travel = np.abs(np.diff(ends[:, linear], axis=0)) / v
        least[moving] = np.maximum(least[moving], np.max(travel[moving], axis=1, initial=0.0))
    total = float(np.sum(least))
    samples = int(np.ceil(total / period - 1e-9)) + 1     # as TimeLaw.n_samples counts
    if samples > max_samples:
        raise ProgramTooLongError(prog.source or "<program>", samples, total, period,
                                  max_samples, at_least=True)


def _check_path_stroke(geometry: Path, machine: Machine) -> np.ndarray:
    """Refuse before retiming a path whose segment ends leave an axis's stroke (the sampled
    commands, arcs' bulges included, are checked again after); returns the machine axes at
    the path's start and at every segment end, (m + 1, axes)."""
    from ..retime.core import check_stroke

    ends = machine.axes_of(np.vstack([geometry.q0[:1], geometry.q1]))
    check_stroke(machine, ends, lines=np.concatenate([geometry.line[:1], geometry.line]))
    return ends


def plan(program, machine: Machine, *, period: float, chord_tol: float,
         max_samples: int) -> tuple[Program, Path]:
    """``(Program, Path)`` of ``program`` (a Program, a path or text) on ``machine``.

    Raises GCodeError (an axis the machine lacks, no motion), LimitError (a segment end out
    of stroke), ProgramTooLongError (more than ``max_samples`` even at the programmed feed and
    the axes' velocity limits)."""
    prog = resolve_program(program)
    check_axes(prog, machine)
    geometry = build_path(prog, chord_tol=chord_tol)
    if len(geometry) == 0:
        raise GCodeError(1, 1, "the program has no motion", prog.source)
    ends = _check_path_stroke(geometry, machine)
    _check_length(geometry, prog, machine, ends, period, max_samples)
    return prog, geometry
