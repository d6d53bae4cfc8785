"""Parser rules and errors of trajgen.gcode, one behaviour a test."""

from __future__ import annotations

import math

import numpy as np
import pytest

import trajgen
from trajgen import GCodeError
from trajgen.gcode import CCW, CW, DWELL, INVERSE_TIME, LINE, RAPID

DEG = math.pi / 180


def parse(text: str):
    return trajgen.parse(text)


def error_of(text: str) -> GCodeError:
    with pytest.raises(GCodeError) as info:
        trajgen.parse(text)
    return info.value


# ---------------------------------------------------------------- syntax


def test_words_without_spaces_and_with_spaces_everywhere():
    a = parse("G1X10Y5F100")
    b = parse("G 0 1 X  1 0 Y 5 F 100")
    assert np.array_equal(a.end, b.end)
    assert a.end[0, :2].tolist() == [10.0, 5.0]
    assert a.kind[0] == LINE and b.kind[0] == LINE


def test_case_insensitive():
    assert np.array_equal(parse("g1 x1 y2 f10").end, parse("G1 X1 Y2 F10").end)


@pytest.mark.parametrize("word,value", [("X10.", 10.0), ("X.25", 0.25), ("X+2.1", 2.1),
                                        ("X-.5", -0.5), ("X007", 7.0)])
def test_number_forms(word, value):
    assert parse(f"G1 {word} F1").end[0, 0] == value


def test_comments_anywhere_and_semicolon_to_end():
    p = parse("G1 (go) X1 (mid;dle) Y2 F10 ; Y99 (ignored\n(only a comment)\nX3")
    assert p.end[0, :2].tolist() == [1.0, 2.0]
    assert p.end[1, 0] == 3.0 and len(p) == 2


def test_percent_framing_block_delete_bom_crlf():
    text = "\ufeff%\r\nG21 G1 X1 F10\r\n/G1 X50\r\n  % trailing framing\r\nX2\r\n%\r\n"
    p = parse(text)
    assert p.end[:, 0].tolist() == [1.0, 2.0]
    assert any("block-deleted" in n for n in p.notes)
    assert any("framing" in n for n in p.notes)


def test_bom_in_file(tmp_path):
    f = tmp_path / "bom.nc"
    f.write_bytes("\ufeffG1 X1 F10\n".encode("utf-8"))
    assert parse(str(f)).end[0, 0] == 1.0


def test_fractional_line_numbers():
    p = parse("N10 G1 X1 F10\nN4567.789 X2\n")
    assert p.end[:, 0].tolist() == [1.0, 2.0]
    assert p.line.tolist() == [1, 2]


def test_modal_motion_continues_lines_and_arcs():
    p = parse("G1 X1 F10\nX2\nG2 X4 I1 J0\nX6 I1 J0\n")
    assert p.kind.tolist() == [LINE, LINE, CW, CW]


def test_program_end_stops_reading():
    p = parse("G1 X1 F10\nM30\nG1 X5 garbage here\n")
    assert len(p) == 1
    assert any("ignored" in n and "after the program end" in n for n in p.notes)


@pytest.mark.parametrize("end", ["M2", "M30", "M02", "M030"])
def test_all_program_ends(end):
    assert len(parse(f"G1 X1 F10\n{end}\nG1 X2\n")) == 1


@pytest.mark.parametrize("code", [0, 1, 60])
def test_pause_codes_do_not_end_the_program(code):
    # LinuxCNC: M0/M1/M60 stop and wait for cycle start; the program goes on after them
    p = parse(f"G21 G1 X1 F10\nM{code}\nG1 X2\nG1 X3\nM2\n")
    assert p.end[:, 0].tolist() == [1.0, 2.0, 3.0]
    assert p.pause.tolist() == [code, -1, -1]
    assert p.exact_stop.tolist() == [True, False, False]


def test_pause_on_a_motion_line_acts_after_the_move():
    p = parse("G21 G1 X1 F10\nG1 X2 M0\nG1 X3\nM2\n")
    assert p.pause.tolist() == [-1, 0, -1]


def test_pause_before_any_move_is_noted():
    p = parse("G21\nM0\nG1 X1 F10\nM2\n")
    assert p.pause.tolist() == [-1]
    assert any("before the first move" in n for n in p.notes)


def test_pause_in_a_later_chunk_attaches_to_the_previous_chunk(monkeypatch):
    import trajgen.gcode.parser as g

    monkeypatch.setattr(g, "_CHUNK_BYTES", 16)
    p = parse("G21 G1 X1 F10\nG1 X2\nG1 X3\nM1\nG1 X4\nM2\n")
    assert p.pause.tolist() == [-1, -1, 1, -1]
    assert p.exact_stop.tolist() == [False, False, True, False]


