"""Pre-warp strategies: on one Table-4 axis against closed forms, and through the pipeline."""

from __future__ import annotations

import numpy as np
import pytest

import trajgen
from trajgen.resolve import parse_limits
from conftest import MACHINES, toolpath
from compensation.inversion import stable_inverse
from compensation.learning import aligned_error, learn_step
from compensation.sato import s1_delay_backlash, s2_fluctuation, smooth_direction
from compensation.servo import from_config
from compensation.tracking import correction_factor, estimate

PERIOD = 1e-3
TABLE4 = dict(model="three-loop", Kpp=95.1, Kpi=50.0, Kvp=1000.0, Kvi=10.0, Kt=100.0,
              J=5.4663e-2, b=0.1)


def _cosine(seconds=4.0, amplitude=10.0, hz=1.0):
    t = np.arange(int(seconds / PERIOD)) * PERIOD
    return amplitude * (1 - np.cos(2 * np.pi * hz * t))


def test_single_axis_order_none_static_corrected_inverse():
    model = from_config(TABLE4)
    r = _cosine()
    err = {}
    err["none"] = r - model.simulate(r, PERIOD)
    est = estimate(r, model, PERIOD)
    err["static"] = r - model.simulate(r + est, PERIOD)
    k = correction_factor(err["none"], est)        # Wen's k from a run of r
    err["corrected"] = r - model.simulate(r + k * est, PERIOD)
    u = stable_inverse(r, *model.discrete(PERIOD))
    err["inverse"] = r - model.simulate(u, PERIOD)
    peak = {k: float(np.max(np.abs(v))) for k, v in err.items()}
    assert peak["none"] > peak["static"] > peak["corrected"] > peak["inverse"]
    assert peak["inverse"] < 1e-3 * peak["none"]


def test_stable_inverse_tracks_to_ten_ppm_with_an_in_loop_delay():
    model = from_config(dict(model="cascade", wn=250.0, R=1.5915494, Kpp=23.270623,
                             delay=0.002))
    r = np.concatenate([np.zeros(300), _cosine(amplitude=5.0), np.zeros(300)])  # rest: room
    u = stable_inverse(r, *model.discrete(PERIOD))
    assert np.max(np.abs(r - model.simulate(u, PERIOD))) < 1e-5 * np.max(np.abs(r))


def test_learning_converges_with_a_model_20_percent_off():
    plant = from_config(TABLE4)
    model = from_config({**TABLE4, "Kpp": 95.1 * 1.2, "Kvp": 800.0})
    r = _cosine()
    u = r.copy()
    peaks = []
    for _ in range(5):
        e = aligned_error(r, plant.simulate(u, PERIOD), 0)
        peaks.append(float(np.max(np.abs(e))))
        u = learn_step(u, e, model.discrete(PERIOD), PERIOD)
    assert peaks[-1] < 0.1 * peaks[0]
    assert all(b < a for a, b in zip(peaks, peaks[1:]))


def test_sato_compensators_switch_with_the_direction():
    t = np.arange(4000) * PERIOD
    c = np.radians(20.0) * np.sin(2 * np.pi * 0.25 * t)     # CCW, then CW from t = 1 s
    d = smooth_direction(np.gradient(c, PERIOD), PERIOD, 0.1)
    assert d[500] == 1.0 and d[2000] == -1.0
    assert np.max(np.abs(np.diff(d))) < 0.05                 # no jump: spread over 0.1 s
    b = np.radians(0.004)
    s1 = s1_delay_backlash(c, PERIOD, b, 0.0, 0.1)
    assert s1[500] == pytest.approx(0.0) and s1[2000] == pytest.approx(-b)
    s2 = s2_fluctuation(c, PERIOD, 72, 0.8, 1.2, 0.1)
    assert s2[500] == pytest.approx(-0.8 * np.sin(72 * c[500]))
    assert s2[2000] == pytest.approx(-1.2 * np.sin(72 * c[2000]))


@pytest.fixture(scope="module")
def xc():
    machine = trajgen.load_machine(MACHINES / "sato_xyc.toml")
    headroom = {f"{n}.j_max": machine.axes[n].in_file_units()["j_max"] * 0.5
                for n in machine.axis_names}
    return machine, toolpath("sato_xc_circle"), headroom


# The X-C tests below pre-warp the default time law (jerk-fir): what a user's command is made
# of, and seconds where jerk-optimal's IPOPT windows on the blended circle took minutes.


