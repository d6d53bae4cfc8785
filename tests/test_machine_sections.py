"""The typed [servo.<axis>], [twin.<axis>] and [compensation.<axis>] tables: a misspelt key is
refused in each, with ``file: section.axis.key: message`` naming the true field path."""

from __future__ import annotations

import re

import pytest
import tomlkit

import trajgen
from compensation.sato import SATO_KEYS, SatoConfig, sato_compensation, sato_config
from compensation.servo import CascadeConfig, ServoConfigError, ThreeLoopConfig, servo_config
from compensation.twin import TWIN_KEYS, TwinConfig, axis_twin
from trajgen import MachineConfigError

from conftest import MACHINES


def _edited(tmp_path, machine, edit):
    doc = tomlkit.parse((MACHINES / f"{machine}.toml").read_text())
    edit(doc)
    path = tmp_path / "machine.toml"
    path.write_text(tomlkit.dumps(doc))
    return path


def _rename(section, axis, old, new):
    def edit(doc):
        table = doc[section][axis]
        table[new] = table.pop(old)
    return edit


@pytest.mark.parametrize("machine, section, axis, old, new, known", [
    ("sato_xyc", "servo", "C", "wn", "wm", "J, Kpp, Kpp_scale, Kvi, Kvp, R, delay, "
                                           "feedforward, wn"),
    ("pmm", "servo", "L3", "Kvi", "Kvl", None),
    ("sato_xyc", "twin", "C", "backlash", "backlsh", None),
    ("sato_xyc", "compensation", "C", "worm_teeth", "worm_teth", None),
])
def test_a_misspelt_key_is_refused_with_its_path(tmp_path, machine, section, axis, old, new,
                                                 known):
    path = _edited(tmp_path, machine, _rename(section, axis, old, new))
    with pytest.raises(MachineConfigError) as info:
        trajgen.load_machine(path)
    err = info.value
    assert str(err).startswith(f"machine.toml: {section}.{axis}.{new}: not a key of the ")
    assert err.field == f"{section}.{axis}.{new}" and "\n" not in str(err)
    if known:
        assert str(err).endswith(f"(known: {known})")


@pytest.mark.parametrize("section, axis, key, value, message", [
    ("servo", "C", "wn", -5.0, "servo.C.wn: must be positive, got -5"),
    ("servo", "X", "Kpp", "fast", "servo.X.Kpp: must be a finite number, got 'fast'"),
    ("servo", "X", "feedforward", "magic", "servo.X.feedforward: must be one of 'none', "
                                           "'butterworth' or 'ideal', got 'magic'"),
    ("servo", "Y", "model", "pid", "servo.Y.model: unknown servo model 'pid' (known: "
                                   "cascade, three-loop)"),
    ("twin", "X", "coulomb", -0.1, "twin.X.coulomb: must not be negative, got -0.1"),
    ("twin", "C", "quantum", True, "twin.C.quantum: must be a finite number, got True"),
    ("compensation", "C", "switch_time", -1.0,
     "compensation.C.switch_time: must not be negative, got -1"),
])
def test_a_bad_value_names_its_path(tmp_path, section, axis, key, value, message):
    def edit(doc):
        doc[section][axis][key] = value
    with pytest.raises(MachineConfigError, match="^machine.toml: " + re.escape(message) + "$"):
        trajgen.load_machine(_edited(tmp_path, "sato_xyc", edit))


def test_a_table_for_no_axis_and_a_missing_key(tmp_path):
    def extra(doc):
        doc["compensation"]["Q"] = {"backlash": 0.1}
    with pytest.raises(MachineConfigError, match=r"^machine.toml: compensation.Q: not an axis"):
        trajgen.load_machine(_edited(tmp_path, "sato_xyc", extra))

    def missing(doc):
        del doc["servo"]["L1"]["Kvp"]
    with pytest.raises(MachineConfigError, match=r"^machine.toml: servo.L1.Kvp: missing \(the "
                                                 r"three-loop model needs it\)$"):
        trajgen.load_machine(_edited(tmp_path, "pmm", missing))


def test_the_models_are_discriminated_by_model_and_keep_the_defaults_of_their_classes():
    m = trajgen.default_machine()
    assert isinstance(servo_config(m.servo["X"]), CascadeConfig)
    pmm = trajgen.load_machine(MACHINES / "pmm.toml")
    assert isinstance(servo_config(pmm.servo["L1"]), ThreeLoopConfig)
    assert TWIN_KEYS == set(TwinConfig.model_fields)
    assert SATO_KEYS == set(SatoConfig.model_fields)
    # a key left out takes the class's default: the twin's Coulomb tanh width, S1/S2's switch
    axis = axis_twin("X", m.servo["X"], {})
    assert axis.coulomb_velocity == 0.05 and axis.backlash == 0.0
    assert sato_config({}).switch_time == 0.1
    with pytest.raises(ServoConfigError) as info:
        sato_config({"backlash": 0.1, "switch": 0.2})
    assert info.value.field == "switch"


def test_sato_compensation_is_the_same_from_a_dict_and_its_model():
    import numpy as np

    c = np.deg2rad(10.0) * np.sin(np.linspace(0, 2 * np.pi, 500))
    table = trajgen.default_machine().compensation["C"]
    a = sato_compensation(c, 1e-3, table, j_max=100.0)
    b = sato_compensation(c, 1e-3, SatoConfig(**table), j_max=100.0)
    assert np.array_equal(a, b) and np.max(np.abs(a)) > 0
