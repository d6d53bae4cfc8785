"""The digital twin: exact when linear, and the signature of each nonlinearity."""

from __future__ import annotations

import numpy as np
import pytest

import trajgen
from compensation.twin import Twin, axis_twin, play, twin_from_machine

PERIOD = 1e-3
SATO_C = {"model": "cascade", "wn": 250.0, "R": 1.0, "Kpp": 4 * 250.0 / 27}
DEG = np.pi / 180


def c_twin(**twin):
    return Twin(("C",), {"C": axis_twin("C", SATO_C, twin, rotary=True)})


def legs(speed_deg: float, seconds: float = 3.0):
    """C turning CCW at ``speed_deg`` deg/s, then back CW at the same speed (rad)."""
    n = int(seconds / PERIOD)
    up = np.arange(n) * PERIOD * speed_deg * DEG
    c = np.concatenate([up, up[-1] - up[1:]])
    return np.arange(c.size) * PERIOD, c


def test_twin_without_nonlinearities_is_the_linear_model():
    m = trajgen.default_machine()
    plain = trajgen.machine_from_dict({**m.table, "twin": {}})
    r = trajgen.convert("G21 G90 G0 X50 Y0 C0\nG1 X20 C90 F600\nG1 X60 C-30\nM2", plain,
                        retime="feed", compensate="none", allow_limit_exceed=True)
    traj = r.trajectory
    run = twin_from_machine(plain.plant()).run(traj.t, traj.values)
    for i, name in enumerate(traj.names):
        if name in plain.servo:
            model = twin_from_machine(plain.plant()).axes[name].model
            expect = model.simulate(traj.values[:, i], PERIOD)
            assert np.max(np.abs(run.actual[:, i] - expect)) <= 1e-12
            assert np.max(np.abs(run.loop[:, i] - expect)) <= 1e-12
        else:
            assert np.array_equal(run.actual[:, i], traj.values[:, i])


def test_play_operator():
    x = np.concatenate([np.linspace(0, 1, 11), np.linspace(1, 0, 11)[1:]])
    y = play(x, 0.2)
    assert np.allclose(y[:11], x[:11])                  # in contact on the first motion
    assert np.allclose(y[11:13], 1.0)                   # the motor crosses the gap
    assert np.allclose(y[13:], x[13:] + 0.2)            # then the table lags by the backlash


def test_backlash_is_lost_motion_after_a_reversal():
    B = 0.004
    t, c = legs(5.0)
    run = c_twin(backlash=B).run(t, c[:, None])
    gap = (run.actual - run.loop)[:, 0] / DEG
    n = t.size // 2
    assert np.allclose(gap[: n], 0.0, atol=1e-12)
    assert np.allclose(gap[n + 500:], B, rtol=1e-9)     # CW leg: the table B behind the motor


def test_delay_makes_the_apparent_backlash_grow_with_speed():
    # Sato eqs. 5-7: table minus the late motor feedback is B_dir + L v
    B, L = 0.004, 0.002
    model = {**SATO_C, "delay": L}
    twin = Twin(("C",), {"C": axis_twin("C", model, {"backlash": B}, rotary=True)})
    speeds = np.array([5.0, 10.0, 20.0, 40.0])
    ccw, cw = [], []
    for v in speeds:
        t, c = legs(v)
        run = twin.run(t, c[:, None])
        seen = (run.actual - run.feedback)[:, 0] / DEG
        n = t.size // 2
        ccw.append(np.mean(seen[n - 1000:n - 10]))
        cw.append(np.mean(seen[-1000:-10]))
    slope_ccw, at0_ccw = np.polyfit(speeds, ccw, 1)
    slope_cw, at0_cw = np.polyfit(-speeds, cw, 1)
    assert slope_ccw == pytest.approx(L, rel=0.02) and slope_cw == pytest.approx(L, rel=0.02)
    assert at0_cw - at0_ccw == pytest.approx(B, rel=0.02)
    assert np.all(np.diff(np.abs(ccw)) > 0)             # and it grows with speed


def test_worm_fluctuation_has_n_cycles_a_turn_and_its_direction_amplitude():
    N, w_ccw, w_cw = 72, 0.0008, 0.0012
    t, c = legs(30.0, seconds=6.0)
    run = c_twin(worm_teeth=N, worm_ccw=w_ccw, worm_cw=w_cw).run(t, c[:, None])
    wave = (run.actual - run.loop)[:, 0] / DEG
    n = t.size // 2
    for part, amp in ((slice(200, n - 10), w_ccw), (slice(n + 200, None), w_cw)):
        theta = run.actual[part, 0]
        basis = np.column_stack([np.sin(N * theta), np.cos(N * theta)])
        coef, *_ = np.linalg.lstsq(basis, wave[part], rcond=None)
        assert np.hypot(*coef) == pytest.approx(amp, rel=1e-3)
    # its frequency: N times the turning rate (30 deg/s -> 6 Hz)
    spectrum = np.abs(np.fft.rfft(wave[200:n - 10]))
    freq = np.fft.rfftfreq(n - 210, PERIOD)
    assert freq[np.argmax(spectrum[1:]) + 1] == pytest.approx(N * 30.0 / 360.0, rel=0.02)


