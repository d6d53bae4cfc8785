"""Independent oracles for the promises trajgen makes, written for the tests only.

Nothing here calls the code under test: a command file is read back with its own small CSV
reader, the limits come straight from the machine's TOML file (``tomllib``), and velocity,
acceleration and jerk are the backward differences of the written samples at the servo period.
The production check (``trajgen.retime.core.check_limits`` with ``LIMIT_MARGIN``) runs inside
``convert`` before it returns; a test that re-ran it would only repeat it.

The margin of the oracle, stated:

* relative: ``REL_MARGIN`` = 1 %, the README's promise ("limits are kept at the servo period,
  1 % allowed" for the discretisation of a continuous law);
* absolute: the rounding of the file's 9 decimals. A k-th difference of values each rounded
  by at most 0.5e-9 is off by at most ``2**k * 0.5e-9``, divided by ``period**k``: 4 mm/s^3
  at 1 ms for the jerk, 1 um/s for the velocity. It only matters for tiny limits.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: the relative margin the README promises for the sampled commands
REL_MARGIN = 0.01
#: the file's resolution: every number has 9 decimals
FILE_QUANTUM = 1e-9
QUANTITIES = {1: ("velocity", "v_max"), 2: ("acceleration", "a_max"), 3: ("jerk", "j_max")}
DEFAULT_MACHINE = Path(__file__).resolve().parent.parent / "data" / "machines" / "sato_xyc.toml"


@dataclass
class Commands:
    """A command CSV as written: time (s), values in the file's units (mm, deg), header."""

    t: np.ndarray
    values: np.ndarray
    names: list[str]
    header: dict[str, str]

    @property
    def period(self) -> float:
        return float(self.header["period_s"])


def read_commands(path) -> Commands:
    """Read a trajgen command CSV with nothing of trajgen: ``# key: value`` lines, then a
    ``t,AXIS...`` row, then numbers."""
    header: dict[str, str] = {}
    names: list[str] = []
    rows = []
    with open(path, encoding="utf-8") as handle:
        for line in handle:
            if line.startswith("#"):
                key, _, value = line[1:].strip().partition(":")
                header[key.strip()] = value.strip()
            elif not names:
                names = line.strip().split(",")[1:]
            else:
                rows.append(line)
    data = np.loadtxt(rows, delimiter=",", ndmin=2)
    return Commands(t=data[:, 0], values=data[:, 1:], names=names, header=header)


def machine_limits(machine_file=None, overrides: dict | None = None) -> dict:
    """``{axis: {"v_max", "a_max", "j_max", "min", "max"}}`` in the file's units, read from the
    machine TOML, or from a machine table (a dict with ``axes``); ``overrides`` as
    ``{"C.j_max": 100.0}``, like ``convert(limits=...)``."""
    if isinstance(machine_file, dict):
        table = machine_file
    else:
        table = tomllib.loads(Path(machine_file or DEFAULT_MACHINE).read_text(encoding="utf-8"))
    out = {name: {k: float(v) for k, v in axis.items() if k in
                  ("v_max", "a_max", "j_max", "min", "max")}
           for name, axis in table["axes"].items()}
    for key, value in (overrides or {}).items():
        axis, _, quantity = key.partition(".")
        out[axis][quantity] = float(value)
    return out


def differences(values: np.ndarray, period: float, order: int) -> np.ndarray:
    """|k-th backward difference| / period^k, written out (no np.diff(n=k)): binomial weights."""
    n = len(values)
    d = np.zeros((max(n - order, 0), values.shape[1]))
    for i in range(order + 1):
        w = (-1) ** i * math.comb(order, i)
        d += w * values[order - i:n - i]
    return np.abs(d) / period ** order


def tolerance(limit: float, order: int, period: float) -> float:
    """The largest value the oracle accepts for a limit (relative margin + file rounding)."""
    return limit * (1 + REL_MARGIN) + 2 ** order * 0.5 * FILE_QUANTUM / period ** order


