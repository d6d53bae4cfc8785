"""Batch throughput: the process pool and Dask's LocalCluster side by side on 1 and 2 workers,
the cost of ``--resume`` on a finished batch, the dask per-task overhead and payload, an
extrapolation to 32 workers on 8 hosts, and peak memory of client and worker on a large output.

Run: ``python bench/bench_batch.py [programs] [retime]`` (default 200 generated CAM-like
X-Y programs of 40 lines and arcs, ``toppra`` uncompensated, the default machine; the bench
measures the batch's machinery, so it asks for a fast method by name with
``allow_limit_exceed``: TOPP-RA does not keep the jerk). Each configuration converts the same
programs into a fresh folder (the worker start-up is part of the time, as for a user); the
outputs of every configuration must be the same bytes. Targets: close to 2x with 2 workers on
a 2-core machine (pool and dask); resume on a finished batch under 5 % of a fresh run.
``python bench/bench_batch.py --memory [MB]`` only measures peak memory (VmHWM) of the client
and of a dask worker while one output of about MB megabytes travels back in chunks.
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

#: the throughput of the batch, not of a method: uncompensated, the limits TOPP-RA (or feed)
#: leaves behind written with a warning instead of an error
MECHANICS = {"compensate": "none", "allow_limit_exceed": True}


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


def dask_overhead(n: int = 200) -> tuple[float, int, float]:
    """(seconds of scheduling per task beyond the conversion, bytes of a task's payload,
    seconds of a tiny conversion) on a 1-worker LocalCluster, measured."""
    import pickle

    from dask.distributed import Client, LocalCluster

    import dask

    tb = sys.modules["trajgen.batch"]
    task = {"input": "x.nc", "program": small_program(0).encode(), "input_sha256": "",
            "machine": None, "machine_sha256": "bench-tiny",
            "options": {**tb.DEFAULT_OPTIONS, **MECHANICS, "retime": "toppra"},
            "options_hash": "", "output": "x", "outdir": None}
    tiny = {**task, "program": b"G21 G90 G1 X1 Y1 F600\nG1 X2\nM2\n"}
    payload = len(pickle.dumps(task))
    with dask.config.set(tb.WORKER_CONFIG):
        cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                               dashboard_address=None)
    with cluster, Client(cluster) as client:
        client.submit(tb.run_task, tiny, pure=False).result()     # imports, machine
        t0 = time.perf_counter()
        recs = [client.submit(tb.run_task, tiny, pure=False).result() for _ in range(n)]
        per_task = (time.perf_counter() - t0) / n
    work = sum(r["seconds"] for r in recs) / n
    return per_task - work, payload, work


def extrapolate(t_task: float, overhead: float, payload: int, n: int = 200,
                hosts: int = 8, per_host: int = 4, link: float = 100e6 / 8,
                output: int = 600_000) -> None:
    """What 32 workers on 8 hosts would give for ``n`` programs: the scheduler hands out
    tasks one after the other (``overhead`` each, serial), the payload and the output
    cross a ``link`` (bytes/s, default 100 Mbit/s) of the client, the work is parallel."""
    workers = hosts * per_host
    for programs in (n, 10 * n):
        for how, back in (("sent back to the client", output), ("written to a URL", 0)):
            serial = programs * (overhead + (payload + back) / link)
            parallel = programs * t_task / workers
            wall = max(serial, parallel) + min(serial, parallel) / workers
            one = programs * t_task
            print(f"  extrapolation, {programs} programs on {workers} workers ({hosts} hosts), "
                  f"outputs {how}: {wall:7.1f} s vs {one:7.1f} s on one worker = "
                  f"{one / wall:4.1f}x (scheduling + transfer {serial:.1f} s, conversion "
                  f"{parallel:.1f} s)")


def main(n: int = 200, retime: str = "toppra") -> None:
    work = Path(tempfile.mkdtemp(prefix="bench_batch_"))
    try:
        lib = work / "lib"
        lib.mkdir()
        for k in range(n):
            text = small_program(k)
            (lib / f"p{k:04d}.nc").write_text(text)
        options = dict(retime=retime, period=1e-3, **MECHANICS)
        times, digests = {}, {}
        for executor in ("process", "dask"):
            for workers in (1, 2):
                try:
                    times[executor, workers], digests[executor, workers] = run(
                        lib, work / f"{executor}{workers}", workers=workers,
                        executor=executor, **options)
                    print(f"  ... {executor} {workers}: {times[executor, workers]:.1f} s",
                          flush=True)
                except trajgen.TrajgenError as exc:
                    print(f"  {executor}: {exc}")
        t1 = times["process", 1]
        print(f"{n} programs, retime {retime} (ratios against the 1-worker pool, same run):")
        for (executor, workers), t in times.items():
            name = "pool" if executor == "process" else "dask LocalCluster"
            print(f"  {name:18s} {workers} worker{'s' if workers > 1 else ' '}: {t:7.2f} s  "
                  f"{n / t:6.2f} programs/s  speed-up {t1 / t:.2f}x")
        if ("dask", 2) in times:
            print(f"  dask / pool on 2 workers: {times['process', 2] / times['dask', 2]:.2f}")
        print(f"  outputs identical across executors and workers: "
              f"{all(d == digests['process', 1] for d in digests.values())}")
        tr, _ = run(lib, work / "process2", workers=2, resume=True, **options)
        print(f"  resume on the finished batch: {tr:.3f} s = "
              f"{100 * tr / times['process', 2]:.1f} % of a fresh 2-worker run")
        if ("dask", 2) in times:
            overhead, payload, tiny = dask_overhead()
            print(f"  dask per-task overhead {1e3 * overhead:.1f} ms (scheduler round trip, "
                  f"tiny conversion {1e3 * tiny:.1f} ms), task payload {payload} bytes")
            out = sum(f.stat().st_size for f in (work / "dask2").glob("*.csv")) / n
            extrapolate(t1 / n, overhead, payload, n, output=int(out))
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _vmhwm_kb() -> int:
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    return 0


def memory(mb: float = 200.0) -> None:
    """Peak memory (VmHWM) of this client and of a dask worker while one program's output of
    about ``mb`` MB is converted on the worker and streamed back in CHUNK pieces."""
    import dask
    from dask.distributed import Client, LocalCluster

    tb = sys.modules["trajgen.batch"]
    rows = int(mb * 1e6 / 56)                       # about 56 bytes per CSV row
    # 100 mm lines at 6000 mm/min: one second (1000 rows) each, back and forth
    zigzag = "\n".join(f"G1 X{100 * (k % 2)} Y{10 * (k % 3)}" for k in range(rows // 1000))
    text = f"G21 G90 G94 G64 P0.01\nG1 X0 Y0 F6000\n{zigzag}\nM2\n"
    work = Path(tempfile.mkdtemp(prefix="bench_batch_mem_"))
    try:
        (work / "lib").mkdir()
        (work / "lib" / "long.nc").write_text(text)
        with dask.config.set(tb.WORKER_CONFIG):
            cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                   dashboard_address=None)
        with cluster, Client(cluster) as client:
            base = _vmhwm_kb()
            worker_base = list(client.run(_vmhwm_kb).values())[0]
            s = trajgen.batch([work / "lib"], None, work / "out", executor="dask",
                              scheduler=cluster.scheduler_address, max_samples=10 ** 9,
                              retime="feed", **MECHANICS)
            worker = list(client.run(_vmhwm_kb).values())[0]
        size = (work / "out" / "long.csv").stat().st_size if s.ok else 0
        print(f"one output of {size / 1e6:.0f} MB sent back in {tb.CHUNK >> 20} MB chunks: "
              f"client VmHWM {base / 1e3:.0f} -> {_vmhwm_kb() / 1e3:.0f} MB, worker VmHWM "
              f"{worker_base / 1e3:.0f} -> {worker / 1e3:.0f} MB "
              f"({s.failed[0]['error'] if s.failed else 'ok'})")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    if sys.argv[1:2] == ["--memory"]:
        memory(float(sys.argv[2]) if len(sys.argv) > 2 else 200.0)
    else:
        main(int(sys.argv[1]) if len(sys.argv) > 1 else 200,
             sys.argv[2] if len(sys.argv) > 2 else "toppra")
