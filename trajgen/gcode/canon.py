"""Sequential interpreter for the constructs whose state only a line-by-line reading carries.

Work offsets (G54-G59.3, G10 L2 / L20 with the XY rotation R), G92 / G92.1 / G92.2 / G92.3,
G52, machine-coordinate moves (G53), the returns G28 / G30 (and G28.1 / G30.1), tool length
offsets (G43 / G43.1 / G43.2 / G49 with T, M6, M61 and G10 L1 / L10 / L11), the canned
cycles G73, G74, G81-G89 (G80, G98 / G99, L repeats, incremental mode, every plane), polar
coordinates (@ ^), splines (G5, G5.1, G5.2 / G5.3), cutter radius compensation (G40-G42.1,
:mod:`trajgen.gcode.cutter`) and straight probes (G38.2-G38.5, offline as LinuxCNC's standalone
interpreter runs them: :meth:`_Canon.probe`) follow LinuxCNC's interpreter (``rs274ngc``:
``interp_convert.cc``, ``interp_cycles.cc``; LinuxCNC documentation "G Codes" and "Coordinate
Systems"), checked against LinuxCNC 2.9's ``rs274`` (tests/test_rs274_diff.py,
tests/test_rs274_probe.py).

A program that uses any of them is *lowered* here to plain G-code: every move becomes an
absolute ``G0``/``G1``/``G2``/``G3`` line in the program's units, every canned cycle its
moves, and the offsets disappear into the coordinates. The vectorised passes of
:mod:`trajgen.gcode.parser` then read the lowered lines (checks, feeds, arcs) exactly as they
read any program; ``line_map`` keeps each lowered line's source line. Runs of plain lines in a
translated frame or in inch are copied as written and their words moved into the start frame
by those passes (:class:`Shifts`), with the same arithmetic as here.

The frame of the lowered coordinates (so of ``Program.start``/``end``): the tool tip in the work
coordinate system in effect when the program starts (G54 unless the parameter file selects
another). While no offset changes this is what LinuxCNC's canonical calls print; when a program
changes offsets (G92, G10, G5x), rs274's canonical coordinates jump while the machine does not
move, and the lowered coordinates stay continuous: they are the machine position expressed in the
starting frame. Tool length offsets follow LinuxCNC (the canonical tool-tip coordinates).
"""

from __future__ import annotations

import math
import re

import numpy as np

from ..errors import GCodeError
from .codes import SEQUENTIAL, G, g_name
from .cutter import Segment, corner, offset
from .lexer import format_number, lex_line
from .setup import (
    ACTIVE_SYSTEM, G28_HOME, G30_HOME, G5X_BASE, G92_BASE, MachineSetup, Tool,
)

__all__ = ["lower", "lower_stream", "Shifts", "CANON_G", "CANON_G_SETUP", "CANON_M_SETUP"]

AXES = "XYZABC"
_ROTARY = (False, False, False, True, True, True)
# plane code -> (first in-plane axis, second, normal axis) as indices into AXES; LinuxCNC's
# canned cycles name them aa, bb, cc (G17: X Y Z, G18: Z X Y, G19: Y Z X)
_PLANE = {G.PLANE_XY: (0, 1, 2), G.PLANE_XZ: (2, 0, 1), G.PLANE_YZ: (1, 2, 0)}
_PLANE_OFFSET_LETTERS = {G.PLANE_XY: "IJ", G.PLANE_XZ: "IK", G.PLANE_YZ: "JK"}
_PLANE_NAME = {G.PLANE_XY: "XY", G.PLANE_XZ: "XZ", G.PLANE_YZ: "YZ"}

_CYCLES = {G.PECK_CHIP_BREAK, G.TAP_LEFT, G.DRILL, G.DRILL_DWELL, G.PECK, G.TAP, G.BORE,
           G.BORE_SPINDLE_STOP, G.BACK_BORE, G.BORE_MANUAL, G.BORE_DWELL}
_SPLINES = {G.CUBIC_SPLINE, G.QUADRATIC_SPLINE, G.NURBS, G.NURBS_END}
_PROBES = {G.PROBE, G.PROBE_NO_ERROR, G.PROBE_AWAY, G.PROBE_AWAY_NO_ERROR}
#: where LinuxCNC's standalone interpreter leaves the tool after a probe move: this far back
#: from the probe point toward the start, mm (0.254 mm in mm programs, 0.01 in in inch ones)
PROBE_BACKOFF_MM = 0.254
PROBE_NOTE = ("G38.2-G38.5 probing offline, as LinuxCNC's standalone interpreter (rs274) runs "
              "it: each probe move feeds to its target and is taken to trip there (#5061-#5069 "
              "the target, #5070 0), then backs off 0.254 mm (0.01 in) toward its start")
#: largest distance between a spline (G5, G5.1, G5.2) and the chords that replace it, mm
SPLINE_TOL_MM = 1e-3
_MOTION = {G.RAPID, G.LINE, G.ARC_CW, G.ARC_CCW, G.CYCLE_OFF} | _CYCLES | _SPLINES | _PROBES
_AXIS_USERS = {G.SET_OFFSETS: "G10", G.HOME: "G28", G.HOME_2: "G30", G.LOCAL_OFFSET: "G52",
               G.AXIS_OFFSET: "G92"}
_PASS_G = {G.PLANE_XY, G.PLANE_XZ, G.PLANE_YZ, G.INCH, G.MM, G.INVERSE_TIME, G.UNITS_PER_MINUTE,
           G.EXACT_STOP, G.EXACT_PATH, G.BLEND, G.SURFACE_SPEED, G.SPINDLE_RPM,
           G.EXACT_STOP_BLOCK}
_COMP = {G.CUTTER_COMP_OFF: 0, G.CUTTER_COMP_LEFT: 1, G.CUTTER_COMP_RIGHT: -1,
         G.CUTTER_COMP_LEFT_DYNAMIC: 1, G.CUTTER_COMP_RIGHT_DYNAMIC: -1}
_STOPS = {0, 1, 2, 30, 60}  # M codes
_WORK_SYSTEMS = {G.G54: 1, G.G55: 2, G.G56: 3, G.G57: 4, G.G58: 5, G.G59: 6, G.G59_1: 7,
                 G.G59_2: 8, G.G59_3: 9}
# codes the interpreter reads besides motion, the passed-through ones and the axis users
_OTHER_G = {G.DWELL, G.SET_HOME, G.SET_HOME_2, G.MACHINE_COORDINATES, G.TOOL_LENGTH,
            G.TOOL_LENGTH_DYNAMIC, G.TOOL_LENGTH_ADD, G.TOOL_LENGTH_OFF, G.ABSOLUTE,
            G.INCREMENTAL, G.ARC_ABSOLUTE, G.ARC_INCREMENTAL, G.RETRACT_INITIAL, G.RETRACT_R,
            G.AXIS_OFFSET_RESET, G.AXIS_OFFSET_CLEAR, G.AXIS_OFFSET_RESTORE}
_LETTERS = "XYZABCFSTHDPQRLIJKN@^"
POLAR_WORDS = "@^"  # LinuxCNC's polar coordinates: @ radius, ^ angle in degrees (XY plane)

# What makes a program need this interpreter: G codes (x10) always, and with a parameter file or
# a tool table also G43, G54 and tool changes (without them these change nothing: a CAM habit)
CANON_G = SEQUENTIAL
CANON_G_SETUP = (G.TOOL_LENGTH, G.G54)
CANON_M_SETUP = (6, 61)


def lower(lines: list[str], setup: MachineSetup, notes: dict) -> tuple[str, list[int],
                                                                      "Shifts | None"]:
    """Lower the source ``lines`` to plain G-code.

    Returns ``(lowered text, source line of each of its lines, shifts)``: ``shifts`` (None
    when there are none) are the ranges of lowered lines copied from the source whose axis
    words the vectorised passes still move into the start frame (:class:`Shifts`).

    Raises
    ------
    GCodeError
        A construct used wrongly, with LinuxCNC's message (its line and the column of its word).
    """
    return _Canon(setup, notes).run(lines)


def lower_stream(setup: MachineSetup, notes: dict) -> "_Stream":
    """A lowering fed the lines as the NGC layer yields them (``add(line)``, then ``finish()``:
    what :func:`lower` returns), which reads the machine parameters (``parameter(n)``) the lines
    so far leave."""
    return _Stream(_Canon(setup, notes))


class _Stream:
    """Lines added are lowered when a machine parameter is read (then the state is that of the
    lines so far) and at the end: in batches, with the runs of :meth:`_Canon.feed`, so a
    program that reads one parameter keeps the speed of :func:`lower`."""

    def __init__(self, canon: "_Canon"):
        self.canon = canon
        self.pending: list[str] = []
        self.first = 1  # the program line of pending[0]

    def add(self, line: str):
        self.pending.append(line)

    def flush(self):
        if self.pending:
            lines, self.pending = self.pending, []
            self.canon.lower_lines(lines, self.first)
            self.first += len(lines)

    def parameter(self, n: int) -> float | None:
        """:meth:`_Canon.parameter` after the lines added so far."""
        self.flush()
        return self.canon.parameter(n)

    def finish(self):
        self.flush()
        return self.canon.finish()


def _number(v: float) -> str:
    """``v`` as the shortest text that reads back to it, never with an exponent."""
    text = repr(v)
    return text if "e" not in text and "n" not in text else format_number(v)