def peaks(cmds: Commands) -> dict:
    """``{axis: {1: v_peak, 2: a_peak, 3: j_peak}}`` by differences of the file's samples."""
    return {name: {order: float(differences(cmds.values[:, [i]], cmds.period, order).max(
        initial=0.0)) for order in (1, 2, 3)} for i, name in enumerate(cmds.names)}


def at_rest(values: np.ndarray, order: int = 3) -> np.ndarray:
    """``values`` with the machine at rest ``order`` periods before the first sample and after
    the last: a file that starts or stops moving at full speed has a step there."""
    return np.vstack([np.repeat(values[:1], order, 0), values, np.repeat(values[-1:], order, 0)])


def violations(path, machine_file=None, *, orders=(1, 2, 3), axes=None, overrides=None,
               stroke: bool = True, rest: bool = True) -> list[str]:
    """Every limit the written file breaks, one readable line per (axis, quantity).

    With ``rest`` (the default) the machine is at rest before the file's first sample and after
    its last (:func:`at_rest`); the lines name the file's sample (from 0). Also
    checks that the time column is the servo grid (a file on another grid would make the
    differences meaningless) and that no value is NaN.
    """
    cmds = read_commands(path)
    period = cmds.period
    out = []
    if not np.all(np.isfinite(cmds.values)):
        out.append("a value is not finite")
    dt = np.diff(cmds.t)
    if dt.size and np.max(np.abs(dt - period)) > 1.5 * FILE_QUANTUM:
        out.append(f"the time column is not on the {period} s grid")
    lims = machine_limits(machine_file, overrides)
    padded = at_rest(cmds.values) if rest else cmds.values
    for i, name in enumerate(cmds.names):
        if axes is not None and name not in axes:
            continue
        lim = lims[name]
        for order in orders:
            quantity, key = QUANTITIES[order]
            d = differences(padded[:, [i]], period, order)[:, 0]
            if d.size and d.max() > tolerance(lim[key], order, period):
                k = int(np.argmax(d))
                sample = k + order - (3 if rest else 0)      # the file's row (from 0)
                out.append(f"axis {name}: sample {sample}: {quantity} {d[k]:.6g} > "
                           f"{key} {lim[key]:.6g} (+{REL_MARGIN:.0%})")
        if stroke:
            col = cmds.values[:, i]
            if "min" in lim and col.min() < lim["min"] - FILE_QUANTUM:
                out.append(f"axis {name}: position {col.min():.6g} < min {lim['min']:.6g}")
            if "max" in lim and col.max() > lim["max"] + FILE_QUANTUM:
                out.append(f"axis {name}: position {col.max():.6g} > max {lim['max']:.6g}")
    return out


def assert_within_limits(path, machine_file=None, **kwargs) -> Commands:
    """Assert that the written command file keeps the machine's limits; returns the file read."""
    bad = violations(path, machine_file, **kwargs)
    assert not bad, f"{Path(path).name}: " + "; ".join(bad[:6])
    return read_commands(path)


# ----------------------------------------------------------------------------- closed forms

def trapezoid_time(length: float, v: float, a: float) -> float:
    """Rest-to-rest time of a velocity- and acceleration-limited move of ``length``."""
    if length >= v * v / a:
        return length / v + v / a
    return 2.0 * math.sqrt(length / a)


def jerk_limited_time(length: float, v: float, a: float, j: float) -> float:
    """Rest-to-rest time of the time-optimal v, a, j-limited move of ``length`` when it reaches
    both the velocity and the acceleration limit (``v >= a^2/j`` and a long enough move):
    ``L/v + v/a + a/j``."""
    assert v >= a * a / j and length >= v * (v / a + a / j), "not the 7-phase case"
    return length / v + v / a + a / j


def circle_peaks(radius: float, speed: float) -> tuple[float, float, float]:
    """Per-axis peaks of uniform motion on a circle: ``v, v^2/r, v^3/r^2``."""
    return speed, speed ** 2 / radius, speed ** 3 / radius ** 2
