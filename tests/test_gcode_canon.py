"""The sequential constructs of trajgen.gcode.canon: splines, files, line numbers, errors.

What rs274 can check (end points, arcs) is in test_rs274_diff.py; here are the closed forms and
the behaviours rs274 does not print (spline geometry, which it shows as ``NURBS_FEED(...)``).
"""

from __future__ import annotations

import numpy as np
import pytest

import trajgen
from trajgen import GCodeError
from trajgen.errors import InputFileError
from trajgen.gcode import LINE, parse
from trajgen.gcode.canon import SPLINE_TOL_MM


def _bezier(ctrl, u):
    """De Casteljau, independent of the implementation's scipy B-splines."""
    pts = np.repeat(np.asarray(ctrl, float)[None], len(u), axis=0)
    u = np.asarray(u)[:, None]
    while pts.shape[1] > 1:
        pts = (1 - u[:, None]) * pts[:, :-1] + u[:, None] * pts[:, 1:]
    return pts[:, 0]


def test_cubic_spline_chords_lie_on_the_bezier_curve_within_tolerance():
    p = parse("G21 G17 G0 X0 Y0\nG5 I0 J3 P0 Q-3 X1 Y1 F100\nM2\n")
    ctrl = [(0, 0), (0, 3), (1, -2), (1, 1)]
    moves = p.end[1:, :2]
    n = len(moves)
    assert np.all(p.kind[1:] == LINE) and np.all(p.line[1:] == 2)
    np.testing.assert_allclose(moves, _bezier(ctrl, np.arange(1, n + 1) / n), atol=1e-12)
    # chord sag measured on a fine grid of the true curve
    u = np.linspace(0, 1, 20001)
    curve = _bezier(ctrl, u)
    starts = p.start[1:, :2]
    seg = np.minimum((u * n).astype(int), n - 1)
    a, b = starts[seg], moves[seg]
    t = np.clip(np.sum((curve - a) * (b - a), 1) / np.sum((b - a) ** 2, 1), 0, 1)
    sag = np.linalg.norm(curve - (a + t[:, None] * (b - a)), axis=1)
    assert sag.max() <= SPLINE_TOL_MM
    assert np.allclose(p.feed[1:], 100 / 60)


def test_g5_continues_tangent_from_the_previous_g5():
    p = parse("G21 G0 X0 Y0\nG5 I0 J1 P-1 Q0 X2 Y2 F60\nG5 P0 Q-1 X4 Y0\nM2\n")
    second = p.end[p.line == 3, :2]
    n = len(second)
    ctrl = [(2, 2), (3, 2), (4, -1), (4, 0)]  # first control point: minus the previous P Q
    np.testing.assert_allclose(second, _bezier(ctrl, np.arange(1, n + 1) / n), atol=1e-12)


def test_quadratic_spline():
    p = parse("G21 G0 X0 Y0\nG5.1 I1 J1 X2 Y0 F60\nM2\n")
    n = len(p) - 1
    np.testing.assert_allclose(p.end[1:, :2], _bezier([(0, 0), (1, 1), (2, 0)],
                                                      np.arange(1, n + 1) / n), atol=1e-12)


def test_rational_nurbs_quarter_circle_is_exact():
    # a rational quadratic with weights 1, sqrt(2)/2, 1 is an exact quarter circle
    w = float(np.sqrt(2) / 2)
    p = parse(f"G21 G0 X10 Y0\nG5.2 X10 Y10 P{w!r} L3 F60\nX0 Y10 P1\nG5.3\nM2\n")
    r = np.hypot(p.end[1:, 0], p.end[1:, 1])
    np.testing.assert_allclose(r, 10.0, atol=1e-9)
    assert p.end[-1, :2].tolist() == [0.0, 10.0]
    assert np.all(p.line[1:] == 4)
    mid = (p.start[1:, :2] + p.end[1:, :2]) / 2  # chord sag of a circle: r - |midpoint|
    assert (10 - np.hypot(mid[:, 0], mid[:, 1])).max() <= SPLINE_TOL_MM


@pytest.mark.parametrize("text, message", [
    ("G18 G5 I0 J1 P0 Q1 X1 Z1 F1\n", "only allowed in the XY plane"),
    ("G5 P0 Q1 X1 Y1 F1\n", "G5 requires I and J"),
    ("G5 I1 J0 X1 Y1 F1\n", "G5 requires both P and Q"),
    ("G5.3\n", "G5.3 without a G5.2"),
    ("G5.2 X1 Y0 L4 F1\nX2 Y1\nG5.3\n", "needs at least 4 control points"),
])
def test_spline_errors(text, message):
    with pytest.raises(GCodeError) as info:
        parse("G21 G0 X0 Y0\n" + text + "M2\n")
    assert message in info.value.msg
    assert info.value.line >= 2


def test_g9_is_an_exact_stop_for_its_line_only():
    p = parse("G21 G1 X1 F10\nG1 X2 G9\nG1 X3\nM2\n")
    assert p.exact_stop.tolist() == [False, True, False]


def test_canned_cycle_moves_keep_the_source_line_and_stop_exactly():
    p = parse("G21 G0 X0 Y0 Z5\nG99 G81 X1 Y1 Z-1 R1 F100 L2\nG80\nM2\n")
    assert set(p.line[1:].tolist()) == {2}
    assert np.all(p.exact_stop[1:])


