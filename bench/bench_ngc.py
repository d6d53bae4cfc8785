"""NGC interpreter speed: parse_ngc on a generated program with subroutines and loops.

Run: ``python bench/bench_ngc.py [n_source_lines]`` (default 100,000). The program mixes
subroutines with arguments and local parameters, ``repeat`` and ``while`` loops, ``if`` blocks,
expressions and plain CAM lines. Prints, measured in the same run: lines/s of
``trajgen.ngc.parse_ngc`` (executed flat lines per second, the expansion and the vectorised
parse together), of gcodeparser on the flat equivalent (the same lines, already expanded:
target, parse_ngc at least as fast), their ratio, and the peak memory of the streaming
expansion (flat: it does not grow with the executed lines) and of parse_ngc.
"""

from __future__ import annotations

import sys
import time
import tracemalloc
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from timing import best_of  # noqa: E402

import trajgen  # noqa: E402
from trajgen.ngc import expand, parse_ngc  # noqa: E402


def ngc_program(n_lines: int) -> str:
    """About ``n_lines`` source lines: blocks of a subroutine, a loop that calls it, CAM lines."""
    out = ["%", "(generated NGC program with subroutines and loops)", "G21 G90 G17 G94",
           "G0 X0 Y0 Z5", "F1200", "#<_depth> = -1.0"]
    k = 0
    while len(out) < n_lines - 2:
        out += [
            f"o<pocket{k}> sub",
            "  #<w> = [#1 * 0.5]",
            "  #<h> = [#2 * 0.5]",
            "  G0 X[#3 - #<w>] Y[#4 - #<h>]",
            "  G1 Z#<_depth> F300",
            "  G1 X[#3 + #<w>] F1200",
            "  G1 Y[#4 + #<h>]",
            "  G3 X[#3 - #<w>] Y[#4 + #<h>] I[-#<w>] J0",
            "  G1 Y[#4 - #<h>]",
            "  o<c{k}> if [#1 GT 8]".format(k=k),
            "    G1 X#3 Y#4",
            f"  o<c{k}> endif",
            "  G0 Z5",
            f"o<pocket{k}> endsub",
            "#<i> = 0",
            f"o<loop{k}> while [#<i> LT 4]",
            f"  o<pocket{k}> call [6 + #<i> * 1.5] [4 + #<i>] [{k % 50} * 20 + #<i> * 3] "
            f"[{k % 37} * 10]",
            "  #<i> = [#<i> + 1]",
            f"o<loop{k}> endwhile",
            f"o<r{k}> repeat [3]",
            "  G91 G1 X0.5 Y0.25",
            f"o<r{k}> endrepeat",
            "G90",
        ]
        for j in range(12):
            out.append(f"X{(k * 7 + j * 13) % 200 - 100:.4f} Y{(k * 11 + j * 5) % 200 - 100:.4f}"
                       f" Z{(j % 5) - 2:.3f}")
        k += 1
    out += ["M2", "%"]
    return "\n".join(out) + "\n"


def main(n_lines: int = 100_000) -> None:
    text = ngc_program(n_lines)
    n_source = text.count("\n")
    flat_lines = [t for _, t in expand(text)]
    n_flat = len(flat_lines)
    flat_text = "\n".join(flat_lines) + "\n"
    print(f"program: {n_source:,} source lines, {n_flat:,} executed flat lines")

    t_ours = best_of(lambda: parse_ngc(text), 3)
    program = parse_ngc(text)
    t0 = time.perf_counter()
    for _ in expand(text):
        pass
    t_expand = time.perf_counter() - t0
    try:
        from gcodeparser import parse_gcode_lines
    except ImportError:
        print("gcodeparser is not installed (pip install gcodeparser): no ratio")
        t_peer = float("nan")
    else:
        t_peer = best_of(lambda: list(parse_gcode_lines(flat_text)), 3)

    tracemalloc.start()
    for _ in expand(text):
        pass
    _, peak_stream = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    tracemalloc.start()
    parse_ngc(text)
    _, peak_parse = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    print(f"parse_ngc        : {n_flat / t_ours:12,.0f} lines/s  ({t_ours:.2f} s, "
          f"{len(program):,} moves; expansion alone {n_flat / t_expand:,.0f} lines/s)")
    print(f"gcodeparser flat : {n_flat / t_peer:12,.0f} lines/s  ({t_peer:.2f} s)")
    print(f"ratio            : {t_peer / t_ours:.2f}x  (target >= 1x)")
    # a program that names a machine parameter is lowered as it is expanded (the parameter
    # reads the machine state of the lines before it): trajgen.parse's path for it
    machine_text = "#<start_x> = #5420\n" + text
    t_machine = best_of(lambda: trajgen.parse(machine_text), 3)
    print(f"naming #5420     : {n_flat / t_machine:12,.0f} lines/s  ({t_machine:.2f} s, "
          f"trajgen.parse, lowered as expanded; {t_peer / t_machine:.2f}x gcodeparser)")
    print(f"peak memory: streaming expand {peak_stream / 2**20:.1f} MiB (the source text is "
          f"{len(text) / 2**20:.1f} MiB); parse_ngc {peak_parse / 2**20:.0f} MiB")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 100_000)
