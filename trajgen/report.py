"""The simulation report: PNG plots (matplotlib, Agg, no display) and an index.html.

With a baseline (``convert --simulate`` of a compensated command: the same time law without
compensation, on the same twin) every plot overlays the two runs:

- ``deviation.png``: the contour error against time (Sato's Figs. 9 and 10), both runs on one
  scale, and the compensated run on its own scale below;
- ``polar.png``: the contour error in polar form around the path, as Sato's Fig. 12, for a
  circular path (angle about the fitted centre) or a tool held over one table point while C
  turns (angle = C, as a ball bar on the table sees it); outward deviation positive;
- ``path.png``: the path with the deviation magnified (Sato's Fig. 14), one gain for both;
- ``tracking.png``: each axis's tracking error on its own axes, in its own unit (um, mdeg).

``index.html`` holds the metrics with their labels and units, before and after, and every
axis's command peaks (velocity, acceleration, jerk) beside its limit, over-limit marked.
"""

from __future__ import annotations

import html
import json
from pathlib import Path as FsPath

import numpy as np

from .io import atomic_write

__all__ = ["write_report", "simulate_compared", "metric_rows", "peak_rows"]

_DEG = 180.0 / np.pi
#: a command peak is marked over its limit above limit x this (the check's allowance)
OVER = 1.01
#: (label, unit) of the scalar metrics, in the order the page shows them
LABELS = {
    "contour_error_max_um": ("Contour error, max", "µm"),
    "contour_error_rms_um": ("Contour error, RMS", "µm"),
    "contour_error_wen_max_um": ("Contour error (Wen's estimate), max", "µm"),
    "contour_error_wen_rms_um": ("Contour error (Wen's estimate), RMS", "µm"),
    "wen_minus_exact_max_um": ("Wen's estimate minus the exact contour error, max", "µm"),
    "tcp_tracking_error_max_um": ("Tool-point tracking error, max", "µm"),
}
COLOURS = {"uncompensated": "tab:red", "compensated": "tab:blue"}
def _figure():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: FsPath) -> None:
    with atomic_write(path, binary=True) as fh:
        fig.savefig(fh, format="png", dpi=110, metadata={"Software": None})


def _circle(points: np.ndarray):
    """Least-squares circle (centre, radius, rms residual) through xy points (Kasa fit)."""
    x, y = points[:, 0], points[:, 1]
    A = np.column_stack([x, y, np.ones_like(x)])
    b = x * x + y * y
    (a2, b2, c), *_ = np.linalg.lstsq(A, b, rcond=None)   # x^2 + y^2 = 2 cx x + 2 cy y + c
    cx, cy = a2 / 2, b2 / 2
    r = np.sqrt(max(c + cx * cx + cy * cy, 0.0))
    res = np.hypot(x - cx, y - cy) - r
    return np.array([cx, cy]), r, float(np.sqrt(np.mean(res ** 2)))


def _polar_data(result):
    """(angle rad, signed deviation um, label) for a polar plot, or None."""
    poly = result.polyline
    vec = result.contour.vector
    span = np.ptp(poly[:, :2], axis=0)
    names = result.machine.axis_names
    if np.max(span) < 1e-6 and "C" in names:    # the tool over one table point: a ball bar
        c = result.twin.command[:, names.index("C")]
        centre = poly[0, :2]
        radial = result.actual_points[:, :2] - centre
        sign = np.sign(np.sum(vec[:, :2] * radial, axis=1))
        return c, sign * result.contour.size * 1000, "C command angle"
    if poly.shape[0] < 8 or np.max(span) <= 0:
        return None
    centre, r, rms = _circle(poly)
    if r <= 0 or rms > 1e-3 * r:
        return None
    angle = np.unwrap(np.arctan2(poly[:, 1] - centre[1], poly[:, 0] - centre[0]))
    if np.ptp(angle) < np.deg2rad(300):
        return None
    rel = result.actual_points[:, :2] - centre
    sign = np.sign(np.sum(vec[:, :2] * rel, axis=1))
    theta = np.arctan2(rel[:, 1], rel[:, 0])
    return theta, sign * result.contour.size * 1000, "angle about the circle's centre"


def _runs(result, baseline):
    """``[(label, SimulationResult)]``: the baseline first, so the compensated run is on top."""
    if baseline is None:
        return [("commands", result)]
    return [("uncompensated", baseline), ("compensated", result)]