def test_user_m_codes_are_ignored_with_a_note():
    p = parse("G21 G1 X1 F10\nM101\nG1 X2\nM2\n")
    assert len(p) == 2
    assert any("M101" in n and "user M code" in n for n in p.notes)


def test_ignored_words_listed_once():
    p = parse("G21 S1000 M3 T1 M6\nG1 X1 F10 S2000\nM5\nM3\n")
    notes = "\n".join(p.notes)
    assert p.notes.count("ignored: M3") == 1
    for word in ("M5", "M6", "S (spindle speed)", "T (tool select)"):
        assert word in notes


def test_constant_bracket_expressions():
    p = parse("G21 G0 X0 Y0\nG1 X[2 * [1 + 0.5]] Y[sqrt[16]] F[60/2]\n")
    assert p.end[1, :2].tolist() == [3.0, 4.0]
    assert p.feed[1] == pytest.approx(0.5)


# ---------------------------------------------------------------- semantics


def test_inch_scales_linear_words_and_feed_not_rotary():
    p = parse("G20 G1 X1 Y2 Z3 A10 F10\n")
    assert p.end[0, :3] == pytest.approx([25.4, 50.8, 76.2])
    assert p.end[0, 3] == pytest.approx(10 * DEG)
    assert p.feed[0] == pytest.approx(10 * 25.4 / 60)


def test_incremental_and_rotary_degrees():
    p = parse("G21 G90 G0 X1 Y1 C10\nG91 G1 X1 C5 F10\nX1\nG90 X0\n")
    assert p.end[:, 0].tolist() == [1.0, 2.0, 3.0, 0.0]
    assert p.end[:, 5] == pytest.approx(np.array([10, 15, 15, 15]) * DEG)


def test_rotary_only_move_feed_is_degrees_per_minute():
    p = parse("G21 G0 X0 C0\nG1 C90 F1800\n")
    assert p.feed[1] == pytest.approx(1800 * DEG / 60)


def test_start_position_is_the_first_coordinate():
    p = parse("G0 X10 Y20 Z5\nG1 X11 F10\n")
    assert p.start[0, :3].tolist() == [10.0, 20.0, 5.0]
    assert p.start[1, :3].tolist() == [10.0, 20.0, 5.0]


@pytest.mark.parametrize("plane,words,center", [
    ("G17", "X2 Y0 I1 J0", [1, 0, 0]),
    ("G18", "X2 Z0 I1 K0", [1, 0, 0]),
    ("G19", "Y2 Z0 J1 K0", [0, 1, 0]),
])
def test_arcs_in_all_planes(plane, words, center):
    p = parse(f"G21 G0 X0 Y0 Z0\n{plane} G2 {words} F10\n")
    assert p.kind[1] == CW
    assert p.center[1] == pytest.approx(center)
    assert p.plane[1] == {"G17": 0, "G18": 1, "G19": 2}[plane]


def test_absolute_arc_centre_g90_1():
    p = parse("G21 G90.1 G0 X10 Y0\nG3 X0 Y10 I0 J0 F10\n")
    assert p.center[1, :2].tolist() == [0.0, 0.0]


def test_r_arc_short_and_long_way():
    short = parse("G21 G0 X0 Y0\nG2 X10 Y0 R10 F10\n")
    long = parse("G21 G0 X0 Y0\nG2 X10 Y0 R-10 F10\n")
    h = math.sqrt(100 - 25)
    assert short.center[1, :2] == pytest.approx([5, -h])   # CW short: centre right of chord
    assert long.center[1, :2] == pytest.approx([5, h])


def test_helical_arc_and_turns():
    p = parse("G21 G0 X10 Y0 Z0 C0\nG3 X10 Y0 Z-5 C90 I-10 J0 P3 F100\n")
    assert p.turns[1] == 3
    assert p.end[1, 2] == -5 and p.end[1, 5] == pytest.approx(90 * DEG)


def test_full_circle_from_offsets_only():
    p = parse("G21 G0 X10 Y0\nG2 I-10 J0 F10\n")
    assert p.kind[1] == CW and np.array_equal(p.start[1], p.end[1])


def test_inverse_time_and_reset_on_g94():
    p = parse("G21 G0 X0\nG93 G1 X10 F2\nX20 F4\nG94 G1 X30 F600\n")
    assert p.duration[1:3] == pytest.approx([30.0, 15.0])
    assert p.feed_mode[1] == INVERSE_TIME and np.isnan(p.feed[1])
    assert p.feed[3] == pytest.approx(10.0)
    err = error_of("G93 G1 X1 F1\nG94\nG1 X2\n")
    assert err.line == 3 and "no feed rate" in err.msg