def test_friction_gives_a_quadrant_glitch_that_the_loop_then_removes():
    m = trajgen.default_machine()
    servo = m.servo["X"]
    t = np.arange(4000) * PERIOD
    x = 20.0 * np.sin(2 * np.pi * 0.5 * t)                  # reversal at t = 0.5 s
    plain = Twin(("X",), {"X": axis_twin("X", servo, {})}).run(t, x[:, None])
    rough = Twin(("X",), {"X": axis_twin("X", servo, {"coulomb": 0.08})}).run(t, x[:, None])
    glitch = (rough.actual - plain.actual)[:, 0]
    rev = 500
    peak = rev + np.argmax(np.abs(glitch[rev:rev + 300]))
    assert 15 <= peak - rev <= 40                            # right after the reversal
    size = abs(glitch[peak])
    # the friction's sign flips at the reversal: a torque step of 2 x 0.08 N m into the linear
    # loop, whose position response peaks at 6.85 um 24 ms later (measured when written); the
    # glitch is that linear response, so it scales with the friction exactly
    assert size == pytest.approx(6.85e-3, rel=0.03)
    double = Twin(("X",), {"X": axis_twin("X", servo, {"coulomb": 0.16})}).run(t, x[:, None])
    np.testing.assert_allclose((double.actual - plain.actual)[:, 0], 2 * glitch, rtol=0,
                               atol=1e-9)
    assert np.max(np.abs(glitch[rev + 400:rev + 900])) < 0.2 * size   # and it decays


def test_quantised_feedback_and_the_two_following_errors():
    q = 3.8147e-6
    t, c = legs(10.0)
    run = Twin(("C",), {"C": axis_twin("C", {**SATO_C, "delay": 0.002}, {"quantum": q},
                                       rotary=True)}).run(t, c[:, None])
    steps = run.feedback[:, 0] / (q * DEG)
    assert np.allclose(steps, np.round(steps), atol=1e-6)
    # the controller's error is the drive's plus v t_delay (Wen eq. 3)
    diff = (run.fe_controller - run.fe_drive)[500:2900, 0] / DEG
    assert np.allclose(diff, 10.0 * 0.002, atol=2 * q)


def test_twin_errors_name_the_key():
    with pytest.raises(trajgen.MachineConfigError, match=r"twin\.C\.backlash"):
        m = trajgen.default_machine().table
        trajgen.machine_from_dict({**m, "twin": {"C": {"backlash": -1.0}}})
    with pytest.raises(trajgen.MachineConfigError, match=r"twin\.C\.spring"):
        trajgen.machine_from_dict({**m, "twin": {"C": {"spring": 1.0}}})


def test_play_side_is_set_by_the_first_motion_beyond_the_play():
    from compensation.twin import play

    x = np.concatenate([[0.0, -1e-9, 0.0], np.linspace(0.0, 1.0, 50)])  # noise, then +
    y = play(x, 0.1)
    assert y[0] == 0.0 and y[-1] == pytest.approx(1.0)    # in contact on the + side


def test_play_and_the_drive_train_continue_a_run_exactly():
    """The drive train of a run equals that of its first part continued from the table where
    the first part ended (the optimal pre-warp measures a window that way)."""
    from compensation.twin import contact_side, drive_train

    axis = c_twin(backlash=0.004, worm_teeth=72, worm_ccw=0.0008, worm_cw=0.0012).axes["C"]
    t = np.arange(4000) * PERIOD
    x = 0.3 * np.sin(2 * np.pi * 0.6 * t) + 1e-4 * np.sin(2 * np.pi * 7 * t)
    table, actual = drive_train(axis, x)
    scale, first = float(np.max(np.abs(x))), contact_side(x, axis.backlash)
    for k in (1, 900, 2500):                     # a cut in a run, at a reversal, anywhere
        part, rest = drive_train(axis, x[k - 1:], start=table[k - 1], first=first, scale=scale)
        np.testing.assert_allclose(part[1:], table[k:], rtol=0, atol=1e-15)
        np.testing.assert_allclose(rest[2:], actual[k + 1:], rtol=0, atol=1e-15)
    assert np.ptp(actual - table) > 1e-5                       # the worm is in it


def test_coulomb_friction_is_a_tanh_of_the_velocity():
    from compensation.twin import AxisTwin, friction_torque

    axis = AxisTwin(name="X", model=None, coulomb=0.08, viscous=5e-4)
    v = np.array([-10.0, -1e-6, 0.0, 1e-6, 10.0])
    torque = friction_torque(axis, v)
    assert torque[2] == 0.0 and abs(torque[1]) < 1e-4 * 0.08       # no flip at rest
    assert torque[4] == pytest.approx(0.08 + 5e-3, rel=1e-9)
    assert torque[0] == pytest.approx(-torque[4])


def test_a_machine_object_still_builds_the_twin_with_a_deprecation_warning():
    """compensation takes a Plant (``Machine.plant()``); trajgen's Machine is deprecated there
    but still works, with a warning that names the replacement."""
    m = trajgen.default_machine()
    with pytest.warns(DeprecationWarning, match=r"Machine\.plant\(\)"):
        old = twin_from_machine(m)
    new = twin_from_machine(m.plant())
    assert sorted(old.axes) == sorted(new.axes) == sorted(m.servo)
    t = np.arange(2000) * 1e-3
    values = np.column_stack([np.sin(t)] * len(m.axis_names))
    np.testing.assert_array_equal(old.run(t, values).actual, new.run(t, values).actual)
