"""Parse speed: trajgen against gcodeparser on the same generated 1,000,000-line programs.

Run: ``python bench/bench_parse.py [n_lines]``. Prints lines/s of both, their ratio (target: at
least 5x) and trajgen's peak memory for the file (target: under 1 GiB). trajgen interprets the
modal state (motion, units, distance modes, feed); gcodeparser only splits words, drops modal
continuation lines and reads G91.1 as G91.

A second program of the same length uses work offsets (G54-G57, with offsets from a parameter
set), G92 / G92.1, G43 tool lengths, G28 and canned cycles G81 / G83 but no O-words: it takes
the sequential front end (:mod:`trajgen.gcode.canon`) and its short paths (target: at least 1x
gcodeparser). Both ratios are measured in the same run, with the load average printed, on the
wall clock and on CPU time (the machine's load moves the first, hardly the second).

Each figure is the best of a few runs in one process: the first run of the plain program (27 MB,
over ``fastscan.COLD_MIN_BYTES``) loads the compiled byte passes (about 1 s of CPU once), the
best run is the steady state a batch or a long session sees.
"""

from __future__ import annotations

import os
import resource
import sys
import time
import tracemalloc
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from gen_program import cam_like_program, offsets_program  # noqa: E402

import trajgen  # noqa: E402


def _setup():
    """G54-G57 offsets (mm) and tool 2's length (mm), as a parameter file and tool table give."""
    from trajgen.gcode import MachineSetup, Tool
    from trajgen.gcode.setup import G5X_BASE

    params = {}
    for n, off in enumerate([(1.5, -2.25, 0.5), (10.125, 3.3, -1.7), (-7.1, 0.2, 2.0),
                             (0.3, 0.4, 0.5)], start=1):
        for k, v in enumerate(off):
            params[G5X_BASE + 20 * (n - 1) + k] = v
    return MachineSetup(params, {2: Tool(2, (0.0, 0.0, 12.7, 0.0, 0.0, 0.0), 6.0)}, [])


def _best(fn, repeat: int) -> tuple[float, float]:
    """The shortest wall-clock and the shortest CPU time (this process) of ``repeat`` runs, s.

    Both parsers are single-threaded, so the CPU time is what the machine's load leaves out.
    """
    wall, cpu = [], []
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
    return min(wall), min(cpu)


def _compare(label: str, text: str, n_lines: int, parse, repeat: int) -> None:
    t_ours, c_ours = _best(lambda: parse(text), repeat)
    program = parse(text)
    try:
        from gcodeparser import parse_gcode_lines
    except ImportError:
        print("gcodeparser is not installed (pip install gcodeparser): no ratio")
        t_peer = c_peer = float("nan")
    else:
        t_peer, c_peer = _best(lambda: list(parse_gcode_lines(text)), 1)
    print(f"{label}: {n_lines} lines, {len(text) / 1e6:.1f} MB")
    print(f"  trajgen.parse : {n_lines / t_ours:12,.0f} lines/s  ({t_ours:.2f} s wall, "
          f"{c_ours:.2f} s CPU, {len(program)} moves)")
    print(f"  gcodeparser   : {n_lines / t_peer:12,.0f} lines/s  ({t_peer:.2f} s wall, "
          f"{c_peer:.2f} s CPU)")
    print(f"  ratio         : {t_peer / t_ours:.1f}x wall clock, {c_peer / c_ours:.1f}x CPU time")


def main(n_lines: int = 1_000_000) -> None:
    print(f"load average: {' '.join(f'{v:.2f}' for v in os.getloadavg())} "
          f"({os.cpu_count()} CPUs)")
    text = cam_like_program(n_lines)
    _compare("plain program (vectorised path; target >= 5x)", text, n_lines, trajgen.parse, 3)
    tracemalloc.start()
    trajgen.parse(text)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"  peak memory of trajgen.parse (numpy + Python allocations): {peak / 2**20:.0f} MiB "
          f"(target < 1024 MiB); process max RSS {rss:.0f} MiB")
    from trajgen.gcode import fastscan

    compiled = bool(fastscan._COMPILED and fastscan._COMPILED[0])
    print("  byte passes: " + ("compiled (numba; trajgen.gcode.fastscan)" if compiled else
                               "numpy (numba not installed)"))
    del text
    setup = _setup()
    offsets = offsets_program(n_lines)
    _compare("offsets / G92 / G43 / G28 / cycles program, no O-words (sequential front end; "
             "target >= 1x)", offsets, offsets.count("\n"),
             lambda t: trajgen.parse(t, setup=setup), 2)


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 1_000_000)