def test_dwell_and_exact_stop_and_blend_tolerance():
    p = parse("G21 G1 X1 F10\nG4 P0.5\nG61 G1 X2\nG64 P0.02 Q0.01 G1 X3\n")
    assert p.kind.tolist() == [LINE, DWELL, LINE, LINE]
    assert p.duration[1] == 0.5
    assert p.exact_stop.tolist() == [False, True, True, False]
    assert p.blend_tol[3] == pytest.approx(0.02) and p.blend_q[3] == pytest.approx(0.01)
    assert np.isnan(p.blend_tol[0])


def test_g80_beside_a_motion_code_and_accepted_modal_codes():
    p = parse("G90 G17 G40 G80 G00 G21 G49 G54 G97 G98 X1 Y1\n")
    assert p.kind[0] == RAPID
    assert any("G54" in n for n in p.notes)


def test_program_number_line():
    assert len(parse("O0001 (part)\nG1 X1 F10\n")) == 1


def test_rapid_needs_no_feed():
    assert np.isnan(parse("G0 X5\n").feed[0])


def test_len_and_source(tmp_path):
    f = tmp_path / "part.nc"
    f.write_text("G1 X1 F10\nX2\nX3\n")
    p = trajgen.parse(f)
    assert len(p) == 3 and p.source == str(f) and len(p.sha256) == 64


# ---------------------------------------------------------------- errors


@pytest.mark.parametrize("text,line,col,words", [
    ("G1 X1 F1\nG7.5 X1\n", 2, 1, "unknown G code G7.5"),
    ("G0 G1 X1 F1\n", 1, 4, "two G codes of one modal group"),
    ("G17 G18 G1 X1 F1\n", 1, 5, "two G codes of one modal group"),
    ("M3 M5\n", 1, 4, "two M codes of one modal group"),
    ("G1 X1 X2 F1\n", 1, 7, "repeated word: X"),
    ("G1 X1 F1 E5\n", 1, 10, "unknown word E"),
    ("G1 U1 F1\n", 1, 4, "axis U is not supported"),
    ("G1 X1.2.3 F1\n", 1, 5, "malformed number"),
    ("G1 X- F1\n", 1, 5, "malformed number"),
    ("G1 X F1\n", 1, 4, "X word without a number"),
    ("G1 X1 F1 (a (b) c)\n", 1, 13, "nested comment"),
    ("G1 X1 F1 (open\n", 1, 10, "unclosed comment"),
    ("G1 X1\n", 1, 1, "no feed rate set"),
    ("G1 X1 F-5\n", 1, 7, "negative feed rate"),
    ("G93 G1 X1\n", 1, 1, "G93 inverse-time move without F"),
    ("G2 X1 F1\n", 1, 1, "arc with neither I/J/K nor R"),
    ("G2 X1 Y1 I1 R1 F1\n", 1, 13, "mixed R and I/J/K"),
    ("G17 G2 X1 Y1 I1 K0 F1\n", 1, 17, "K word given for an arc in the XY (G17) plane"),
    ("G18 G2 X1 Z1 I1 J0 F1\n", 1, 17, "J word given for an arc in the XZ (G18) plane"),
    ("G19 G2 Y1 Z1 I1 J0 F1\n", 1, 14, "I word given for an arc in the YZ (G19) plane"),
    ("G21 G0 X0 Y0\nG2 R5 F1\n", 2, 4, "arc endpoint words missing"),
    ("G21 G0 X0 Y0\nG2 X10 R2 F1\n", 2, 8, "arc radius too small"),
    ("G21 G0 X0 Y0\nG2 X0 Y0 R2 F1\n", 2, 10, "end point equals its start"),
    ("G21 G0 X0 Y0\nG2 X1 Y0 I0 J0 F1\n", 2, 1, "zero-radius arc"),
    ("G21 G0 X0 Y0\nG2 X10 Y0 I4 J0 F1\n", 2, 1, "arc radius mismatch"),
    ("G1 X1 F1\nO100 sub\n", 2, 1, "sub is never closed"),
    ("G1 X#<nope> F1\n", 1, 5, "Named parameter #<nope> not defined"),
    ("G1 X[1 + #<_nope>] F1\n", 1, 10, "Named parameter #<_nope> not defined"),
    ("G1 X[1 EQ] F1\n", 1, 10, "Bad number format"),
    ("G1 X1 F1\nX[1/0]\n", 2, 4, "Attempt to divide by zero"),
    ("G1 X1 F100\nG92 E0\n", 2, 5, "unknown word E"),  # a printer's G92: the word, not G92
    ("G1 X1 F1 K1\n", 1, 10, "K word with no arc"),
    ("G61 R0.5\n", 1, 5, "R word with no arc"),
    ("G1 X1 F1 P2\n", 1, 10, "P word with no G code"),
    ("G4\n", 1, 1, "G4 dwell without its time P"),
    ("X1\n", 1, 1, "axis words with no motion mode"),
    ("G1 X1 F1\nG90.1 G2 X2 Y0 J0 F1\n", 2, 1, "I word missing in an absolute-centre"),
    ("G2 X1 Y0 I1 P1.5 F1\n", 1, 13, "arc P (number of turns) must be an integer"),
    ("G38.2 Z-1\n", 1, 1, "Cannot probe with zero feed rate"),
    ("G1 X1 F1\nG38.5 F5\n", 2, 1, "All axes missing with motion code"),
    ("G0 Z1\nG38.4 Z1 F10\n", 2, 1, "Start point too close to probe point"),
    ("G1 X1 F10\nG93 G38.4 Z1 F10\n", 2, 5, "Cannot probe in inverse time feed mode"),
    ("G1 X1 F1\n$H\n", 2, 1, "controller command '$'"),
    ("G1 X1 F1 @5\n", 1, 10, "Cannot use polar coordinates with X or Y words"),
])
def test_errors_name_line_column_and_problem(text, line, col, words):
    err = error_of(text)
    assert (err.line, err.col) == (line, col), str(err)
    assert words in err.msg, str(err)
    assert str(err).startswith(f"<program>:{line}:{col}: ")


