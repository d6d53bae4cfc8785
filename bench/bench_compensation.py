"""The defaults as a user gets them: ``trajgen convert P -m M --simulate`` on every shipped
toolpath with its machine, and what it costs.

Run: ``python bench/bench_compensation.py [toolpath ...] [--optimal] [--strategies]``
(default: the five shipped ones).

For each toolpath (sato_* on sato_xyc.toml, pmm_* on pmm.toml) it runs the command line itself
(a subprocess: exactly what a user runs, with the defaults) and prints:

- the exit status and the wall time (targets: X-C circle < 20 s, PMM rabbit < 60 s, RTCP
  sweep < 120 s), and beside it the wall time of the uncompensated run of the same time law
  in this process (the peer: the machine is noisy);
- the limit violations of the written file, counted here independently by differences of the
  CSV's values at the servo period against the machine file's v, a, j (1 % margin) and stroke;
- the contour error on the twin (max, RMS, um) from the run's ``metrics.json``, and the cut
  against the same time law uncompensated (``ConvertOptions.from_metadata`` of the file's
  header with ``compensate="none"``: the same path, law, smoothing and headroom factor);
- the cycle time against ``feed`` (the programmed feed, limits ignored).

``--optimal`` adds ``--compensate optimal`` on the X-C circle (target < 40 s);
``--strategies`` every strategy on the default law (the table of the README).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import trajgen  # noqa: E402
from trajgen.options import ConvertOptions  # noqa: E402

TOOLPATHS = {"sato_xc_circle": "sato_xyc", "sato_ellipse": "sato_xyc",
             "sato_3axis_nonuniform": "sato_xyc", "pmm_rabbit": "pmm",
             "pmm_rtcp_sweep": "pmm"}
TARGET_S = {"sato_xc_circle": 20.0, "pmm_rabbit": 60.0, "pmm_rtcp_sweep": 120.0}


def violations(path: Path, machine) -> dict:
    """``{"X.j": count, ...}``: samples whose |d^k x / dt^k| by differences exceeds the
    machine file's limit by more than 1 %, and samples outside the stroke (``X.stroke``)."""
    traj = trajgen.read(path)
    period = float(traj.metadata.get("period_s", traj.t[1] - traj.t[0]))
    out = {}
    for i, name in enumerate(traj.names):
        lim = machine.axes[name]
        x = traj.values[:, i]
        for order, (q, limit) in enumerate((("v", lim.v_max), ("a", lim.a_max),
                                            ("j", lim.j_max)), start=1):
            d = np.abs(np.diff(x, n=order)) / period ** order
            out[f"{name}.{q}"] = int(np.sum(d > limit * 1.01))
        lo = -np.inf if lim.min is None else lim.min
        hi = np.inf if lim.max is None else lim.max
        out[f"{name}.stroke"] = int(np.sum((x < lo - 1e-9) | (x > hi + 1e-9)))
    return out


def cli(program: Path, machine_file: Path, out: Path, *extra: str):
    """``trajgen convert PROGRAM -m MACHINE --simulate -o OUT`` in a subprocess."""
    cmd = [sys.executable, "-c", "from cli.main import main; main()", "convert", str(program),
           "-m", str(machine_file), "--simulate", "-q", "-o", str(out), *extra]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT,
                          env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    return proc, time.perf_counter() - t0


