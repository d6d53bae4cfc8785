"""write_gains: the values tune and identify produce go into the machine file."""

from __future__ import annotations

import tomllib

import pytest

import trajgen
from trajgen.errors import MachineConfigError
from trajgen.tuning import write_gains

from conftest import MACHINES


@pytest.mark.parametrize("machine, axis, other, gains, comment", [
    ("sato_xyc", "X", "Y", {"Kpp": 40.5}, "trajgen identify"),      # identify --test ramp
    ("pmm", "L1", "L2", {"Kpi": 12.25}, "trajgen identify"),        # --test accel
    ("sato_xyc", "X", "Y", {"delay": 0.003}, "trajgen identify"),   # --test delay
    ("sato_xyc", "X", "Y", {"model": "cascade", "wn": 300.0, "Kpp": 27.9},
     "trajgen tune, wn = 300 rad/s"),
])
def test_write_gains_of_each_test(tmp_path, machine, axis, other, gains, comment):
    path = tmp_path / "m.toml"
    original = (MACHINES / f"{machine}.toml").read_text()
    path.write_text(original)
    write_gains(path, {axis: gains})
    text = path.read_text()
    table = tomllib.loads(text)["servo"]
    for key, value in gains.items():
        assert table[axis][key] == value
    assert table[other] == tomllib.loads(original)["servo"][other]
    line = next(li for li in text.split(f"[servo.{axis}]")[1].splitlines()
                if li.startswith(next(k for k in gains if k not in ("model",)) + " "))
    assert line.endswith(f"# {comment}")
    trajgen.load_machine(path)                      # still a valid machine file
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.toml"]


def test_gains_that_would_break_the_file_are_refused_and_nothing_written(tmp_path):
    """An accel test's Kpi is not a key of Sato's cascade model: refused, file unchanged."""
    path = tmp_path / "m.toml"
    original = (MACHINES / "sato_xyc.toml").read_text()
    path.write_text(original)
    with pytest.raises(MachineConfigError, match=r"m.toml: servo.X.Kpi: not a key of the "
                                                 r"cascade model .*; nothing written$"):
        write_gains(path, {"X": {"Kpi": 12.25}})
    assert path.read_text() == original
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.toml"]


def test_cli_identify_write_of_a_kpi_into_a_cascade_axis_is_one_line_exit_2(tmp_path):
    """The CLI path: exit 2, one line naming the field, the machine file as it was."""
    import numpy as np
    from typer.testing import CliRunner

    from cli.main import app

    t = np.arange(3000) * 1e-3
    r = np.where(t < 0.5, 0.0, 50.0 * (t - 0.5) ** 2)          # a constant acceleration
    log = tmp_path / "accel.csv"
    with open(log, "w") as fh:
        fh.write("# units: t=s X=mm\nt,X_command,X_feedback\n")
        np.savetxt(fh, np.column_stack([t, r, r - 0.01 * (t > 0.5)]), delimiter=",",
                   fmt="%.9f")
    path = tmp_path / "m.toml"
    original = (MACHINES / "sato_xyc.toml").read_text()
    path.write_text(original)
    res = CliRunner().invoke(app, ["identify", str(log), "--axis", "X", "--test", "accel",
                                   "--kpp", "40", "-m", str(path), "--write"])
    assert res.exit_code == 2, res.output
    lines = [li for li in res.output.splitlines() if "servo.X.Kpi" in li]
    assert len(lines) == 1 and "not a key of the cascade model" in lines[0]
    assert "nothing written" in lines[0] and "Traceback" not in res.output
    assert path.read_text() == original
