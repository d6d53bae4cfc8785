"""The report ``--simulate`` writes: the compensated commands against the same time law
uncompensated on the same twin, labelled metrics, peaks beside limits, titled plots, a page
that a real browser renders."""

from __future__ import annotations

import json
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

import trajgen
from trajgen.report import OVER, peak_rows, simulate_compared

from conftest import toolpath

CIRCLE = "G21 G90\nG0 X20 Y0 Z0 C0\nG2 X20 Y0 I-10 J0 F1200\nM2\n"
CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium" if Path("/usr/bin/chromium").exists()
                                        else None)


class _Page(HTMLParser):
    def __init__(self):
        super().__init__()
        self.images, self.tables, self.text = [], {}, []
        self._table = None
        self._row = None
        self._cell = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.images.append(a["src"])
        elif tag == "table":
            self._table = self.tables.setdefault(a.get("id", "?"), [])
        elif tag == "tr" and self._table is not None:
            self._row = []
            self._table.append(self._row)
        elif tag in ("td", "th") and self._row is not None:
            self._cell = [a.get("class", "")]
            self._row.append(self._cell)

    def handle_endtag(self, tag):
        if tag == "table":
            self._table = None
        elif tag in ("td", "th"):
            self._cell = None

    def handle_data(self, data):
        self.text.append(data)
        if self._cell is not None:
            self._cell.append(data)


def _page(folder: Path) -> _Page:
    p = _Page()
    p.feed((folder / "index.html").read_text(encoding="utf-8"))
    return p


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    folder = tmp_path_factory.mktemp("report")
    result = trajgen.convert(CIRCLE, retime="toppra", compensate="inverse",
                             allow_limit_exceed=True, period=2e-3)
    sim = simulate_compared(result, result.machine, CIRCLE, folder / "r")
    return result, sim, folder / "r"


def test_the_baseline_is_the_same_time_law_uncompensated(compared):
    """The uncompensated run is what simulate gives for the time law's commands without the
    pre-warp: the same samples, the same twin, the same path."""
    from trajgen.sampling import stream

    result, sim, _ = compared
    plain = stream(result.path, result.time_law, result.machine,
                   dict(result.metadata, compensate="none",
                        compensate_options={})).materialise()   # none takes no options
    assert not np.allclose(plain.values, result.trajectory.values)     # it was compensated
    direct = trajgen.simulate(plain, result.machine, CIRCLE)
    for key in ("contour_error_max_um", "contour_error_rms_um", "tcp_tracking_error_max_um"):
        assert sim.baseline.metrics[key] == pytest.approx(direct.metrics[key], rel=1e-9), key
    assert sim.baseline.time.size == sim.time.size == result.summary["samples"]


def test_metrics_json_compares_both_runs(compared):
    _, sim, folder = compared
    m = json.loads((folder / "metrics.json").read_text())
    assert m["compensate"] == "inverse"
    base = m["uncompensated"]
    assert m["contour_error_max_um"] == sim.metrics["contour_error_max_um"]
    assert m["contour_error_cut_percent"]["contour_error_max_um"] == pytest.approx(
        100 * (1 - m["contour_error_max_um"] / base["contour_error_max_um"]), abs=0.01)


def test_page_has_labels_units_and_every_plot(compared):
    _, sim, folder = compared
    page = _page(folder)
    assert set(page.images) == {"deviation.png", "polar.png", "path.png", "tracking.png"}
    for name in page.images:
        data = (folder / name).read_bytes()
        assert data.startswith(b"\x89PNG") and len(data) > 10_000
    metrics = page.tables["metrics"]
    head = ["".join(c[1:]).strip() for c in metrics[0]]
    assert head == ["quantity", "unit", "uncompensated", "compensated", "change"]
    rows = {"".join(r[0][1:]).strip(): r for r in metrics[1:]}
    row = rows["Contour error, max"]
    assert "".join(row[1][1:]) == "µm"
    assert float("".join(row[2][1:])) == pytest.approx(sim.baseline.metrics[
        "contour_error_max_um"], rel=1e-3)
    assert float("".join(row[3][1:])) == pytest.approx(sim.metrics["contour_error_max_um"],
                                                       rel=1e-3)
    assert "C tracking error (intended position - actual), max" in rows
    assert "".join(rows["C tracking error (intended position - actual), max"][1][1:]) == "deg"
    assert not any("_um" in k or "_" in k for k in rows)               # no raw keys


