"""Speed of the sequential interpreter path (trajgen.gcode.canon) against gcodeparser.

Run: ``python bench/bench_interp.py [n_lines]``. The generated CAM-like program gets a G55 work
offset (G10 L2 P2 X10 Y5) and a G92 shift that together move it by a real translation (none
cancels), and canned drilling cycles, so the whole program takes the sequential path (LinuxCNC
semantics line by line, runs of plain lines in bulk) before the vectorised passes read the
lowered moves; a second program is the same in inch (G20: every linear word is scaled). Prints
lines/s of both parsers, their ratio on the wall clock and on CPU time, and the load average
(target: at least 1x, the interpreter path must not be slower than a word splitter).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

from bench_parse import _best  # noqa: E402
from gen_program import cam_like_program  # noqa: E402

import trajgen  # noqa: E402


def program(n_lines: int, inch: bool = False) -> str:
    """The bench program: G55 (X10 Y5 from G54) and ``G92 X1 Y2``, cycles every 1000 lines."""
    lines = cam_like_program(n_lines).splitlines()
    head, body = lines[:5], lines[5:-1]
    if inch:
        head[2] = head[2].replace("G21", "G20")
    out = head + ["G10 L2 P2 X10 Y5", "G55", "G92 X1 Y2"]
    for i, line in enumerate(body):
        out.append(line)
        if i % 1000 == 999:
            out += ["G0 Z5", "G98 G81 X1 Y1 Z-1 R1 F200 L3", "G80", "G1 X0 Y0 F1000"]
    return "\n".join(out + ["M2"]) + "\n"


def translation(inch: bool) -> np.ndarray:
    """The XY translation of the bench program's moves against the same body without the
    offset lines, mm (checked constant: the offsets do not cancel)."""
    text = program(3000, inch)
    moved = trajgen.parse(text)
    plain = trajgen.parse(text.replace("G10 L2 P2 X10 Y5\nG55\nG92 X1 Y2\n", ""))
    d = moved.end[:, :2] - plain.end[:, :2]
    assert np.allclose(d[1:], d[1], atol=1e-9) and np.all(np.abs(d[1]) > 0.1), d
    return d[1]


def main(n_lines: int = 200_000) -> None:
    print(f"load average: {' '.join(f'{v:.2f}' for v in os.getloadavg())} "
          f"({os.cpu_count()} CPUs)")
    try:
        from gcodeparser import parse_gcode_lines
    except ImportError:
        parse_gcode_lines = None
        print("gcodeparser is not installed (pip install gcodeparser): no ratio")
    for inch in (False, True):
        text = program(n_lines, inch)
        n = text.count("\n")
        d = translation(inch)
        t_ours, c_ours = _best(lambda: trajgen.parse(text), 3)
        prog = trajgen.parse(text)
        assert any("canned cycles" in note for note in prog.notes)  # the sequential path ran
        t_peer = c_peer = float("nan")
        if parse_gcode_lines is not None:
            t_peer, c_peer = _best(lambda: list(parse_gcode_lines(text)), 2)
        print(f"{'inch' if inch else 'mm'} program: {n} lines, translated by X{d[0]:g} Y{d[1]:g}"
              f" mm, sequential path ({len(prog)} moves)")
        print(f"  trajgen.parse : {n / t_ours:12,.0f} lines/s  ({t_ours:.2f} s wall, "
              f"{c_ours:.2f} s CPU)")
        print(f"  gcodeparser   : {n / t_peer:12,.0f} lines/s  ({t_peer:.2f} s wall, "
              f"{c_peer:.2f} s CPU)")
        print(f"  ratio         : {t_peer / t_ours:.2f}x wall clock, {c_peer / c_ours:.2f}x CPU "
              "time (target >= 1x)")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 200_000)
