"""Digital twin speed: 10 minutes of a 3-axis command at 1 kHz.

Run: ``python bench/bench_twin.py [minutes]``. The Sato XYC machine's twin (X, Y, C with
friction, quantisation, the in-loop delay of C, backlash and worm fluctuation) runs a
10-minute X-Y-C command (a circle traced again and again, C turning back and forth), once
vectorised (``Twin.run``) and once as a plain per-sample Python loop of the same model (the
same difference equations, play and fluctuation, one sample at a time). Prints both times,
their ratio, and the largest difference between the two (they must agree).
Target: the vectorised twin under 10 s.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import trajgen  # noqa: E402
from compensation.servo import _zoh  # noqa: E402
from compensation.twin import twin_from_machine  # noqa: E402


def command(minutes: float, period: float = 1e-3):
    t = np.arange(int(minutes * 60 / period)) * period
    x = 50.0 * np.cos(2 * np.pi * t / 12.0)
    y = 50.0 * np.sin(2 * np.pi * t / 12.0)
    c = np.deg2rad(90.0) * np.sin(2 * np.pi * t / 20.0)
    z = np.zeros_like(t)
    return t, np.column_stack([x, y, z, c])


def _df2t(b, a, u, y0):
    """lfilter, one sample at a time, started at rest at y0 (or 0)."""
    from scipy.signal import lfilter_zi

    n = len(b)
    z = list(lfilter_zi(b, a) * y0) if y0 is not None else [0.0] * (n - 1)
    out = np.empty(len(u))
    for k in range(len(u)):
        x = u[k]
        y = b[0] * x + z[0]
        for j in range(n - 2):
            z[j] = b[j + 1] * x + z[j + 1] - a[j + 1] * y
        z[n - 2] = b[n - 1] * x - a[n - 1] * y
        out[k] = y
    return out


def loop_twin(twin, t, values):
    """The same twin, one sample at a time (what the vectorised one replaces)."""
    period = t[1] - t[0]
    out = np.empty_like(values)
    for i, name in enumerate(twin.names):
        axis = twin.axes.get(name)
        r = values[:, i]
        if axis is None:
            out[:, i] = r
            continue
        b, a = axis.model.discrete(period)
        y = _df2t(b, a, r, r[0])
        if axis.coulomb or axis.viscous:
            db, da = _zoh(*axis.model.disturbance_tf(), period)
            R = getattr(axis.model, "R", 1.0)
            torque = np.empty(r.size)
            for k in range(r.size):
                lo, hi = max(k - 1, 0), min(k + 1, r.size - 1)
                v = (r[hi] - r[lo]) / ((hi - lo) * period) / R
                torque[k] = axis.coulomb * np.sign(v) + axis.viscous * v
            y = y + _df2t(db / da[0], da / da[0], torque, None)
        if not axis.semi_closed:
            out[:, i] = y
            continue
        half = axis.backlash / 2
        tiny = 1e-12 * max(float(np.max(np.abs(y))), 1.0)
        first = 1.0
        for k in range(1, y.size):                     # the side of the first motion
            if abs(y[k] - y[k - 1]) > tiny:
                first = np.sign(y[k] - y[k - 1])
                break
        table = y[0] - half * first
        turning = 1.0
        for k in range(y.size):
            table = min(max(table, y[k] - half), y[k] + half)
            lo, hi = max(k - 1, 0), min(k + 1, y.size - 1)
            step = (y[hi] - y[lo]) / (hi - lo)
            if step != 0:
                turning = np.sign(step)
            pos = table + half * first
            amp = axis.worm_ccw if turning > 0 else axis.worm_cw
            out[k, i] = pos + amp * np.sin(axis.worm_teeth * pos) if axis.worm_teeth else pos
    return out


def main() -> None:
    minutes = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
    machine = trajgen.default_machine()
    twin = twin_from_machine(machine)
    t, values = command(minutes)
    twin.run(t[:100], values[:100])            # imports (scipy.signal) and filter design
    t0 = time.perf_counter()
    run = twin.run(t, values)
    fast = time.perf_counter() - t0
    t0 = time.perf_counter()
    slow_actual = loop_twin(twin, t, values)
    slow = time.perf_counter() - t0
    diff = np.max(np.abs(slow_actual - run.actual))
    print(f"{minutes:g} min of X-Y-C at 1 kHz ({t.size:,} samples x {values.shape[1]} axes)")
    print(f"  vectorised twin:        {fast:8.3f} s  (target < 10 s)")
    print(f"  per-sample Python loop: {slow:8.3f} s")
    print(f"  ratio loop / vectorised: {slow / fast:,.0f}x; largest difference "
          f"{diff:.2e} (mm or rad)")


if __name__ == "__main__":
    main()