def test_error_after_a_lowered_construct_is_reported_at_its_source_line_and_word():
    text = "G21 G0 X0 Y0\nG28\nG92 X0\n(comment)\nG2 X10 Y0 I4 J0 F10\nM2\n"
    with pytest.raises(GCodeError) as info:
        parse(text)
    assert info.value.line == 5
    assert info.value.col == 1
    assert "radius" in info.value.msg


def test_an_unsupported_code_next_to_a_lowered_one_is_named():
    with pytest.raises(GCodeError) as info:
        parse("G21 G0 X0 Y0\nG92 X0\nG33 X5 K1\nM2\n")
    assert info.value.line == 3 and "G33" in info.value.msg


def test_var_file_and_tool_table_errors_are_one_line(tmp_path):
    var = tmp_path / "bad.var"
    var.write_text("5221 1.0\n5222 abc\n")
    with pytest.raises(InputFileError) as info:
        parse("G55 G0 X1\nM2\n", var_file=var)
    assert str(info.value) == f"{var}: line 2: expected 'parameter value', found '5222 abc'"
    tbl = tmp_path / "bad.tbl"
    tbl.write_text("T1 P1 Z1 D2\nP2 Z1\n")
    with pytest.raises(InputFileError) as info:
        parse("G43 H1 G0 Z1\nM2\n", tool_table=tbl)
    assert "line 2" in str(info.value) and "\n" not in str(info.value)


def test_setup_object_gives_offsets_and_tools_without_files():
    from trajgen.gcode.setup import MachineSetup, Tool

    setup = MachineSetup(params={5241: 100.0, 5161: 5.0}, tools={3: Tool(3, (0, 0, 20, 0, 0, 0))})
    p = parse("G21 G0 X0 Y0 Z0\nG55 G0 X1\nT3 M6 G43\nG0 Z1\nG28 X0\nM2\n", setup=setup)
    # G55 is 100 mm further in X: in the starting (G54) frame the point X1 of G55 is X101
    assert p.end[1, 0] == pytest.approx(101.0)
    assert p.end[2, 2] == pytest.approx(1.0)         # tool tip coordinates
    assert p.end[-1, 0] == pytest.approx(5.0)        # G28 X home from #5161, in the G54 frame


def test_programs_without_these_constructs_keep_the_vectorised_path(monkeypatch):
    import trajgen.gcode.parser as gp

    def boom(*a, **k):
        raise AssertionError("sequential path used")

    monkeypatch.setattr(gp, "lower", boom)
    p = trajgen.parse("G21 G54 G43 H1 T1 M6 G0 X1\nG1 X2 F10\nM0\nG1 X3\nM2\n")
    assert len(p) == 3


def test_ngc_language_hook_expands_first_and_keeps_source_lines(monkeypatch):
    """The NGC layer (trajgen.ngc, written separately) expands control flow into flat lines."""
    import sys
    import types

    fake = types.ModuleType("trajgen.ngc")
    fake.needs_interpreter = lambda text: "o100" in text
    # a subroutine called twice: lines 3 and 4 of the source run twice, then line 7
    fake.expand = lambda text, source: [
        (1, "G21 G0 X0 Y0 Z5"), (3, "G81 X1 Y1 Z-1 R1 F100"), (4, "G80"),
        (3, "G81 X2 Y1 Z-1 R1"), (4, "G80"), (7, "G1 X9 Y9 F100"), (8, "M2")]
    monkeypatch.setitem(sys.modules, "trajgen.ngc", fake)
    monkeypatch.setattr(trajgen, "ngc", fake, raising=False)
    p = parse("G21 G0 X0 Y0 Z5\no100 sub\n...\n...\no100 endsub\no100 call\nG1 X9 Y9\nM2\n")
    assert sorted(set(p.line.tolist())) == [1, 3, 7]
    assert p.end[-1, :2].tolist() == [9.0, 9.0]
    fake.expand = lambda text, source: [(1, "G21 G0 X0 Y0"), (6, "G2 X10 I4 J0 F10")]
    with pytest.raises(GCodeError) as info:
        parse("G21 G0 X0 Y0\no100 sub\n\n\n\n  G2 X10 I4 J0 F10\n")
    assert info.value.line == 6 and info.value.col == 3


def test_a_program_naming_a_machine_parameter_reads_the_state_of_the_lines_before_it():
    # lowered as expanded (canon.lower_stream): the loop leaves X at 4, so Y is 8; G92 X0 there
    # makes the G92 X offset 4 (#5211, program units), so Z is 8; in inch the same numbers
    for units, scale in (("G21", 1.0), ("G20", 25.4)):
        body = (f"{units} G90 G0 X1 Y2 Z3\no1 repeat [3]\nG91 G1 X1 F100\no1 endrepeat\nG90\n"
                "G1 Y[#5420 * 2]\nG92 X0\nG1 Z[#5211 + 4]\nG1 X[#5420 + 1]\nM2\n")
        p = parse(body)
        np.testing.assert_allclose(p.end[-3:, :3] / scale, [[4, 8, 3], [4, 8, 8], [5, 8, 8]],
                                   atol=1e-12)
        assert p.line[-3:].tolist() == [6, 8, 9]
