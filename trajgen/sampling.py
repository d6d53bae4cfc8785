"""Time law + path + kinematics -> machine-axis commands at the servo period.

Feed moves are sampled on the programmed geometry (``Path.evaluate`` at each ``s(t)``) and
mapped through the inverse kinematics. Rapids are joint-space moves: the machine axes go
straight from the inverse kinematics of the rapid's start to that of its end, with the fraction
of the move done given by the time law. Samples are made in chunks of the servo grid, so a long
program is never held whole unless asked for.

Rotary branches stay continuous across chunks: the machine axes at every segment end are solved
once, in program order, and each chunk starts from the ones of the segment it starts in.
"""

from __future__ import annotations

import numpy as np

from .path import SEG_RAPID, Path
from .retime import TimeLaw
from .trajectory import Trajectory, TrajectoryStream

__all__ = ["Sampler", "sample", "stream", "axis_path"]


class Sampler:
    """Machine axes along a path for one machine; see the module docstring."""

    def __init__(self, path: Path, machine):
        self.path = path
        self.machine = machine
        ends = np.empty((2 * len(path), 6))
        ends[0::2] = path.q0
        ends[1::2] = path.q1
        a = machine.axes_of(ends)
        self.start_axes = a[0::2]
        self.end_axes = a[1::2]

    def axes(self, s: np.ndarray, segment: np.ndarray | None = None) -> np.ndarray:
        """Machine axes (n, m) at path parameters ``s`` (non-decreasing)."""
        path, machine = self.path, self.machine
        seg = path.segment_of(s) if segment is None else segment
        (q,) = path.evaluate(s, 0, segment=seg)
        hint = machine.kinematics.program_hint(q)
        guess = hint if hint is not None else (self.start_axes[seg[0]] if seg.size else None)
        axes = machine.kinematics.inverse(machine.poses(q), guess=guess)
        rapid = np.flatnonzero(path.kind[seg] == SEG_RAPID)
        if rapid.size:
            k = seg[rapid]
            frac = np.clip((s[rapid] - path.s0[k]) / path.length[k], 0.0, 1.0)[:, None]
            axes[rapid] = self.start_axes[k] + frac * (self.end_axes[k] - self.start_axes[k])
        return axes

    def sample_range(self, law: TimeLaw, start: int, stop: int):
        """``(t, axes)`` of servo samples ``start .. stop-1``."""
        t = law.sample_times(start, stop)
        s, _, _ = law.evaluate(t)
        return t, self.axes(s)


def axis_path(path: Path, machine, s: np.ndarray) -> np.ndarray:
    """Machine axes (n, m) at path parameters ``s``."""
    return Sampler(path, machine).axes(np.asarray(s, dtype=float))


def stream(path: Path, law: TimeLaw, machine, metadata: dict | None = None) -> TrajectoryStream:
    """The commands of ``law`` along ``path`` as a stream of chunks."""
    sampler = Sampler(path, machine)
    model = machine.kinematics
    return TrajectoryStream(
        n_samples=law.n_samples, names=tuple(model.axis_names), units=tuple(model.axis_units),
        make=lambda a, b: sampler.sample_range(law, a, b), metadata=dict(metadata or {}))


def sample(path: Path, law: TimeLaw, machine, metadata: dict | None = None) -> Trajectory:
    """The commands of ``law`` along ``path`` for ``machine``, one row a servo sample."""
    return stream(path, law, machine, metadata).materialise()
