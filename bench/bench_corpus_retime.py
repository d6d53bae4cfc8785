"""Retiming the real programs of the corpus: program x method, each run in its own subprocess.

Run: ``python bench/bench_corpus_retime.py [--corpus DIR] [--timeout 120] [--methods ...]
[--only SUBSTRING] [--json ROWS] [--summary-of ROWS]``. Every program of the corpus that parses is converted
(``trajgen.convert``, default options of the main job, nothing written) on a machine whose
axes and strokes fit it: XYZ and XYZC on ``vmc_xyc``, A / AC on ``trt_ac``, B / BC on
``trt_bc``; a program that leaves that machine's stroke runs again on the same machine with its
linear strokes widened to fit (the row says ``strokes +-N mm``; limits unchanged). Each (program, method) runs in a subprocess with a wall-clock budget, so one slow
program does not stall the matrix. Per run it prints the result (ok, the error's first line,
or TIMEOUT), the wall time of the conversion (parse excluded), the written samples per wall
second (and that figure over the 1 kHz real-time rate: "x RT"), the cycle time against
TOPP-RA's velocity/acceleration-only time on the same program (a lower bound for the jerk
limited methods), and the limit violations counted here, independently of the retimers, by
finite differences of the sampled commands at the servo period (the limits each method
promises: toppra v, a of every axis; sato v, a, j of C; the jerk-limited ones v, a, j of every
axis; a sample counts when it exceeds a limit by more than the project's 1 % margin).

The summary gives per method the programs converted, those with zero violations, the
written samples per wall second over them, and the median and largest ratio of its cycle time
to TOPP-RA's and to sato's on the programs both converted (``--summary-of`` prints it again
from an earlier run's ``--json`` rows). The corpus is read in place (never copied). The machine is shared: wall times are noisy and
the ratios between methods of one run are what to compare.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

CORPUS = Path("/work/shared/corpus")
METHODS = ["sato", "toppra", "jerk-optimal", "jerk-fir"]
SUFFIXES = {".ngc", ".nc", ".tap", ".gcode"}
MARGIN = 1.01


def programs(corpus: Path) -> list[Path]:
    out = []
    for p in sorted(corpus.rglob("*")):
        if p.is_file() and p.suffix.lower() in SUFFIXES and "/bad/" not in str(p):
            out.append(p)
    return out


def pick_machine(prog) -> str | None:
    """The machine file for the axes the program moves (None: no shipped machine fits)."""
    import numpy as np

    from trajgen.gcode import AXES

    if not len(prog):
        return None
    used = {w for j, w in enumerate(AXES)
            if np.any(prog.start[:, j] != 0) or np.any(prog.end[:, j] != 0)}
    rot = used & {"A", "B", "C"}
    if rot <= {"C"}:
        return "vmc_xyc"
    if rot <= {"A", "C"}:
        return "trt_ac"
    if rot <= {"B", "C"}:
        return "trt_bc"
    return None


def _child_probe(path: str) -> dict:
    from trajgen.gcode import parse

    t0 = time.perf_counter()
    prog = parse(Path(path))
    return {"moves": len(prog), "machine": pick_machine(prog),
            "parse_s": time.perf_counter() - t0}


def _violations(commands, mach, period, method) -> tuple[int, float]:
    """(samples over a promised limit by more than MARGIN, worst ratio) by differences."""
    import numpy as np

    from trajgen.pipeline import promised_limits

    spec = promised_limits(method, mach)
    if spec is None:
        return 0, 0.0
    axes, orders = spec
    v, a, j = mach.limit_arrays()
    lims = {1: v, 2: a, 3: j}
    cols = np.arange(v.size) if axes is None else np.asarray(axes, dtype=int)
    if cols.size == 0:
        return 0, 0.0
    count, worst = 0, 0.0
    tail = None                     # the last three rows of the previous chunk
    for _, values in commands.chunks(1 << 18):
        block = values[:, cols] if tail is None else np.vstack([tail, values[:, cols]])
        for order in orders:
            if block.shape[0] <= order:
                continue
            d = np.abs(np.diff(block, n=order, axis=0)) / period ** order
            if tail is not None:    # rows wholly in the previous chunk were counted there
                d = d[tail.shape[0] - order:]
            r = d / lims[order][cols]
            count += int(np.count_nonzero(r.max(axis=1) > MARGIN))
            worst = max(worst, float(r.max(initial=0.0)))
        tail = block[-3:]
    return count, worst


def _child_run(path: str, machine: str, method: str, max_samples: int) -> dict:
    from trajgen import LimitError, convert
    from trajgen.gcode import parse
    from trajgen.machine import load_machine
    from trajgen._resources import data_path

    prog = parse(Path(path))
    mach = load_machine(data_path("machines", machine + ".toml"))
    widened = None
    t0 = time.perf_counter()
    # the limits a method does not promise (toppra's jerk, sato's axes other than C) are
    # written anyway: the violations of those it promises are counted here, independently
    try:
        res = convert(prog, mach, retime=method, max_samples=max_samples,
                      allow_limit_exceed=True)
    except LimitError as exc:
        if exc.quantity != "position":
            raise
        # a program made for a larger machine (or in another frame): the same machine with
        # its linear strokes widened to fit, the time spent on the refused run not counted
        mach, widened = _widened(prog, mach)
        t0 = time.perf_counter()
        res = convert(prog, mach, retime=method, max_samples=max_samples,
                      allow_limit_exceed=True)
    n = 0
    for t, _ in res.commands.chunks(1 << 18):   # what a writer does, without the file
        n += len(t)
    wall = time.perf_counter() - t0
    count, worst = _violations(res.commands, mach, 1e-3, method)
    return {"result": "ok", "wall_s": wall, "samples": n, "cycle_s": res.time_law.duration,
            "violations": count, "worst_ratio": worst,
            "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "warnings": len(res.warnings), "strokes_widened_mm": widened}


def _widened(prog, mach):
    """``mach`` with every linear axis's stroke symmetric about 0 and twice the program's
    largest linear coordinate plus 1 m (room for a rotary table's turn), and that half-stroke
    (mm)."""
    import numpy as np

    reach = float(np.nanmax(np.abs(np.vstack([prog.start[:, :3], prog.end[:, :3]]))))
    half = float(np.ceil(2 * reach + 1000.0))
    linear = [n for n in mach.axis_names if mach.axes[n].in_file_units()["units"] == "mm"]
    return mach.with_limits({f"{n}.{k}": v for n in linear
                             for k, v in (("min", -half), ("max", half))}), half


def child(argv: list[str]) -> None:
    kind = argv[0]
    try:
        if kind == "probe":
            out = _child_probe(argv[1])
        else:
            out = _child_run(argv[1], argv[2], argv[3], int(argv[4]))
    except Exception as exc:  # noqa: BLE001 - the bench reports every failure as a row
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        out = {"result": f"{type(exc).__name__}: {msg}"[:160]}
    print("@@" + json.dumps(out))


def _spawn(args: list[str], timeout: float) -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    t0 = time.perf_counter()
    try:
        proc = subprocess.run([sys.executable, __file__, "--child", *args], env=env,
                              capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"result": f"TIMEOUT {timeout:g}s", "wall_s": time.perf_counter() - t0}
    for line in proc.stdout.splitlines():
        if line.startswith("@@"):
            return json.loads(line[2:])
    err = (proc.stderr.strip().splitlines() or ["no output"])[-1]
    return {"result": f"crash: {err}"[:160]}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--corpus", type=Path, default=CORPUS)
    ap.add_argument("--timeout", type=float, default=120.0)
    ap.add_argument("--methods", nargs="+", default=METHODS)
    ap.add_argument("--only", default="")
    ap.add_argument("--max-samples", type=int, default=500_000_000)
    ap.add_argument("--json", type=Path, help="also write the rows as JSON lines here")
    ap.add_argument("--summary-of", type=Path,
                    help="only print the summary of the rows of an earlier run's --json")
    args = ap.parse_args()
    if args.summary_of:
        rows = [json.loads(x) for x in args.summary_of.read_text().splitlines() if x.strip()]
        summarise(rows, list(dict.fromkeys(r["method"] for r in rows)))
        return
    print(f"corpus {args.corpus}; timeout {args.timeout:g} s per run; 1 ms servo period; "
          f"violations: samples over a promised limit by > {100 * (MARGIN - 1):g} %; load "
          f"average {os.getloadavg()[0]:.2f} (1 min)")
    rows = []
    hdr = (f"{'program':38s} {'machine':8s} {'moves':>7s} {'method':13s} {'result':10s} "
           f"{'wall s':>8s} {'samples':>10s} {'smp/s':>9s} {'x RT':>6s} {'cycle s':>9s} "
           f"{'/toppra':>7s} {'viol':>5s}")
    print(hdr)
    for path in programs(args.corpus):
        if args.only and args.only not in str(path):
            continue
        name = path.name[:38]
        probe = _spawn(["probe", str(path)], args.timeout)
        if "moves" not in probe:
            print(f"{name:38s} {'-':8s} {'-':>7s} {'-':13s} does not parse: {probe['result']}")
            continue
        if probe["machine"] is None or probe["moves"] == 0:
            print(f"{name:38s} {'-':8s} {probe['moves']:7d} {'-':13s} skipped (no machine "
                  f"fits its axes)" if probe["moves"] else f"{name:38s} no motion")
            continue
        results = {}
        order = ["toppra"] + [m for m in args.methods if m != "toppra"] \
            if "toppra" in args.methods else args.methods
        for method in order:
            r = _spawn(["run", str(path), probe["machine"], method, str(args.max_samples)],
                       args.timeout)
            results[method] = r
        bound = results.get("toppra", {}).get("cycle_s")
        for method in args.methods:
            r = results[method]
            ok = r["result"] == "ok"
            sps = r["samples"] / r["wall_s"] if ok and r["wall_s"] > 0 else None
            ratio = r["cycle_s"] / bound if ok and bound else None
            result = "ok" if ok else r["result"]
            if ok and r.get("strokes_widened_mm"):
                result = f"ok (strokes +-{r['strokes_widened_mm']:g} mm)"
            print(f"{name:38s} {probe['machine']:8s} {probe['moves']:7d} {method:13s} "
                  f"{result[:60]:10s} "
                  f"{r.get('wall_s', float('nan')):8.2f} "
                  f"{r.get('samples', 0):10d} {sps or 0:9.0f} {(sps or 0) / 1000:6.1f} "
                  f"{r.get('cycle_s', float('nan')):9.2f} "
                  f"{ratio if ratio else float('nan'):7.3f} {r.get('violations', -1):5d}",
                  flush=True)
            rows.append({"program": str(path.relative_to(args.corpus)),
                         "machine": probe["machine"], "moves": probe["moves"],
                         "method": method, **r})
    if args.json:
        args.json.write_text("".join(json.dumps(r) + "\n" for r in rows))
    print()
    summarise(rows, args.methods)


def summarise(rows: list[dict], methods: list[str]) -> None:
    """Per method: converted, clean, samples per wall second over the converted programs, and
    the distribution of its cycle time over each peer's on the programs both converted."""
    import numpy as np

    print(f"load average {os.getloadavg()[0]:.2f} (1 min) at the end of the run")
    cycle = {(r["program"], r["method"]): r["cycle_s"] for r in rows if r["result"] == "ok"}
    for method in methods:
        mine = [r for r in rows if r["method"] == method]
        ok = [r for r in mine if r["result"] == "ok"]
        clean = [r for r in ok if r["violations"] == 0]
        wall = sum(r["wall_s"] for r in ok)
        samples = sum(r["samples"] for r in ok)
        line = (f"{method:13s}: {len(ok)}/{len(mine)} converted, {len(clean)} with zero "
                f"violations, {samples:,} samples in {wall:.1f} s "
                f"({samples / wall if wall else 0:,.0f} samples/s)")
        for peer in ("toppra", "sato"):
            if peer == method or peer not in methods:
                continue
            ratios = [cycle[(r["program"], method)] / cycle[(r["program"], peer)]
                      for r in ok if (r["program"], peer) in cycle]
            if ratios:
                line += (f"; cycle / {peer} median {np.median(ratios):.3f} max "
                         f"{np.max(ratios):.3f} (n {len(ratios)})")
        print(line)


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        child(sys.argv[2:])
    else:
        main()
