"""Where a time law must come to rest: the path cut into spans at exact stops.

A span is a run of segments that the path speed may cross without stopping. It ends at every
exact stop of the path (program end, dwell, G61, direction reversal, the edges of rapids) and,
where corners are not blended, at every tangent discontinuity: there the speed must reach zero
(an instantaneous change of direction at speed would need infinite acceleration). Rapids are
spans of their own (moved by Ruckig).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..path import SEG_BLEND, SEG_RAPID, Path

__all__ = ["Span", "split_spans", "CORNER_DEG"]

#: tangent changes above this are corners (below it: rounding of tangent-continuous joins)
CORNER_DEG = 1e-6


@dataclass(frozen=True)
class Span:
    """Segments ``first .. last`` (inclusive) between two stops, s from ``s0`` to ``s1``."""

    first: int
    last: int
    s0: float
    s1: float
    rapid: bool

    @property
    def length(self) -> float:
        return self.s1 - self.s0


def split_spans(path: Path) -> list[Span]:
    """The spans of ``path``; see the module docstring."""
    m = len(path)
    if m == 0:
        return []
    stop = path.stop_after.copy()
    corner = (path.corner_deg > CORNER_DEG) & (path.kind != SEG_BLEND)
    corner[:-1] &= path.kind[1:] != SEG_BLEND
    stop |= corner
    stop[:-1] |= (path.kind[:-1] == SEG_RAPID) | (path.kind[1:] == SEG_RAPID)
    stop[-1] = True
    ends = np.flatnonzero(stop)
    starts = np.concatenate(([0], ends[:-1] + 1))
    return [Span(int(a), int(b), float(path.s0[a]), float(path.s0[b] + path.length[b]),
                 bool(path.kind[a] == SEG_RAPID)) for a, b in zip(starts, ends)]
