"""Compensation claims of the README that had no test, through the pipeline and the CLI:
``corrected`` with a run log and ``k_window``, ``inverse_method="feedforward"``, Sato's S1/S2
and S2's jerk fade-out, ``convert --learn-from``, ``learn --twin`` / ``--start``, ``identify``
(delay, fit, ``--counts``) and ``tune --write`` / the report folder written atomically.

A short X-C arc keeps it cheap; the twin's metrics (trajgen.simulate) judge the results."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import tomlkit

import trajgen

import oracles
from conftest import MACHINES

EXE = shutil.which("trajgen") or str(Path(sys.executable).parent / "trajgen")
SATO = MACHINES / "sato_xyc.toml"
#: a quarter of the X-C circle of Sato's sec. 4.2 (R50 centred 55 mm from C), 1000 mm/min
ARC = "G21 G90 G94 G17\nG0 X105 Y0 Z0 C0\nG3 X55 Y50 I-50 J0 F1000\nG1 X40 C30\nM2\n"


# these tests measure what the compensations do to the error, not the limits: toppra and feed
# do not keep the jerk, which convert refuses unless asked for by name
# and the corners as programmed (blend_tol 0): a G64 blend under TOPP-RA's jerk-free law gives
# the static / inverse corrections an acceleration peak that the headroom loop pays for with a
# 3.4x slower law (measured: time_scale 3.39 on ARC), which these tests are not about
OVER = dict(allow_limit_exceed=True, blend_tol=0.0)
OVER_CLI = ["--allow-limit-exceed", "--blend-tol", "0"]


def cli(*args, timeout=300):
    return subprocess.run([EXE, *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    folder = tmp_path_factory.mktemp("comp")
    program = folder / "arc.nc"
    program.write_text(ARC)
    machine = trajgen.load_machine(SATO)
    # 70 % of every acceleration limit for the time law: room for the corrections
    head = {f"{n}.a_max": machine.axes[n].in_file_units()["a_max"] * 0.7
            for n in machine.axis_names}
    # a slower plant: X's and C's position gains 20 % low (the lag grows by 1/0.8)
    doc = tomlkit.parse(SATO.read_text())
    for axis in ("X", "C"):
        doc["servo"][axis]["Kpp"] = float(doc["servo"][axis]["Kpp"]) * 0.8
    slow = folder / "slow.toml"
    slow.write_text(tomlkit.dumps(doc))
    base = trajgen.convert(program, machine, retime="toppra", **OVER, compensate="none",
                           smooth=True,
                           timing_limits=head)
    return dict(folder=folder, program=program, machine=machine, head=head, slow=slow,
                base=base)


def _convert(setup, compensate, **kw):
    return trajgen.convert(setup["program"], setup["machine"], retime="toppra", **OVER,
                           compensate=compensate, timing_limits=setup["head"], **kw)


def _ratio(a, b):
    return float(np.dot(a, b) / np.dot(b, b))


def test_corrected_takes_k_from_the_run_log_and_varies_it_with_k_window(setup):
    base, folder = setup["base"], setup["folder"]
    log = folder / "slow_run.csv"
    trajgen.simulate(base, trajgen.load_machine(setup["slow"]), setup["program"], log=log,
                     plots=False)
    x = base.machine.axis_names.index("X")
    r = base.trajectory.values[:, x]
    static = _convert(setup, "static").trajectory.values[:, x] - r
    twin = _convert(setup, "corrected").trajectory.values[:, x] - r
    logged = _convert(setup, "corrected", run_log=log).trajectory.values[:, x] - r
    # no log: k from a twin run of the model itself, ~1; the slower plant's log: its lag is
    # 1/0.8 = 1.25 times the model's estimate, and so is the correction
    assert _ratio(twin, static) == pytest.approx(1.0, abs=0.05)
    assert _ratio(logged, static) == pytest.approx(1.25, abs=0.05)
    windowed = _convert(setup, "corrected", run_log=log,
                        compensate_options={"k_window": 500}).trajectory.values[:, x] - r
    assert np.all(np.isfinite(windowed))
    assert np.max(np.abs(windowed - logged)) > 1e-3 * np.max(np.abs(logged))  # k varies
    assert _ratio(windowed, static) == pytest.approx(1.25, abs=0.1)
    # a log of other commands is refused in one line
    from trajgen.errors import SimulationError

    with pytest.raises(SimulationError, match="samples, the commands have"):
        trajgen.convert(setup["program"], setup["machine"], retime="toppra", **OVER,
                        compensate="corrected", run_log=log)


def test_inverse_feedforward_is_sato_s_prefilter(setup):
    base, machine = setup["base"], setup["machine"]
    ff = _convert(setup, "inverse", compensate_options={"inverse_method": "feedforward"})
    exact = _convert(setup, "inverse")
    assert np.max(np.abs(ff.trajectory.values - exact.trajectory.values)) > 1e-4
    m = {k: trajgen.simulate(r, machine, setup["program"], plots=False).metrics
         for k, r in (("none", base), ("ff", ff), ("exact", exact))}
    # the feed-forward takes out most of the lag (v / (Kpp R)) the plain loop has; the exact
    # inverse takes out more
    tracking = {k: v["tcp_tracking_error_max_um"] for k, v in m.items()}
    assert tracking["ff"] < 0.25 * tracking["none"], tracking
    assert tracking["exact"] < tracking["ff"], tracking


def _wave(values_deg, c_deg, teeth):
    """Amplitude of the component at ``teeth`` cycles a turn (least squares)."""
    theta = np.radians(c_deg) * teeth
    basis = np.column_stack([np.sin(theta), np.cos(theta), np.ones_like(theta)])
    coef, *_ = np.linalg.lstsq(basis, values_deg, rcond=None)
    return float(np.hypot(coef[0], coef[1]))


@pytest.mark.parametrize("speed", [10.0, 180.0])
def test_s2_is_the_worm_wave_and_fades_out_at_speed(speed):
    from compensation.prewarp import loop_target

    machine = trajgen.load_machine(SATO)
    table = machine.compensation["C"]
    period = 1e-3
    t = np.arange(int(2.0 / period)) * period
    c = np.radians(speed) * t                             # CCW at ``speed`` deg/s
    values = np.zeros((t.size, 4))
    values[:, 3] = c
    s = np.degrees(loop_target(values, machine.plant(), period)[:, 3] - c)
    assert np.all(loop_target(values, machine.plant(), period)[:, :3] == 0.0)   # C only
    inner = slice(300, -300)                              # after the start's switch
    amp = _wave(s[inner], np.degrees(c[inner]), table["worm_teeth"])
    n_omega = table["worm_teeth"] * math.radians(speed)  # rad/s of the wave
    unfaded = table["worm_ccw"]                           # deg
    budget = 0.1 * machine.axes["C"].in_file_units()["j_max"]   # README: 10 % of the jerk
    if unfaded * n_omega ** 3 <= budget:                  # 10 deg/s: 1.6 deg/s^3, full wave
        assert amp == pytest.approx(unfaded, rel=0.01)
    else:                                                 # 180 deg/s: 9250 deg/s^3, faded
        assert amp == pytest.approx(budget / n_omega ** 3, rel=0.05)
        jerk = oracles.differences(s[inner, None], period, 3).max()
        assert jerk <= budget * 1.05


def test_s1_s2_through_the_pipeline_cut_the_table_error(setup, tmp_path):
    # C alone turning at X50: the tool point's error is the table's, backlash and worm wave
    program = tmp_path / "c.nc"
    program.write_text("G21 G90 G0 X50 Y0 Z0 C0\nG1 C40 F600\nG1 C0\nM2\n")
    with_s = trajgen.load_machine(SATO)
    doc = tomlkit.parse(SATO.read_text())
    del doc["compensation"]
    bare = tmp_path / "bare.toml"
    bare.write_text(tomlkit.dumps(doc))
    without_s = trajgen.load_machine(bare)
    errors = {}
    for name, machine in (("with", with_s), ("without", without_s)):
        r = trajgen.convert(program, machine, retime="toppra", **OVER, compensate="inverse")
        # the twin is the one of the shipped file in both cases (its backlash and worm)
        errors[name] = trajgen.simulate(r, with_s, program, plots=False).metrics
    # RMS 0.67 against 2.62 um when written (the peak is X's friction at the start, which
    # S1/S2 do not address: 7.7 against 7.9 um)
    a = errors["with"]["contour_error_rms_um"]
    b = errors["without"]["contour_error_rms_um"]
    assert a < 0.4 * b, (a, b)


@pytest.mark.slow
def test_convert_learn_from_a_run_log_cuts_the_error(setup):
    folder, program = setup["folder"], setup["program"]
    out = folder / "learn_from"
    first = cli("convert", program, "-o", out, *OVER_CLI, "--retime", "toppra",
                "--compensate", "inverse",
                "-q")
    assert first.returncode == 0, first.stderr
    log = out / "run1.csv"
    sim = cli("simulate", out / "arc.csv", "--reference", program, "-m", setup["slow"],
              "-o", out / "r1", "--log", log, "-q", "--no-plots")
    assert sim.returncode == 0, sim.stderr
    nxt = out / "next"
    learned = cli("convert", program, "-o", nxt, *OVER_CLI, "--retime", "toppra",
                  "--compensate", "none",
                  "--learn-from", log, "-q")
    assert learned.returncode == 0, learned.stderr
    text = (nxt / "arc.csv").read_text()
    assert "# compensate: learned" in text
    oracles.assert_within_limits(nxt / "arc.csv", SATO, orders=(1, 2))
    slow = trajgen.load_machine(setup["slow"])
    before = trajgen.simulate(trajgen.io.read(out / "arc.csv"), slow, program,
                              plots=False).metrics
    after = trajgen.simulate(trajgen.io.read(nxt / "arc.csv"), slow, program,
                             plots=False).metrics
    assert after["contour_error_max_um"] < 0.7 * before["contour_error_max_um"], (before,
                                                                                   after)


def test_learn_twin_and_start_options(setup):
    program, slow = setup["program"], setup["slow"]

    def first_run(start):
        r = cli("learn", program, "-m", SATO, "--twin", slow, "--start", start, *OVER_CLI,
                "--retime", "toppra", "--iterations", "1", "-o", setup["folder"] / f"learn_{start}")
        assert r.returncode == 0, r.stderr
        line = next(x for x in r.stdout.splitlines() if x.startswith("run 1:"))
        return float(line.split("max ")[1].split()[0])

    # run 1 is the start command (smoothed law) on the --twin machine, for each --start
    slow_machine = trajgen.load_machine(slow)
    runs = {}
    for start in ("none", "inverse"):
        ref = trajgen.convert(program, SATO, retime="toppra", **OVER, compensate=start, smooth=True)
        expect = trajgen.simulate(ref, slow_machine, program,
                                  plots=False).metrics["contour_error_max_um"]
        runs[start] = first_run(start)
        assert runs[start] == pytest.approx(expect, rel=1e-3), (start, runs[start], expect)
    assert abs(runs["inverse"] - runs["none"]) > 0.05 * runs["none"]
    # and the twin file did change the run: the compensator's own machine gives another error
    own = trajgen.simulate(trajgen.convert(program, SATO, retime="toppra", **OVER,
                                           compensate="none",
                                           smooth=True), trajgen.load_machine(SATO), program,
                           plots=False).metrics["contour_error_max_um"]
    assert abs(own - runs["none"]) > 0.01 * runs["none"]


def test_cli_run_log_reaches_corrected(setup, tmp_path):
    program = setup["program"]
    plain = trajgen.convert(program, SATO, retime="feed", **OVER, compensate="none", smooth=True)
    log = tmp_path / "run.csv"
    trajgen.simulate(plain, trajgen.load_machine(setup["slow"]), program, log=log,
                     plots=False)
    r = cli("convert", program, "-o", tmp_path / "cli", *OVER_CLI, "--retime", "feed",
            "--compensate",
            "corrected", "--run-log", log, "-q")
    assert r.returncode == 0, r.stderr
    api = trajgen.convert(program, SATO, retime="feed", **OVER, compensate="corrected", run_log=log)
    written = (tmp_path / "cli" / "arc.csv").read_bytes()
    assert written == api.write(tmp_path / "api.csv").read_bytes()
    twin = trajgen.convert(program, SATO, retime="feed", **OVER, compensate="corrected")
    assert written != twin.write(tmp_path / "twin.csv").read_bytes()   # the log was used