def test_radius_mismatch_names_both_radii():
    err = error_of("G21 G0 X0 Y0\nG2 X50 Y0 I24.985716 J0 F1\n")
    assert "24.9857 mm" in err.msg and "25.0143 mm" in err.msg


def test_radius_tolerance_boundaries_metric_and_inch():
    ok = 25.0 - 0.0099 * math.sqrt(2)
    bad = 25.0 - 0.0101 * math.sqrt(2)
    parse(f"G21 G0 X0 Y0\nG2 X50 Y0 I{ok:.6f} F1\n")
    error_of(f"G21 G0 X0 Y0\nG2 X50 Y0 I{bad:.6f} F1\n")
    parse("G20 G0 X0 Y0\nG2 X200 I99.95 F1\n")
    assert "in" in error_of("G20 G0 X0 Y0\nG2 X200 I99.85 F1\n").msg
    # big radius: the absolute cap of 100x the tolerance decides
    parse(f"G21 G0 X0 Y0\nG2 X6000 I{3000 + 100 * 0.0099 * math.sqrt(2):.6f} F1\n")
    error_of(f"G21 G0 X0 Y0\nG2 X6000 I{3000 + 100 * 0.0101 * math.sqrt(2):.6f} F1\n")


def test_first_error_in_file_order_is_reported():
    # a lexical error on line 3 and a semantic error on line 2: line 2 wins
    err = error_of("G1 X1 F1\nG1 X1 X2\nG1 X1.2.3\n")
    assert err.line == 2
    err = error_of("G1 X1 F1\nG1 Y1.2.3\nG5.2 X1\n")
    assert err.line == 2


def test_errors_name_the_file(tmp_path):
    f = tmp_path / "bad.nc"
    f.write_text("G1 X1 F1\nG1 X1 X2\n")
    with pytest.raises(GCodeError) as info:
        trajgen.parse(f)
    assert str(info.value) == f"{f}:2:7: repeated word: X appears twice on the line"


def test_non_utf8_byte_in_a_comment_is_fine_outside_is_an_error():
    assert len(trajgen.parse(b"G1 X1 F1 (caf\xe9)\n")) == 1
    err = error_of("G1 X1 F1 \ufffd\n")
    assert "bad character U+FFFD" in err.msg


def test_long_program_in_chunks_matches_small_pieces(monkeypatch):
    import trajgen.gcode.parser as g

    lines = ["G21 G90", "G0 X0 Y0 Z1"]
    for i in range(3000):
        lines.append(f"G1 X{i % 17} Y{(i * 7) % 13} F{100 + i % 5}")
        if i % 500 == 0:
            lines += ["G91", "X1 C2", "G90", "G2 I1 J0"]
        if i == 2000:
            lines.append("G1 A5")  # an axis first seen late: earlier moves hold it at 5
    text = "\n".join(lines) + "\nM2\n"
    whole = g.parse(text)
    monkeypatch.setattr(g, "_CHUNK_BYTES", 64)
    chunked = g.parse(text)
    for name in ("kind", "start", "end", "feed", "center", "line", "plane", "turns"):
        assert np.array_equal(getattr(whole, name), getattr(chunked, name), equal_nan=True), name
    assert whole.notes == chunked.notes
    assert whole.start[0, 3] == pytest.approx(5 * DEG)


def test_random_bytes_give_only_gcode_errors():
    rng = np.random.default_rng(3)
    for _ in range(300):
        data = bytes(rng.integers(0, 256, rng.integers(1, 80), dtype=np.uint8))
        try:
            trajgen.parse(data)
        except GCodeError:
            pass
