"""The parsed program: one row a move, as numpy arrays (:class:`Program`) and its constants."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Program", "RAPID", "LINE", "CW", "CCW", "DWELL", "KIND_NAMES", "AXES", "ROTARY",
           "FEED_PER_MINUTE", "INVERSE_TIME", "PLANE_AXES", "PAUSE_CODES"]

RAPID, LINE, CW, CCW, DWELL = 0, 1, 2, 3, 4
KIND_NAMES = ("rapid", "line", "cw", "ccw", "dwell")
AXES = ("X", "Y", "Z", "A", "B", "C")
ROTARY = np.array([False, False, False, True, True, True])
FEED_PER_MINUTE, INVERSE_TIME = 0, 1
#: plane index -> (first in-plane axis, second in-plane axis, normal axis); G17, G18, G19
PLANE_AXES = ((0, 1, 2), (2, 0, 1), (1, 2, 0))
_PLANE_NAMES = ("XY (G17)", "XZ (G18)", "YZ (G19)")
_PLANE_OFFSETS = ("IJ", "KI", "JK")  # offset letters of the first and second in-plane axes
#: M codes that pause the program (LinuxCNC: M0 program stop, M1 optional stop, M60 pallet stop)
PAUSE_CODES = (0, 1, 60)


@dataclass(frozen=True, eq=False)
class Program:
    """A parsed program: one row a move, in internal units (mm, rad, s).

    Attributes
    ----------
    kind : ndarray of int8, shape (n,)
        ``RAPID`` (G0), ``LINE`` (G1), ``CW`` (G2), ``CCW`` (G3) or ``DWELL`` (G4).
    start, end : ndarray, shape (n, 6)
        X Y Z in mm and A B C in rad at the start and end of the move, in the program
        (workpiece) frame.
    feed : ndarray, shape (n,)
        Programmed speed under G94: tool-tip speed in mm/s for moves with X, Y or Z motion, and
        the rotary speed in rad/s (F in deg/min) for moves where only A, B, C turn. NaN for
        rapids, dwells and G93 moves.
    duration : ndarray, shape (n,)
        Move time in s: 60/F for G93 (inverse-time) moves, the P time for dwells, NaN otherwise.
    feed_mode : ndarray of int8
        ``FEED_PER_MINUTE`` (G94) or ``INVERSE_TIME`` (G93).
    center : ndarray, shape (n, 3)
        Absolute arc centre (XYZ, mm; the normal coordinate is the start's), NaN if not an arc.
    turns : ndarray of int16
        Number of turns of an arc (P, default 1); 0 for other moves.
    plane : ndarray of int8
        0 XY (G17), 1 XZ (G18), 2 YZ (G19): see ``PLANE_AXES``.
    line : ndarray of int32
        1-based source line of the move.
    exact_stop : ndarray of bool
        True where the program asks to stop at the end of the move (G61, G61.1, dwell).
    blend_tol, blend_q : ndarray
        G64 P and Q of the move in mm, NaN where no tolerance is set.
    pause : ndarray of int16
        The M code of a pause after the move (0: M0 program stop, 1: M1 optional stop, 60: M60
        pallet change stop), -1 where the program goes straight on. A move followed by a pause
        is also an ``exact_stop``; the machine waits there for cycle start, and the time law
        restarts from rest. A pause before the first move has no move to attach to and is only
        noted.
    notes : tuple of str
        Ignored words and conventions applied, each listed once.
    source : str or None
        File name (None for program text); ``sha256`` the digest of its bytes.
    """

    kind: np.ndarray
    start: np.ndarray
    end: np.ndarray
    feed: np.ndarray
    duration: np.ndarray
    feed_mode: np.ndarray
    center: np.ndarray
    turns: np.ndarray
    plane: np.ndarray
    line: np.ndarray
    exact_stop: np.ndarray
    blend_tol: np.ndarray
    blend_q: np.ndarray
    pause: np.ndarray
    notes: tuple[str, ...] = ()
    source: str | None = None
    sha256: str = ""
    lines: int = 0
    metadata: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.kind.shape[0])

    def __repr__(self) -> str:
        counts = ", ".join(f"{np.count_nonzero(self.kind == k)} {n}"
                           for k, n in enumerate(KIND_NAMES) if np.any(self.kind == k))
        return f"Program({self.source or '<text>'}: {len(self)} moves: {counts})"

    @property
    def uses_axes(self) -> tuple[str, ...]:
        """Program axes that move somewhere in the program."""
        moved = np.any(self.start != self.end, axis=0) if len(self) else np.zeros(6, bool)
        return tuple(a for a, m in zip(AXES, moved) if m)

