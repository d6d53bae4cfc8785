"""Stage 4: the time law sampled at the servo period into machine-axis commands."""

from __future__ import annotations

from ..machine import Machine
from ..path import Path
from ..retime import TimeLaw
from ..sampling import stream

__all__ = ["sample", "MATERIALISE_SAMPLES"]

#: programs with more samples than this are streamed instead of held in memory
MATERIALISE_SAMPLES = 2_000_000


def sample(path: Path, law: TimeLaw, machine: Machine, metadata: dict, whole: bool = False,
           materialise_samples: int = MATERIALISE_SAMPLES):
    """The commands: a :class:`Trajectory` (``whole``, or short programs) or a
    :class:`TrajectoryStream` (computed chunk by chunk, flat memory)."""
    commands = stream(path, law, machine, metadata)
    if whole or law.n_samples <= materialise_samples:
        return commands.materialise()
    return commands
