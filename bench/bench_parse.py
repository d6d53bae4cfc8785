"""Parse speed: trajgen against gcodeparser on the same generated 1,000,000-line program.

Run: ``python bench/bench_parse.py [n_lines]``. Prints lines/s of both, their ratio (target: at
least 5x) and trajgen's peak memory for the file (target: under 1 GiB). trajgen interprets the
modal state (motion, units, distance modes, feed); gcodeparser only splits words, drops modal
continuation lines and reads G91.1 as G91.
"""

from __future__ import annotations

import resource
import sys
import tracemalloc
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from gen_program import cam_like_program  # noqa: E402
from timing import best_of  # noqa: E402

import trajgen  # noqa: E402


def main(n_lines: int = 1_000_000) -> None:
    text = cam_like_program(n_lines)
    print(f"program: {n_lines} lines, {len(text) / 1e6:.1f} MB")
    t_ours = best_of(lambda: trajgen.parse(text), 3)
    program = trajgen.parse(text)
    try:
        from gcodeparser import parse_gcode_lines
    except ImportError:
        print("gcodeparser is not installed (pip install gcodeparser): no ratio")
        t_peer = float("nan")
    else:
        t_peer = best_of(lambda: list(parse_gcode_lines(text)), 1)
    tracemalloc.start()
    trajgen.parse(text)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"trajgen.parse : {n_lines / t_ours:12,.0f} lines/s  ({t_ours:.2f} s, {len(program)} moves)")
    print(f"gcodeparser   : {n_lines / t_peer:12,.0f} lines/s  ({t_peer:.2f} s)")
    print(f"ratio         : {t_peer / t_ours:.1f}x  (target >= 5x)")
    print(f"peak memory of trajgen.parse (numpy + Python allocations): {peak / 2**20:.0f} MiB "
          f"(target < 1024 MiB); process max RSS {rss:.0f} MiB")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 1_000_000)
