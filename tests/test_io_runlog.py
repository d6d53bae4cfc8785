"""Run logs are trajgen.io's: one header codec for command files and logs, a write/read round
trip, LogError one of trajgen's errors, and the old import paths still working."""

from __future__ import annotations

import warnings
from types import SimpleNamespace

import numpy as np
import pytest

import trajgen
from compensation import identify as ident
from trajgen import io as tio
from trajgen.errors import USER_ERRORS, LogError, TrajgenError


def run(n=400, seed=1):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    arrays = {k: np.cumsum(rng.normal(0, 1e-3, (n, 2)), axis=0) for k in tio.LOG_KINDS}
    return SimpleNamespace(t=t, names=("X", "C"), **arrays)


def test_log_round_trip_in_internal_units(tmp_path):
    r = run()
    path = tio.write_log(tmp_path / "log.csv", r, ("mm", "rad"), machine="m",
                         servo_delay_s={"X": 0.001, "C": 0.0})
    lines = path.read_text().splitlines()
    assert lines[:5] == ["# format: trajgen-log 1", "# machine: m", "# period_s: 0.001",
                         "# units: t=s X=mm C=deg (velocity: units/s)",
                         "# servo_delay_s: X=0.001 C=0"]
    assert lines[5] == "t," + ",".join(f"{a}_{k}" for a in "XC" for k in tio.LOG_KINDS)
    log = tio.read_log(path)
    assert isinstance(log, ident.Log) and log.units["C"] == "deg"
    np.testing.assert_allclose(log.t, r.t, atol=1e-12)
    for i, axis in enumerate(r.names):
        for kind in tio.LOG_KINDS:
            # 9 decimals of mm; of deg for C, i.e. 1.7e-11 rad
            atol = 5e-10 if axis == "X" else 5e-10 * np.pi / 180 * 1.01
            np.testing.assert_allclose(log.column(axis, kind), getattr(r, kind)[:, i],
                                       rtol=0, atol=atol)


def test_one_header_codec_for_command_files_and_logs(tmp_path):
    entries = {"format": "x 1", "period_s": 0.002, "limits": {"X": [1, 2]}, "note": "a\nb"}
    lines = tio.encode_header(entries)
    assert lines == ["format: x 1", "period_s: 0.002", 'limits: {"X":[1,2]}', "note: a b"]
    meta, k = tio.decode_header([f"# {line}" for line in lines] + ["t,X", "0,1"])
    assert k == 4 and meta == {"format": "x 1", "period_s": "0.002",
                               "limits": '{"X":[1,2]}', "note": "a b"}
    assert tio.decode_units("t=s X=mm C=deg (velocity: units/s)") == {
        "t": "s", "X": "mm", "C": "deg"}
    # a command CSV's header is the same codec's
    traj = trajgen.Trajectory(t=np.arange(3) * 1e-3, values=np.zeros((3, 1)), names=("X",),
                              units=("mm",), metadata={"period_s": 1e-3, "source": "p.nc"})
    text = tio.write_csv(traj, tmp_path / "a.csv").read_text().splitlines()
    meta, k = tio.decode_header(text)
    assert text[k] == "t,X" and meta["source"] == "p.nc" and meta["period_s"] == "0.001"
    assert tio.read_csv(tmp_path / "a.csv").metadata == {"source": "p.nc", "period_s": "0.001"}


def test_log_errors_are_trajgen_errors_in_one_line(tmp_path):
    assert issubclass(LogError, TrajgenError) and issubclass(LogError, ident.LogError)
    bad = tmp_path / "bad.csv"
    bad.write_text("# units: t=s X=counts\nt,X_command,X_feedback\n0,1,2\n0.001,1,2\n")
    with pytest.raises(LogError, match=r"^\S*bad.csv: axis X is in counts: give its counts"):
        tio.read_log(bad)
    with pytest.raises(LogError, match="no header row"):
        bad.write_text("# x: y\n1,2\n")
        tio.read_log(bad)
    with pytest.raises(LogError, match="cannot read"):
        tio.read_log(tmp_path / "missing.csv")


def test_identify_raises_trajgen_log_errors(tmp_path):
    """The estimators' errors (compensation's, which imports no trajgen) reach the API user as
    trajgen's LogError, and every kind is in USER_ERRORS (the CLI's exit 2)."""
    r = run()
    path = tio.write_log(tmp_path / "log.csv", r, ("mm", "rad"), machine="m")
    with pytest.raises(LogError, match="no columns for axis Q"):
        trajgen.identify(path, "Q", "ramp")
    with pytest.raises(ident.LogError) as info:           # the old name still catches it
        trajgen.identify(path, "X", "ramp")               # a random walk: no steady ramp
    assert isinstance(info.value, TrajgenError)
    with pytest.raises(USER_ERRORS):
        ident.ramp(tio.read_log(path), "X")               # compensation's own, still a user error


def test_old_paths_are_deprecated_not_broken(tmp_path):
    from trajgen.simulate import LOG_FORMAT, write_log

    assert LOG_FORMAT == tio.LOG_FORMAT
    r = run(50)
    new = tio.write_log(tmp_path / "new.csv", r, ("mm", "rad"), machine="sato",
                        servo_delay_s={"X": 0.002})
    machine = SimpleNamespace(name="sato", servo={"X": {"delay": 0.002}})
    with pytest.warns(DeprecationWarning, match="trajgen.io.write_log"):
        old = write_log(tmp_path / "old.csv", r, ("mm", "rad"), machine)
    assert old.read_bytes() == new.read_bytes()
    with pytest.warns(DeprecationWarning, match="trajgen.io.read_log"):
        log = ident.read_log(new)
    np.testing.assert_array_equal(log.column("C", "feedback"),
                                  tio.read_log(new).column("C", "feedback"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tio.read_log(new)