def _check_within_limits(result, machine_file=MACHINES / "sato_xyc.toml"):
    """The compensated commands, written and re-read, keep every v, a, j limit of the machine
    file by the tests' own oracle (finite differences, 1 % + file rounding)."""
    import tempfile
    from pathlib import Path

    import oracles

    with tempfile.TemporaryDirectory() as folder:
        oracles.assert_within_limits(result.write(Path(folder) / "c.csv"), machine_file)


def test_inverse_cuts_the_contour_error_within_the_limits(xc):
    machine, program, headroom = xc
    inv = trajgen.convert(program, machine, compensate="inverse",
                          timing_limits=headroom)
    # the same time law uncompensated (its header's options; the averaged law alone may
    # exceed a jerk limit, which the comparison allows)
    none = trajgen.convert(program, machine, trajgen.ConvertOptions.from_metadata(
        inv.metadata, compensate="none", allow_limit_exceed=True))
    assert inv.time_law.n_samples == none.time_law.n_samples
    assert inv.metadata["smooth"] and inv.metadata["timing_limits"]
    _check_within_limits(inv)
    before = trajgen.simulate(none, machine, program, plots=False).metrics
    after = trajgen.simulate(inv, machine, program, plots=False).metrics
    assert after["contour_error_rms_um"] < 0.2 * before["contour_error_rms_um"]
    assert after["contour_error_max_um"] < 0.5 * before["contour_error_max_um"]
    # the tool point now keeps to the reference instant too (X lagged 450 um behind it)
    assert after["tcp_tracking_error_max_um"] < 0.05 * before["tcp_tracking_error_max_um"]


@pytest.mark.slow
def test_optimal_improves_on_its_inverse_start_within_the_limits(xc):
    """On the X-C circle (twin = compensator, friction known to both) the optimal command keeps
    every limit and lands closer than the inverse it starts from (on jerk-optimal's law max 0.69
    against 5.45 um, RMS 0.046 against 0.260 um when this was written; on the default jerk-fir
    law of the blended circle max 0.66 against 1.97 um: the Coulomb glitch at X's reversal is
    mostly gone), and C, which has backlash and a worm, keeps the direction of every step the
    inverse takes."""
    machine, program, headroom = xc
    runs, commands = {}, {}
    for strategy in ("inverse", "optimal"):
        result = trajgen.convert(program, machine, compensate=strategy,
                                 timing_limits=headroom)
        _check_within_limits(result)
        runs[strategy] = trajgen.simulate(result, machine, program, plots=False).metrics
        commands[strategy] = result.trajectory.values[:, machine.axis_names.index("C")]
    inv, opt = runs["inverse"], runs["optimal"]
    assert opt["contour_error_max_um"] < 0.4 * inv["contour_error_max_um"], (opt, inv)
    assert opt["contour_error_max_um"] < 0.75, opt           # um: the README's figure
    assert opt["contour_error_rms_um"] < 0.35 * inv["contour_error_rms_um"], (opt, inv)
    from compensation.twin import step_signs

    way = step_signs(commands["inverse"])
    assert np.all(step_signs(commands["optimal"])[way != 0] * way[way != 0] >= 0)


@pytest.mark.slow
def test_a_compensation_over_a_limit_is_given_headroom(xc):
    """static on the full limits exceeds C's jerk; the headroom is reserved (jerk by
    retiming on reduced jerk limits, what is left by a stretch; both recorded), never ending
    in an error."""
    machine, program, _ = xc
    # jerk-optimal's law, at the limits (the default jerk-fir's has room for static here)
    slowed = trajgen.convert(program, machine, retime="jerk-optimal", compensate="static")
    timed = parse_limits(slowed.metadata["timing_limits"])
    assert timed["C.j_max"] < machine.axes["C"].in_file_units()["j_max"]
    assert float(slowed.metadata["time_scale"]) >= 1.0
    assert slowed.summary["headroom_rounds"] >= 2
    _check_within_limits(slowed)


def test_unknown_strategy_names_the_known_ones():
    with pytest.raises(ValueError, match="static, corrected, inverse, optimal"):
        trajgen.convert(toolpath("sato_xc_circle"), retime="feed", compensate="magic")


