"""Speed of the sequential interpreter path (trajgen.gcode.canon) against gcodeparser.

Run: ``python bench/bench_interp.py [n_lines]``. The generated CAM-like program gets work-offset
and G92 lines and canned drilling cycles, so the whole program takes the sequential path (LinuxCNC
semantics line by line) before the vectorised passes read the lowered moves. Prints lines/s of
both and their ratio (target: at least 1x, the interpreter path must not be slower than a
word splitter).
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from gen_program import cam_like_program  # noqa: E402
from timing import best_of  # noqa: E402

import trajgen  # noqa: E402


def program(n_lines: int) -> str:
    lines = cam_like_program(n_lines).splitlines()
    head, body = lines[:5], lines[5:-1]
    out = head + ["G10 L2 P2 X10 Y5", "G55", "G92 X0 Y0"]
    for i, line in enumerate(body):
        out.append(line)
        if i % 1000 == 999:
            out += ["G0 Z5", "G98 G81 X1 Y1 Z-1 R1 F200 L3", "G80", "G1 X0 Y0 F1000"]
    return "\n".join(out + ["M2"]) + "\n"


def main(n_lines: int = 200_000) -> None:
    text = program(n_lines)
    n = text.count("\n")
    t_ours = best_of(lambda: trajgen.parse(text), 2)
    prog = trajgen.parse(text)
    assert any("canned cycles" in note for note in prog.notes)  # the sequential path ran
    try:
        from gcodeparser import parse_gcode_lines
    except ImportError:
        print("gcodeparser is not installed (pip install gcodeparser): no ratio")
        t_peer = float("nan")
    else:
        t_peer = best_of(lambda: list(parse_gcode_lines(text)), 1)
    print(f"program: {n} lines, sequential path ({len(prog)} moves)")
    print(f"trajgen.parse : {n / t_ours:12,.0f} lines/s  ({t_ours:.2f} s)")
    print(f"gcodeparser   : {n / t_peer:12,.0f} lines/s  ({t_peer:.2f} s)")
    print(f"ratio         : {t_peer / t_ours:.2f}x  (target >= 1x)")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 200_000)