# a line of plain words only (no comment, expression, framing or block delete): read by regex
_PLAIN_LINE = re.compile(r"(?:[ \t]*[A-Za-z@^][ \t]*[+-]?(?:\d+\.?\d*|\.\d+))*[ \t]*")
_PLAIN_WORD = re.compile(r"([A-Za-z@^])[ \t]*([+-]?(?:\d+\.?\d*|\.\d+))")


def _words(raw: str, line: int) -> list[tuple[str, float, int]]:
    """The words of a source line: by regex when it is plain, else by the exact lexer."""
    if _PLAIN_LINE.fullmatch(raw) and raw[:1] not in ("O", "o"):
        return [(m.group(1).upper(), float(m.group(2)), m.start() + 1)
                for m in _PLAIN_WORD.finditer(raw)]
    return lex_line(raw, line)


# a straight move of plain words: an optional N, an optional G0 / G1, then axis and F words only.
# Such a line needs none of the interpreter's checks (it has no word that a check is about), so
# _Canon.fast_line moves it without building a _Block (the bulk of a program that uses offsets)
_SIMPLE_MOVE = re.compile(
    r"[ \t]*(?:[Nn][ \t]*\d+[ \t]*)?(?:[Gg][ \t]*0*([01])(?![\d.])[ \t]*)?"
    r"((?:[XYZABCFxyzabcf][ \t]*[+-]?(?:\d+\.?\d*|\.\d+)[ \t]*)+)(?:\([^()]*\)[ \t]*|;.*)?")
_AXIS_INDEX = {a: k for k, a in enumerate(AXES)}
# the lines verbatim_run lowers as a whole, in the upper-cased text (possessive quantifiers:
# no backtracking): a G0 / G1 line whose G code comes before its first axis word, or a line of
# axis, F, S and spindle / coolant M words (M3-M5, M7-M9) without a G code, each with an
# optional N before and a comment after; blank and comment-only lines
_NUM = r"[ \t]*+[+-]?+(?:\d++\.?+\d*+|\.\d++)[ \t]*+"
_RUN_M = r"M[ \t]*+0*+[345789](?![\d.])[ \t]*+"
_RUN_ANY = rf"(?:[XYZABCFS]{_NUM}|{_RUN_M})"
_RUN_LINE = (r"[ \t]*+(?:(?:N[ \t]*+\d++[ \t]*+)?+(?:G[ \t]*+0*[01](?![\d.])[ \t]*+"
             rf"(?:[FS]{_NUM}|{_RUN_M})*+[XYZABC]{_NUM}{_RUN_ANY}*+|{_RUN_ANY}++))?+")
_RUN_END = r"(?:\([^()\n]*+\)[ \t]*+|;[^\n]*+)?+\n"


def _arc_line(centre: str) -> str:
    """A G2 / G3 line of the plane whose centre words are ``centre`` (I J, I K or J K) or R,
    not both, no P; the next line starts with a G0-G3 word (a line without a G code after it
    would be an arc too: block() reads those)."""
    return (rf"[ \t]*+(?:N[ \t]*+\d++[ \t]*+)?+G[ \t]*+0*[23](?![\d.])[ \t]*+(?:{_RUN_ANY}*+"
            rf"[{centre}]{_NUM}(?:{_RUN_ANY}|[{centre}]{_NUM})*+|{_RUN_ANY}*+R{_NUM}{_RUN_ANY}*+)"
            rf"{_RUN_END}(?=[ \t]*+(?:N[ \t]*+\d++[ \t]*+)?+G[ \t]*+0*[0-3](?![\d.]))")


# the runs of lines verbatim_run takes, by plane (None: absolute arc centres, G90.1: no arcs)
_VERBATIM_RUN = {None: re.compile(rf"(?:{_RUN_LINE}{_RUN_END})++")}
for _plane, _centre in _PLANE_OFFSET_LETTERS.items():
    _VERBATIM_RUN[_plane] = re.compile(
        rf"(?:{_RUN_LINE}{_RUN_END}|{_arc_line(_centre)})++")
_COMMENT = re.compile(r"\([^()\n]*\)|;[^\n]*")
# a letter twice on one line of an upper-case run without comments: block() keeps the
# state of before the line (S carries none; M may repeat: M3 M8)
_REPEATED = {a: re.compile(f"{a}[^\\n{a}]*+{a}") for a in "XYZABCFIJKR"}
_RUN_NUMBER = re.compile(r"[ \t]*([+-]?(?:\d+\.?\d*|\.\d+))")
_SPINDLE_WORD = re.compile(r"M[ \t]*0*([345])(?![\d.])")
_MOTION_WORD = re.compile(r"G[ \t]*0*([0-3])(?![\d.])")


def _rot(x: float, y: float, deg: float) -> tuple[float, float]:
    if deg == 0.0:
        return x, y
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return c * x - s * y, s * x + c * y


class Shifts:
    """Ranges of lowered lines copied from the source whose axis words are not yet in the
    start frame: the vectorised passes move them (:meth:`apply`) instead of the interpreter
    rewriting their text.

    Lines ``start[i] <= line < stop[i]`` (0-based, of the lowered text) hold the axis words of
    a frame without XY rotation that differs from the start's by the translation
    ``offset[i]`` (mm / deg an axis) and the units ``scale[i]`` (25.4: inch). A word ``v`` of
    axis ``k`` where ``moved[i, k]`` becomes ``(v * s + offset[i, k]) / s`` (``s`` the scale
    for X Y Z, 1 for A B C): :meth:`_Canon.word`, :meth:`_Canon.to_out` and
    :meth:`_Canon.value` in the same order of operations, so the same bits as the lowered text
    that :meth:`_Canon.block` writes for the line (tests/test_gcode_interp_speed.py).
    """

    def __init__(self, start, stop, offset, scale, moved):
        self.start, self.stop = start, stop
        self.offset, self.scale, self.moved = offset, scale, moved

    @classmethod
    def of(cls, runs: list[tuple], first: int = 0) -> "Shifts | None":
        """From ``(first lowered line, count, offset, scale, moved)`` tuples, the lines
        counted from ``first``; None without runs."""
        if not runs:
            return None
        start = np.array([r[0] for r in runs], dtype=np.int64) + first
        stop = start + np.array([r[1] for r in runs], dtype=np.int64)
        return cls(start, stop, np.array([r[2] for r in runs], dtype=np.float64),
                   np.array([r[3] for r in runs], dtype=np.float64),
                   np.array([r[4] for r in runs], dtype=bool))

    def apply(self, first_line: int, n_lines: int, present: dict, values: dict) -> None:
        """Move, in place, the axis words of lines ``first_line`` to ``first_line + n_lines``
        (a chunk of the lowered text); ``present`` and ``values``: per axis letter, whether
        each line of the chunk has the word and its value (program units, degrees)."""
        i0 = int(np.searchsorted(self.stop, first_line, side="right"))
        i1 = int(np.searchsorted(self.start, first_line + n_lines, side="left"))
        if i0 >= i1:
            return
        run = np.full(n_lines, -1, dtype=np.intp)  # the range of each line of the chunk
        for i in range(i0, i1):
            run[max(self.start[i] - first_line, 0):self.stop[i] - first_line] = i
        for k, letter in enumerate(AXES):
            if letter not in present:
                continue
            at = np.flatnonzero(present[letter] & (run >= 0))
            r = run[at]
            keep = self.moved[r, k]
            at, r = at[keep], r[keep]
            if not at.size:
                continue
            v = values[letter]
            if _ROTARY[k]:
                v[at] = v[at] + self.offset[r, k]
            else:
                s = self.scale[r]
                v[at] = (v[at] * s + self.offset[r, k]) / s


class _Block:
    """The words of one line: G and M codes (x10 / int) and single letters (raw values)."""

    def __init__(self, words, line):
        self.line = line
        self.g: list[tuple[int, int]] = []   # (code*10, column)
        self.m: list[tuple[int, int]] = []
        self.w: dict[str, float] = {}
        self.col: dict[str, int] = {}
        self.repeated = False
        for letter, value, col in words:
            if letter == "G":
                self.g.append((int(round(value * 10)), col))
            elif letter == "M":
                self.m.append((int(round(value)), col))
            else:
                if letter in self.w:
                    self.repeated = True
                self.w[letter] = value
                self.col[letter] = col

    def codes(self):
        return {c for c, _ in self.g}

    def mcodes(self):
        return {c for c, _ in self.m}

    def fail(self, msg: str, letter: str | None = None, code: int | None = None) -> GCodeError:
        col = 1
        if letter is not None and letter in self.col:
            col = self.col[letter]
        elif code is not None:
            col = next((c for g, c in self.g if g == code), 1)
        elif self.g:
            col = self.g[0][1]
        return GCodeError(self.line, col, msg)