@pytest.mark.slow
def test_learning_from_twin_runs_with_a_model_off_cuts_the_error(xc, tmp_path):
    from test_learning_fir import off_model_file   # the compensator 15-20 % off, no friction

    machine, program, headroom = xc
    off = off_model_file(tmp_path)
    runs = []
    result = trajgen.learn(program, off, twin=machine, iterations=3, timing_limits=headroom,
                           log_dir=tmp_path, callback=lambda k, m: runs.append(m))
    peaks = [m["contour_error_max_um"] for m in runs]
    assert peaks[2] < 0.6 * peaks[0], peaks
    assert [h["contour_error_max_um"] for h in result.summary["learning"]] == peaks
    assert (tmp_path / "run3.csv").exists()
    _check_within_limits(result)


@pytest.mark.parametrize("machine_name", ["sato_xyc", "pmm"])
def test_optimal_updates_the_prediction_locally_and_exactly(machine_name):
    """The optimal strategy re-predicts only over a changed window and the models' settling
    length: that must equal predicting the whole command again (friction included)."""
    from compensation.optimal import _repredict
    from compensation.prewarp import _settling_samples, axis_models, predict

    machine = trajgen.load_machine(MACHINES / f"{machine_name}.toml")
    models = axis_models(machine.plant())
    names = machine.axis_names
    settle = _settling_samples(models, PERIOD)
    assert settle is not None and 10 < settle < 5000
    n = 3 * settle + 600
    t = np.arange(n) * PERIOD
    u = np.column_stack([np.sin(2 * np.pi * (0.7 + 0.1 * i) * t) for i in range(len(names))])
    rng = np.random.default_rng(3)
    trial = u.copy()
    trial[settle:settle + 150] += 1e-3 * rng.standard_normal((150, len(names)))
    whole = lambda v: predict(models, names, v, PERIOD)  # noqa: E731
    y = whole(u)
    local = _repredict(whole, u, y, trial, settle, settle + 150, settle)
    expect = whole(trial)
    assert np.max(np.abs(expect - y)) > 1e-5                     # the change does show
    np.testing.assert_allclose(local, expect, rtol=0, atol=1e-10)


def test_corner_weights_free_the_tangent_only_where_the_path_runs_straight():
    """The tangential error costs mu along a line and a wide arc, and the full tracking error
    (weight 1) within the reach of a corner or of a tight arc."""
    from compensation.optimal import corner_weights

    s = np.linspace(0.0, 10.0, 2001)                        # 5 um apart
    line = np.column_stack([s, 0.5 * s, 0 * s])
    assert np.all(corner_weights(line, 0.01) == 0.01)
    phi = s / 20.0                                         # radius 20 mm
    arc = np.column_stack([20 * np.cos(phi), 20 * np.sin(phi), 0 * s])
    assert np.all(corner_weights(arc, 0.01) == 0.01)
    corner = np.vstack([np.column_stack([s, 0 * s, 0 * s]),
                        np.column_stack([10 + 0 * s[1:], s[1:], 0 * s[1:]])])
    w = corner_weights(corner, 0.01, reach=0.02)
    at = np.linalg.norm(corner - [10.0, 0.0, 0.0], axis=1)
    assert np.all(w[at < 0.0199] == 1.0) and np.all(w[at > 0.0201] == 0.01)
    phi = s / 0.2                                          # radius 0.2 mm: 5.7 deg per 20 um
    tight = np.column_stack([0.2 * np.cos(phi), 0.2 * np.sin(phi), 0 * s])
    assert np.all(corner_weights(tight, 0.01)[10:-10] == 1.0)


@pytest.mark.parametrize("machine_name, program_name", [("pmm", "pmm_rabbit"),
                                                         ("sato_xyc", "sato_xc_circle")])
def test_the_optimal_measure_is_the_simulated_contour_error(machine_name, program_name):
    """The measure optimal judges its steps by is the contour error simulate reports, over
    the whole command and over a stretch continued from the accepted command (on the X-Y-C
    machine through C's backlash and worm, after a step was recorded elsewhere), to 1e-9 mm;
    and a step that takes C's backlash up on the other side measures infinite."""
    from compensation.prewarp import ContourMeasure, axis_models, predict
    from trajgen.simulate import _instant_points, reference_polyline

    machine = trajgen.load_machine(MACHINES / f"{machine_name}.toml")
    program = toolpath(program_name)
    # feed (fast) leaves the jerk: asked for by name, the measure is what this tests
    options = {"retime": "feed", "allow_limit_exceed": True}
    if machine_name == "sato_xyc":
        options = dict(retime="jerk-optimal", timing_limits={
            f"{n}.j_max": machine.axes[n].in_file_units()["j_max"] * 0.5
            for n in machine.axis_names})
    result = trajgen.convert(program, machine, compensate="inverse", **options)
    sim = trajgen.simulate(result, machine, program, plots=False)
    poses = _instant_points(result.path, result.time_law, machine)
    models, names = axis_models(machine.plant()), machine.axis_names
    y = predict(models, names, result.trajectory.values, PERIOD)
    measure = ContourMeasure(machine.kinematics, poses, reference_polyline(result.path, machine),
                             None, models, names, y)
    everywhere = slice(0, y.shape[0])
    np.testing.assert_allclose(measure(y, everywhere), sim.contour.size, rtol=0, atol=1e-9)
    measure.accept(y[100:300], slice(100, 300))          # the same command: nothing changes
    part = slice(4000, 4500)
    np.testing.assert_allclose(measure(y[part], part), sim.contour.size[part], rtol=0,
                               atol=1e-9)
    if "C" in names:
        c = names.index("C")
        moved = y[part].copy()
        moved[:, c] += np.where(np.arange(500) < 250, 0.0, -3 * models["C"].backlash)
        assert np.all(np.isinf(measure(moved, part)))


