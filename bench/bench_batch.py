"""Batch throughput: programs per second with 1 and 2 workers and Dask's LocalCluster, and the
cost of ``--resume`` on a finished batch.

Run: ``python bench/bench_batch.py [programs] [retime]`` (default 200 generated CAM-like
X-Y programs of 40 lines and arcs, ``toppra``, the default machine). Each configuration converts the same
programs into a fresh folder (the worker start-up is part of the time, as for a user); the
outputs of every configuration must be the same bytes. Targets: close to 2x with 2 workers on
a 2-core machine; resume on a finished batch under 5 % of a fresh run.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import trajgen  # noqa: E402


def small_program(seed: int, moves: int = 40) -> str:
    """A CAM-like X-Y program of ``moves`` lines and arcs within 20 mm (deterministic)."""
    import numpy as np

    rng = np.random.default_rng(seed)
    out = ["G21 G90 G17 G94 G91.1 G64 P0.005", "G0 X0 Y0"]
    x = y = 0.0
    for k in range(moves):
        nx, ny = np.round(rng.uniform(-20, 20, 2), 3)
        if rng.random() < 0.25:          # a half circle to the new point
            out.append(f"G2 X{nx:.3f} Y{ny:.3f} I{(nx - x) / 2:.4f} J{(ny - y) / 2:.4f} "
                       f"F{int(rng.integers(1000, 4000))}")
        else:
            out.append(f"G1 X{nx:.3f} Y{ny:.3f} F{int(rng.integers(1000, 4000))}")
        x, y = nx, ny
    out.append("M30")
    return "\n".join(out) + "\n"


def run(lib, out, **kw):
    t0 = time.perf_counter()
    s = trajgen.batch([lib], None, out, **kw)
    seconds = time.perf_counter() - t0
    for r in s.failed:
        print(f"  failed: {r['input']}: {r['error']}")
    return seconds, {Path(r["input"]).name: r["output_sha256"] for r in s.records}


def main(n: int = 200, retime: str = "toppra") -> None:
    work = Path(tempfile.mkdtemp(prefix="bench_batch_"))
    try:
        lib = work / "lib"
        lib.mkdir()
        for k in range(n):
            text = small_program(k)
            (lib / f"p{k:04d}.nc").write_text(text)
        options = dict(retime=retime, period=1e-3)
        t1, d1 = run(lib, work / "w1", workers=1, **options)
        t2, d2 = run(lib, work / "w2", workers=2, **options)
        print(f"{n} programs, retime {retime}:")
        print(f"  1 worker : {t1:7.2f} s  {n / t1:6.2f} programs/s")
        print(f"  2 workers: {t2:7.2f} s  {n / t2:6.2f} programs/s  speed-up {t1 / t2:.2f}x")
        try:
            td, dd = run(lib, work / "dask", workers=2, executor="dask", **options)
            print(f"  dask LocalCluster (2 processes): {td:7.2f} s  {n / td:6.2f} programs/s  "
                  f"speed-up {t1 / td:.2f}x")
            assert dd == d1
        except trajgen.TrajgenError as exc:
            print(f"  dask: {exc}")
        tr, _ = run(lib, work / "w2", workers=2, resume=True, **options)
        print(f"  resume on the finished batch: {tr:.3f} s = {100 * tr / t2:.1f} % of a fresh "
              f"2-worker run")
        print(f"  outputs identical across 1 and 2 workers: {d1 == d2}")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 200,
         sys.argv[2] if len(sys.argv) > 2 else "toppra")
