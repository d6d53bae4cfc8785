"""Golden command files compared as numbers with a tolerance per method, and the header field
by field.

Why not as text: the solver methods' last digits depend on the solver build (IPOPT's ``tol``
moved from 1e-7 to 1e-9, as a newer casadi could ship, changes every jerk-optimal golden in the
6th decimal), and a version bump or a comment in a machine file changes the version and the
hash lines of every golden; both invite a blanket ``--update-golden`` that would also hide a
real change. So:

* ``TOLERANCES`` per method, on every value (mm, deg) and on the duration (s). The goldens
  were written on an earlier machine (its CPU not recorded); the figures below were measured
  against them on another (AMD EPYC, AVX2 without AVX-512, 2026-12-23), where the same
  versions of every package gave last digits that differ (numpy dispatches its transcendental
  functions and OpenBLAS its kernels by CPU: SVML on AVX-512, libm here) and the retimers carry
  them on:

  - ``feed`` is a closed form evaluated in float64: identical on both, 2e-9 (the last printed
    digit) and the duration to 1e-9 s;
  - ``sato`` runs TOPP-RA's reachability passes and the rounds of its step 3 on sampled
    commands: up to 1.2e-6 mm (the PMM rabbit's limbs) and 4.4e-7 deg (C of the X-C circle),
    and with one BLAS thread (``OMP_NUM_THREADS=1``: OpenBLAS splits its products by thread)
    up to 1.5e-5 mm on the rabbit; no duration changed; allowed 1e-4 mm / deg (0.1 um) and
    the duration to 1e-9 s;
  - ``jerk-optimal`` stops IPOPT at ``tol`` 1e-7 on a non-convex problem with flat
    directions: the other CPU moved the X-C circle's C by 6.2e-4 deg and X by 1.4e-4 mm, the
    PMM's limbs by up to 8.5e-5 mm, no duration (IPOPT's ``tol`` 1e-7 -> 1e-9 moved them by
    3.4e-6 at most); allowed 2e-3 mm / deg (2 um) and the duration to 0.05 % (one 10 ms sample
    in 20 s);
  - ``toppra`` solves one LP per grid point (seidel): up to 3.1e-7 mm on the PMM rabbit on the
    other CPU; allowed 1e-4 mm / deg and the duration to 0.05 %.

  A real change of a law (a limit, a grid, a blend) moves the commands by far more (a limit
  cut by 10 % changes the ellipse's duration by several %).
* the header field by field: ``trajgen_version`` and ``machine_sha256`` are expected to change
  (a release; a comment in a machine file) and are ignored, while ``limits`` (the machine's
  limits, as described), ``machine_file``, ``kinematics`` and ``source_sha256`` (the shipped
  toolpath, checked against its generator elsewhere) are compared; ``samples`` and
  ``duration_s`` within the method's duration tolerance; every other field exactly.
"""

from __future__ import annotations

import difflib
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: per method: (values, mm or deg; duration, relative; duration, absolute s)
TOLERANCES = {
    "feed": (2e-9, 0.0, 1e-9),
    "sato": (1e-4, 0.0, 1e-9),
    "toppra": (1e-4, 5e-4, 0.0),
    "jerk-optimal": (2e-3, 5e-4, 0.0),
}
#: header fields expected to change without the commands changing
IGNORED = {"trajgen_version", "machine_sha256"}
#: header fields compared within the duration tolerance
TIMED = {"samples", "duration_s"}

#: (golden file, diff text) written by --update-golden, printed at the end of the run
UPDATES: list[tuple[str, str]] = []


@dataclass
class Parsed:
    header: dict[str, str]
    names: list[str]
    data: np.ndarray


def parse(text: str) -> Parsed:
    header, rows, names = {}, [], None
    for line in text.splitlines():
        if line.startswith("#"):
            key, _, value = line[1:].strip().partition(":")
            header[key.strip()] = value.strip()
        elif names is None:
            names = line.split(",")
        else:
            rows.append(line)
    data = np.loadtxt(io.StringIO("\n".join(rows)), delimiter=",", ndmin=2)
    return Parsed(header, names or [], data)


