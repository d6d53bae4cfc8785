"""Compensation on the twin: every strategy's contour error as a reduction against ``none``.

Run: ``python bench/bench_compensation.py [toolpath ...]`` (default: the five shipped ones;
about 30 minutes on a 2-core machine).

For each toolpath the time law is found once: jerk-optimal on half the machine's jerk limits,
averaged for compensation (:mod:`trajgen.retime.smoothing`), slowed further where the
``inverse`` command still needs it (``allow_limit_scale``); every strategy then uses exactly
that law (``timing_limits`` and ``smooth`` recorded by the first), so the errors compare the
strategies and nothing else.

1. compensator = twin (the shipped machine file, friction known): none, static, corrected,
   inverse, optimal;
2. compensator off (every servo parameter 15-20 % off, friction unknown), twin = the shipped
   file: inverse, optimal, and learning control from 5 twin runs (``trajgen.learn``);
3. one Table-4 axis (Wen's three-loop model) under a cosine: none, static, corrected, inverse.

Prints max and RMS contour error (um) and the reduction against none (%), and whether any
compensated command broke a limit (they are checked in ``convert``: a violation raises).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import trajgen  # noqa: E402

TOOLPATHS = {"sato_xc_circle": "sato_xyc", "sato_ellipse": "sato_xyc",
             "sato_3axis_nonuniform": "sato_xyc", "pmm_rabbit": "pmm",
             "pmm_rtcp_sweep": "pmm"}
OFF = {"Kpp": 1.2, "wn": 0.8, "J": 1.2, "Kvp": 0.85, "Kvi": 1.15, "Kpi": 0.8, "delay": 0.8}


def off_machine(name: str):
    """The compensator's machine: servo parameters off by up to 20 %, no friction."""
    import tomlkit

    path = ROOT / "data" / "machines" / f"{name}.toml"
    doc = tomlkit.parse(path.read_text())
    for table in doc.get("servo", {}).values():
        for key, factor in OFF.items():
            if key in table:
                table[key] = float(table[key]) * factor
    for table in doc.get("twin", {}).values():
        for key in ("coulomb", "viscous"):
            table.pop(key, None)
    out = Path("/tmp") / f"bench_compensation_{name}_off.toml"
    out.write_text(tomlkit.dumps(doc))
    return trajgen.load_machine(out)


def line(label, m, base, seconds):
    mx, rms = m["contour_error_max_um"], m["contour_error_rms_um"]
    if base is None:
        print(f"  {label:22s} max {mx:9.4g} um  rms {rms:9.4g} um  ({seconds:5.1f} s)",
              flush=True)
    else:
        print(f"  {label:22s} max {mx:9.4g} um  rms {rms:9.4g} um  cut max "
              f"{100 * (1 - mx / base[0]):5.1f} %  rms {100 * (1 - rms / base[1]):5.1f} %  "
              f"({seconds:5.1f} s)", flush=True)


def measure(program, compensator, twin, strategy, common, label, base):
    """Convert with the compensator's models, run on the twin's machine, print one line."""
    t0 = time.perf_counter()
    try:
        result = trajgen.convert(program, compensator, compensate=strategy, **common)
    except trajgen.LimitError as exc:
        print(f"  {label:22s} LimitError: {exc}", flush=True)
        return None
    m = trajgen.simulate(result, twin, program, plots=False).metrics
    line(label, m, base, time.perf_counter() - t0)
    return m