def toolpath(name: str, machine_name: str, extra=(), label="defaults") -> None:
    machine_file = ROOT / "data" / "machines" / f"{machine_name}.toml"
    machine = trajgen.load_machine(machine_file)
    program = ROOT / "data" / "toolpaths" / machine_name / f"{name}.nc"
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        proc, wall = cli(program, machine_file, out, *extra)
        target = TARGET_S.get(name) if not extra else (40.0 if name == "sato_xc_circle"
                                                        else None)
        head = f"{name} ({machine_name}, {label}): exit {proc.returncode}, {wall:.1f} s" + \
            (f" (target {target:g} s)" if target else "")
        if proc.returncode != 0:
            print(head + f"\n  stderr: {proc.stderr.strip()}", flush=True)
            return
        written = out / f"{name}.csv"
        metrics = json.loads((out / f"{name}_report" / "metrics.json").read_text())
        counts = violations(written, machine)
        bad = {k: v for k, v in counts.items() if v}
        commands = trajgen.read(written)
    # the comparison only: the averaged law alone may exceed a jerk limit the compensated
    # command keeps (the averaging's spline), so it is allowed to
    base_opts = ConvertOptions.from_metadata(commands.metadata, compensate="none",
                                             allow_limit_exceed=True)
    t0 = time.perf_counter()
    base = trajgen.convert(program, machine, base_opts)
    base_sim = trajgen.simulate(base, machine, program, plots=False)
    peer = time.perf_counter() - t0
    feed = trajgen.convert(program, machine, retime="feed", compensate="none",
                           allow_limit_exceed=True)
    mx, rms = metrics["contour_error_max_um"], metrics["contour_error_rms_um"]
    bmx, brms = base_sim.metrics["contour_error_max_um"], base_sim.metrics["contour_error_rms_um"]
    duration = float(commands.metadata["duration_s"])
    print(f"{head}; uncompensated run of the same law {peer:.1f} s "
          f"(x{wall / max(peer, 1e-9):.2f})\n"
          f"  {commands.metadata['retime']} + {commands.metadata['compensate']}, time scale "
          f"{float(commands.metadata['time_scale']):.4g}, timed on "
          f"{commands.metadata.get('timing_limits') or 'the machine limits'}: violations by differences "
          f"{sum(counts.values())} {bad or ''}\n"
          f"  contour error max {mx:.4g} um, rms {rms:.4g} um; uncompensated {bmx:.4g} / "
          f"{brms:.4g} um: cut max {100 * (1 - mx / bmx):.1f} %, rms "
          f"{100 * (1 - rms / brms):.1f} %\n"
          f"  cycle time {duration:.3f} s, feed {feed.summary['duration_s']:.3f} s "
          f"(x{duration / feed.summary['duration_s']:.3f})", flush=True)


def strategies(name: str, machine_name: str) -> None:
    """Every strategy on the default law of the toolpath (the law of the default run)."""
    machine = trajgen.load_machine(ROOT / "data" / "machines" / f"{machine_name}.toml")
    program = ROOT / "data" / "toolpaths" / machine_name / f"{name}.nc"
    first = trajgen.convert(program, machine)
    base = None
    from compensation.strategies import STRATEGIES

    for strategy in STRATEGIES:
        t0 = time.perf_counter()
        opts = ConvertOptions.from_metadata(first.metadata, compensate=strategy,
                                            allow_limit_exceed=strategy == "none")
        try:
            result = trajgen.convert(program, machine, opts)
        except trajgen.LimitError as exc:
            print(f"  {strategy:10s} LimitError: {exc}", flush=True)
            continue
        m = trajgen.simulate(result, machine, program, plots=False).metrics
        mx, rms = m["contour_error_max_um"], m["contour_error_rms_um"]
        base = base or (mx, rms)
        print(f"  {strategy:10s} max {mx:9.4g} um  rms {rms:9.4g} um  cut max "
              f"{100 * (1 - mx / base[0]):5.1f} %  rms {100 * (1 - rms / base[1]):5.1f} %  "
              f"({time.perf_counter() - t0:5.1f} s)", flush=True)


if __name__ == "__main__":
    names = [a for a in sys.argv[1:] if not a.startswith("--")] or list(TOOLPATHS)
    for name in names:
        toolpath(name, TOOLPATHS[name])
    if "--optimal" in sys.argv and "sato_xc_circle" in names:
        toolpath("sato_xc_circle", "sato_xyc", ("--compensate", "optimal"), "optimal")
    if "--strategies" in sys.argv:
        for name in names:
            print(name)
            strategies(name, TOOLPATHS[name])
