"""Optional back end: read a program through LinuxCNC's own interpreter (``rs274 -g``).

``rs274`` (Debian package ``linuxcnc-uspace``) runs the whole LinuxCNC language, O-words,
parameters and remaps included, and prints the canonical machining calls. They are read here into
the same :class:`~trajgen.gcode.Program` as :func:`trajgen.gcode.parse` gives, in the frame the
program starts in (rs274's coordinates taken back through its ``SET_G5X_OFFSET`` /
``SET_G92_OFFSET`` / ``SET_XY_ROTATION`` calls, as :mod:`trajgen.gcode.canon` does).

Differences from the native front end: rs274 prints no source line numbers, so ``Program.line``
is 0; inverse-time feeds come converted to units per minute, so every feed move is
``FEED_PER_MINUTE``. The standalone rs274 reads tool tables and parameter files in inches (its
internal unit), so the files given here must be in inches too.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import tempfile

import numpy as np

from ..errors import GCodeError, InputFileError
from .canon import PROBE_BACKOFF_MM
from .program import CCW, CW, DWELL, FEED_PER_MINUTE, LINE, RAPID, Program

__all__ = ["parse_linuxcnc", "available", "run_rs274"]

_CALL = re.compile(r"^\s*\d+ N[.0-9]+\s+([A-Z_0-9]+)\((.*)\)\s*$", re.M)
_NUM = re.compile(r"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?")
_PLANES = {"XY": (0, 1, 2, 0), "XZ": (2, 0, 1, 1), "YZ": (1, 2, 0, 2)}  # first, second, normal


def available(executable: str = "rs274") -> bool:
    """Whether LinuxCNC's standalone interpreter is installed."""
    return shutil.which(executable) is not None