def test_the_friction_slope_linearises_the_prediction():
    """optimal's step models the friction response's change as its filter of the friction
    torque's slope times the velocity change: a small step's predicted change must match."""
    from scipy.signal import lfilter

    from compensation.prewarp import _friction_slopes, axis_models, predict

    machine = trajgen.load_machine(MACHINES / "sato_xyc.toml")
    models = axis_models(machine.plant())
    names = machine.axis_names
    filters, gain = _friction_slopes(models, names, PERIOD)
    i = names.index("X")
    assert filters[i] is not None and filters[names.index("Z")] is None
    t = np.arange(3000) * PERIOD
    u = np.zeros((t.size, len(names)))
    u[:, i] = 5.0 * np.sin(2 * np.pi * 0.4 * t)            # reverses at 0.625 s and 1.875 s
    du = np.zeros_like(u)
    du[1600:2200, i] = 2e-6 * np.sin(np.linspace(0, 3 * np.pi, 600)) ** 2
    exact = (predict(models, names, u + du, PERIOD) - predict(models, names, u, PERIOD))[:, i]
    num, den = models["X"].model.discrete(PERIOD)
    change = np.zeros(t.size)
    change[1:-1] = du[2:, i] - du[:-2, i]
    linear = lfilter(num, den, du[:, i]) + lfilter(*filters[i], gain(u)[:, i] * change)
    friction_part = exact - lfilter(num, den, du[:, i])
    assert np.max(np.abs(friction_part)) > 0.1 * np.max(np.abs(exact))   # it does respond
    np.testing.assert_allclose(linear, exact, rtol=0, atol=2e-3 * np.max(np.abs(exact)))


@pytest.mark.slow
def test_optimal_improves_on_its_inverse_start_at_a_pmm_corner(tmp_path):
    """At a sharp corner on the PMM the same-instant linearisation calls a step along the
    corner's bisector free (the rabbit went from 11.3 to 28.9 um that way); judged by the
    simulated contour error and with the tracking error weighed at the corner, optimal lands
    closer than its inverse start: max 0.67 against 1.48 um, RMS 0.083 against 0.255 um when
    this was written."""
    program = tmp_path / "corner.nc"
    program.write_text("G21 G90 G94 G17\nG0 X-20 Y0 Z-1150 A45 B10\nG1 X0 Y0 F3000\n"
                       "G1 X-10 Y17.320508\nM2\n")
    machine = trajgen.load_machine(MACHINES / "pmm.toml")
    half = {f"{n}.j_max": machine.axes[n].in_file_units()["j_max"] * 0.5
            for n in machine.axis_names}
    # both on half the jerk for the time law; the headroom each correction needs is reserved
    # automatically (allow_limit_scale is gone), the oracle checks the written files
    runs = {}
    for strategy in ("inverse", "optimal"):
        # blend_tol 0: the sharp corner as programmed (G64 would round it by 0.01 mm)
        result = trajgen.convert(program, machine, retime="jerk-optimal", compensate=strategy,
                                 smooth=True, timing_limits=half, blend_tol=0.0)
        _check_within_limits(result, MACHINES / "pmm.toml")
        runs[strategy] = trajgen.simulate(result, machine, program, plots=False).metrics
    inv, opt = runs["inverse"], runs["optimal"]
    assert opt["contour_error_max_um"] < 0.7 * inv["contour_error_max_um"]
    assert opt["contour_error_rms_um"] < 0.5 * inv["contour_error_rms_um"]