def toolpath(name: str, machine_name: str) -> None:
    machine = trajgen.load_machine(ROOT / "data" / "machines" / f"{machine_name}.toml")
    program = ROOT / "data" / "toolpaths" / machine_name / f"{name}.nc"
    half = {f"{n}.j_max": machine.axes[n].in_file_units()["j_max"] * 0.5
            for n in machine.axis_names}
    t0 = time.perf_counter()
    first = trajgen.convert(program, machine, retime="jerk-optimal", compensate="inverse",
                            timing_limits=half, allow_limit_scale=True)
    timing = trajgen.pipeline.parse_limits(first.metadata["timing_limits"])
    print(f"{name} ({machine_name}): {first.time_law.n_samples} samples, "
          f"{first.time_law.duration:.3f} s; timing limits {first.metadata['timing_limits']}",
          flush=True)
    common = dict(retime="jerk-optimal", smooth=True, timing_limits=timing)
    base = None
    for strategy in ("none", "static", "corrected", "inverse", "optimal"):
        m = measure(program, machine, machine, strategy, common, strategy, base)
        if base is None and m is not None:
            base = (m["contour_error_max_um"], m["contour_error_rms_um"])
    off = off_machine(machine_name)
    for strategy in ("inverse", "optimal"):
        measure(program, off, machine, strategy, common, f"off: {strategy}", base)
    t0 = time.perf_counter()
    runs = []
    try:
        trajgen.learn(program, off, twin=machine, iterations=5, start="inverse",
                      timing_limits=timing, callback=lambda k, m: runs.append(m))
    except trajgen.LimitError as exc:
        print(f"  off: learn            LimitError after {len(runs)} runs: {exc}")
    for k, m in enumerate(runs, start=1):
        line(f"off: learn run {k}", m, base, time.perf_counter() - t0)


def single_axis() -> None:
    from compensation.inversion import stable_inverse
    from compensation.servo import from_config
    from compensation.tracking import correction_factor, estimate

    period = 1e-3
    model = from_config(dict(model="three-loop", Kpp=95.1, Kpi=50.0, Kvp=1000.0, Kvi=10.0,
                             Kt=100.0, J=5.4663e-2, b=0.1))
    t = np.arange(6000) * period
    r = 10.0 * (1 - np.cos(2 * np.pi * 0.5 * t))
    est = estimate(r, model, period)
    k = correction_factor(r - model.simulate(r, period), est)
    commands = {"none": r, "static": r + est, "corrected": r + k * est,
                "inverse": stable_inverse(r, *model.discrete(period))}
    print("single axis (Table 4 three-loop, 10 mm cosine at 0.5 Hz): tracking error")
    base = None
    for name, u in commands.items():
        e = r - model.simulate(u, period)
        m = {"contour_error_max_um": float(np.max(np.abs(e)) * 1e3),
             "contour_error_rms_um": float(np.sqrt(np.mean(e ** 2)) * 1e3)}
        line(name, m, base, 0.0)
        base = base or (m["contour_error_max_um"], m["contour_error_rms_um"])


def optimal_speed(samples: int = 100_000) -> None:
    """``optimal`` on a long X-Y-C command (a circle traced again and again)."""
    from compensation.prewarp import Context, prewarp

    machine = trajgen.load_machine(ROOT / "data" / "machines" / "sato_xyc.toml")
    period = 1e-3
    t = np.arange(samples) * period
    w = 2 * np.pi / 10.0
    values = np.column_stack([40 * np.cos(w * t) - 40, 40 * np.sin(w * t), 0 * t,
                              np.radians(20) * np.sin(w * t / 2)])
    ramp = np.minimum(t / 1.0, 1.0) ** 3 * np.minimum((t[-1] - t) / 1.0, 1.0) ** 3
    values[:, :2] *= ramp[:, None]
    poses = machine.kinematics.forward(values)
    context = Context(machine=machine, period=period, poses=poses)
    t0 = time.perf_counter()
    prewarp(t, values, "optimal", context)
    print(f"optimal on {samples} samples: {time.perf_counter() - t0:.1f} s, "
          f"{context.info.get('optimal_windows_solved')} windows solved")


if __name__ == "__main__":
    names = [a for a in sys.argv[1:] if not a.startswith("--")] or list(TOOLPATHS)
    single_axis()
    for name in names:
        toolpath(name, TOOLPATHS[name])
    optimal_speed()