def run_rs274(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    """``subprocess.run(cmd, **kw)`` for an ``rs274`` command line, one at a time per machine.

    Standalone rs274 processes that run at once share memory and some die of SIGBUS (return
    code -7; seen with LinuxCNC 2.9's ``linuxcnc-uspace``): an exclusive lock on a file in the
    temporary directory serialises them (other processes, pytest-xdist workers, batch workers).
    """
    import fcntl

    lock = os.path.join(tempfile.gettempdir(), "trajgen-rs274.lock")
    with open(lock, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            return subprocess.run(cmd, **kw)
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def parse_linuxcnc(path, *, text: str, display: str, digest: str, var_file=None, tool_table=None,
                   executable: str = "rs274", timeout: float = 600.0) -> Program:
    """The :class:`Program` of ``rs274 -g`` on the program (``path``, or ``text`` if None).

    Raises
    ------
    GCodeError
        rs274 refused the program: its message, at the first source line equal to the block it
        names (column 1).
    InputFileError
        rs274 is not installed or did not finish.
    """
    if not available(executable):
        raise InputFileError(executable, "not installed (the LinuxCNC interpreter back end needs "
                             "the package linuxcnc-uspace)")
    with tempfile.TemporaryDirectory() as work:
        if path is None:
            path = os.path.join(work, "program.ngc")
            with open(path, "w", encoding="utf-8") as fh:
                fh.write(text)
        cmd = [executable]
        if tool_table is not None:
            cmd += ["-t", os.path.abspath(tool_table)]
        if var_file is not None:
            copy = os.path.join(work, "params.var")  # rs274 rewrites its parameter file
            shutil.copyfile(var_file, copy)
            cmd += ["-v", copy]
        try:
            run = run_rs274(cmd + ["-g", os.path.abspath(path)], capture_output=True,
                                 text=True, timeout=timeout, cwd=work, stdin=subprocess.DEVNULL)
        except subprocess.TimeoutExpired:
            raise InputFileError(str(display), f"{executable} did not finish in {timeout:g} s") \
                from None
    if run.returncode != 0:
        raise _refusal(run.stdout + run.stderr, text, display)
    fields = _read_calls(run.stdout)
    return Program(**fields, source=display, sha256=digest, lines=text.count("\n") + 1,
                   notes=("read through LinuxCNC's interpreter (rs274): no source line numbers",))


def _refusal(output: str, text: str, display: str) -> GCodeError:
    tail = [ln.strip() for ln in output.strip().splitlines()
            if ln.strip() and "ON_RESET" not in ln and ln.strip() != "executing"]
    block = tail[-1] if tail else ""
    msg = tail[-2] if len(tail) >= 2 else "refused by LinuxCNC's interpreter"
    line = next((n for n, src in enumerate(text.splitlines(), 1) if src.strip() == block), 1)
    return GCodeError(line, 1, f"LinuxCNC: {msg}", display)


def _rot(x, y, deg):
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return c * x - s * y, s * x + c * y


def _read_calls(out: str) -> dict:
    scale, plane = 1.0, "XY"
    g5x, g92, rot = [0.0] * 6, [0.0] * 6, 0.0
    frame = None
    feed = 0.0
    exact, tol = False, np.nan
    pos = [0.0] * 6
    rows: dict[str, list] = {k: [] for k in ("kind", "start", "end", "feed", "duration",
                                              "center", "turns", "plane", "exact_stop",
                                              "blend_tol", "pause")}

    def to_start_frame(p):
        x, y = _rot(p[0] + g92[0], p[1] + g92[1], rot)
        m = [x + g5x[0], y + g5x[1]] + [p[k] + g92[k] + g5x[k] for k in range(2, 6)]
        off, r0, n92 = frame
        x, y = _rot(m[0] - off[0], m[1] - off[1], -r0)
        return [x - n92[0], y - n92[1]] + [m[k] - off[k] - n92[k] for k in range(2, 6)]

    def internal(p):  # mm and degrees -> mm and rad
        return [p[k] if k < 3 else math.radians(p[k]) for k in range(6)]

    def add(kind, end, f=np.nan, duration=np.nan, centre=None, turns=0):
        rows["kind"].append(kind)
        rows["start"].append(list(pos))
        rows["end"].append(list(end))
        rows["feed"].append(f)
        rows["duration"].append(duration)
        rows["center"].append(centre if centre is not None else [np.nan] * 3)
        rows["turns"].append(turns)
        rows["plane"].append(_PLANES[plane][3])
        rows["exact_stop"].append(exact or kind == DWELL)
        rows["blend_tol"].append(tol)
        rows["pause"].append(-1)
        pos[:] = end

    for name, args in _CALL.findall(out):
        v = [float(x) for x in _NUM.findall(args)]
        if name == "USE_LENGTH_UNITS":
            scale = 25.4 if "INCH" in args else (10.0 if "CM" in args else 1.0)
        elif name == "SELECT_PLANE":
            plane = "XZ" if "XZ" in args else ("YZ" if "YZ" in args else "XY")
        elif name == "SET_G5X_OFFSET":
            g5x = [v[1 + k] * (scale if k < 3 else 1.0) for k in range(6)]
        elif name == "SET_G92_OFFSET":
            g92 = [v[k] * (scale if k < 3 else 1.0) for k in range(6)]
        elif name == "SET_XY_ROTATION":
            rot = v[0]
        elif name == "SET_FEED_RATE":
            feed = v[0]
        elif name == "SET_MOTION_CONTROL_MODE":
            exact = "EXACT" in args
            tol = v[0] * scale if "CONTINUOUS" in args and v and v[0] > 0 else np.nan
        elif name in ("STRAIGHT_TRAVERSE", "STRAIGHT_FEED", "ARC_FEED", "STRAIGHT_PROBE"):
            if frame is None:
                frame = (list(g5x), rot, list(g92))
            if name == "ARC_FEED":
                e1, e2, c1, c2, turn, axis_end = v[:6]
                i1, i2, i3, _ = _PLANES[plane]
                end_p, centre_p = [0.0] * 6, [0.0] * 6
                end_p[i1], end_p[i2], end_p[i3] = e1, e2, axis_end
                end_p[3:6] = v[6:9]
                centre_p[i1], centre_p[i2] = c1, c2
                end = internal(to_start_frame([end_p[k] * (scale if k < 3 else 1.0)
                                               for k in range(6)]))
                c = to_start_frame([centre_p[k] * scale for k in range(3)] + [0.0] * 3)
                centre = list(c[:3])
                centre[i3] = pos[i3]
                add(CCW if turn > 0 else CW, end, feed * scale / 60.0, centre=centre,
                    turns=int(abs(turn)))
            else:
                p = [v[k] * (scale if k < 3 else 1.0) for k in range(6)]
                end = internal(to_start_frame(p))
                if name == "STRAIGHT_TRAVERSE":
                    add(RAPID, end)
                else:
                    linear = any(abs(end[k] - pos[k]) > 0 for k in range(3))
                    f = feed * scale / 60.0 if linear else math.radians(feed) / 60.0
                    before = list(pos)
                    add(LINE, end, f)
                    if name == "STRAIGHT_PROBE":  # and rs274's back-off (canon._Canon.probe)
                        rows["exact_stop"][-1] = True
                        d = [before[k] - end[k] for k in range(3)]
                        distance = math.sqrt(sum(x * x for x in d))
                        if distance > 0:
                            add(LINE, [end[k] + PROBE_BACKOFF_MM * d[k] / distance
                                       for k in range(3)] + end[3:], f)
                            rows["exact_stop"][-1] = True
        elif name == "DWELL":
            add(DWELL, list(pos), duration=v[0])
        elif name in ("PROGRAM_STOP", "OPTIONAL_PROGRAM_STOP", "PALLET_SHUTTLE"):
            if rows["kind"]:
                rows["pause"][-1] = {"PROGRAM_STOP": 0, "OPTIONAL_PROGRAM_STOP": 1}.get(name, 60)
                rows["exact_stop"][-1] = True
    n = len(rows["kind"])
    return dict(
        kind=np.array(rows["kind"], dtype=np.int8),
        start=np.array(rows["start"], float).reshape(n, 6),
        end=np.array(rows["end"], float).reshape(n, 6),
        feed=np.array(rows["feed"], float), duration=np.array(rows["duration"], float),
        feed_mode=np.full(n, FEED_PER_MINUTE, dtype=np.int8),
        center=np.array(rows["center"], float).reshape(n, 3),
        turns=np.array(rows["turns"], dtype=np.int16),
        plane=np.array(rows["plane"], dtype=np.int8), line=np.zeros(n, dtype=np.int32),
        exact_stop=np.array(rows["exact_stop"], bool),
        blend_tol=np.array(rows["blend_tol"], float), blend_q=np.full(n, np.nan),
        pause=np.array(rows["pause"], dtype=np.int16),
    )

