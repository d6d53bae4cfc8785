"""Learning control on the default time law (jerk-fir): the learning gain.

The X-C circle of the default machine with the compensator's servo models 15-20 % off and no
friction, the twin with its Coulomb friction, encoder quantisation and the worm gear's lost
motion: what a user learning against a real machine meets.
"""

from __future__ import annotations

import numpy as np
import pytest

import trajgen
from conftest import MACHINES, toolpath
from compensation.learning import LEARNING_GAIN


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


def test_with_the_exact_model_each_run_leaves_one_minus_the_gain_of_the_error():
    """An in-band reference (0.5 Hz, smooth at both ends) and the model equal to the plant:
    ``e_k+1 = (1 - gain) e_k`` exactly, so the gain is what the runs apply."""
    from compensation.learning import aligned_error, learn_step
    from compensation.servo import from_config

    period = 1e-3
    plant = from_config(dict(model="three-loop", Kpp=95.1, Kpi=50.0, Kvp=1000.0, Kvi=10.0,
                             Kt=100.0, J=5.4663e-2, b=0.1))
    t = np.arange(4000) * period
    r = 10.0 * (1 - np.cos(np.pi * t)) ** 2
    u, peaks = r.copy(), []
    for _ in range(3):
        e = aligned_error(r, plant.simulate(u, period), 0)
        peaks.append(float(np.max(np.abs(e))))
        u = learn_step(u, e, plant.discrete(period), period)
    assert 0.0 < LEARNING_GAIN < 1.0
    assert peaks[1] == pytest.approx((1 - LEARNING_GAIN) * peaks[0], rel=1e-3)
    assert peaks[2] == pytest.approx((1 - LEARNING_GAIN) ** 2 * peaks[0], rel=1e-3)


def test_five_runs_on_jerk_fir_never_raise_the_error(tmp_path):
    """Each run's contour error max and RMS at most 3 % of the first run's above the run
    before (the floor's wobble, ~0.6-0.8 um here: run 4 was 0.05 um above run 3 with the
    blended circle, 2.1 % of run 1), and every command within the limits. With gain 1 the max
    rose from the third run (2.42, 1.34, 1.65, 2.32, 3.14 um on the blended circle) at the X
    reversal, where the twin's Coulomb friction
    (which the compensator's model lacks) answered the correction more than twice as strongly
    as predicted."""
    from test_prewarp import _check_within_limits

    machine = trajgen.load_machine(MACHINES / "sato_xyc.toml")
    headroom = {f"{n}.j_max": machine.axes[n].in_file_units()["j_max"] * 0.5
                for n in machine.axis_names}
    results = []
    program = toolpath("sato_xc_circle")
    off = off_model_file(tmp_path)
    result = trajgen.learn(program, off, twin=machine, iterations=5, timing_limits=headroom,
                           log_dir=tmp_path, callback=lambda k, m: results.append(m))
    assert result.options.retime == trajgen.retime.DEFAULT_METHOD == "jerk-fir"
    peaks = [m["contour_error_max_um"] for m in results]
    rms = [m["contour_error_rms_um"] for m in results]
    assert all(b <= a + 0.03 * peaks[0] for a, b in zip(peaks, peaks[1:])), peaks
    assert all(b <= a + 0.03 * rms[0] for a, b in zip(rms, rms[1:])), rms
    assert rms[-1] < 0.3 * rms[0], rms
    assert peaks[-1] < 0.4 * peaks[0], peaks      # the floor: C's lost motion, ~0.6-0.8 um
    _check_within_limits(result)