def test_plots_have_titles(compared):
    """Every axes of every figure has a title (checked on the figures as drawn)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    from trajgen import report

    _, sim, _ = compared
    runs = report._runs(sim, sim.baseline)
    made = []
    original = report._save

    def keep(fig, path):
        made.append([ax.get_title() for ax in fig.axes])
        original(fig, path)

    report._save = keep
    try:
        folder = Path(sim.report_dir) / "again"
        folder.mkdir()
        report._plot_contour_time(plt, runs, folder)
        report._plot_polar(plt, runs, folder)
        report._plot_path(plt, runs, folder)
        report._plot_tracking(plt, runs, ("mm", "mm", "mm", "rad"), folder)
    finally:
        report._save = original
    assert len(made) == 4
    for titles in made:
        assert titles and all(t.strip() for t in titles), titles
    assert len(made[3]) == 4                       # one axes per machine axis


def test_peaks_beside_limits_over_limit_marked(tmp_path):
    """Feed on the X-C circle drives C over its velocity limit: the page marks it, with the
    peak measured independently by differences of the written file."""
    result = trajgen.convert(toolpath("sato_xc_circle"), period=0.005, retime="feed",
                             compensate="none", allow_limit_exceed=True)
    sim = simulate_compared(result, result.machine, toolpath("sato_xc_circle"),
                            tmp_path / "r")
    assert sim.baseline is None                   # not compensated: one run
    written = trajgen.read(result.write(tmp_path / "c.csv"))
    c = written.values[:, 3] * 180 / np.pi
    v_peak = np.max(np.abs(np.diff(c))) / 0.005
    limit = result.machine.axes["C"].in_file_units()["v_max"]
    assert v_peak > limit * OVER                  # the fact the page must show
    rows = {(r["axis"], r["quantity"]): r for r in peak_rows([("commands", sim)],
                                                             result.machine)}
    assert rows[("C", "velocity")]["peaks"][0] == pytest.approx(v_peak, rel=1e-5)
    assert rows[("C", "velocity")]["over"] == [True]
    assert rows[("X", "velocity")]["over"] == [False]
    page = _page(tmp_path / "r")
    table = {"".join(r[0][1:]).strip(): r for r in page.tables["peaks"][1:]}
    cell = table["C velocity"][3]
    assert cell[0] == "over" and "OVER" in "".join(cell[1:])
    assert float("".join(table["C velocity"][2][1:])) == limit
    assert table["X velocity"][3][0] == "ok"
    assert "Some command peaks exceed their limits" in "".join(page.text)


@pytest.mark.skipif(CHROMIUM is None, reason="no chromium installed")
def test_page_renders_in_headless_chromium(compared, tmp_path):
    _, _, folder = compared
    shot = tmp_path / "page.png"
    profile = tmp_path / "profile"
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
           "--no-first-run", "--disable-background-networking", "--disable-component-update",
           "--disable-sync", f"--user-data-dir={profile}", "--window-size=1200,2400",
           f"--screenshot={shot}", (folder / "index.html").as_uri()]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    import matplotlib.image as mpimg

    img = mpimg.imread(shot)
    assert img.shape[0] == 2400 and img.shape[1] == 1200
    rgb = img[..., :3]
    # text, tables and the plots' colours: far from a blank page
    assert rgb.std() > 0.05
    blue = (rgb[..., 2] > 0.6) & (rgb[..., 0] < 0.3)          # the compensated lines
    red = (rgb[..., 0] > 0.7) & (rgb[..., 1] < 0.3)           # the uncompensated lines
    assert blue.sum() > 200 and red.sum() > 200


def test_simulate_command_on_a_compensated_file_compares_too(tmp_path):
    """``convert --simulate`` and ``simulate`` of the file it wrote give the same two runs."""
    from conftest import ROOT

    prog = tmp_path / "circle.nc"
    prog.write_text(CIRCLE)
    env = {**__import__("os").environ, "PYTHONPATH": str(ROOT)}

    def cli(*args):
        import sys

        r = subprocess.run([sys.executable, "-m", "cli.main", *map(str, args)],
                           capture_output=True, text=True, timeout=600, env=env)
        assert r.returncode == 0, r.stderr
        return r

    r = cli("convert", prog, "-o", tmp_path / "c.csv", "--retime", "toppra", "--compensate",
            "inverse", "--allow-limit-scale", "--period", "0.002", "--simulate")
    assert "uncompensated max" in r.stdout
    cli("simulate", tmp_path / "c.csv", "--reference", prog, "-o", tmp_path / "again", "-q")
    first = json.loads((tmp_path / "c_report" / "metrics.json").read_text())
    again = json.loads((tmp_path / "again" / "metrics.json").read_text())
    def close(a, b, where="metrics"):      # the file holds 9 decimals: jerk peaks move a bit
        if isinstance(a, dict):
            assert a.keys() == b.keys(), where
            for k in a:
                close(a[k], b[k], f"{where}.{k}")
        elif isinstance(a, (int, float)) and not isinstance(a, bool):
            assert b == pytest.approx(a, rel=1e-3, abs=1e-6), where
        else:
            assert a == b, where

    close(first, again)
    assert first["compensate"] == "inverse" and "uncompensated" in first
    assert (tmp_path / "again" / "index.html").is_file()
