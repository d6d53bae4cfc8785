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
