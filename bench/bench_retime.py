"""Retiming: every method on the same toolpaths and limits, in one run.

Run: ``python bench/bench_retime.py``. For the three Sato motions, the PMM toolpaths and a
random CAM-like polyline of 10,000 moves with blending (G64 P0.01) it prints each method's cycle
time, its limit violations at the 1 ms servo period (the limits it promises: sato C v/a/j,
toppra v/a of every axis, jerk-optimal v/a/j of every axis; must be 0) and its solve time, then
jerk-optimal's cycle time against sato's (target: never slower) and toppra's (target: within
10 %), and how jerk-optimal's solve time grows from a 10,000-sample to a 100,000-sample program
(target: under 60 s for 100,000 samples, at most 10x for 10x the samples).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import trajgen  # noqa: E402
from trajgen.retime.core import check_limits  # noqa: E402

METHODS = ["feed", "sato", "toppra", "jerk-optimal"]
CASES = [("sato_3axis_nonuniform", "sato_xyc"), ("sato_xc_circle", "sato_xyc"),
         ("sato_ellipse", "sato_xyc"), ("pmm_rtcp_sweep", "pmm"), ("pmm_rabbit", "pmm")]


def cam_polyline(moves: int, seed: int = 7, step: float = 0.5, feed: float = 3000.0) -> str:
    """A smooth random closed-form curve in XY (a sum of Lissajous terms inside the stroke)
    cut into ``moves`` G1 blocks of ``step`` mm, blended within 0.01 mm, at ``feed`` mm/min:
    CAM output of a 2.5-D contour, about ``moves * step / feed`` minutes long."""
    rng = np.random.default_rng(seed)
    amp = rng.uniform(20, 60, (2, 3))
    freq = rng.integers(1, 6, (2, 3))
    phase = rng.uniform(0, 2 * np.pi, (2, 3))

    def curve(th):
        x = sum(amp[0, k] * np.sin(freq[0, k] * th + phase[0, k]) for k in range(3))
        y = sum(amp[1, k] * np.cos(freq[1, k] * th + phase[1, k]) for k in range(3))
        return x, y

    th = np.linspace(0.0, 2 * np.pi, 200_001)
    x, y = curve(th)
    per_turn = float(np.sum(np.hypot(np.diff(x), np.diff(y))))
    turns = moves * step / per_turn
    th = np.linspace(0.0, 2 * np.pi * turns, 20 * moves + 1)
    x, y = curve(th)
    arc = np.concatenate(([0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))))
    pick = np.minimum(np.searchsorted(arc, np.arange(moves + 1) * (arc[-1] / moves)), x.size - 1)
    px, py = x[pick], y[pick]
    lines = ["G21 G90 G94 G17 G64 P0.01", f"G0 X{px[0]:.4f} Y{py[0]:.4f} Z0 C0",
             f"G1 X{px[1]:.4f} Y{py[1]:.4f} F{feed:g}"]
    lines += [f"X{a:.4f} Y{b:.4f}" for a, b in zip(px[2:], py[2:])]
    return "\n".join(lines + ["M2"]) + "\n"


def promised(method, machine):
    if method == "feed":
        return None
    if method == "sato":
        return ([machine.axis_names.index("C")] if "C" in machine.axis_names else None), (1, 2, 3)
    return None, ((1, 2) if method == "toppra" else (1, 2, 3))


def run(program, machine, method):
    t0 = time.perf_counter()
    r = trajgen.convert(program, machine, retime=method, max_samples=10**8)
    elapsed = time.perf_counter() - t0
    spec = promised(method, r.machine)
    violations = 0
    if spec is not None:
        v, a, j = r.machine.limit_arrays()
        axes, orders = spec
        values = r.trajectory.values
        for order, lim in zip((1, 2, 3), (v, a, j)):
            if order in orders:
                cols = slice(None) if axes is None else axes
                d = np.abs(np.diff(values[:, cols], n=order, axis=0)) / 1e-3 ** order
                violations += int(np.count_nonzero(d > lim[cols] * 1.01))
    others = 0   # sato limits C only: what it leaves over the limits of the other axes
    if method == "sato":
        v, a, j = r.machine.limit_arrays()
        rest = [k for k, name in enumerate(r.machine.axis_names) if name != "C"]
        for order, lim in zip((1, 2, 3), (v, a, j)):
            d = np.abs(np.diff(r.trajectory.values[:, rest], n=order, axis=0)) / 1e-3 ** order
            others += int(np.count_nonzero(d > lim[rest] * 1.01))
    run.others = others
    return r.summary["duration_s"], violations, elapsed, r.summary["samples"]


def main() -> None:
    cases = [(ROOT / "data" / "toolpaths" / machine / f"{name}.nc",
              ROOT / "data" / "machines" / f"{machine}.toml", name) for name, machine in CASES]
    cases.append((cam_polyline(10_000), None, "cam_polyline_10k"))
    print(f"{'toolpath':24s} {'method':13s} {'cycle s':>9s} {'violations':>10s} {'solve s':>8s}"
          f" {'samples':>8s}")
    ok = True
    for program, machine, name in cases:
        times = {}
        for method in METHODS:
            cycle, viol, solve, samples = run(program, machine, method)
            times[method] = cycle
            ok &= viol == 0
            note = f"  (other axes over their limits: {run.others} samples)" \
                if method == "sato" else ""
            print(f"{name:24s} {method:13s} {cycle:9.3f} {viol:10d} {solve:8.2f} {samples:8d}"
                  f"{note}")
        jerk, sato, toppra = times["jerk-optimal"], times["sato"], times["toppra"]
        print(f"{'':24s} jerk-optimal / sato {jerk / sato:.4f} (target <= 1), "
              f"/ toppra {jerk / toppra:.4f} (target <= 1.10)")
    # growth of the jerk-optimal solve time with the program length
    print("jerk-optimal growth:")
    rates = []
    for moves in (1_000, 5_000, 10_000):
        _, _, solve, samples = run(cam_polyline(moves), None, "jerk-optimal")
        rates.append((samples, solve))
        print(f"  {moves:6d} moves, {samples:7d} samples: {solve:7.2f} s "
              f"({samples / solve:,.0f} samples/s)")
    for (n1, t1), (n2, t2) in zip(rates[:-1], rates[1:]):
        print(f"  {n2 / n1:.1f}x the samples took {t2 / t1:.1f}x the time (target: at most "
              f"{n2 / n1:.1f}x)")
    print(f"  {rates[-1][0]:,} samples in {rates[-1][1]:.1f} s (target: 100,000 under 60 s)")
    print("all limits met" if ok else "LIMIT VIOLATIONS (see above)")


if __name__ == "__main__":
    main()
