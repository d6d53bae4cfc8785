"""Servo models against Sato's and Wen's closed forms."""

from __future__ import annotations

import numpy as np
import pytest

import trajgen
from conftest import MACHINES
from compensation.sato import tune_cascade
from compensation.servo import Cascade, ServoConfigError, ThreeLoop, from_config

PERIOD = 1e-3
TABLE4 = dict(model="three-loop", Kpp=95.1, Kpi=50.0, Kvp=1000.0, Kvi=10.0, Kt=100.0,
              J=5.4663e-2, b=0.1)


def sato(wn=250.0, R=1.5915494, factor=1.0, **extra):
    return from_config(dict(model="cascade", wn=wn, R=R, Kpp=factor * 4 * wn / (27 * R),
                            **extra))


def test_critical_gain_gives_a_double_pole_at_a_third_of_wn():
    # Sato eq. 2: Kpp = 4 wn / (27 R), real double pole at -wn/3 (and one at -4 wn/3)
    wn = 250.0
    poles = sato(wn).poles()
    assert np.allclose(np.sort(poles.real), [-4 * wn / 3, -wn / 3, -wn / 3], rtol=1e-6)
    assert np.max(np.abs(poles.imag)) < 1e-3 * wn
    # a little more gain: the double pole becomes a complex pair just above it
    above = sato(wn, factor=1.02).poles()
    pair = above[np.abs(above.imag) > 0]
    assert pair.size == 2
    assert np.all(np.abs(pair.real + wn / 3) < 0.05 * wn) and np.all(np.abs(pair.imag) > 0)
    below = sato(wn, factor=0.98).poles()
    assert np.all(below.imag == 0)                     # and less gain: two real poles


def test_ideal_feedforward_makes_the_loop_unity():
    num, den = sato(feedforward="ideal").tf()          # Sato eq. 4: x / Xref = 1
    assert np.allclose(num, den, rtol=1e-12)
    num, den = sato(feedforward="butterworth").tf()    # with the low-pass: unity at DC and
    w = 1j * np.array([0.0, 1.0, 10.0])                # close to it far below wn (250 rad/s),
    g = np.polyval(num, w) / np.polyval(den, w)
    assert np.allclose(g[:2], 1.0, atol=1e-3) and abs(g[2] - 1) < 0.03
    plain = sato()                                      # far closer than without it
    g0 = np.polyval(plain.tf()[0], w[2]) / np.polyval(plain.tf()[1], w[2])
    assert abs(g[2] - 1) < 0.2 * abs(g0 - 1)


def test_ramp_error_of_a_type_one_loop_is_v_over_kpp():
    t = np.arange(5000) * PERIOD
    v = 20.0
    cascade = sato()
    e = v * t - cascade.simulate(v * t, PERIOD)
    assert e[-1] == pytest.approx(v / (cascade.Kpp * cascade.R), rel=0.01)
    three = from_config({**TABLE4, "Kpi": 0.0})         # Wen eq. 7: type I without Kpi
    e = v * t - three.simulate(v * t, PERIOD)
    assert e[-1] == pytest.approx(v / 95.1, rel=0.01)
    assert three.error_coefficients()[1] == pytest.approx(1 / 95.1, rel=1e-9)


def test_parabola_error_of_the_three_loop_model_follows_the_acceleration():
    t = np.arange(6000) * PERIOD
    a = 200.0
    for kvff in (0.0, 0.5):
        model = from_config({**TABLE4, "Kvff": kvff})
        e = a * t ** 2 / 2 - model.simulate(a * t ** 2 / 2, PERIOD)
        closed = (1 - kvff) * a / (95.1 * 50.0)          # Wen eq. 6
        assert e[-1] == pytest.approx(closed, rel=0.01)
        c = model.error_coefficients()
        assert c[1] == pytest.approx(0.0, abs=1e-12) and c[2] == pytest.approx(
            (1 - kvff) / (95.1 * 50.0), rel=1e-9)


def test_table4_drive_is_stable_and_its_pade_delay_adds_a_pole():
    model = from_config({**TABLE4, "delay": 0.00875})
    assert np.all(model.poles().real < 0)
    with_delay = model.poles(pade=True)
    assert with_delay.size == model.poles().size + 1
    assert np.any(np.isclose(with_delay, -2 / 0.00875))      # (1 - tau s/2)/(1 + tau s/2)


def test_set_to_actual_coefficients_scale_the_gains():
    model = from_config({**TABLE4, "Kpi": 10.0, "Kpi_scale": 6.34})
    assert isinstance(model, ThreeLoop) and model.Kpi == pytest.approx(63.4)


