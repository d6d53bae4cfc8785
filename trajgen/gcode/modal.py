"""Modal state carried between chunks of lines, and the forward fills that carry it in a chunk."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .codes import G


@dataclass
class _ModalState:
    """What one chunk of lines hands to the next: the modal state at its last line."""

    motion: int = -1        # the G code (x10) of each modal group; -1 no motion mode
    plane: int = G.PLANE_XY
    dist: int = G.ABSOLUTE
    arcdist: int = G.ARC_INCREMENTAL
    fmode: int = G.UNITS_PER_MINUTE
    units: int = G.MM
    path_control: int = G.BLEND
    tol: float = np.nan
    tq: float = np.nan
    f_lin: float = 0.0
    f_raw: float = 0.0
    wcs: int | None = None
    units_given: bool = False
    xyz_given: bool = False
    position: np.ndarray = field(default_factory=lambda: np.zeros(6))
    first_position: np.ndarray = field(default_factory=lambda: np.zeros(6))
    seen: np.ndarray = field(default_factory=lambda: np.zeros(6, dtype=bool))


def _chunks(data: bytes, size: int):
    """Pieces of ``data`` of about ``size`` bytes that end at line ends (the newline between two
    pieces belongs to neither)."""
    start = 0
    n = len(data)
    while True:
        stop = n if n - start <= size else data.find(b"\n", start + size)
        if stop < 0:
            stop = n
        yield data[start:stop]
        if stop >= n:
            return
        start = stop + 1


def _ffill(values: np.ndarray, mask: np.ndarray, initial):
    """Carry ``values`` forward from the positions where ``mask`` is True."""
    idx = np.flatnonzero(mask)
    if 2 * idx.size < mask.size:  # sparse (most modal groups): runs of repeats are cheaper
        out = np.empty(mask.size, dtype=np.result_type(values, initial))
        first = idx[0] if idx.size else mask.size
        out[:first] = initial
        out[first:] = np.repeat(values[idx], np.diff(idx, append=mask.size))
        return out
    j = _last_index(mask)
    out = values[np.maximum(j, 0)]
    return np.where(j >= 0, out, initial)


def _last_index(mask: np.ndarray) -> np.ndarray:
    """For each position, the index of the last True at or before it (-1 if none)."""
    idx = np.where(mask, np.arange(len(mask)), -1)
    return np.maximum.accumulate(idx) if len(idx) else idx

