"""convert(): timing at the programmed feed, geometry unchanged, rapids, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

import trajgen
from trajgen import GCodeError
from trajgen.sampling import axis_path

#: the programmed feed, uncompensated, written although it exceeds limits (what these tests
#: time; the defaults are jerk-optimal + the servo-model pre-warp, tests/test_defaults.py)
FEED = dict(retime="feed", compensate="none", allow_limit_exceed=True)


def test_feed_timing_of_lines_and_arcs():
    r = trajgen.convert("G21 G0 X0 Y0 C0\nG1 X60 F600\nG3 X60 Y20 I0 J10 F1200\nM2", **FEED)
    # 60 mm at 10 mm/s, then a half circle of radius 10 at 20 mm/s
    expected = 6.0 + math.pi * 10 / 20
    assert r.summary["duration_s"] == pytest.approx(expected, abs=1e-3)
    x = r.trajectory.column("X")
    assert np.diff(x)[100] == pytest.approx(10.0 * 1e-3)


def test_rapid_moves_axes_together_at_the_slowest_axis_speed():
    m = trajgen.default_machine()
    r = trajgen.convert("G21 G0 X0 Y0 C0\nG0 X100 Y50 C90\nM2", m, **FEED)
    v_c = m.axes["C"].v_max
    assert r.summary["duration_s"] == pytest.approx(math.pi / 2 / v_c, abs=1e-3)
    values = r.trajectory.values
    frac = (values[:, 3] - values[0, 3]) / (values[-1, 3] - values[0, 3])
    # machine axes move on a straight joint-space line
    a0 = m.kinematics.inverse([[0, 0, 0, 0]])[0]
    a1 = m.kinematics.inverse([[100, 50, 0, math.pi / 2]])[0]
    np.testing.assert_allclose(values, a0 + frac[:, None] * (a1 - a0), atol=1e-9)


def test_sampled_commands_lie_on_the_program_geometry():
    text = "G21 G0 X105 Y0 C0\nG3 X5 Y0 C30 I-50 J0 F1000\nG1 X20 Y10 C0\nM2"
    r = trajgen.convert(text, **FEED)
    m = r.machine
    poses = m.kinematics.forward(r.trajectory.values)
    assert r.path.kind[0] == 2  # the first G0 has no length: the arc is the first segment
    arc = r.time_law.s < r.path.length[0]
    p = poses[arc]
    assert np.abs(np.hypot(p[:, 0] - 55, p[:, 1]) - 50).max() < 1e-6


def test_dwell_holds_position():
    r = trajgen.convert("G21 G0 X0 Y0 C0\nG1 X1 F60\nG4 P0.5\nG1 X2\nM2", **FEED)
    x = r.trajectory.column("X")
    t = r.trajectory.t
    hold = (t > 1.0 + 1e-6) & (t < 1.5 - 1e-6)
    assert np.all(np.abs(x[hold] - 1.0) < 1e-12)
    assert r.summary["duration_s"] == pytest.approx(2.5, abs=1e-3)


def test_program_axis_not_on_machine():
    with pytest.raises(GCodeError, match="axis A is not on this machine"):
        trajgen.convert("G21 G1 X1 A5 F100\nM2", **FEED)


def test_metadata_traces_the_inputs():
    r = trajgen.convert("G21 G0 X0\nG1 X1 F100\nM2", period=2e-3, **FEED)
    meta = r.trajectory.metadata
    assert meta["machine"] == "Sato XYC apparatus" and meta["period_s"] == 2e-3
    assert meta["retime"] == "feed" and meta["compensate"] == "none"
    assert "C v=180 a=360 j=3600 deg/s^k" in meta["limits"]
    assert len(meta["source_sha256"]) == 64


def test_same_inputs_same_bytes(tmp_path):
    text = "G21 G0 X0 Y0 C0\nG2 X10 Y0 C45 I5 J0 F500\nM2"
    a = trajgen.convert(text, **FEED).write(tmp_path / "a.csv").read_bytes()
    b = trajgen.convert(text, **FEED).write(tmp_path / "b.csv").read_bytes()
    assert a == b


def test_unknown_methods_are_refused():
    with pytest.raises(ValueError, match="unknown retime"):
        trajgen.convert("G1 X1 F1", retime="magic")
    with pytest.raises(ValueError, match="unknown compensation"):
        trajgen.convert("G1 X1 F1", retime="feed", compensate="magic")


def test_axis_path_at_segment_ends():
    r = trajgen.convert("G21 G0 X0 Y0 C0\nG1 X10 F100\nM2", **FEED)
    ends = axis_path(r.path, r.machine, np.array([0.0, r.path.total_length]))
    assert ends[-1, 0] == pytest.approx(10.0)


def test_long_programs_stream_with_the_same_bytes(tmp_path, monkeypatch):
    import trajgen.pipeline as pl

    text = "G21 G0 X0 Y0 C0\nG2 X10 Y0 C45 I5 J0 F500\nG1 X30 Y5 C0\nM2"
    whole = pl.convert(text, **FEED)
    assert isinstance(whole.commands, trajgen.Trajectory)
    monkeypatch.setattr(pl, "MATERIALISE_SAMPLES", 10)
    streamed = pl.convert(text, **FEED)
    assert not isinstance(streamed.commands, trajgen.Trajectory)
    assert streamed.summary == {**whole.summary, "solve_time_s": streamed.summary["solve_time_s"]}
    for fmt in ("csv", "npz"):
        a = whole.write(tmp_path / f"a.{fmt}").read_bytes()
        b = streamed.write(tmp_path / f"b.{fmt}").read_bytes()
        assert a == b, fmt


def test_too_long_program_is_refused_with_one_line():
    from trajgen.errors import ProgramTooLongError

    with pytest.raises(ProgramTooLongError, match="more than max_samples 1,000"):
        trajgen.convert("G21 G0 X0\nG1 X100 F1\nM2", max_samples=1000, **FEED)


def test_a_fast_feed_is_counted_at_the_axes_velocity_limits():
    """A feed far above X's v_max (250 mm/s on the default machine) does not make a long
    program look short: 20 strokes of 380 mm take at least 30.4 s at v_max (30,401 samples),
    although 0.76 s at F600000."""
    from trajgen.errors import ProgramTooLongError

    strokes = "\n".join("X190" if k % 2 else "X-190" for k in range(20))
    program = f"G21 G90 G1 X190 Y0 C0 F600000\n{strokes}\nM2"
    with pytest.raises(ProgramTooLongError, match="at least 30,401 samples"):
        trajgen.convert(program, max_samples=30_000, **FEED)
    trajgen.parse(program)        # and the program itself is fine
