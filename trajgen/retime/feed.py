"""The programmed feed, with no limits: constant path speed on each move, instant changes.

Feed moves run at their F (G94) or take their 1/F minutes (G93). Rapids, which have no feed,
move the machine axes on a straight line at the speed of the slowest axis against its
``v_max`` (every axis arrives together), as a controller's rapid would without acceleration
limits. Dwells hold the position. This is the reference against which the limited methods show
their cost; its accelerations are unbounded at every feed change.
"""

from __future__ import annotations

import numpy as np

from ..path import SEG_RAPID, Path
from . import TimeLaw, piecewise_linear

__all__ = ["retime_feed", "segment_durations"]


def segment_durations(path: Path, machine) -> np.ndarray:
    """Duration of every segment at its programmed feed (rapids at the axes' v_max), s."""
    dur = path.length / path.feed
    rapid = np.flatnonzero(path.kind == SEG_RAPID)
    if rapid.size:
        from ..sampling import Sampler

        sampler = Sampler(path, machine)
        a0, a1 = sampler.start_axes[rapid], sampler.end_axes[rapid]
        v_max, _, _ = machine.limit_arrays()
        dur[rapid] = np.max(np.abs(a1 - a0) / v_max, axis=1)
    return dur


def retime_feed(path: Path, machine, period: float) -> TimeLaw:
    """Time law at the programmed feed; see the module docstring."""
    dur = segment_durations(path, machine)
    # times[0] = start of segment 0, times[2k+1] = end of segment k, times[2k+2] = end of its
    # dwell (= start of segment k+1)
    steps = np.stack([dur, path.dwell_after], axis=1).ravel()
    times = path.dwell_before + np.concatenate(([0.0], np.cumsum(steps)))
    s_end = path.s0 + path.length
    law = piecewise_linear(np.concatenate(([0.0], times)),
                           np.concatenate(([0.0, 0.0], np.repeat(s_end, 2))), period, "feed")
    law.info["cycle_time_s"] = law.duration
    return law
