"""The console script, run as a user runs it: exit codes, one-line errors, outputs."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import toolpath

EXE = shutil.which("trajgen") or str(Path(sys.executable).parent / "trajgen")


def run(*args, cwd=None):
    return subprocess.run([EXE, *map(str, args)], capture_output=True, text=True, cwd=cwd,
                          timeout=120)


def test_help_lists_the_commands():
    r = run("--help")
    assert r.returncode == 0
    assert "convert" in r.stdout and "check" in r.stdout


def test_convert_writes_a_command_file(tmp_path):
    r = run("convert", toolpath("sato_xc_circle"), "-o", tmp_path, "--period", "0.01",
            "--retime", "feed", "--compensate", "none", "--allow-limit-exceed")
    assert r.returncode == 0, r.stderr
    out = tmp_path / "sato_xc_circle.csv"
    assert out.exists()
    assert out.read_text().startswith("# format: trajgen-commands 1")
    assert str(out) in r.stdout


@pytest.mark.parametrize("fmt,ext", [("npz", ".npz"), ("gcode", ".ngc")])
def test_convert_formats(tmp_path, fmt, ext):
    r = run("convert", toolpath("sato_ellipse"), "-o", tmp_path, "--format", fmt,
            "--period", "0.01", "-q", "--retime", "feed", "--compensate", "none",
            "--allow-limit-exceed")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / f"sato_ellipse{ext}").exists()
    assert r.stdout == ""


def test_bad_program_one_line_error_exit_2_no_output(tmp_path):
    bad = tmp_path / "bad.nc"
    bad.write_text("G21 G0 X0 Y0\nG1 X1 F100\nG2 X5 Y1 K1\n")
    r = run("convert", bad, "-o", tmp_path / "out")
    assert r.returncode == 2
    assert r.stderr.strip() == f"{bad}:3:10: K word given for an arc in the XY (G17) plane: " \
                               "that plane takes I and J (select another plane with G17, G18 or G19)"
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_bad_machine_file_one_line(tmp_path):
    m = tmp_path / "m.toml"
    m.write_text('name = "x"\n[kinematics]\ntype = "xyc"\n[axes.X]\nunits = "mm"\n')
    r = run("convert", toolpath("sato_ellipse"), "-m", m, "-o", tmp_path)
    assert r.returncode == 2
    assert r.stderr.strip() == "m.toml: axes.X.v_max: missing (required)"


def test_missing_input_file(tmp_path):
    r = run("check", tmp_path / "nope.nc")
    assert r.returncode == 2
    assert "nope.nc: cannot read" in r.stderr and "Traceback" not in r.stderr


def test_check_json_and_good_and_bad_inputs(tmp_path):
    bad = tmp_path / "bad.nc"
    bad.write_text("G1 X1 X2 F10\n")
    r = run("check", toolpath("sato_xc_circle"), bad, "--json", "--retime", "feed",
            "--compensate", "none")
    assert r.returncode == 2
    lines = [json.loads(x) for x in r.stdout.splitlines()]
    assert lines[0]["status"] == "limits exceeded" and lines[0]["moves"] > 1000
    assert lines[0]["axes"]["C"]["v_peak"] > 180  # the programmed feed exceeds the C limit
    assert {(e["axis"], e["quantity"]) for e in lines[0]["limits_exceeded"]} >= {
        ("C", "velocity"), ("C", "jerk")}
    assert lines[1]["status"] == "error" and ":1:7: repeated word" in lines[1]["error"]


def test_unknown_option_value_is_a_usage_error():
    r = run("convert", toolpath("sato_xc_circle"), "--retime", "magic")
    assert r.returncode == 2 and "magic" in r.stderr


def test_limit_override_parsing(tmp_path):
    r = run("convert", toolpath("sato_ellipse"), "-o", tmp_path, "--limit", "C.j_max=100",
            "--period", "0.01", "-q", "--retime", "feed", "--compensate", "none",
            "--allow-limit-exceed")
    assert r.returncode == 0, r.stderr
    assert "C v=180 a=360 j=100 deg/s^k" in (tmp_path / "sato_ellipse.csv").read_text()
    r = run("convert", toolpath("sato_ellipse"), "--limit", "C.j_max")
    assert r.returncode == 2


def _ramp_log(tmp_path, kpp=95.1):
    import numpy as np

    from compensation.servo import from_config

    model = from_config(dict(model="three-loop", Kpp=kpp, Kpi=0.0, Kvp=1000.0, Kvi=10.0,
                             Kt=100.0, J=5.4663e-2, b=0.1))
    t = np.arange(3000) * 1e-3
    r = np.where(t < 0.5, 0.0, 20.0 * (t - 0.5))
    y = model.simulate(r, 1e-3)
    log = tmp_path / "ramp.csv"
    with open(log, "w") as fh:
        fh.write("# units: t=s X=mm\nt,X_command,X_feedback\n")
        np.savetxt(fh, np.column_stack([t, r, y]), delimiter=",", fmt="%.9f")
    return log


def test_identify_prints_kpp(tmp_path):
    log = _ramp_log(tmp_path)
    proc = run("identify", str(log), "--axis", "X", "--test", "ramp", "--set", "95.1")
    assert proc.returncode == 0, proc.stderr
    value = float(proc.stdout.split("Kpp ")[1].split()[0])
    assert abs(value - 95.1) < 0.01 * 95.1 and "actual/set 1" in proc.stdout
    bad = run("identify", str(log), "--axis", "Q", "--test", "ramp")
    assert bad.returncode == 2 and "ramp.csv: no columns for axis Q" in bad.stderr
    assert "Traceback" not in bad.stderr


def test_identify_write_puts_the_estimate_into_the_machine_file(tmp_path):
    import tomllib

    from conftest import MACHINES

    log = _ramp_log(tmp_path)
    value = 95.1
    # --write puts the estimate into [servo.X] of the machine file, keeps the rest (comments
    # included) and leaves no temporary file beside it
    machine = tmp_path / "m.toml"
    original = (MACHINES / "sato_xyc.toml").read_text()
    machine.write_text(original)
    before, R = (tomllib.loads(original)["servo"]["X"][k] for k in ("Kpp", "R"))
    assert abs(before - value / R) > 1.0                   # so that the write shows
    proc = run("identify", str(log), "--axis", "X", "--test", "ramp", "-m", machine, "--write")
    assert proc.returncode == 0, proc.stderr
    assert f"wrote {machine}" in proc.stdout
    table = tomllib.loads(machine.read_text())
    # a cascade axis's Kpp is written in machine-file terms, rad/(mm s): the loop's 1/s over R
    assert table["servo"]["X"]["Kpp"] == pytest.approx(value / R, rel=1e-2)
    assert "# trajgen identify" in machine.read_text().split("[servo.X]")[1].split("[")[0]
    assert table["servo"]["Y"] == tomllib.loads(original)["servo"]["Y"]
    assert "# The experimental apparatus of Sato & Tsutsumi" in machine.read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.toml", "ramp.csv"]
    # --write without --machine is a usage error
    assert run("identify", str(log), "--axis", "X", "--test", "ramp", "--write").returncode == 2


def test_convert_with_a_compensation_records_it(tmp_path):
    r = run("convert", toolpath("sato_ellipse"), "-o", tmp_path, "--period", "0.01",
            "--retime", "feed", "--compensate", "static", "--allow-limit-exceed")
    assert r.returncode == 0, r.stderr
    header = (tmp_path / "sato_ellipse.csv").read_text().split("\n", 40)
    assert "# compensate: static" in header and any(h.startswith("# smooth: ") for h in header)
    bad = run("convert", toolpath("sato_ellipse"), "-o", tmp_path, "--compensate", "magic")
    assert bad.returncode == 2 and "magic" in bad.stderr


def test_learn_prints_each_run_and_writes_the_next_commands(tmp_path):
    r = run("learn", toolpath("sato_ellipse"), "--retime", "toppra", "--iterations", "2",
            "-o", tmp_path, "--allow-limit-exceed")               # toppra leaves the jerk
    assert r.returncode == 0, r.stderr
    runs = [line for line in r.stdout.splitlines() if line.startswith("run ")]
    errors = [float(line.split("max ")[1].split()[0]) for line in runs]
    rms = [float(line.split("rms ")[1].split()[0]) for line in runs]
    # one learning step from the inverse start: 3.67 -> 1.99 um max, 0.274 -> 0.174 um rms
    # when this was written (the twin is the compensator's machine: what is left is the
    # friction and the drive train the inverse does not model)
    assert len(errors) == 2
    assert errors[1] < 0.65 * errors[0] and rms[1] < 0.75 * rms[0], (errors, rms)
    assert 1.0 < errors[0] < 10.0                            # the inverse's own error, um
    assert (tmp_path / "sato_ellipse.csv").exists() and (tmp_path / "run2.csv").exists()
    import oracles
    from conftest import MACHINES

    # the learned commands keep the toppra limits (v, a) of the machine
    oracles.assert_within_limits(tmp_path / "sato_ellipse.csv", MACHINES / "sato_xyc.toml",
                                 orders=(1, 2))