def test_in_loop_delay_slows_the_cascade_but_keeps_its_ramp_error():
    t = np.arange(4000) * PERIOD
    r = 10.0 * t
    fast = sato(R=1.0)
    late = sato(R=1.0, delay=0.004)
    assert late.discrete(PERIOD)[1].size > fast.discrete(PERIOD)[1].size   # 4 more cycles
    y = late.simulate(r, PERIOD)
    # the controller's error (command minus the 4-cycle-old feedback) is still v / Kpp; the
    # axis itself is v L closer to the command
    assert np.isclose(r[-1] - y[-1 - 4], 10.0 / fast.Kpp, rtol=0.01)
    assert np.isclose(r[-1] - y[-1], 10.0 / fast.Kpp - 10.0 * 0.004, rtol=0.01)
    step = np.ones_like(t)
    step[0] = 0.0
    over = lambda y: y.max() - 1.0  # noqa: E731
    assert over(late.simulate(step, PERIOD, initial=0.0)) > over(
        fast.simulate(step, PERIOD, initial=0.0)) + 1e-3


def test_simulation_is_vectorised_over_columns():
    t = np.arange(1000) * PERIOD
    r = np.column_stack([np.sin(3 * t), 5 * t, t ** 2])
    model = sato()
    both = model.simulate(r, PERIOD)
    for k in range(3):
        assert np.allclose(both[:, k], model.simulate(r[:, k], PERIOD), atol=1e-12)


def test_tune_matches_every_axis_and_writes_the_machine_file(tmp_path):
    gains = tune_cascade(300.0, 1.5915494, J=2e-3)
    assert gains["Kpp"] * gains["R"] == pytest.approx(4 * 300 / 27)
    assert gains["Kvp"] == pytest.approx(0.6)                   # eq. 1: Kvp = wn J
    machine_file = tmp_path / "m.toml"
    machine_file.write_text((MACHINES / "sato_xyc.toml").read_text())
    m = trajgen.load_machine(machine_file)
    tuned = trajgen.tune(m, 300.0)
    for name, g in tuned.items():          # every axis the same response
        assert np.allclose(np.sort(g["poles"].real), [-400.0, -100.0, -100.0], rtol=1e-6)
    trajgen.tuning.write_gains(machine_file, {k: {x: y for x, y in g.items() if x != "poles"}
                                              for k, g in tuned.items()})
    again = trajgen.load_machine(machine_file)
    assert again.servo["X"]["wn"] == 300.0
    assert again.servo["C"]["Kpp"] == pytest.approx(4 * 300 / 27, rel=1e-8)
    assert "2 ms late" in machine_file.read_text()           # comments kept


@pytest.mark.parametrize("table, field", [
    ({"model": "pid"}, "model"),
    ({"model": "cascade", "wn": 100.0}, "Kpp"),
    ({"model": "cascade", "Kpp": 10.0}, "wn"),
    ({"model": "cascade", "Kpp": 10.0, "wn": -1.0}, "wn"),
    ({"model": "cascade", "Kpp": 10.0, "wn": 100.0, "Kff": 1.0}, "Kff"),
    ({"model": "three-loop", "Kpp": 1.0, "Kvp": 1.0, "J": "heavy"}, "J"),
])
def test_bad_servo_tables_name_the_key(table, field):
    with pytest.raises(ServoConfigError) as info:
        from_config(table)
    assert info.value.field == field


def test_a_bad_servo_table_in_a_machine_file_is_a_machine_error():
    table = trajgen.default_machine().table
    bad = {**table, "servo": {**table["servo"], "X": {**table["servo"]["X"], "Kpp": 0.0}}}
    with pytest.raises(trajgen.MachineConfigError, match=r"servo\.X\.Kpp: must be positive"):
        trajgen.machine_from_dict(bad)
    bad = {**table, "twin": {**table["twin"], "C": {**table["twin"]["C"], "worm_teeth": 0}}}
    with pytest.raises(trajgen.MachineConfigError, match=r"twin\.C\.worm_teeth"):
        trajgen.machine_from_dict(bad)


def test_models_are_the_named_classes():
    assert isinstance(sato(), Cascade)
    assert isinstance(from_config(TABLE4), ThreeLoop)


def test_tune_cli(tmp_path):
    from typer.testing import CliRunner

    from cli.main import app

    machine_file = tmp_path / "m.toml"
    machine_file.write_text((MACHINES / "sato_xyc.toml").read_text())
    runner = CliRunner()
    res = runner.invoke(app, ["tune", str(machine_file), "--wn", "300"])
    assert res.exit_code == 0, res.output
    assert "C: Kpp 44.4444" in res.output and "poles -400, -100, -100 rad/s" in res.output
    assert trajgen.load_machine(machine_file).servo["X"]["wn"] == 250.0   # not written
    res = runner.invoke(app, ["tune", str(machine_file), "--wn", "300", "--write"])
    assert res.exit_code == 0 and trajgen.load_machine(machine_file).servo["Y"]["wn"] == 300.0
    res = runner.invoke(app, ["tune", str(MACHINES / "pmm.toml"), "--wn", "300"])
    assert res.exit_code == 2 and "three-loop" in res.output
    res = runner.invoke(app, ["tune", str(machine_file), "--wn", "-3"])
    assert res.exit_code == 2
