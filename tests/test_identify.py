"""Identification against Wen's Tables 1 and 2 and against logs the twin writes."""

from __future__ import annotations

import numpy as np
import pytest

from compensation import identify as ident
from compensation.servo import from_config
from trajgen.errors import LogError
from trajgen.io import read_log

PERIOD = 1e-3
# Wen et al., Table 1: r0 (rev/s), Kpp set, error (counts), Kpp actual; Table 2: r0 (rev/s^2),
# Kpi set, error (counts), Kpi actual (Kpp = 40 rad/s)
TABLE1 = [(0.1, 30, 3494.8, 30.00389), (0.05, 30, 1747.2, 30.00733),
          (0.05, 40, 1310.2, 40.01588), (0.025, 40, 654.9, 40.02809)]
TABLE2 = [(0.05, 10, 20.4, 64.2509), (0.1, 10, 41.3, 63.4721), (0.05, 2, 103.9, 12.6152),
          (0.1, 2, 208.1, 12.5970)]
TABLE4 = dict(model="three-loop", Kpp=95.1, Kpi=50.0, Kvp=1000.0, Kvi=10.0, Kt=100.0,
              J=5.4663e-2, b=0.1)


@pytest.mark.parametrize("r0, kpp_set, counts, kpp_actual", TABLE1)
def test_table1_rows(r0, kpp_set, counts, kpp_actual):
    kpp = ident.kpp_from_ramp(r0, counts)
    assert kpp == pytest.approx(kpp_actual, rel=2e-6)
    assert kpp / kpp_set == pytest.approx(1.0, abs=1e-3)     # the coefficient 1


@pytest.mark.parametrize("r0, kpi_set, counts, kpi_actual", TABLE2)
def test_table2_rows(r0, kpi_set, counts, kpi_actual):
    kpi = ident.kpi_from_accel(r0, counts, 40.0)
    assert kpi == pytest.approx(kpi_actual, rel=1e-4)
    assert kpi / kpi_set == pytest.approx(6.34, abs=0.1)


def test_table2_mean_coefficient_is_6_34():
    coef = [ident.kpi_from_accel(r0, c, 40.0) / s for r0, s, c, _ in TABLE2]
    assert np.mean(coef) == pytest.approx(6.34, abs=0.01)


def _log(model, command, noise=0.0, seed=0):
    """A log as the twin writes it: the feedback the controller reads ``delay`` late."""
    rng = np.random.default_rng(seed)
    actual = model.simulate(command, PERIOD)
    d = model.delay_cycles(PERIOD)
    late = np.concatenate([np.repeat(actual[:1], d), actual[:-d]]) if d else actual
    fb = late + noise * rng.standard_normal(late.size)
    act = actual + noise * rng.standard_normal(late.size)
    t = np.arange(command.size) * PERIOD
    return ident.Log(t=t, columns={"X": {"command": command, "feedback": fb,
                                         "fe_controller": command - fb,
                                         "fe_drive": command - act}})


def _ramp(v=20.0, seconds=3.0):
    t = np.arange(int(seconds / PERIOD)) * PERIOD
    return np.where(t < 0.5, 0.0, v * (t - 0.5))


@pytest.mark.parametrize("noise", [0.0, 2e-5])
def test_ramp_gives_kpp_of_a_type_one_loop_back(noise):
    model = from_config({**TABLE4, "Kpi": 0.0})
    est = ident.ramp(_log(model, _ramp(), noise), "X", set_value=95.1)
    assert est.value == pytest.approx(95.1, rel=0.01)
    assert est.coefficient == pytest.approx(1.0, rel=0.01)


@pytest.mark.parametrize("noise", [0.0, 2e-6])
def test_accel_gives_kpi_of_a_type_two_loop_back(noise):
    model = from_config(TABLE4)
    t = np.arange(4000) * PERIOD
    a = 50.0
    command = np.where(t < 0.5, 0.0, 0.5 * a * (t - 0.5) ** 2)
    est = ident.accel(_log(model, command, noise), "X", kpp=95.1)
    assert est.value == pytest.approx(50.0, rel=0.01)


@pytest.mark.parametrize("noise", [0.0, 1e-4])
def test_delay_within_one_cycle_by_errors_and_by_correlation(noise):
    model = from_config({**TABLE4, "Kpi": 0.0, "delay": 0.004})
    t = np.arange(6000) * PERIOD
    command = 5.0 * (1 - np.cos(2 * np.pi * 0.5 * t))
    log = _log(model, command, noise)
    est = ident.delay(log, "X")
    assert abs(est.value - 0.004) <= PERIOD
    # spikes (the outliers the paper removes) do not move it
    spiky = _log(model, command, noise)
    spiky.columns["X"]["fe_controller"][::397] += 0.05
    assert abs(ident.delay(spiky, "X").value - 0.004) <= PERIOD
    only = ident.Log(t=log.t, columns={"X": {"command": command,
                                             "feedback": log.columns["X"]["feedback"]}})
    lagged = ident.delay(only, "X", model=model)
    assert abs(lagged.value - 0.004) <= PERIOD


@pytest.mark.parametrize("noise", [0.0, 1e-5])
def test_fit_gives_the_cascade_back(noise):
    true = dict(model="cascade", wn=250.0, R=1.5915494, Kpp=23.270623, delay=0.002)
    model = from_config(true)
    t = np.arange(3000) * PERIOD
    command = 10.0 * np.sin(2 * np.pi * 1.5 * t) * np.minimum(t / 0.3, 1.0)
    log = _log(model, command, noise)
    start = {**true, "wn": 200.0, "Kpp": 20.0}
    out = ident.fit(log, "X", "cascade", start)
    assert out["Kpp"].value == pytest.approx(23.270623, rel=0.01)
    assert out["wn"].value == pytest.approx(250.0, rel=0.01)
    assert abs(out["delay"].value - 0.002) <= PERIOD
    assert out["Kpp"].stderr < 0.01 * out["Kpp"].value


def test_a_log_without_a_steady_stretch_is_a_clear_error(tmp_path):
    model = from_config({**TABLE4, "Kpi": 0.0})
    t = np.arange(2000) * PERIOD
    log = _log(model, np.sin(7 * t))
    with pytest.raises(ident.LogError, match="axis X: no steady constant-velocity"):
        ident.ramp(log, "X")
    bad = tmp_path / "bad.csv"
    bad.write_text("t,X_command\n0,1\n0.001,nan\n")
    with pytest.raises(LogError, match="bad.csv: non-finite"):
        read_log(bad)
