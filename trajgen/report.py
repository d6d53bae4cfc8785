"""The simulation report: PNG plots (matplotlib, Agg, no display) and an index.html.

- ``polar.png``: the contour error in polar form around the path, as Sato's Fig. 12, for a
  circular path (angle about the fitted centre) or a tool held over one table point while C
  turns (angle = C, as a ball bar on the table sees it); outward deviation positive;
- ``deviation.png``: contour error against time (Sato's Figs. 9 and 10), exact and Wen's;
- ``path.png``: the path with the deviation magnified (Sato's Fig. 14);
- ``tracking.png``: each axis's tracking error against time.
"""

from __future__ import annotations

import html
from pathlib import Path as FsPath

import numpy as np

from .io import atomic_write

__all__ = ["write_report"]

_DEG = 180.0 / np.pi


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


def write_report(folder, result, units) -> list[FsPath]:
    """Write the plots and ``index.html`` of ``result`` into ``folder``; returns the files."""
    plt = _figure()
    folder = FsPath(folder)
    folder.mkdir(parents=True, exist_ok=True)
    files = []
    t = result.time

    polar = _polar_data(result)
    if polar is not None:
        theta, dev, label = polar
        fig = plt.figure(figsize=(6, 6))
        ax = fig.add_subplot(projection="polar")
        span = max(float(np.max(np.abs(dev))), 1e-3)
        base = 2 * span                                  # radius of the zero-deviation circle
        ax.plot(theta, base + dev, lw=0.8, label="contour error")
        ax.plot(np.linspace(0, 2 * np.pi, 361), np.full(361, base), "k--", lw=0.6,
                label="path")
        ax.set_ylim(0, 3.2 * span)
        ax.set_yticks([base - span, base, base + span])
        ax.set_yticklabels([f"{-span:.3g}", "0", f"+{span:.3g} um"])
        ax.set_title(f"Contour error, polar ({label}; outward +)")
        ax.legend(loc="lower left", fontsize=7)
        _save(fig, folder / "polar.png")
        plt.close(fig)
        files.append(folder / "polar.png")

    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(t, result.contour.size * 1000, lw=0.8, label="exact (distance to the path)")
    ax.plot(t, result.contour_wen.size * 1000, lw=0.6, ls="--", label="Wen (bounded search)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("contour error [um]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, folder / "deviation.png")
    plt.close(fig)
    files.append(folder / "deviation.png")

    poly = result.polyline
    vec = result.contour.vector
    size = result.contour.size
    extent = max(float(np.max(np.ptp(poly[:, :2], axis=0))), 1.0)
    gain = 0.05 * extent / max(float(size.max()), 1e-9)
    foot = result.actual_points - vec
    shown = foot + gain * vec
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(poly[:, 0], poly[:, 1], "k-", lw=0.6, label="path")
    ax.plot(shown[:, 0], shown[:, 1], lw=0.8, label=f"actual, deviation x {gain:.3g}")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title("Path with the contour error magnified")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    _save(fig, folder / "path.png")
    plt.close(fig)
    files.append(folder / "path.png")

    run = result.twin
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for i, (name, unit) in enumerate(zip(run.names, units)):
        err = run.command[:, i] - run.actual[:, i]
        if unit == "rad":
            ax.plot(t, err * _DEG * 1000, lw=0.7, label=f"{name} [mdeg]")
        else:
            ax.plot(t, err * 1000, lw=0.7, label=f"{name} [um]")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("command - actual")
    ax.set_title("Tracking error per axis")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=3)
    fig.tight_layout()
    _save(fig, folder / "tracking.png")
    plt.close(fig)
    files.append(folder / "tracking.png")

    files.append(_index(folder, result.metrics, [f.name for f in files]))
    return files


def _rows(metrics: dict) -> list[tuple[str, str]]:
    rows = []
    for key in sorted(metrics):
        value = metrics[key]
        if key == "axes":
            for axis, item in value.items():
                rows.append((f"{axis} tracking error max", f"{item['tracking_error_max']} "
                             f"{item['unit']}"))
        elif key == "command_peaks":
            for axis, item in value.items():
                u = item["unit"]
                rows.append((f"{axis} command peak v / a / j",
                             f"{item['v_peak']} {u}/s, {item['a_peak']} {u}/s^2, "
                             f"{item['j_peak']} {u}/s^3"))
        else:
            rows.append((key, str(value)))
    return rows


def _index(folder: FsPath, metrics: dict, images: list[str]) -> FsPath:
    table = "\n".join(f"<tr><td>{html.escape(k)}</td><td>{html.escape(v)}</td></tr>"
                      for k, v in _rows(metrics))
    imgs = "\n".join(f'<figure><img src="{html.escape(name)}" alt="{html.escape(name)}">'
                     f"<figcaption>{html.escape(name)}</figcaption></figure>" for name in images)
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>trajgen simulation: {html.escape(str(metrics.get('reference', '')))}</title>
<style>body{{font-family:sans-serif;margin:2em}}td{{padding:2px 12px}}
tr:nth-child(even){{background:#f3f3f3}}img{{max-width:100%}}</style></head>
<body><h1>Simulation of {html.escape(str(metrics.get('reference', '')))} on
{html.escape(str(metrics.get('machine', '')))}</h1>
<table>
{table}
</table>
{imgs}
</body></html>
"""
    path = folder / "index.html"
    with atomic_write(path) as fh:
        fh.write(page)
    return path


def simulate_compared(result, machine, program, out_dir, *, progress=None, **convert_options):
    """The twin run of ``result`` with its report in ``out_dir``; returns the
    :class:`~trajgen.simulate.SimulationResult`."""
    from .simulate import simulate

    return simulate(result, machine, program, out_dir=out_dir, **convert_options)
