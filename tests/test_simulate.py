"""simulate(): golden metrics, Wen against exact on the shipped toolpaths, the CLI."""

from __future__ import annotations

import functools
import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

import trajgen
from cli.main import app
from conftest import GOLDEN, MACHINES, toolpath

CASES = {"sato_3axis_nonuniform": "sato_xyc", "sato_xc_circle": "sato_xyc",
         "sato_ellipse": "sato_xyc", "pmm_rtcp_sweep": "pmm", "pmm_rabbit": "pmm"}


@functools.lru_cache(maxsize=None)
def simulated(name: str):
    program = toolpath(name)
    # the golden metrics are of the programmed feed, uncompensated (not the defaults)
    result = trajgen.convert(program, MACHINES / f"{CASES[name]}.toml", retime="feed",
                             compensate="none", allow_limit_exceed=True)
    return result, trajgen.simulate(result, result.machine, program)


def _close(a, b, path="") -> list[str]:
    """Differences between two metric trees (numbers within 2e-5 relative)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = [f"{path}: missing in one" for k in set(a) ^ set(b)]
        for k in set(a) & set(b):
            out += _close(a[k], b[k], f"{path}.{k}")
        return out
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        ok = math.isclose(a, b, rel_tol=2e-5, abs_tol=1e-9)
        return [] if ok else [f"{path}: {a} != {b}"]
    return [] if a == b else [f"{path}: {a!r} != {b!r}"]


@pytest.mark.parametrize("name", list(CASES))
def test_golden_metrics(name, update_golden):
    _, sim = simulated(name)
    golden = GOLDEN / f"{name}.metrics.json"
    text = json.dumps(sim.metrics, indent=2, sort_keys=True) + "\n"
    if update_golden:
        golden.write_text(text)
        return
    assert golden.exists(), f"{golden} missing: run pytest --update-golden and review the diff"
    diffs = _close(json.loads(golden.read_text()), sim.metrics)
    assert not diffs, f"{golden.name}: " + "; ".join(diffs[:5])


@pytest.mark.parametrize("name", list(CASES))
def test_wen_and_exact_agree_except_next_to_corners(name):
    result, sim = simulated(name)
    exact, wen = sim.contour.size, sim.contour_wen.size
    apart = np.abs(exact - wen) > np.maximum(0.01 * exact, 1e-5)      # 1 % or 0.01 um
    assert apart.mean() < 0.005
    if apart.any():
        # where they differ: within 1 mm of a tangent discontinuity of the program (or of
        # its ends), where the tangent line through the nearest reference point is not the
        # path
        law = result.time_law
        s, _, _ = law.evaluate(law.sample_times(0, law.n_samples))
        path = result.path
        ends = path.s0 + path.length                 # corner_deg[k]: between k and k + 1
        corners = np.concatenate([ends[path.corner_deg > 0.1], [0.0, path.total_length]])
        near = np.min(np.abs(s[apart][:, None] - corners[None, :]), axis=1)
        assert np.all(near < 1.0), s[apart][near >= 1.0]


def test_contour_error_is_what_the_servo_lag_predicts_on_the_xc_circle():
    # without feed-forward every axis lags by v / (Kpp R) = v / 37.04 1/s (type I); the axes
    # are matched, so the lag shows as tracking error, not as contour error
    _, sim = simulated("sato_xc_circle")
    m = sim.metrics
    assert m["axes"]["X"]["tracking_error_max"] > 10 * m["contour_error_max_um"]
    assert m["contour_error_max_um"] > 1.0


def test_simulate_cli_writes_report_and_log(tmp_path):
    runner = CliRunner()
    program = toolpath("sato_xc_circle")
    res = runner.invoke(app, ["convert", str(program), "-o", str(tmp_path), "-q", "--retime",
                              "feed", "--compensate", "none", "--allow-limit-exceed"])
    assert res.exit_code == 0, res.output
    cmd = tmp_path / "sato_xc_circle.csv"
    report = tmp_path / "report"
    log = tmp_path / "log.csv"
    res = runner.invoke(app, ["simulate", str(cmd), "--reference", str(program), "-o",
                              str(report), "--log", str(log)])
    assert res.exit_code == 0, res.output
    assert "contour error max" in res.output
    for name in ("metrics.json", "index.html", "polar.png", "deviation.png", "path.png",
                 "tracking.png"):
        assert (report / name).stat().st_size > 0
    html = (report / "index.html").read_text()
    assert "contour_error_max_um" in html and 'src="polar.png"' in html
    metrics = json.loads((report / "metrics.json").read_text())
    _, sim = simulated("sato_xc_circle")
    # from the file = in memory, but for the jerk: the file's 9 decimals leave +-4 mm/s^3 in
    # third differences at 1 ms
    peaks_file, peaks_mem = metrics.pop("command_peaks"), dict(sim.metrics)
    peaks_mem = peaks_mem.pop("command_peaks")
    assert not _close(metrics, {k: v for k, v in sim.metrics.items() if k != "command_peaks"})
    for axis in peaks_mem:
        assert abs(peaks_file[axis]["j_peak"] - peaks_mem[axis]["j_peak"]) <= 4.0
    head = [line for line in log.read_text().splitlines()[:8] if not line.startswith("#")][0]
    assert head.startswith("t,X_command,X_feedback,X_fe_controller,X_fe_drive,X_velocity,")
    data = np.loadtxt(log, delimiter=",", comments="#", skiprows=6)
    assert data.shape == (sim.time.size, 1 + 5 * 4)
    # a second run gives the same bytes (the old file removed first: the run must write it)
    first = (report / "metrics.json").read_bytes()
    (report / "metrics.json").unlink()
    again = runner.invoke(app, ["simulate", str(cmd), "--reference", str(program), "-o",
                                str(report), "-q", "--no-plots"])
    assert again.exit_code == 0, again.output
    assert (report / "metrics.json").read_bytes() == first


def test_convert_simulate_flag(tmp_path):
    res = CliRunner().invoke(app, ["convert", str(toolpath("pmm_rabbit")), "-m",
                                   str(MACHINES / "pmm.toml"), "-o", str(tmp_path),
                                   "--retime", "feed", "--compensate", "none", "--simulate",
                                       "--allow-limit-exceed"])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "pmm_rabbit_report" / "metrics.json").exists()
    assert not (tmp_path / "pmm_rabbit_report" / "polar.png").exists()   # not circular


def test_simulate_errors_are_one_line_and_leave_no_report(tmp_path):
    runner = CliRunner()
    res = runner.invoke(app, ["convert", str(toolpath("sato_xc_circle")), "-o",
                              str(tmp_path), "-q", "--retime", "feed", "--compensate", "none",
                              "--allow-limit-exceed"])
    cmd = tmp_path / "sato_xc_circle.csv"
    report = tmp_path / "report"
    res = runner.invoke(app, ["simulate", str(cmd), "--reference",
                              str(toolpath("sato_ellipse")), "-o", str(report)])
    assert res.exit_code == 2
    assert "samples" in res.output and "Traceback" not in res.output
    assert len(res.output.strip().splitlines()) == 1
    assert not report.exists()
    bare = tmp_path / "bare.toml"
    text = (MACHINES / "sato_xyc.toml").read_text()
    bare.write_text(text[:text.index("[servo.X]")])
    res = runner.invoke(app, ["simulate", str(cmd), "-m", str(bare), "--reference",
                              str(toolpath("sato_xc_circle")), "-o", str(report)])
    assert res.exit_code == 2 and "servo" in res.output
    assert not report.exists()