def _colour(label: str) -> str:
    return COLOURS.get(label, "tab:blue")


def _plot_contour_time(plt, runs, folder: FsPath) -> FsPath:
    rows = 2 if len(runs) > 1 else 1
    fig, axes = plt.subplots(rows, 1, figsize=(9, 3.2 * rows), squeeze=False)
    ax = axes[0, 0]
    for label, run in runs:
        ax.plot(run.time, run.contour.size * 1000, lw=0.8, color=_colour(label),
                label=f"{label}: max {run.metrics['contour_error_max_um']:.4g} µm")
    ax.set_title("Contour error against time (exact distance to the path)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("contour error [µm]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if rows == 2:
        label, run = runs[-1]
        ax = axes[1, 0]
        ax.plot(run.time, run.contour.size * 1000, lw=0.8, color=_colour(label),
                label="exact")
        ax.plot(run.time, run.contour_wen.size * 1000, lw=0.6, ls="--", color="0.4",
                label="Wen's estimate")
        ax.set_title(f"Contour error of the {label} commands on their own scale")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("contour error [µm]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    path = folder / "deviation.png"
    _save(fig, path)
    plt.close(fig)
    return path


def _plot_polar(plt, runs, folder: FsPath) -> FsPath | None:
    data = [(label, _polar_data(run)) for label, run in runs]
    if any(d is None for _, d in data):
        return None
    span = max(max(float(np.max(np.abs(d[1]))) for _, d in data), 1e-3)
    base = 2 * span                                  # radius of the zero-deviation circle
    fig = plt.figure(figsize=(6.5, 6.5))
    ax = fig.add_subplot(projection="polar")
    for label, (theta, dev, _) in data:
        ax.plot(theta, base + dev, lw=0.8, color=_colour(label), label=label)
    ax.plot(np.linspace(0, 2 * np.pi, 361), np.full(361, base), "k--", lw=0.6,
            label="the path (zero error)")
    ax.set_ylim(0, 3.2 * span)
    ax.set_yticks([base - span, base, base + span])
    ax.set_yticklabels([f"{-span:.3g}", "0", f"+{span:.3g} µm"])
    ax.set_title(f"Contour error, polar\n({data[0][1][2]}; outward +)", fontsize=10)
    ax.legend(loc="lower left", fontsize=7, bbox_to_anchor=(-0.1, -0.1))
    fig.tight_layout()
    path = folder / "polar.png"
    _save(fig, path)
    plt.close(fig)
    return path


def _plot_path(plt, runs, folder: FsPath) -> FsPath:
    poly = runs[-1][1].polyline
    extent = max(float(np.max(np.ptp(poly[:, :2], axis=0))), 1.0)
    worst = max(float(run.contour.size.max()) for _, run in runs)
    gain = 0.05 * extent / max(worst, 1e-9)
    fig, ax = plt.subplots(figsize=(6.5, 6.5))
    ax.plot(poly[:, 0], poly[:, 1], "k-", lw=0.6, label="path")
    for label, run in runs:
        vec = run.contour.vector
        shown = run.actual_points - vec + gain * vec
        ax.plot(shown[:, 0], shown[:, 1], lw=0.8, color=_colour(label), label=label)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title(f"Path with the contour error magnified {gain:.3g} times")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = folder / "path.png"
    _save(fig, path)
    plt.close(fig)
    return path


def _axis_errors(runs) -> list[np.ndarray]:
    """Each run's axis error against the intended position, (n, m) internal units: the
    uncompensated command (the baseline's, or the run's own command without a baseline)
    minus the actual position (a pre-warped command's own tracking error includes its
    correction, so it is not the error the part sees)."""
    intended = runs[0][1].twin.command
    return [intended - run.twin.actual for _, run in runs]


def _plot_tracking(plt, runs, units, folder: FsPath) -> FsPath:
    names = runs[-1][1].twin.names
    errors = _axis_errors(runs)
    fig, axes = plt.subplots(len(names), 1, figsize=(9, 1.9 * len(names) + 0.8), sharex=True,
                             squeeze=False)
    for i, (name, unit) in enumerate(zip(names, units)):
        ax = axes[i, 0]
        scale, shown = (_DEG * 1000, "mdeg") if unit == "rad" else (1000.0, "µm")
        for (label, run), error in zip(runs, errors):
            ax.plot(run.time, error[:, i] * scale, lw=0.7, color=_colour(label), label=label)
        ax.set_title(f"{name} tracking error (intended position - actual)", fontsize=9)
        ax.set_ylabel(f"{name} [{shown}]")
        ax.grid(alpha=0.3)
        if i == 0:
            ax.legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle("Tracking error per axis", fontsize=11)
    fig.tight_layout()
    path = folder / "tracking.png"
    _save(fig, path)
    plt.close(fig)
    return path


def write_report(folder, result, units, *, baseline=None, title: str | None = None
                 ) -> list[FsPath]:
    """Write the plots and ``index.html`` of ``result`` into ``folder``; returns the files.

    Parameters
    ----------
    folder : path
        The report folder (made when missing).
    result : SimulationResult
        The twin run of the commands.
    units : sequence of str
        The command columns' internal units (``"mm"``, ``"rad"``).
    baseline : SimulationResult, optional
        The run to compare against (the same time law uncompensated, on the same twin): every
        plot and table shows both.
    title : str, optional
        What the commands are (``"inverse compensation"``), for the headings.
    """
    plt = _figure()
    folder = FsPath(folder)
    folder.mkdir(parents=True, exist_ok=True)
    runs = _runs(result, baseline)
    files = [_plot_contour_time(plt, runs, folder)]
    polar = _plot_polar(plt, runs, folder)
    if polar is not None:
        files.append(polar)
    files.append(_plot_path(plt, runs, folder))
    files.append(_plot_tracking(plt, runs, units, folder))
    files.append(_index(folder, runs, [f.name for f in files], title))
    return files


def _fmt(value) -> str:
    return f"{value:.4g}" if isinstance(value, (int, float)) else str(value)


def metric_rows(runs) -> list[dict]:
    """The metrics of each run with labels and units: ``{"label", "unit", "values", "change"}``
    (``change``: the compensated value against the uncompensated, %, when there are two)."""
    first = runs[-1][1].metrics
    rows = []
    items = [(key, *LABELS[key]) for key in LABELS if key in first]
    errors = _axis_errors(runs)
    for i, (axis, item) in enumerate(first.get("axes", {}).items()):
        rotary = item["unit"] == "deg"
        scale = _DEG if rotary else 1000.0
        values = [float(f"{np.max(np.abs(e[:, i])) * scale:.6g}") for e in errors]
        items.append((f"{axis}_tracking_error_max", f"{axis} tracking error (intended "
                      "position - actual), max", "deg" if rotary else "µm", values))
    for item in items:
        key, label, unit = item[:3]
        values = item[3] if len(item) > 3 else [run.metrics[key] for _, run in runs]
        change = None
        if len(values) == 2 and values[0] and not key.startswith("wen_minus"):
            change = 100.0 * (values[1] - values[0]) / values[0]
        rows.append({"key": key, "label": label, "unit": unit, "values": values,
                     "change": change})
    return rows


def peak_rows(runs, machine) -> list[dict]:
    """Every axis's command peak v, a, j beside its limit (file units), for each run:
    ``{"axis", "quantity", "unit", "limit", "peaks", "over"}``; ``over[i]`` when run i's peak
    exceeds the limit by more than the check's allowance (``OVER``)."""
    rows = []
    names = runs[-1][1].twin.names
    for name in names:
        lim = machine.axes[name].in_file_units()
        u = "deg" if machine.axes[name].units in ("deg", "rad") else "mm"
        for key, limit_key, quantity, power in (("v_peak", "v_max", "velocity", "/s"),
                                                ("a_peak", "a_max", "acceleration", "/s²"),
                                                ("j_peak", "j_max", "jerk", "/s³")):
            limit = float(lim[limit_key])
            peaks = [float(run.metrics["command_peaks"][name][key]) for _, run in runs]
            rows.append({"axis": name, "quantity": quantity, "unit": u + power,
                         "limit": limit, "peaks": peaks,
                         "over": [bool(np.isfinite(limit) and p > limit * OVER)
                                  for p in peaks]})
    return rows


_STYLE = """body{font-family:sans-serif;margin:2em;max-width:70em;color:#222}
table{border-collapse:collapse;margin:0.5em 0 1.5em}
td,th{padding:3px 12px;text-align:right;border-bottom:1px solid #ddd}
td:first-child,th:first-child{text-align:left}th{background:#eee}
.over{color:#b00000;font-weight:bold}.ok{color:#2a6a2a}
figure{margin:1em 0}img{max-width:100%;border:1px solid #ddd}
figcaption{font-size:90%;color:#555}"""

_CAPTIONS = {
    "deviation.png": "Contour error against time: the distance of the tool point the twin "
                        "predicts from the programmed path.",
    "polar.png": "Contour error in polar form around the path (outward positive).",
    "path.png": "The path and the predicted tool point with its deviation magnified.",
    "tracking.png": "Each axis's tracking error (the intended position, the uncompensated "
                    "command, minus the actual position), in its own unit.",
}


def _index(folder: FsPath, runs, images: list[str], title: str | None) -> FsPath:
    result = runs[-1][1]
    m = result.metrics
    esc = html.escape
    labels = [label for label, _ in runs]
    heads = "".join(f"<th>{esc(label)}</th>" for label in labels)
    change_head = "<th>change</th>" if len(runs) == 2 else ""
    body = []
    for row in metric_rows(runs):
        cells = "".join(f"<td>{_fmt(v)}</td>" for v in row["values"])
        if len(runs) == 2:
            c = row["change"]
            cells += f"<td>{'' if c is None else f'{c:+.1f} %'}</td>"
        body.append(f"<tr data-key=\"{esc(row['key'])}\"><td>{esc(row['label'])}</td>"
                    f"<td>{esc(row['unit'])}</td>{cells}</tr>")
    metrics_table = (f"<table id=\"metrics\"><tr><th>quantity</th><th>unit</th>{heads}"
                     f"{change_head}</tr>\n" + "\n".join(body) + "\n</table>")
    prow = []
    any_over = False
    for row in peak_rows(runs, result.machine):
        cells = ""
        for peak, over in zip(row["peaks"], row["over"]):
            share = 100.0 * peak / row["limit"] if row["limit"] > 0 else float("nan")
            mark = " OVER" if over else ""
            any_over |= over
            cells += (f"<td class=\"{'over' if over else 'ok'}\">{peak:.4g} "
                      f"({share:.0f} %){mark}</td>")
        prow.append(f"<tr><td>{esc(row['axis'])} {esc(row['quantity'])}</td>"
                    f"<td>{esc(row['unit'])}</td><td>{row['limit']:.6g}</td>{cells}</tr>")
    peaks_table = (f"<table id=\"peaks\"><tr><th>command peak</th><th>unit</th><th>limit</th>"
                   f"{heads}</tr>\n" + "\n".join(prow) + "\n</table>")
    verdict = ("<p class=\"over\">Some command peaks exceed their limits (marked OVER: more "
               f"than {100 * (OVER - 1):.0f} % above the limit).</p>" if any_over else
               "<p class=\"ok\">Every command peak is within its limit.</p>")
    what = f" ({esc(title)})" if title else ""
    compare = (f"<p>Both runs use the same time law and the same digital twin; "
               f"<b>uncompensated</b> is the command without pre-warp, <b>compensated</b> the "
               f"command written{what}.</p>" if len(runs) == 2 else "")
    figs = "\n".join(f'<figure><img src="{esc(name)}" alt="{esc(_CAPTIONS.get(name, name))}">'
                     f"<figcaption>{esc(_CAPTIONS.get(name, name))}</figcaption></figure>"
                     for name in images)
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>trajgen simulation: {esc(str(m.get('reference', '')))}</title>
<style>{_STYLE}</style></head>
<body><h1>Simulation of {esc(str(m.get('reference', '')))} on {esc(str(m.get('machine', '')))}</h1>
<p>{m.get('samples', '')} samples, {_fmt(m.get('duration_s', ''))} s, time law
{esc(str(m.get('retime', '')))}{what}. Metrics in <a href="metrics.json">metrics.json</a>.</p>
{compare}
<h2>Errors predicted by the twin</h2>
{metrics_table}
<h2>Command peaks against the machine's limits</h2>
<p>Peaks by differences at the servo period; a share of the limit in brackets.</p>
{verdict}
{peaks_table}
<h2>Plots</h2>
{figs}
</body></html>
"""
    path = folder / "index.html"
    with atomic_write(path) as fh:
        fh.write(page)
    return path


def _measure(traj, reference, machine, program_result):
    """The twin run of ``traj`` measured against ``reference``'s path and instants (another
    :class:`~trajgen.simulate.SimulationResult` of the same program and time law)."""
    from compensation.contour import exact_contour_error, tracking_error, wen_contour_error
    from compensation.twin import twin_from_machine

    from .simulate import SimulationResult, _instant_points, _metrics

    run = twin_from_machine(machine.plant()).run(traj.t, traj.values)
    guess = _instant_points(program_result.path, program_result.time_law, machine)
    pose = machine.kinematics.forward(run.actual, guess=guess)
    actual = pose[:, :3]
    exact = exact_contour_error(actual, reference.polyline)
    wen = wen_contour_error(actual, reference.reference_points)
    tcp = tracking_error(actual, reference.reference_points)
    metrics = _metrics(traj, run, exact, wen, tcp, machine, program_result)
    return SimulationResult(metrics=metrics, twin=run, time=traj.t,
                            reference_points=reference.reference_points, actual_points=actual,
                            contour=exact, contour_wen=wen, polyline=reference.polyline,
                            machine=machine)


def simulate_compared(commands, machine, program, out_dir, *, progress=None,
                      plots: bool = True, log=None, **convert_options):
    """Run the commands and, when they are compensated, the same time law without compensation
    through the machine's twin; write one report comparing them.

    Parameters
    ----------
    commands : ConvertResult, Trajectory or path
        The converted program (compensated or not), or a command file written by trajgen.
    machine : Machine or path
        The machine (with servo models).
    program : Program, path or str
        The program the commands were made from.
    out_dir : path
        The report folder: ``metrics.json`` (the run's metrics, with ``compensate``,
        ``uncompensated`` and ``contour_error_cut_percent`` when there are two runs), PNG plots
        and ``index.html``.
    progress : callable, optional
        ``progress(stage, done, total)`` (:mod:`trajgen.progress`): ``"twin"`` per run,
        then ``"report"``.
    plots : bool
        Draw the plots and the page (``metrics.json`` is always written).
    log : path, optional
        The controller's log of the commands' run (:func:`trajgen.simulate`).
    **convert_options
        Passed to :func:`trajgen.simulate` (``blend_tol``, ...).

    Returns
    -------
    SimulationResult
        The run of the commands; ``.baseline`` holds the uncompensated run (None when the
        commands are not compensated).
    """
    from .io import read
    from .pipeline import resolve_machine
    from .sampling import stream
    from .simulate import simulate

    report = progress or (lambda stage, done, total: None)
    mach = resolve_machine(machine)
    converted = hasattr(commands, "time_law") and hasattr(commands, "trajectory")
    traj = commands.trajectory if converted else (
        commands if hasattr(commands, "metadata") else read(commands))
    strategy = str((traj.metadata or {}).get("compensate", "none"))
    total = 1 if strategy == "none" else 2
    report("twin", 0, total)
    sim = simulate(traj, mach, program, plots=False, log=log, **convert_options)
    report("twin", 1, total)
    baseline = None
    if strategy != "none":
        # the same path and time law (the reference conversion's, which simulate checked
        # has the commands' samples), sampled without the pre-warp
        law_of = commands if converted else sim.reference
        meta = dict(traj.metadata, compensate="none")
        # simulate's reference records no machine: the twin's has the same kinematics
        plain = stream(law_of.path, law_of.time_law, law_of.machine if converted else mach,
                       meta).materialise()
        baseline = _measure(plain, sim, mach, law_of)
        report("twin", 2, total)
    sim.baseline = baseline
    metrics = dict(sim.metrics)
    if baseline is not None:
        metrics["compensate"] = strategy
        metrics["uncompensated"] = baseline.metrics
        metrics["contour_error_cut_percent"] = {
            key: round(100.0 * (1 - sim.metrics[key] / baseline.metrics[key]), 2)
            if baseline.metrics[key] else 0.0
            for key in ("contour_error_max_um", "contour_error_rms_um")}
    folder = FsPath(out_dir)
    with atomic_write(folder / "metrics.json") as fh:
        fh.write(json.dumps(metrics, indent=2, sort_keys=True) + "\n")
    if plots:
        report("report", 0, 1)
        title = None if strategy == "none" else f"{strategy} compensation"
        write_report(folder, sim, traj.units, baseline=baseline, title=title)
    sim.report_dir = folder
    return sim
