"""Machine files: the shipped ones load, bad ones fail with file: field: message."""

from __future__ import annotations

import math

import pytest

import trajgen
from trajgen import MachineConfigError
from trajgen.machine import load_machine

from conftest import MACHINES

GOOD = """
name = "test"
[kinematics]
type = "xyc"
[axes.X]
units = "mm"
v_max = 100
a_max = 1000
j_max = 10000
[axes.Y]
units = "mm"
v_max = 100
a_max = 1000
j_max = 10000
[axes.Z]
units = "mm"
v_max = 100
a_max = 1000
j_max = 10000
[axes.C]
units = "deg"
v_max = 90
a_max = 180
j_max = 1800
"""


def write(tmp_path, text, name="m.toml"):
    f = tmp_path / name
    f.write_text(text)
    return f


def test_default_machine_is_the_sato_apparatus():
    m = trajgen.default_machine()
    assert m.name == "Sato XYC apparatus" and m.kinematics.type == "xyc"
    assert m.axis_names == ("X", "Y", "Z", "C")
    assert m.axes["C"].v_max == pytest.approx(math.radians(180))
    assert len(m.sha256) == 64


def test_every_shipped_machine_loads():
    for f in sorted(MACHINES.glob("*.toml")):
        load_machine(f)


def test_good_file_and_unit_conversion(tmp_path):
    m = load_machine(write(tmp_path, GOOD))
    assert m.axes["C"].j_max == pytest.approx(math.radians(1800))
    assert m.axes["C"].in_file_units()["j_max"] == pytest.approx(1800)


@pytest.mark.parametrize("change,field,words", [
    (("j_max = 1800", "j_max = 0"), "axes.C.j_max", "must be > 0"),
    (("j_max = 1800", "j_max = -3"), "axes.C.j_max", "must be > 0"),
    (("v_max = 90", 'v_max = "fast"'), "axes.C.v_max", "must be a number"),
    (('units = "deg"', 'units = "rad"'), "axes.C.units", "must be one of"),
    (('type = "xyc"', 'type = "delta"'), "kinematics.type", "unknown kinematics"),
    (('name = "test"', ""), "name", "missing"),
    (("[axes.C]", "[axes.W]"), "axes.C", "missing"),
    (("a_max = 180", "a_max = 180\nspeed = 3"), "axes.C.speed", "unknown field"),
    (('type = "xyc"', 'type = "xyc"\nrotation_sign = 2'), "kinematics.rotation_sign",
     "must be 1 or -1"),
])
def test_bad_fields_name_file_field_and_problem(tmp_path, change, field, words):
    f = write(tmp_path, GOOD.replace(*change))
    with pytest.raises(MachineConfigError) as info:
        load_machine(f)
    err = info.value
    assert err.field == field, str(err)
    assert words in err.msg
    assert str(err).startswith(f"m.toml: {field}: ")


def test_wrong_units_for_axis(tmp_path):
    f = write(tmp_path, GOOD.replace('[axes.X]\nunits = "mm"', '[axes.X]\nunits = "deg"'))
    with pytest.raises(MachineConfigError, match=r"axes.X.units: must be \"mm\""):
        load_machine(f)


def test_toml_syntax_error(tmp_path):
    with pytest.raises(MachineConfigError, match="TOML syntax"):
        load_machine(write(tmp_path, "name = \n"))


def test_limit_overrides():
    m = trajgen.default_machine().with_limits({"C.j_max": 1000.0})
    assert m.axes["C"].j_max == pytest.approx(math.radians(1000))
    with pytest.raises(MachineConfigError, match="no such axis"):
        trajgen.default_machine().with_limits({"Q.j_max": 1.0})