def differences(expected: str, actual: str, method: str) -> list[str]:
    """What differs beyond the method's tolerances, one line each (empty: equal)."""
    tol_value, tol_rel, tol_abs = TOLERANCES[method]
    a, b = parse(expected), parse(actual)
    out = []
    for key in list(dict.fromkeys([*a.header, *b.header])):
        if key in IGNORED:
            continue
        x, y = a.header.get(key), b.header.get(key)
        if x is None or y is None:
            out.append(f"header {key}: {'missing now' if y is None else 'new'} "
                       f"(golden {x!r}, now {y!r})")
        elif key in TIMED:
            fx, fy = float(x), float(y)
            scale = 1.0 if key == "duration_s" else float(a.header["period_s"])
            if not math.isclose(fx * scale, fy * scale, rel_tol=tol_rel,
                                abs_tol=tol_abs + (scale if key == "samples" and tol_rel else 0)):
                out.append(f"header {key}: golden {x}, now {y}")
        elif x != y:
            out.append(f"header {key}: golden {x!r}, now {y!r}")
    if a.names != b.names:
        out.append(f"columns: golden {a.names}, now {b.names}")
        return out
    n = max(len(a.data), len(b.data))
    if len(a.data) != len(b.data) and tol_rel == 0.0:
        out.append(f"rows: golden {len(a.data)}, now {len(b.data)}")
        return out

    def held(d):        # a law that ends earlier is at rest at its end: hold the last row
        return np.vstack([d, np.repeat(d[-1:], n - len(d), 0)])

    va, vb = held(a.data)[:, 1:], held(b.data)[:, 1:]
    delta = np.abs(va - vb)
    for c, name in enumerate(a.names[1:]):
        if delta[:, c].max(initial=0.0) > tol_value:
            k = int(np.argmax(delta[:, c]))
            out.append(f"column {name}: row {k + 1}: golden {va[k, c]:.9f}, now {vb[k, c]:.9f} "
                       f"(|diff| {delta[k, c]:.3g} > {tol_value:g} for {method})")
    return out


def diff_text(expected: str | None, actual: str, name: str, method: str) -> str:
    """What an update changes: the header lines, and the data rows summarised per column."""
    if expected is None:
        return f"{name}: new file ({actual.count(chr(10))} lines)"
    old, new = expected.splitlines(), actual.splitlines()
    head = [line for line in difflib.unified_diff(
        [x for x in old if x.startswith("#")], [x for x in new if x.startswith("#")],
        f"a/{name}", f"b/{name}", lineterm="", n=0)]
    lines = head or [f"{name}: header unchanged"]
    rows_changed = sum(1 for x, y in zip(old, new) if x != y and not x.startswith("#"))
    lines.append(f"{name}: {rows_changed} data rows changed, rows {len(old)} -> {len(new)}")
    try:
        bad = differences(expected, actual, method)
    except ValueError:
        bad = ["(not comparable as numbers)"]
    lines += [f"  beyond the {method} tolerance: {b}" for b in bad] or \
        [f"  all within the {method} tolerances"]
    return "\n".join(lines)


def compare(path: Path, text: str, method: str, update: bool) -> None:
    """Compare ``text`` with the golden ``path`` (or rewrite it, recording the diff)."""
    if update:
        old = path.read_text(encoding="utf-8") if path.exists() else None
        if old != text:
            UPDATES.append((path.name, diff_text(old, text, path.name, method)))
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text, encoding="utf-8", newline="\n")
        return
    assert path.exists(), f"{path} missing: run pytest --update-golden and review the diff"
    bad = differences(path.read_text(encoding="utf-8"), text, method)
    assert not bad, (f"{path.name} differs from its golden file:\n  " + "\n  ".join(bad[:8]) +
                     "\n(if the change is intended: pytest --update-golden, review the diff)")
