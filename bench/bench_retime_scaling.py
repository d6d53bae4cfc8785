"""Retiming cost against program length on generated CAM polylines (G64, 0.5 mm chords).

Run: ``python bench/bench_retime_scaling.py [--moves 5000 20000] [--methods ...]``. For each
size and method it converts the program on ``vmc_xyc`` (default blending, nothing written)
and prints the wall time, the written samples per wall second, that figure over real time at
1 ms ("x RT"; targets: jerk-limited >= 20, toppra and sato >= 100), the cycle time over
TOPP-RA's of the same run, and the violations of the promised limits by differences (every
method's file is written although it leaves a limit it does not promise: toppra's jerk). The last
column is the wall time over the smallest size's, over the ratio of sizes: 1.0 is linear.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import trajgen  # noqa: E402
from bench_retime import cam_polyline  # noqa: E402
from trajgen.pipeline import promised_limits  # noqa: E402
from trajgen.retime.core import check_limits  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--moves", nargs="+", type=int, default=[5000, 20000])
    ap.add_argument("--methods", nargs="+", default=["toppra", "sato", "jerk-fir"])
    args = ap.parse_args()
    machine = trajgen.load_machine(ROOT / "data" / "machines" / "vmc_xyc.toml")
    v, a, j = machine.limit_arrays()
    first = {}
    for method in args.methods:     # imports and numba's compile (cached) out of the timing
        trajgen.convert("G21 G90 G1 X1 Y1 F600\nX2 Y1.5\nM2", machine, retime=method,
                        allow_limit_exceed=True)   # toppra leaves the jerk (not promised)
    print(f"{'moves':>7s} {'method':10s} {'wall s':>8s} {'samples':>9s} {'smp/s':>8s} "
          f"{'x RT':>6s} {'/toppra':>7s} {'viol':>5s} {'linear':>6s}")
    for n in args.moves:
        text = cam_polyline(n).replace(" G64 P0.01", " G64")   # the machine's tolerance
        bound = None
        for method in ["toppra"] + [m for m in args.methods if m != "toppra"]:
            t0 = time.perf_counter()
            r = trajgen.convert(text, machine, retime=method, allow_limit_exceed=True)
            values = r.trajectory.values
            wall = time.perf_counter() - t0
            axes, orders = promised_limits(method, machine)
            worst = check_limits(values, 1e-3, v, a, j, orders=orders, axes=axes)
            bound = bound or r.time_law.duration
            key = method
            first.setdefault(key, (n, wall))
            lin = (wall / first[key][1]) / (n / first[key][0])
            sps = r.time_law.n_samples / wall
            if method in args.methods:
                print(f"{n:7d} {method:10s} {wall:8.2f} {r.time_law.n_samples:9d} {sps:8.0f} "
                      f"{sps / 1000:6.1f} {r.time_law.duration / bound:7.3f} "
                      f"{0 if worst is None else 1:5d} {lin:6.2f}", flush=True)


if __name__ == "__main__":
    main()
