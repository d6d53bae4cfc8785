"""``trajgen machine import``: LinuxCNC INI (+ HAL) -> machine TOML, with the values it could not
find marked as assumptions. The INI and HAL files are written by the tests."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest
from typer.testing import CliRunner

from cli.main import app
from trajgen.errors import MachineConfigError
from trajgen.linuxcnc_config import import_config, read_ini
from trajgen.machine import load_machine, machine_from_dict

RUNNER = CliRunner()


def joints(n, vel=100.0, acc=1000.0, lo=400.0, hi=1500.0, jerk=None):
    out = []
    for i in range(n):
        out.append(f"[JOINT_{i}]\nTYPE = LINEAR\nMAX_VELOCITY = {vel}\nMAX_ACCELERATION = {acc}\n"
                   f"MIN_LIMIT = {lo}\nMAX_LIMIT = {hi}\n"
                   + (f"MAX_JERK = {jerk}\n" if jerk and i == 0 else ""))
    return "\n".join(out)


PENTA_BASE = [[-418, 500, -140], [418, 500, -140], [0, 500, -310], [418, 500, 510],
              [-418, 500, 510]]
PENTA_Z = [87, 114.5, 140.5, 232.5, 258.5]


def write_pentapod(tmp_path):
    hal = []
    for i, (b, z) in enumerate(zip(PENTA_BASE, PENTA_Z)):
        hal += [f"setp pentakins.base.{i}.{c} {v}" for c, v in zip("xyz", b)]
        hal += [f"setp pentakins.effector.{i}.r 80.30", f"setp pentakins.effector.{i}.z {z}"]
    (tmp_path / "kinematics.hal").write_text("# geometry\n" + "\n".join(hal) + "\n")
    ini = tmp_path / "pentapod.ini"
    ini.write_text("[EMC]\nMACHINE = SIM-PENTAPOD\n[EMCMOT]\nSERVO_PERIOD = 1000000\n"
                   "[HAL]\nHALFILE = LIB:basic_sim.tcl\nHALFILE = kinematics.hal\n"
                   "[TRAJ]\nCOORDINATES = X Y Z A B\nLINEAR_UNITS = mm\n"
                   "ANGULAR_UNITS = degree\n[KINS]\nKINEMATICS = pentakins\nJOINTS = 5\n"
                   + joints(5, jerk=30000))
    return ini


def test_pentapod_from_its_ini_and_hal(tmp_path):
    result = import_config(write_pentapod(tmp_path))
    assert (result.module, result.kinematics, result.servo_period) == ("pentakins", "pmm", 1e-3)
    table = tomllib.loads(result.toml)
    m = machine_from_dict(table, "pentapod.toml")
    k = m.kinematics
    np.testing.assert_allclose(k.limbs.base, PENTA_BASE)
    np.testing.assert_allclose(k.inverse([[0, 0, 0, 0, 0]])[0],
                               [614.846892, 625.522143, 615.709623, 635.227480, 624.307577],
                               atol=1e-6)
    assert k.tool_axis_words == "roll-pitch"
    assert table["axes"]["L1"] == {"units": "mm", "v_max": 100.0, "a_max": 1000.0,
                                   "j_max": 30000.0, "min": 400.0, "max": 1500.0}
    assert table["axes"]["L2"]["j_max"] == 20000.0          # assumed: 20 x a_max
    assert "j_max = 20000.0" in result.toml and "# ASSUMPTION: no MAX_JERK" in result.toml
    assert "j_max = 30000.0                             # [JOINT_0] MAX_JERK" in result.toml
    assert any("kinematics.home" in a for a in result.assumptions)
    assert "--period 0.001" in result.toml


def test_trivkins_in_inches_and_axis_sections(tmp_path):
    ini = tmp_path / "mill.ini"
    ini.write_text("[KINS]\nKINEMATICS = trivkins coordinates=XYZ\nJOINTS = 3\n"
                   "[TRAJ]\nLINEAR_UNITS = inch\n"
                   "[AXIS_X]\nMAX_VELOCITY = 2\nMAX_ACCELERATION = 20\nMIN_LIMIT = -10\n"
                   "MAX_LIMIT = 10\n[JOINT_1]\nMAX_VELOCITY = 1\nMAX_ACCELERATION = 10\n")
    result = import_config(ini)
    table = tomllib.loads(result.toml)
    assert table["kinematics"]["type"] == "xyz"
    assert table["axes"]["X"]["v_max"] == pytest.approx(50.8)
    assert table["axes"]["X"]["min"] == pytest.approx(-254.0)
    assert table["axes"]["Y"]["a_max"] == pytest.approx(254.0)
    assert table["axes"]["Z"]["v_max"] == 100.0 and "axes.Z.v_max" in " ".join(result.assumptions)
    assert any("servo period" in a for a in result.assumptions)
    m = machine_from_dict(table)
    assert m.axis_names == ("X", "Y", "Z")


def test_five_axis_modules(tmp_path):
    def ini(module, hal=""):
        (tmp_path / "k.hal").write_text(hal)
        path = tmp_path / f"{module}.ini"
        path.write_text(f"[KINS]\nKINEMATICS = {module}\n[HAL]\nHALFILE = k.hal\n"
                        "[TRAJ]\nLINEAR_UNITS = mm\nCOORDINATES = X Y Z B C\n" + joints(5))
        return path

    r = import_config(ini("5axiskins", "setp 5axiskins.pivot-length 300\n"))
    k = machine_from_dict(tomllib.loads(r.toml)).kinematics
    assert (k.type, k.pivot_length, k.tilt_sign, k.c_sign) == ("head-head", 300.0, -1.0, 1.0)
    r = import_config(ini("maxkins"))
    k = machine_from_dict(tomllib.loads(r.toml)).kinematics
    assert k.type == "head-table" and k.pivot_length == pytest.approx(0.666)
    assert any("maxkins.pivot-length" in a for a in r.assumptions)
    path = tmp_path / "trt.ini"
    path.write_text("[KINS]\nKINEMATICS = xyzac-trt-kins\n[TRAJ]\nLINEAR_UNITS = mm\n"
                    "COORDINATES = X Y Z A C\n" + joints(5))
    (tmp_path / "trt.hal").write_text("setp xyzac-trt-kins.y-offset 20\n"
                                      "setp xyzac-trt-kins.z-offset 10\n"
                                      "setp xyzac-trt-kins.tool-offset 50\n")
    r = import_config(path, [tmp_path / "trt.hal"])
    k = machine_from_dict(tomllib.loads(r.toml)).kinematics
    assert k.type == "trt-ac" and k.tool_length == 50.0
    np.testing.assert_allclose(k.pivot, [0, -20, -10])


def test_genhexkins_needs_its_hal(tmp_path):
    path = tmp_path / "hexapod.ini"
    path.write_text("[KINS]\nKINEMATICS = genhexkins\nJOINTS = 6\n[TRAJ]\nHOME = 0 0 20 0 0 0\n"
                    "LINEAR_UNITS = inch\n" + joints(6, 20, 200, -1000, 1000))
    with pytest.raises(MachineConfigError, match="HAL: genhexkins.base.0.x is not set"):
        import_config(path)
    base = [[-22.95, 13.25, 0], [22.95, 13.25, 0], [22.95, 13.25, 0], [0, -26.5, 0],
            [0, -26.5, 0], [-22.95, 13.25, 0]]
    plat = [[-1, 11.5, 0], [1, 11.5, 0], [10.459, -4.884, 0], [9.459, -6.616, 0],
            [-9.459, -6.616, 0], [-10.459, -4.884, 0]]
    lines = [f"setp genhexkins.{key}.{i}.{c} {v}" for key, pts in (("base", base),
             ("platform", plat)) for i, p in enumerate(pts) for c, v in zip("xyz", p)]
    hal = tmp_path / "kinematics.hal"
    hal.write_text("\n".join(lines) + "\n")
    r = import_config(path, [hal])
    m = machine_from_dict(tomllib.loads(r.toml))
    k = m.kinematics
    np.testing.assert_allclose(k.home[:3], [0, 0, 508.0])
    np.testing.assert_allclose(k.inverse(k.home[None]) / 25.4, 29.7466, atol=1e-3)
    assert m.axes["L1"].v_max == pytest.approx(508.0)


def test_cli_writes_the_file_and_reports(tmp_path):
    ini = write_pentapod(tmp_path)
    out = tmp_path / "m.toml"
    res = RUNNER.invoke(app, ["machine", "import", str(ini), "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert "LinuxCNC pentakins -> trajgen pmm" in res.output
    assert "assumed: axes.L2.j_max" in res.output
    m = load_machine(out)
    assert m.kinematics.type == "pmm"
    res = RUNNER.invoke(app, ["machine", "import", str(ini)])      # to stdout
    assert res.exit_code == 0 and 'type = "pmm"' in res.output


def test_cli_errors_are_one_line_exit_2_and_no_file(tmp_path):
    ini = tmp_path / "x.ini"
    ini.write_text("[KINS]\nKINEMATICS = scarakins\n")
    out = tmp_path / "x.toml"
    res = RUNNER.invoke(app, ["machine", "import", str(ini), "-o", str(out)])
    assert res.exit_code == 2
    assert res.output.strip().splitlines()[-1].startswith(
        "x.ini: [KINS] KINEMATICS: 'scarakins' is not mapped")
    assert not out.exists()
    res = RUNNER.invoke(app, ["machine", "import", str(tmp_path / "missing.ini")])
    assert res.exit_code == 2 and "cannot read" in res.output


def test_ini_reader_keeps_repeated_keys(tmp_path):
    path = tmp_path / "a.ini"
    path.write_text("# c\n[HAL]\nHALFILE = a.hal\nHALFILE = b.hal\n; c\n[kins]\nkinematics = x\n")
    ini = read_ini(path)
    assert ini["HAL"]["HALFILE"] == ["a.hal", "b.hal"]
    assert ini["KINS"]["KINEMATICS"] == ["x"]


def test_gantry_coordinates_take_the_first_joint(tmp_path):
    ini = tmp_path / "gantry.ini"
    ini.write_text("[KINS]\nKINEMATICS = trivkins coordinates=XYYZ\n[TRAJ]\nLINEAR_UNITS = mm\n"
                   + joints(4, 200, 2000, -500, 500))
    result = import_config(ini)
    m = machine_from_dict(tomllib.loads(result.toml))
    assert m.axis_names == ("X", "Y", "Z")
    assert m.axes["Z"].v_max == 200.0
    assert any("gantry" in n for n in result.notes)
