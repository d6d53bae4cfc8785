"""Time law + path + kinematics -> machine-axis commands at the servo period.

Feed moves are sampled on the programmed geometry (``Path.evaluate`` at each ``s(t)``) and
mapped through the inverse kinematics. Rapids are joint-space moves: the machine axes go
straight from the inverse kinematics of the rapid's start to that of its end, with the fraction
of the move done given by the time law. Samples are made in chunks of the servo grid, so a long
program is never held whole unless asked for.
"""

from __future__ import annotations

import numpy as np

from .path import SEG_RAPID, Path
from .retime import TimeLaw
from .trajectory import Trajectory, TrajectoryStream

__all__ = ["sample", "stream", "axis_path", "sample_range"]


def axis_path(path: Path, machine, s: np.ndarray, segment: np.ndarray | None = None) -> np.ndarray:
    """Machine axes (n, m) at path parameters ``s``."""
    seg = path.segment_of(s) if segment is None else segment
    (q,) = path.evaluate(s, 0, segment=seg)
    axes = machine.kinematics.inverse(machine.poses(q))
    rapid = np.flatnonzero(path.kind[seg] == SEG_RAPID)
    if rapid.size:
        k = seg[rapid]
        ends, inv = np.unique(k, return_inverse=True)
        a0 = machine.kinematics.inverse(machine.poses(path.q0[ends]))[inv]
        a1 = machine.kinematics.inverse(machine.poses(path.q1[ends]))[inv]
        frac = np.clip((s[rapid] - path.s0[k]) / path.length[k], 0.0, 1.0)[:, None]
        axes[rapid] = a0 + frac * (a1 - a0)
    return axes


def sample_range(path: Path, law: TimeLaw, machine, start: int, stop: int):
    """``(t, axes)`` of servo samples ``start .. stop-1``."""
    t = law.sample_times(start, stop)
    s, _, _ = law.evaluate(t)
    return t, axis_path(path, machine, s)


def stream(path: Path, law: TimeLaw, machine, metadata: dict | None = None) -> TrajectoryStream:
    """The commands of ``law`` along ``path`` as a stream of chunks."""
    model = machine.kinematics
    return TrajectoryStream(
        n_samples=law.n_samples, names=tuple(model.axis_names), units=tuple(model.axis_units),
        make=lambda a, b: sample_range(path, law, machine, a, b),
        metadata=dict(metadata or {}))


def sample(path: Path, law: TimeLaw, machine, metadata: dict | None = None) -> Trajectory:
    """The commands of ``law`` along ``path`` for ``machine``, one row a servo sample."""
    return stream(path, law, machine, metadata).materialise()