class _Canon:
    def __init__(self, setup: MachineSetup, notes: dict):
        self.s = MachineSetup(dict(setup.params), dict(setup.tools), list(setup.sources))
        self.notes = notes
        p = setup.param
        self.system = int(p(ACTIVE_SYSTEM)) if 1 <= p(ACTIVE_SYSTEM) <= 9 else 1
        self.g5x = {n: setup.axes(G5X_BASE + 20 * (n - 1)) for n in range(1, 10)}
        self.rotation = {n: p(G5X_BASE + 20 * (n - 1) + 9) for n in range(1, 10)}
        self.g92 = setup.axes(G92_BASE)
        self.g92_params = list(self.g92)
        self.home = {G.HOME: setup.axes(G28_HOME), G.HOME_2: setup.axes(G30_HOME)}
        self.frame0 = (list(self.g5x[self.system]), self.rotation[self.system], list(self.g92))
        self.pos = [0.0] * 6          # program coordinates, mm / deg
        self.last_out: list[float | None] = [None] * 6
        self.scale = 1.0
        self.incremental = False
        self.arc_absolute = False
        self.plane = G.PLANE_XY
        self.motion: int | None = None
        self.retract_r = True         # G99 (LinuxCNC starts in G99)
        self.inverse_time = False
        self.feed = 0.0
        self.spindle = 0              # 1 cw, -1 ccw, 0 stopped
        self.tool_offset = [0.0] * 6
        self.prepared = 0
        self.current_tool = 0
        self.cycle_il: float | None = None
        self.cycle = {"R": 0.0, "Z": 0.0, "P": -1.0, "Q": -1.0, "I": 0.0, "J": 0.0, "K": 0.0}
        self.out: list[str] = []
        self.map: list[int] = []
        self.ended = False
        self.nurbs: list | None = None
        self.comp_side = 0            # cutter radius compensation: +1 G41 left, -1 G42 right
        self.comp_r = 0.0
        self.comp_entry = self.comp_exit = False
        self.comp_buf: dict | None = None   # the last compensated move, until the next is known
        self.comp_last: Segment | None = None
        self.comp_queue: list[tuple[str, int]] = []
        self.tool: list[float] = [0.0] * 6  # where the tool is while compensating
        self._flushing = False
        self.last_spline_pq: tuple[float, float] | None = None
        self.prev_motion: int | None = None
        self.verbatim: str | bool = False  # see fast_line and verbatim_run
        self.moves = 0                # moves written by move()
        self.shifts: list[tuple] = []  # runs copied in a moved frame: see shift_run
        self.probed: list[float] | None = None  # the last probe's target (program units)
        self._out_frame: tuple | None = None  # (in the start frame, translation): to_out

    # ------------------------------------------------------------------ frames
    def machine(self, p) -> list[float]:
        """Machine position (without the tool offset) of program point ``p``."""
        off = self.g5x[self.system]
        x, y = _rot(p[0] + self.g92[0], p[1] + self.g92[1], self.rotation[self.system])
        return [x + off[0], y + off[1]] + [p[k] + self.g92[k] + off[k] for k in range(2, 6)]

    def program(self, m) -> list[float]:
        """Program coordinates (current system) of machine position ``m``."""
        off = self.g5x[self.system]
        x, y = _rot(m[0] - off[0], m[1] - off[1], -self.rotation[self.system])
        return [x - self.g92[0], y - self.g92[1]] + [m[k] - off[k] - self.g92[k]
                                                   for k in range(2, 6)]

    def to_out(self, p) -> list[float]:
        """Program point ``p`` in the frame of the program's start (see the module docstring)."""
        frame = self._out_frame
        if frame is None:  # the frame changed since the last call (see frame_changed)
            frame = self._out_frame = (self.in_start_frame(), self.translation())
        if frame[0]:
            return list(p)  # the frame of the start (the common case): nothing to transform
        d = frame[1]
        if d is not None:  # no XY rotation: one addition an axis (what shift_run computes)
            return [v + e for v, e in zip(p, d)]
        off0, rot0, g920 = self.frame0
        m = self.machine(p)
        x, y = _rot(m[0] - off0[0], m[1] - off0[1], -rot0)
        return [x - g920[0], y - g920[1]] + [m[k] - off0[k] - g920[k] for k in range(2, 6)]

    def translation(self) -> list[float] | None:
        """Per-axis shift from the current frame to the start frame; None with an XY rotation.

        ``((g92 + g5x) - g5x0) - g920`` an axis: :meth:`to_out` adds it to a program point (an
        exact zero leaves the coordinate as it is, ``v + 0.0 == v``, so a frame whose offsets
        cancel, a G92 that undoes a G5x shift, lowers by copy: :meth:`verbatim_mode`).
        """
        if self.rotation[self.system] != 0.0 or self.frame0[1] != 0.0:
            return None
        off0, _, g920 = self.frame0
        off = self.g5x[self.system]
        return [((self.g92[k] + off[k]) - off0[k]) - g920[k] for k in range(6)]

    def changing_frame(self, change):
        """Apply ``change`` (a function) to the offsets keeping the machine position."""
        m = self.machine(self.pos)
        change()
        self.frame_changed()
        self.pos = self.program(m)

    def frame_changed(self):
        """Forget the frame :meth:`to_out` keeps (called before every :meth:`block` line and
        after every change of offsets: runs and fast lines change none)."""
        self._out_frame = None

    # ------------------------------------------------------------------ output
    def value(self, k: int, v: float) -> str:
        return AXES[k] + _number(v if _ROTARY[k] else v / self.scale)

    def emit(self, text: str):
        if self.comp_buf is not None and not self._flushing:
            self.comp_queue.append((text, self.line))  # after the held compensated move
            return
        self.out.append(text)
        self.map.append(self.line)

    def move(self, code: int, target, words: str = "", given=(), arc: str = ""):
        """Emit a move to program point ``target`` (G code ``code`` x10)."""
        out = self.to_out(target)
        here = self.pos_out()
        axes = [k for k in range(6) if k in given or out[k] != (
            here[k] if self.last_out[k] is None else self.last_out[k])]
        self.pos = list(target)
        if not axes and not arc:
            if words:
                self.emit(words)
            return
        text = g_name(code) + "".join(self.value(k, out[k]) for k in axes)
        self.moves += 1
        self.emit(text + arc + words)
        for k in axes:
            self.last_out[k] = out[k]

    def pos_out(self):
        return self.to_out(self.pos)

    # ------------------------------------------------------------------ main loop
    def run(self, lines):
        """Lower all ``lines``; returns what :func:`lower` returns."""
        self.lower_lines(lines, 1)
        return self.finish()

    def lower_lines(self, lines, first: int):
        """Lower ``lines``, the lines ``first``, ``first + 1``, ... (1-based) of the program, with
        the runs where they apply (:meth:`verbatim_run`), else line by line (:meth:`step`)."""
        text = "\n".join(lines) + "\n"
        if text.isascii():
            upper = text.upper()  # what verbatim_run reads (the offsets are those of text)
        else:  # a non-ASCII line may change its length in upper case: it takes block()
            upper = "\n".join(ln.upper() if ln.isascii() else "\0" * len(ln)
                               for ln in lines) + "\n"
        at = 0        # offset of line n in text
        n = 0
        while n < len(lines):
            raw = lines[n]
            if self.verbatim and not self.ended:
                count, at, lowered = self.verbatim_run(upper, at)
                if count:
                    self.out.append(lowered)  # its count lines
                    self.map.extend(range(first + n, first + n + count))
                    n += count
                    continue
            at += len(raw) + 1
            n += 1
            self.step(raw, first + n - 1)

    def step(self, raw: str, n: int):
        """Lower one line, ``raw``, line ``n`` (1-based) of the lines being lowered.

        :meth:`lower_lines` calls it for the lines its runs do not take.
        """
        self.line = n
        if self.ended:
            self.emit(raw)
            return
        if self.fast_line(raw):
            return
        words = _words(raw, n)
        if not words:
            self.emit(raw)
            return
        block = _Block(words, n)
        unsupported = [c for c in block.codes() if c not in _MOTION | _PASS_G | set(
            _AXIS_USERS) | _OTHER_G | set(_COMP) and c not in _WORK_SYSTEMS]
        foreign = set(block.w) - set(_LETTERS)
        if block.repeated or unsupported or foreign:
            self.emit(raw)  # the vectorised passes report it in their words
            self.verbatim = False
            return
        self.block(block)

    def finish(self):
        """The lowered text, the line of each of its lines and the shifts (see :func:`lower`)."""
        self.comp_flush()
        self.out.insert(0, "G90 G91.1")
        self.map.insert(0, 1)
        return "\n".join(self.out), self.map, Shifts.of(self.shifts, first=1)

    def parameter(self, n: int) -> float | None:
        """The value of machine parameter ``#n`` after the lines lowered so far, as LinuxCNC's
        interpreter holds it (LinuxCNC documentation, "Parameters"; None: not one trajgen knows).

        Lengths are in the program's units: offsets and home positions are in the machine's
        units in LinuxCNC, taken here to be the program's (rs274's standalone machine is in
        inch, a milling machine usually in the units of its programs). The current position
        ``#5420``-``#5425`` is the tool tip in the current coordinate system; the probe results
        ``#5061``-``#5066`` the last probe's target in the system it ran in, ``#5070`` 0
        (:meth:`probe`); G92 ``#5210``-``#5216``, the coordinate system ``#5220``, work offsets
        ``#5221``-``#5390`` (each system's X Y Z A B C and its rotation R), G28 / G30 homes
        ``#5161``-``#5166`` / ``#5181``-``#5186`` (machine coordinates), the tool ``#5400``.
        """
        def units(values, k):
            return values[k] if _ROTARY[k] else values[k] / self.scale

        if 5420 <= n <= 5425:
            return units(self.pos, n - 5420)
        if 5061 <= n <= 5066:
            return None if self.probed is None else self.probed[n - 5061]
        if n == 5070:
            return None if self.probed is None else 0.0
        if n == 5210:
            return 1.0 if any(self.g92) else 0.0
        if 5211 <= n <= 5216:
            return units(self.g92, n - 5211)
        if n == 5220:
            return float(self.system)
        if 5221 <= n <= 5390:
            system, slot = divmod(n - 5221, 20)
            if slot < 6:
                return units(self.g5x[system + 1], slot)
            return self.rotation[system + 1] if slot == 9 else None
        for base, code in ((5161, G.HOME), (5181, G.HOME_2)):
            if base <= n <= base + 5:
                return units(self.home[code], n - base)
        if n == 5400:
            return float(self.current_tool)
        return None

    def verbatim_run(self, upper: str, at: int) -> tuple[int, int, str]:
        """Take the lines of ``upper`` (the program upper-cased) from offset ``at`` as a whole.

        While :attr:`verbatim` holds (see :meth:`fast_line`), a run of lines of
        ``_VERBATIM_RUN`` (G0 / G1 moves, lines of axis, F, S and M3-M5 / M7-M9 words, blank
        and comment-only lines; with incremental arc centres, G2 / G3 lines of the plane's
        centre words or R followed by a line with a G code; a comment is dropped, as
        :meth:`block` drops it and the vectorised passes ignore it) is lowered at once: copied
        as it is, in the frame of the start or one that differs from it by no translation, mm
        (``"copy"``), or in any frame without XY rotation (``"shift"``) with its range recorded
        for the vectorised passes to move its axis words into the start frame by the same
        arithmetic as :meth:`to_out` (:meth:`shift_run`; a translation leaves centre offsets
        and radii as written, as :meth:`arc` writes them). Only the state after its last line is
        read, by ``rfind`` and regular expressions over the run. Returns ``(number of lines,
        offset after, the lowered lines as one text without the last newline)``.
        """
        match = _VERBATIM_RUN[None if self.arc_absolute else self.plane].match(upper, at)
        if match is None:
            return 0, at, ""
        run = match.group()
        end = match.end()
        if "(" in run or ";" in run:
            run = _COMMENT.sub("", run)  # as block() writes the lowered line
        first = min((m.start() for a, pattern in _REPEATED.items() if a in run
                     and (m := pattern.search(run)) is not None), default=None)
        if first is not None:  # up to the line with a repeated word (block() emits it)
            run = run[:run.rfind("\n", 0, first) + 1]
            end = at
            for _ in range(run.count("\n")):
                end = upper.index("\n", end) + 1
        count = run.count("\n")
        if not count:
            return 0, at, ""
        # a run follows a move of fast_line (after which comp_exit is False and cycle_il None)
        if self.verbatim == "shift":
            self.shift_run(run, count)
        else:
            self.copy_last(run, AXES)
        i = run.rfind("F")
        if i >= 0:
            self.feed = float(_RUN_NUMBER.match(run, i + 1)[1])
        i = run.rfind("G")
        if i >= 0:
            self.motion = int(_MOTION_WORD.match(run, i)[1]) * 10
        if "M" in run and (spindle := _SPINDLE_WORD.findall(run)):
            self.spindle = {"3": 1, "4": -1, "5": 0}[spindle[-1]]
        if self.motion not in (G.RAPID, G.LINE):
            self.verbatim = False  # after an arc: a line without G code is an arc (block())
        return count, end, run[:-1]

    def shift_run(self, run: str, count: int):
        """Record that the ``count`` lines of ``run`` (upper case), copied as they are, have
        their axis words in the current frame and units; updates the position.

        The vectorised passes move those words into the start frame (:class:`Shifts`) by the
        arithmetic of :meth:`word`, :meth:`to_out` and :meth:`value`, in the same order of
        operations (so to the same bits as the lines :meth:`block` lowers), for frames without
        XY rotation. Axes the frame neither moves nor scales (inch) are not touched.
        """
        scale = [1.0 if _ROTARY[k] else self.scale for k in range(6)]
        d = [0.0] * 6 if self.in_start_frame() else self.translation()
        moved = [d[k] != 0.0 or scale[k] != 1.0 for k in range(6)]
        if any(moved):
            self.shifts.append((len(self.map), count, d, self.scale, moved))
        for axis, letter in enumerate(AXES):
            i = run.rfind(letter)  # the last word of each axis
            if i >= 0:
                p = float(_RUN_NUMBER.match(run, i + 1)[1]) * scale[axis]
                self.pos[axis] = p
                self.last_out[axis] = p + d[axis] if moved[axis] else p

    def copy_last(self, run: str, letters):
        """The position after ``run`` (upper case) on the axes of ``letters``, whose words the
        frame leaves as they are (mm, no translation): the last word of each."""
        for letter in letters:
            i = run.rfind(letter)
            if i >= 0:
                k = _AXIS_INDEX[letter]
                self.pos[k] = self.last_out[k] = float(_RUN_NUMBER.match(run, i + 1)[1])

    def fast_line(self, raw: str) -> bool:
        """Move a straight G0 / G1 line of axis and F words the short way; False: not such a line.

        The same lowered line as :meth:`block` gives (tests/test_gcode_fastpath.py compares both
        paths): :meth:`move`, and after it, while the frame is the start's, the units mm and
        every axis where its last lowered value says, the source line itself.
        """
        match = _SIMPLE_MOVE.fullmatch(raw)
        if match is None or self.comp_side or self.comp_buf is not None or self.incremental:
            return False
        code = self.motion if match.group(1) is None else int(match.group(1)) * 10
        if code not in (G.RAPID, G.LINE):
            return False
        words = _PLAIN_WORD.findall(match.group(2))
        given = {}
        feed = None
        for letter, value in words:
            letter = letter.upper()
            if letter == "F":
                if feed is not None:
                    return False
                feed = float(value)
            elif _AXIS_INDEX[letter] in given:
                return False  # a repeated word: the vectorised passes report it
            else:
                given[_AXIS_INDEX[letter]] = float(value)
        if not given:
            return False
        self.prev_motion = self.motion
        self.motion = code
        if match.group(1) is not None:
            self.cycle_il = None  # as block() on a G0 / G1 word
        self.comp_exit = False
        if feed is not None:
            self.feed = feed
        end = list(self.pos)
        if self.verbatim == "copy":  # stays so until a line of block() runs
            for k, v in given.items():
                end[k] = v
                self.last_out[k] = v
            self.pos = end
            self.out.append(raw[:match.end(2)])  # a comment would not be kept by block()
            self.map.append(self.line)
            return True
        for k, v in given.items():
            end[k] = v if _ROTARY[k] else v * self.scale
        self.move(code, end, "" if feed is None else "F" + format_number(feed), tuple(given))
        # from here the lowered motion mode is this line's (move() wrote its G code)
        self.verbatim = self.verbatim_mode()
        return True

    def verbatim_mode(self) -> str | bool:
        """How :meth:`verbatim_run` may lower the next lines (False: it may not).

        Valid only where the lowered lines so far leave the motion mode at :attr:`motion`.
        """
        if self.comp_side or self.comp_buf is not None or self.incremental or self.ended or \
                self.motion not in (G.RAPID, G.LINE):
            return False
        if not all(v is None or v == o for v, o in zip(self.last_out, self.pos_out())):
            return False  # a lowered line would carry an axis the source line does not give
        if self.in_start_frame():
            d = [0.0]
        elif (d := self.translation()) is None:
            return False
        return "copy" if self.scale == 1.0 and not any(d) else "shift"

    def in_start_frame(self) -> bool:
        off0, rot0, g920 = self.frame0
        return self.g92 == g920 and self.g5x[self.system] == off0 and \
            self.rotation[self.system] == rot0

    def block(self, b: _Block):
        verbatim, moves, motion = self.verbatim, self.moves, self.motion
        self.verbatim = False
        self.frame_changed()
        self.block_body(b)
        if verbatim and self.moves == moves and self.motion == motion:
            # no move and no motion mode written (S, M, T, G17, G43, G92 lines): still valid
            self.verbatim = self.verbatim_mode()

    def block_body(self, b: _Block):
        codes = b.codes()
        w = b.w
        words = []   # words passed through to the lowered line
        # order of execution as LinuxCNC ("Order of Execution" in its G code documentation)
        for c in (G.INVERSE_TIME, G.UNITS_PER_MINUTE):
            if c in codes:
                self.inverse_time = c == G.INVERSE_TIME
                words.append(g_name(c))
                if c == G.UNITS_PER_MINUTE:
                    self.feed = 0.0
        if "F" in w:
            self.feed = w["F"]
            words.append("F" + format_number(w["F"]))
        if "S" in w:
            words.append("S" + format_number(w["S"]))
        if "T" in w:
            self.prepared = int(w["T"])
            words.append("T" + format_number(w["T"]))
        mc = b.mcodes()
        if 6 in mc:
            self.current_tool = self.prepared
        if 61 in mc:
            if "Q" not in w:
                raise b.fail("Q word missing with M61", code=None)
            self.current_tool = int(w["Q"])
        for m, _ in b.m:
            if m == 3:
                self.spindle = 1
            elif m == 4:
                self.spindle = -1
            elif m == 5:
                self.spindle = 0
        words += [f"M{m}" for m, _ in b.m if m not in _STOPS and m != 61]
        if G.DWELL in codes:
            if "P" not in w:
                raise b.fail("Dwell time missing with G4", code=G.DWELL)
            if any(a in w for a in AXES):
                raise b.fail("G4 dwell on a line with axis words: put the dwell on its own line",
                             code=G.DWELL)
            self.emit("G4P" + format_number(w["P"]))
        for c in (G.PLANE_XY, G.PLANE_XZ, G.PLANE_YZ):
            if c in codes:
                if self.comp_side and c != self.plane:
                    raise b.fail("Cannot change planes with cutter radius compensation on",
                                 code=c)
                self.plane = c
                words.append(g_name(c))
        for c in (G.INCH, G.MM):
            if c in codes:
                self.scale = 25.4 if c == G.INCH else 1.0
                words.append(g_name(c))
        for c in _COMP:
            if c in codes:
                self.compensation(b, c)
        for c in (G.SURFACE_SPEED, G.SPINDLE_RPM):
            if c in codes:
                words.append(g_name(c))
        self.tool_length(b, codes)
        for c in sorted(codes):
            if c in _WORK_SYSTEMS:
                n = _WORK_SYSTEMS[c]
                self.changing_frame(lambda n=n: setattr(self, "system", n))
        for c in (G.EXACT_STOP, G.EXACT_PATH, G.BLEND):
            if c in codes:
                words.append(g_name(c))
                if c == G.BLEND:
                    words += [ltr + format_number(w[ltr]) for ltr in "PQ" if ltr in w]
        if G.EXACT_STOP_BLOCK in codes:
            words.append("G9")
        if G.ABSOLUTE in codes:
            self.incremental = False
        if G.INCREMENTAL in codes:
            self.incremental = True
        if G.ARC_ABSOLUTE in codes:
            self.arc_absolute = True
        if G.ARC_INCREMENTAL in codes:
            self.arc_absolute = False
        if G.RETRACT_INITIAL in codes:
            self.retract_r = False
        if G.RETRACT_R in codes:
            self.retract_r = True
        motion_codes = [c for c in codes if c in _MOTION]
        self.prev_motion = self.motion
        if motion_codes:
            self.motion = motion_codes[0]
            if self.motion not in _CYCLES:
                self.cycle_il = None
            if self.motion == G.NURBS_END:
                self.nurbs_end(b)
        users = [c for c in codes if c in _AXIS_USERS]
        has_axes = any(a in w for a in AXES + POLAR_WORDS)
        if motion_codes and motion_codes[0] in _PROBES and not has_axes:
            raise b.fail("All axes missing with motion code", code=motion_codes[0])
        if users and motion_codes and motion_codes[0] != G.CYCLE_OFF and has_axes:
            raise b.fail("Cannot use two G codes that both use axis values", code=users[0])
        self.check_words(b, codes, users)
        text = "".join(words)
        self.prefix = text
        if G.SET_HOME in codes or G.SET_HOME_2 in codes:
            home = G.HOME if G.SET_HOME in codes else G.HOME_2
            self.home[home] = self.machine_spindle()
        for c in (G.AXIS_OFFSET_RESET, G.AXIS_OFFSET_CLEAR):
            if c in codes:
                self.changing_frame(lambda: self.g92.__setitem__(slice(0, 6), [0.0] * 6))
                if c == G.AXIS_OFFSET_RESET:
                    self.g92_params = [0.0] * 6
        if G.AXIS_OFFSET_RESTORE in codes:
            self.changing_frame(lambda: self.g92.__setitem__(slice(0, 6), list(self.g92_params)))
        if users:
            self.axis_user(b, users[0])
        elif G.MACHINE_COORDINATES in codes:
            self.g53(b)
        elif self.motion is not None and (has_axes or (self.motion in (G.ARC_CW, G.ARC_CCW) and any(
                c in w for c in "IJKR"))):
            if self.motion == G.CYCLE_OFF:
                raise b.fail("Cannot use axis values with G80",
                             letter=next(a for a in AXES + POLAR_WORDS if a in w))
            if self.motion in _CYCLES:
                self.canned(b)
            else:
                self.plain_move(b)
        elif has_axes:
            raise b.fail("Cannot use axis values without a G code that uses them",
                         letter=next(a for a in AXES + POLAR_WORDS if a in w))
        if self.prefix:
            self.emit(self.prefix)
        stops = [m for m, _ in b.m if m in _STOPS]
        if stops:
            self.emit("".join(f"M{m}" for m in stops))
            if stops[0] in (2, 30):
                self.ended = True

    def check_words(self, b: _Block, codes, users):
        """LinuxCNC's refusals of words that no G or M code on the line uses."""
        w = b.w
        mc = b.mcodes()
        motion = self.motion if not users else None
        arc = motion in (G.ARC_CW, G.ARC_CCW)
        spline = motion in (G.CUBIC_SPLINE, G.QUADRATIC_SPLINE)
        cycle = motion in _CYCLES or motion == G.NURBS
        g10 = G.SET_OFFSETS in codes
        uses = {
            "I": arc or spline or motion == G.BACK_BORE,
            "J": arc or spline or motion == G.BACK_BORE,
            "K": arc or motion == G.BACK_BORE,
            "R": arc or cycle or g10,
            "P": arc or spline or cycle or g10 or bool({G.DWELL, G.BLEND} & codes)
            or any(62 <= m <= 68 for m in mc),
            "Q": cycle or motion == G.CUBIC_SPLINE or G.BLEND in codes or bool({61, 66} & mc),
            "L": cycle or g10,
        }
        for letter, used in uses.items():
            if letter in w and not used:
                if letter in "IJK":
                    msg = f"{letter} word with no G2, G3 or G87 to use it"
                elif letter == "L":
                    msg = "L word with no G10 or canned cycle to use it"
                else:
                    msg = f"{letter} word with no G code that uses it"
                raise b.fail(msg, letter=letter)

    def take_prefix(self) -> str:
        text, self.prefix = self.prefix, ""
        return text

    def note(self, text: str):
        self.notes[text] = None

    # ------------------------------------------------------------------ positions
    def word(self, b: _Block, k: int) -> float:
        v = b.w[AXES[k]]
        return v if _ROTARY[k] else v * self.scale

    def ends(self, b: _Block) -> list[float]:
        """End point of a move (program coordinates), as LinuxCNC's ``find_ends``."""
        end = list(self.pos)
        for k in range(6):
            if AXES[k] in b.w:
                end[k] = self.pos[k] + self.word(b, k) if self.incremental else self.word(b, k)
        if "@" in b.w or "^" in b.w:
            end[0], end[1] = self.polar(b, self.pos[0], self.pos[1], self.incremental)
        return end

    def polar(self, b: _Block, x: float, y: float, incremental: bool) -> tuple[float, float]:
        """XY of the polar words ``@`` (radius) and ``^`` (angle, deg) from the point (x, y)."""
        if "X" in b.w or "Y" in b.w:
            raise b.fail("Cannot use polar coordinates with X or Y words",
                         letter="@" if "@" in b.w else "^")
        if self.plane != G.PLANE_XY:
            raise b.fail("Polar coordinates are only in the XY plane (G17)",
                         letter="@" if "@" in b.w else "^")
        radius, theta = math.hypot(x, y), math.atan2(y, x)
        if incremental:
            if x == 0.0 and y == 0.0:
                raise b.fail("Incremental motion with polar coordinates is indeterminate when "
                             "at the origin", letter="@" if "@" in b.w else "^")
            radius += b.w.get("@", 0.0) * self.scale
            theta += math.radians(b.w.get("^", 0.0))
        else:
            radius = b.w["@"] * self.scale if "@" in b.w else radius
            theta = math.radians(b.w["^"]) if "^" in b.w else theta
        return radius * math.cos(theta), radius * math.sin(theta)

    def machine_spindle(self) -> list[float]:
        m = self.machine(self.pos)
        return [m[k] + self.tool_offset[k] for k in range(6)]

    def from_machine_spindle(self, m) -> list[float]:
        return self.program([m[k] - self.tool_offset[k] for k in range(6)])

    # ------------------------------------------------------------------ moves
    def plain_move(self, b: _Block):
        end = self.ends(b)
        given = [k for k in range(6) if AXES[k] in b.w]
        code = self.motion
        if code in (G.ARC_CW, G.ARC_CCW):
            self.arc(b, end, given)
            return
        if code == G.NURBS_END:
            raise b.fail("Cannot use axis values with G5.3", letter=next(
                a for a in AXES + POLAR_WORDS if a in b.w))
        if code in _SPLINES:
            if self.comp_side:
                raise b.fail("not supported: splines with cutter radius compensation",
                             code=code)
            self.spline(b, end)
            return
        if code in _PROBES:
            self.probe(b, end, given)
            return
        self.comp_exit = False
        if self.comp_side:
            self.comp_move(b, code, end, None, self.take_prefix())
            return
        self.move(code, end, self.take_prefix(), given)

    def probe(self, b: _Block, end, given):
        """G38.2-G38.5 as LinuxCNC's standalone interpreter runs them (``rs274``; LinuxCNC
        documentation, "G38.x Straight Probe"; ``interp_convert.cc`` ``convert_probe`` and the
        standalone canon ``saicanon.cc`` ``STRAIGHT_PROBE``).

        Offline no probe input exists: the probe move is a straight feed to the target at the
        current feed, taken to trip there, and the tool then stands :data:`PROBE_BACKOFF_MM`
        back from the target toward the start along X Y Z (not at all when only A B C move),
        where rs274 puts the position the next move starts from. Both moves end in an exact
        stop (G9). The probe results ``#5061``-``#5070`` ("in the coordinate system in which
        the G38 took place", LinuxCNC's ``interp_parameter_def.hh``) are the target and 0, as
        rs274 sets them (:meth:`parameter`).
        """
        if self.comp_side:
            raise b.fail("Cannot probe with cutter radius comp on", code=self.motion)
        if self.inverse_time:
            raise b.fail("Cannot probe in inverse time feed mode", code=self.motion)
        if self.feed == 0.0:
            raise b.fail("Cannot probe with zero feed rate", code=self.motion)
        start = list(self.pos)
        self.note(PROBE_NOTE)
        self.probed = [end[k] if _ROTARY[k] else end[k] / self.scale for k in range(6)]
        if end == start:  # G38.3 / G38.5 do not signal errors: no move
            if self.motion in (G.PROBE, G.PROBE_AWAY):
                raise b.fail("Start point too close to probe point", code=self.motion)
            return
        self.comp_exit = False
        self.move(G.LINE, end, self.take_prefix() + "G9", given)
        d = [start[k] - end[k] for k in range(3)]
        distance = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        if distance != 0.0:
            back = [end[k] + PROBE_BACKOFF_MM * d[k] / distance for k in range(3)] + end[3:]
            self.move(G.LINE, back, "G9")

    def arc(self, b: _Block, end, given):
        w = b.w
        letters = _PLANE_OFFSET_LETTERS[self.plane]
        wrong = [c for c in "IJK" if c in w and c not in letters]
        if wrong or ("R" in w and any(c in w for c in "IJK")):
            # the vectorised passes explain the mistake; keep the words as written
            raise b.fail(f"{wrong[0]} word given for arc in {_PLANE_NAME[self.plane]} plane"
                         if wrong else "Mixed radius-ijk format for arc",
                         letter=wrong[0] if wrong else "R")
        iu, iv, _ = _PLANE[self.plane]
        extra = ""
        if "P" in w:
            extra += "P" + format_number(w["P"])
        if self.comp_exit:
            raise b.fail("The move just after exiting cutter compensation mode must be straight, "
                         "not an arc", code=self.motion)
        if self.comp_side:
            if "P" in w and w["P"] != 1:
                raise b.fail("not supported: arcs of several turns with cutter compensation",
                             letter="P")
            self.comp_move(b, self.motion, end, self.arc_centre(b, end),
                           self.take_prefix() + extra)
            return
        if "R" in w:
            arc = "R" + format_number(w["R"])
        else:
            if not any(c in w for c in letters):
                raise b.fail("R, I, J and K words all missing for arc", code=self.motion)
            centre = list(self.pos)
            for axis, letter in ((iu, "IJK"[iu]), (iv, "IJK"[iv])):
                if letter in w:
                    v = w[letter] * self.scale
                    centre[axis] = v if self.arc_absolute else self.pos[axis] + v
                elif self.arc_absolute:
                    raise b.fail(f"{letter} word missing in absolute center arc",
                                 code=self.motion)
            if not self.arc_absolute and (self.in_start_frame() or
                                          self.translation() is not None):
                # a translation leaves the offsets from the start as written (verbatim_run
                # copies them): (c + d) - (s + d) would only round them
                arc = "".join("IJK"[a] + format_number(w.get("IJK"[a], 0.0))
                              for a in sorted((iu, iv)))
            else:
                c_out = self.to_out(centre)
                s_out = self.pos_out()
                arc = "".join("IJK"[a] + format_number((c_out[a] - s_out[a]) / self.scale)
                              for a in sorted((iu, iv)))
        self.move(self.motion, end, self.take_prefix() + extra, given, arc=arc)

    def g53(self, b: _Block):
        if self.comp_side:
            raise b.fail("Cannot use G53 with cutter radius compensation on",
                         code=G.MACHINE_COORDINATES)
        if self.motion not in (0, 10):
            raise b.fail("Must use G0 or G1 with G53", code=G.MACHINE_COORDINATES)
        if self.incremental:
            raise b.fail("Cannot use G53 incremental", code=G.MACHINE_COORDINATES)
        m = self.machine_spindle()
        given = []
        for k in range(6):
            if AXES[k] in b.w:
                m[k] = self.word(b, k)
                given.append(k)
        self.note("G53 moves: machine coordinates from the parameter file's offsets")
        self.move(self.motion, self.from_machine_spindle(m), self.take_prefix(), given)

    def axis_user(self, b: _Block, code: int):
        if self.comp_side and code in (G.HOME, G.HOME_2):
            raise b.fail(f"Cannot use {g_name(code)} with cutter radius compensation on",
                         code=code)
        if code in (G.HOME, G.HOME_2):
            self.home_return(b, code)
        elif code == G.AXIS_OFFSET:
            self.g92_set(b)
        elif code == G.LOCAL_OFFSET:
            self.g52_set(b)
        else:
            self.g10(b)

    def home_return(self, b: _Block, code: int):
        """G28 / G30: through the intermediate point of the given axes to the stored position."""
        name = _AXIS_USERS[code]
        given = [k for k in range(6) if AXES[k] in b.w]
        first = G28_HOME if code == G.HOME else G30_HOME
        self.note(f"{name}: home position from the parameter file (#{first}-); 0 in machine "
                  "coordinates where none is given")
        if given:
            self.move(0, self.ends(b), self.take_prefix(), given)
            moving = given
        else:
            moving = list(range(6))
        m = self.machine_spindle()
        for k in moving:
            m[k] = self.home[code][k]
        self.move(0, self.from_machine_spindle(m), self.take_prefix(), moving)

    def g92_set(self, b: _Block):
        given = [k for k in range(6) if AXES[k] in b.w]
        if not given:
            raise b.fail("All axes missing with G52 or G92", code=G.AXIS_OFFSET)
        for k in given:
            # LinuxCNC: the current point gets the given coordinates (G91 does not apply)
            self.g92[k] = self.pos[k] + self.g92[k] - self.word(b, k)
            self.pos[k] = self.word(b, k)
        self.g92_params = list(self.g92)
        self.note("G92 offsets applied: coordinates are in the frame the program starts in")

    def g52_set(self, b: _Block):
        given = [k for k in range(6) if AXES[k] in b.w]
        if not given:
            raise b.fail("All axes missing with G52 or G92", code=G.LOCAL_OFFSET)

        def change():
            for k in given:
                self.g92[k] = self.word(b, k)
        self.changing_frame(change)
        self.g92_params = list(self.g92)
        self.note("G52 local offsets applied: coordinates are in the frame the program starts in")

    def g10(self, b: _Block):
        w = b.w
        if "L" not in w:
            raise b.fail("Line number missing with G10", code=G.SET_OFFSETS)
        lval = int(round(w["L"]))
        given = [k for k in range(6) if AXES[k] in w]
        if lval in (2, 20):
            if "P" not in w:
                raise b.fail(f"P word missing with G10 L{lval}", code=G.SET_OFFSETS)
            n = int(round(w["P"]))
            if not 0 <= n <= 9:
                raise b.fail(f"P value out of range with G10 L{lval}", letter="P")
            n = n or self.system

            def change():
                if lval == 2:
                    for k in given:
                        self.g5x[n][k] = self.word(b, k)
                    if "R" in w:
                        self.rotation[n] = w["R"]
                else:  # L20: the current point gets the given coordinates in system n
                    m = self.machine(self.pos)
                    saved, self.system = self.system, n
                    cur = self.program(m)
                    self.system = saved
                    for k in given:
                        if k > 1:
                            self.g5x[n][k] = m[k] - self.g92[k] - self.word(b, k)
                    if 0 in given or 1 in given:
                        want = [self.word(b, k) if AXES[k] in w else cur[k] for k in (0, 1)]
                        x, y = _rot(want[0] + self.g92[0], want[1] + self.g92[1],
                                    self.rotation[n])
                        self.g5x[n][0], self.g5x[n][1] = m[0] - x, m[1] - y
            self.changing_frame(change)
            self.note("G10 work offsets applied: coordinates are in the frame the program "
                      "starts in")
        elif lval in (1, 10, 11):
            if "P" not in w:
                raise b.fail(f"P word missing with G10 L{lval}", code=G.SET_OFFSETS)
            number = int(round(w["P"]))
            old = self.s.tool(number)
            offset = list(old.offset)
            for k in given:
                if lval == 1:
                    offset[k] = self.word(b, k)
                else:
                    m = self.machine_spindle()
                    if lval == 11:
                        ref = self.g5x[9]
                        base = m[k] - ref[k] - self.word(b, k)
                    else:
                        base = m[k] - self.g5x[self.system][k] - self.g92[k] - self.word(b, k)
                    offset[k] = base
            diameter = old.diameter if "R" not in w else 2 * w["R"] * self.scale
            self.s.tools[number] = Tool(number, tuple(offset), diameter)
            self.note("G10 L1/L10/L11 tool table changes applied (from the next G43)")
        else:
            raise b.fail(f"not supported: G10 L{lval}", letter="L")

    def tool_length(self, b: _Block, codes):
        w = b.w
        new = None
        if G.TOOL_LENGTH in codes:
            number = int(w["H"]) if "H" in w else self.current_tool
            new = list(self.s.tool(number).offset)
        elif G.TOOL_LENGTH_DYNAMIC in codes:
            new = [self.word(b, k) if AXES[k] in w else 0.0 for k in range(6)]
        elif G.TOOL_LENGTH_ADD in codes:
            if "H" not in w:
                raise b.fail("H word missing with G43.2", code=G.TOOL_LENGTH_ADD)
            add = self.s.tool(int(w["H"])).offset
            new = [self.tool_offset[k] + add[k] for k in range(6)]
        elif G.TOOL_LENGTH_OFF in codes:
            new = [0.0] * 6
        if new is None:
            return
        if not self.s.tools and any(c in codes for c in (G.TOOL_LENGTH, G.TOOL_LENGTH_ADD)):
            self.note("G43 without a tool table: tool length offsets are 0")
        # LinuxCNC: the current point keeps its machine position; its program coordinates move
        for k in range(6):
            self.pos[k] += self.tool_offset[k] - new[k]
        self.tool_offset = new
        if G.TOOL_LENGTH_DYNAMIC in codes:
            for k in range(6):
                b.w.pop(AXES[k], None)

    # ------------------------------------------------------------------ canned cycles
    def canned(self, b: _Block):
        """G73, G74, G81-G89 as LinuxCNC's ``convert_cycle_xy`` (and its YZ, XZ versions)."""
        motion = self.motion
        if self.comp_side:
            raise b.fail("Cannot use canned cycles with cutter compensation on", code=motion)
        name = g_name(motion)
        w = b.w
        if self.feed == 0.0:
            raise b.fail("Cannot feed with zero feed rate", code=motion)
        if self.inverse_time:
            raise b.fail("Cannot use inverse time feed with canned cycles", code=motion)
        for a in "ABC":
            if a in w:
                raise b.fail(f"Cannot put an {a} in canned cycle", letter=a)
        aa_i, bb_i, cc_i = _PLANE[self.plane]
        cc_letter = AXES[cc_i]
        first = self.prev_motion != motion
        if "R" in w:
            r_word = w["R"] * self.scale
        elif not first:
            r_word = self.cycle["R"]
        else:
            raise b.fail("R clearance plane unspecified in cycle", code=motion)
        if cc_letter in w:
            z_word = w[cc_letter] * self.scale
        elif not first:
            z_word = self.cycle["Z"]
        else:
            raise b.fail(f"{cc_letter} value unspecified in {_PLANE_NAME[self.plane].lower()} "
                         "plane canned cycle", code=motion)
        repeats = 1
        if "L" in w:
            repeats = int(round(w["L"]))
            if repeats == 0:
                raise b.fail("Cannot do zero repeats of cycle", letter="L")
        current_cc = self.pos[cc_i]
        if self.cycle_il is None:
            self.cycle_il = current_cc
        old_cc = self.cycle_il
        polar = "@" in w or "^" in w
        if self.incremental:
            inc_a = w[AXES[aa_i]] * self.scale if AXES[aa_i] in w else 0.0
            inc_b = w[AXES[bb_i]] * self.scale if AXES[bb_i] in w else 0.0
            r = r_word + old_cc
            cc = r + z_word
            aa, bb = self.pos[aa_i], self.pos[bb_i]
        else:
            inc_a = inc_b = 0.0
            r, cc = r_word, z_word
            aa = w[AXES[aa_i]] * self.scale if AXES[aa_i] in w else self.pos[aa_i]
            bb = w[AXES[bb_i]] * self.scale if AXES[bb_i] in w else self.pos[bb_i]
            if polar:
                aa, bb = self.polar(b, self.pos[0], self.pos[1], False)
        if r < cc:
            raise b.fail(f"R less than {cc_letter.lower()} in cycle in "
                         f"{_PLANE_NAME[self.plane].lower()} plane",
                         letter="R" if "R" in w else None)
        p = self.cycle["P"]
        if "P" in w:
            p = w["P"]
        q = self.cycle["Q"]
        if "Q" in w:
            q = w["Q"] * self.scale
        if first and "P" not in w and motion in (G.DRILL_DWELL, G.BORE_SPINDLE_STOP,
                                                 G.BORE_MANUAL, G.BORE_DWELL):
            raise b.fail(f"Dwell time P word missing with {name}", code=motion)
        if motion in (G.PECK_CHIP_BREAK, G.PECK) and first and "Q" not in w:
            raise b.fail(f"Q word missing with {name}", code=motion)
        if motion in (G.PECK_CHIP_BREAK, G.PECK) and q <= 0:
            raise b.fail("Negative or zero Q value used", letter="Q")
        if motion == G.BACK_BORE:
            ijk = {}
            for c in "IJK":
                if c in w:
                    ijk[c] = w[c] * self.scale
                elif first:
                    raise b.fail(f"{c} word missing with G87", code=motion)
                else:
                    ijk[c] = self.cycle[c]
            self.cycle.update(ijk)
        if motion in (G.TAP_LEFT, G.TAP, G.BORE_SPINDLE_STOP, G.BACK_BORE, G.BORE_MANUAL):
            need = {G.TAP_LEFT: -1, G.TAP: 1}.get(motion)
            if self.spindle == 0:
                raise b.fail(f"Spindle not turning in {name}", code=motion)
            if need is not None and self.spindle != need:
                raise b.fail(f"Spindle turning {'counterclockwise' if need > 0 else 'clockwise'}"
                             f" in {name}", code=motion)
        if old_cc < r:
            self.cycle_move(0, {cc_i: r})
            old_cc = r
            current_cc = r
        clear = r if self.retract_r else old_cc
        # rs274 2.9 positions over the first hole at the higher of the current and the
        # clearance levels (one traverse), then goes down to R
        current_cc = max(current_cc, clear)
        self.note("canned cycles expanded to their moves as LinuxCNC's interpreter does")
        for _ in range(repeats):
            aa += inc_a
            bb += inc_b
            if polar and self.incremental:  # LinuxCNC's CYCLE_MACRO: about the origin
                aa, bb = self.polar(b, aa, bb, True)
            self.cycle_move(0, {aa_i: aa, bb_i: bb, cc_i: current_cc})
            if current_cc != r:
                self.cycle_move(0, {cc_i: r})
            self.cycle_body(motion, r, clear, cc, p, q, (aa_i, bb_i, cc_i), aa, bb)
            current_cc = clear
        self.cycle["R"], self.cycle["Z"], self.cycle["P"], self.cycle["Q"] = r_word, z_word, p, q

    def cycle_move(self, code: int, axes: dict):
        target = list(self.pos)
        for k, v in axes.items():
            target[k] = v
        self.move(code, target, self.take_prefix() + " G9")

    def cycle_body(self, motion, r, clear, bottom, p, q, idx, aa, bb):
        aa_i, bb_i, cc_i = idx
        feed, rapid = (lambda z: self.cycle_move(10, {cc_i: z})), \
            (lambda z: self.cycle_move(0, {cc_i: z}))

        def dwell(t):
            if t > 0:
                self.emit("G4P" + format_number(t))
        if motion == G.DRILL:
            feed(bottom)
            rapid(clear)
        elif motion == G.DRILL_DWELL:
            feed(bottom)
            dwell(p)
            rapid(clear)
        elif motion in (G.PECK_CHIP_BREAK, G.PECK):
            # peck clearance: LinuxCNC's default (#<_ini[rs274ngc]...> absent) 0.010 in / 0.254 mm
            delta = 0.254
            depth = r - q
            while depth > bottom:
                feed(depth)
                if motion == G.PECK:
                    rapid(r)
                rapid(depth + delta)
                depth -= q
            feed(bottom)
            rapid(clear)
        elif motion in (G.TAP_LEFT, G.TAP):
            feed(bottom)
            dwell(p)
            feed(clear)
            self.note("G74/G84 tapping: the spindle reversal is not modelled, only the moves")
        elif motion == G.BORE:
            feed(bottom)
            feed(r)
            rapid(clear)
        elif motion == G.BORE_SPINDLE_STOP:
            feed(bottom)
            dwell(p)
            rapid(clear)
        elif motion == G.BACK_BORE:
            ox, oy = aa + self.cycle["I"], bb + self.cycle["J"]
            middle = self.cycle["K"] + (bottom if self.incremental else 0.0)
            self.cycle_move(0, {aa_i: ox, bb_i: oy, cc_i: r})
            self.cycle_move(0, {cc_i: bottom})
            self.cycle_move(0, {aa_i: aa, bb_i: bb})
            feed(middle)
            feed(bottom)
            self.cycle_move(0, {aa_i: ox, bb_i: oy})
            rapid(clear)
            self.cycle_move(0, {aa_i: aa, bb_i: bb})
        elif motion == G.BORE_MANUAL:
            feed(bottom)
            dwell(p)
            self.emit("M0")
            self.note("G88: the program stops at the hole bottom for a manual retract")
        elif motion == G.BORE_DWELL:
            feed(bottom)
            dwell(p)
            feed(clear)

    # ------------------------------------------------------------------ splines
    def spline(self, b: _Block, end):
        """G5 (cubic), G5.1 (quadratic) and the control points of G5.2 (NURBS): XY plane only.

        LinuxCNC documentation, "G5 Cubic spline": I J the offset of the first control point from
        the start (after a G5, the negative of its P Q by default), P Q that of the second from
        the end; "G5.1": I J the offset of the control point from the start; "G5.2 / G5.3": one
        control point (X Y, weight P) a block, order L (default 3), from the current point.
        """
        w = b.w
        code = self.motion
        name = g_name(code)
        if self.plane != G.PLANE_XY:
            raise b.fail(f"{name} is only allowed in the XY plane (G17)", code=code)
        if self.inverse_time and code != G.NURBS:
            raise b.fail(f"not supported: {name} with inverse time feed (G93)", code=code)
        if code == G.NURBS:
            if self.nurbs is None:
                self.nurbs = [(self.pos[0], self.pos[1], 1.0)]
                self.nurbs_order = int(round(w.get("L", 3)))
                self.nurbs_start = list(self.pos)
            self.nurbs.append((end[0], end[1], w.get("P", 1.0)))
            self.pos = list(end)   # the control point; no move until G5.3
            return
        s = self.pos
        if code == G.CUBIC_SPLINE:
            if "I" in w or "J" in w:
                i, j = w.get("I", 0.0) * self.scale, w.get("J", 0.0) * self.scale
            elif self.last_spline_pq is not None and self.prev_motion == G.CUBIC_SPLINE:
                i, j = -self.last_spline_pq[0], -self.last_spline_pq[1]
            else:
                raise b.fail("G5 requires I and J unless the previous move was a G5", code=code)
            if "P" not in w or "Q" not in w:
                raise b.fail("G5 requires both P and Q", code=code)
            p, q = w["P"] * self.scale, w["Q"] * self.scale
            self.last_spline_pq = (p, q)
            ctrl = np.array([[s[0], s[1]], [s[0] + i, s[1] + j], [end[0] + p, end[1] + q],
                             [end[0], end[1]]])
        else:
            i, j = w.get("I", 0.0) * self.scale, w.get("J", 0.0) * self.scale
            ctrl = np.array([[s[0], s[1]], [s[0] + i, s[1] + j], [end[0], end[1]]])
        degree = len(ctrl) - 1
        knots = np.r_[np.zeros(degree + 1), np.ones(degree + 1)]
        from scipy.interpolate import BSpline   # here: 0.4 s of every CLI start otherwise

        self.emit_curve(BSpline(knots, ctrl, degree), None, end, b)

    def nurbs_end(self, b: _Block):
        if self.nurbs is None:
            raise b.fail("G5.3 without a G5.2 NURBS block before it", code=G.NURBS_END)
        pts = np.array(self.nurbs)
        order = self.nurbs_order
        n = len(pts)
        if order < 2 or n < order:
            raise b.fail(f"G5.2 NURBS of order {order} needs at least {order} control points "
                         f"(has {n})", code=G.NURBS_END)
        k = order - 1
        knots = np.r_[np.zeros(k), np.linspace(0.0, 1.0, n - k + 1), np.ones(k)]
        from scipy.interpolate import BSpline

        num = BSpline(knots, pts[:, :2] * pts[:, 2:], k)
        den = BSpline(knots, pts[:, 2], k)
        self.pos = list(self.nurbs_start)
        end = list(self.nurbs_start)
        end[0], end[1] = pts[-1, 0], pts[-1, 1]
        self.nurbs = None
        self.emit_curve(num, den, end, b)

    def emit_curve(self, num, den, end, b: _Block):
        """Feed moves along the curve, chords within ``SPLINE_TOL_MM`` of it."""
        def at(u):
            xy = num(u)
            return xy / den(u)[:, None] if den is not None else xy
        n = 4
        while True:
            u = np.linspace(0.0, 1.0, n + 1)
            pts = at(u)
            mid = at((u[:-1] + u[1:]) / 2)
            err = np.linalg.norm(mid - (pts[:-1] + pts[1:]) / 2, axis=1)
            if err.max() <= SPLINE_TOL_MM or n >= 1 << 16:
                break
            n *= 2
        self.note(f"G5 / G5.1 / G5.2 splines as feed moves within {SPLINE_TOL_MM * 1000:g} um "
                  "of the curve")
        start_z = self.pos[2:]
        for k in range(1, n + 1):
            target = [pts[k, 0], pts[k, 1]] + [start_z[m] + (end[2 + m] - start_z[m]) * k / n
                                               for m in range(4)]
            if k == n:
                target = list(end)
            self.move(10, target, self.take_prefix() if k == 1 else "", (0, 1))

    # ------------------------------------------------------------------ cutter compensation
    def compensation(self, b: _Block, code: int):
        """G40 / G41 / G42 / G41.1 / G42.1 (LinuxCNC: D the tool number, or the diameter with .1;
        a negative diameter swaps the side)."""
        side = _COMP[code]
        if side == 0:
            if self.comp_side:
                self.comp_flush()
                self.comp_exit = True
            self.comp_side = 0
            return
        if self.comp_side:
            raise b.fail("Cannot turn cutter radius comp on when on", code=code)
        if self.plane != G.PLANE_XY:
            raise b.fail("not supported: cutter radius compensation outside the XY plane",
                         code=code)
        if code in (G.CUTTER_COMP_LEFT_DYNAMIC, G.CUTTER_COMP_RIGHT_DYNAMIC):
            if "D" not in b.w:
                raise b.fail(f"D word missing with {g_name(code)}", code=code)
            diameter = b.w["D"] * self.scale
        else:
            number = int(b.w["D"]) if "D" in b.w else self.current_tool
            diameter = self.s.tool(number).diameter
            if not self.s.tools:
                self.note("G41/G42 without a tool table: tool diameter 0")
        if diameter < 0:
            side, diameter = -side, -diameter
        self.comp_side, self.comp_r = side, diameter / 2
        self.comp_entry, self.comp_exit = True, False
        self.comp_last = None
        self.tool = list(self.pos)
        self.note("cutter radius compensation (G41/G42) applied as LinuxCNC does")

    def arc_centre(self, b: _Block, end):
        """Programmed XY centre of an arc in the XY plane (I J or R format)."""
        w = b.w
        if "R" in w:
            r = w["R"] * self.scale
            x0, y0, x1, y1 = self.pos[0], self.pos[1], end[0], end[1]
            d = math.hypot(x1 - x0, y1 - y0)
            if d == 0:
                raise b.fail("Current point same as end point of arc", letter="R")
            h = math.sqrt(max(r * r - d * d / 4, 0.0))
            side = (1 if self.motion == G.ARC_CCW else -1) * (-1 if r < 0 else 1)
            return ((x0 + x1) / 2 - side * h * (y1 - y0) / d,
                    (y0 + y1) / 2 + side * h * (x1 - x0) / d)
        if not any(c in w for c in "IJ"):
            raise b.fail("R, I, J and K words all missing for arc", code=self.motion)
        centre = []
        for k, letter in ((0, "I"), (1, "J")):
            v = w.get(letter, 0.0) * self.scale
            centre.append(v if self.arc_absolute else self.pos[k] + v)
        return tuple(centre)

    def comp_move(self, b: _Block, code: int, end, centre, words: str):
        """A move under compensation: offset it, resolve the corner with the move held before."""
        p0, p1 = (self.pos[0], self.pos[1]), (end[0], end[1])
        if centre is None and math.dist(p0, p1) == 0:  # no XY motion: the tool keeps its XY
            self.comp_flush()
            target = list(end)
            target[0], target[1] = self.tool[0], self.tool[1]
            self.emit_tool(code, target, words)
            self.pos = list(end)
            return
        seg = Segment(p0, p1, centre, code == G.ARC_CCW)
        if self.comp_entry:
            if centre is not None:
                raise b.fail("not supported: an arc as the entry move of cutter compensation",
                             code=code)
            # the tool goes straight from where it is; a concave corner after the entry cuts
            # the offset of the programmed entry line (as LinuxCNC)
            offset(seg, self.comp_side, self.comp_r)
            self.comp_entry = False
        else:
            err = offset(seg, self.comp_side, self.comp_r)
            if err:
                raise b.fail(err, code=code)
            held = self.comp_buf["seg"] if self.comp_buf else self.comp_last
            if held is not None:
                kind, value = corner(held, seg, self.comp_side)
                if kind == "error":
                    raise b.fail(value, code=code)
                if kind == "cut" and self.comp_buf is not None:
                    held.q1 = value
                    seg.q0 = value
                    self.comp_flush()
                else:
                    self.comp_flush()
                    if kind == "arc":
                        target = list(self.tool)
                        target[0], target[1] = seg.q0
                        cx, cy = seg.p0
                        self.emit_tool(G.ARC_CCW if value else G.ARC_CW, target,
                                       self.g93_feed(), centre=(cx, cy))
                    elif kind == "cut":
                        seg.q0 = (self.tool[0], self.tool[1])
        self.comp_buf = {"seg": seg, "code": code, "end": list(end), "words": words,
                         "line": self.line}
        self.pos = list(end)

    def g93_feed(self) -> str:
        """F of an inserted corner arc: the feed of the move after it (needed under G93, and
        after a G94 that cleared the feed)."""
        return "F" + format_number(self.feed) if self.feed else ""

    def emit_tool(self, code: int, target, words: str, centre=None):
        """Emit a move of the tool from ``self.tool`` to ``target`` (program coordinates)."""
        saved = self.pos
        self.pos = list(self.tool)
        arc = ""
        if centre is not None:
            c = self.to_out([centre[0], centre[1]] + self.tool[2:])
            here = self.pos_out()
            arc = "I" + _number((c[0] - here[0]) / self.scale) + \
                "J" + _number((c[1] - here[1]) / self.scale)
        self._flushing = True
        try:
            self.move(code, target, words, (0, 1), arc=arc)
        finally:
            self._flushing = False
        self.tool = list(target)
        self.pos = saved

    def comp_flush(self):
        """Emit the held compensated move, then the lines that came after it."""
        buf, self.comp_buf = self.comp_buf, None
        queue, self.comp_queue = self.comp_queue, []
        line = self.line
        if buf is not None:
            seg = buf["seg"]
            target = list(buf["end"])
            target[0], target[1] = seg.q1
            self.line = buf["line"]
            self.emit_tool(buf["code"], target, buf["words"], seg.centre)
            self.comp_last = seg
        self._flushing = True
        for text, ln in queue:
            self.line = ln
            self.emit(text)
        self._flushing = False
        self.line = line
