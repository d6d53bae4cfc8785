"""Learning control on the default time law (jerk-fir): the learning filter's band and gain.

The X-C circle of the default machine with the compensator's servo models 15-20 % off and no
friction, the twin with its Coulomb friction, encoder quantisation and the worm gear's lost
motion: what a user learning against a real machine meets.
"""

from __future__ import annotations

import numpy as np
import pytest

import trajgen
from conftest import MACHINES, toolpath
from compensation.learning import LEARNING_BANDWIDTH_SHARE, learning_cutoff_hz


def off_model_file(folder):
    """The default machine with its servo models 15-20 % off and no friction (the compensator's
    view), written to ``folder/off.toml``."""
    import tomlkit

    doc = tomlkit.parse((MACHINES / "sato_xyc.toml").read_text())
    for table in doc["servo"].values():
        for key, factor in (("Kpp", 1.2), ("wn", 0.8), ("Kvp", 0.85), ("delay", 0.8)):
            if key in table:
                table[key] = float(table[key]) * factor
    for table in doc["twin"].values():
        table.pop("coulomb", None)
        table.pop("viscous", None)
    off = folder / "off.toml"
    off.write_text(tomlkit.dumps(doc))
    return off


def test_learning_cutoff_is_the_share_of_a_first_order_lag_s_closed_form_bandwidth():
    period, pole = 1e-3, 0.95
    # |(1-p) / (1 - p z^-1)|^2 = 1/2  <=>  cos w = (1 + p^2 - 2 (1-p)^2) / (2 p)
    w = np.arccos((1 + pole ** 2 - 2 * (1 - pole) ** 2) / (2 * pole))
    expected = LEARNING_BANDWIDTH_SHARE * w / (2 * np.pi * period)
    got = learning_cutoff_hz((np.array([1 - pole]), np.array([1.0, -pole])), period)
    assert got == pytest.approx(expected, rel=5e-3)          # the frequency grid's step 0.33 %


def test_learning_cutoff_of_the_default_machine_is_below_its_position_loop():
    from compensation.prewarp import axis_models

    machine = trajgen.load_machine(MACHINES / "sato_xyc.toml")
    for name, axis in axis_models(machine.plant()).items():
        cutoff = learning_cutoff_hz(axis.model.discrete(1e-3), 1e-3)
        assert 3.0 < cutoff < 6.0, (name, cutoff)            # Kpp R = 37 1/s: 5.9 Hz


def test_five_runs_on_jerk_fir_never_raise_the_error(tmp_path):
    """Each run's contour error max at most 2 % above the run before (the floor the runs cannot
    learn, C's lost motion outside its semi-closed loop, wanders by the encoder quantum), the
    RMS falling every run, and every command within the limits."""
    from test_prewarp import _check_within_limits

    machine = trajgen.load_machine(MACHINES / "sato_xyc.toml")
    headroom = {f"{n}.j_max": machine.axes[n].in_file_units()["j_max"] * 0.5
                for n in machine.axis_names}
    results = []

    def check(k, metrics):
        results.append(metrics)

    program = toolpath("sato_xc_circle")
    off = off_model_file(tmp_path)
    result = trajgen.learn(program, off, twin=machine, iterations=5, timing_limits=headroom,
                           log_dir=tmp_path, callback=check)
    assert result.options.retime == trajgen.retime.DEFAULT_METHOD == "jerk-fir"
    peaks = [m["contour_error_max_um"] for m in results]
    rms = [m["contour_error_rms_um"] for m in results]
    assert all(b <= 1.02 * a for a, b in zip(peaks, peaks[1:])), peaks
    assert all(b < a for a, b in zip(rms, rms[1:])), rms
    assert peaks[-1] < 0.3 * peaks[0], peaks
    _check_within_limits(result)
