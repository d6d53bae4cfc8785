"""The NGC language (trajgen.ngc): expressions, parameters, O-words, errors, and LinuxCNC itself.

The closed forms come from LinuxCNC's documented semantics; the differential test runs programs
written here through LinuxCNC's own interpreter (``rs274``) and compares every end point.
"""

from __future__ import annotations

import math
import re
import shutil
import subprocess
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from trajgen.errors import GCodeError
from trajgen.ngc import expand, needs_interpreter, parse_ngc
from trajgen.gcode.linuxcnc import run_rs274  # rs274 processes at once crash


def flat(text, **kw):
    return [t.strip() for _, t in expand(text, **kw)]


def value(expr: str, setup: str = "") -> float:
    """The value of ``expr`` as the interpreter writes it into an X word."""
    out = flat(f"{setup}\nG1 X{expr}\nM2")
    word = next(t for t in out if t.startswith("G1X"))
    return float(word[3:])


# ------------------------------------------------------------------ detection
@pytest.mark.parametrize("text, expected", [
    ("G1 X1 Y2 F100\nM2", False),
    ("G1 X1 (a comment with [brackets] and #)\n; #1 here too\n", False),
    ("O0001\nG1 X1", False),                       # a program number, not control flow
    ("#1 = 2\nG1 X#1", True),
    ("G1 X[1 + 2]", True),
    ("o100 sub\no100 endsub", True),
    ("  N10 O<probe> call", True),
    ("G1 X1 (c) Y#2", True),
])
def test_needs_interpreter(text, expected):
    assert needs_interpreter(text) is expected


# ------------------------------------------------------------------ expressions
@pytest.mark.parametrize("expr, expected", [
    ("[2**3**2]", 64.0),                 # left-associative power, as LinuxCNC
    ("[-2**2]", 4.0),                    # the sign belongs to the value
    ("[1 + 2 * 3]", 7.0),
    ("[[1 + 2] * 3]", 9.0),
    ("[10 - 4 - 3]", 3.0),
    ("[12 / 4 / 3]", 1.0),
    ("[-7 MOD 3]", 2.0),                 # never negative
    ("[7 MOD -3]", 1.0),
    ("[7.5 MOD 2]", 1.5),
    ("[1 + 2 * 3 EQ 7]", 1.0),           # comparison below arithmetic
    ("[1 EQ 1.00005]", 1.0),             # within LinuxCNC's 0.0001
    ("[1 EQ 1.0002]", 0.0),
    ("[1 NE 1.00005]", 0.0),
    ("[2 GT 1]", 1.0), ("[2 LT 1]", 0.0), ("[1 GE 1.00005]", 1.0), ("[1.00005 LE 1]", 1.0),
    ("[1 EQ 1 AND 0 OR 1]", 1.0),        # one level, left to right
    ("[0 OR 0]", 0.0), ("[1 XOR 1]", 0.0), ("[0 XOR 2]", 1.0), ("[3 AND 2]", 1.0),
    ("[ABS[-2.5]]", 2.5),
    ("[ACOS[0.5]]", 60.0), ("[ASIN[0.5]]", 30.0), ("[ATAN[1]/[-1]]", 135.0),
    ("[COS[60]]", 0.5), ("[SIN[30]]", 0.5), ("[TAN[45]]", 1.0),
    ("[FIX[SIN[30] * 2]]", 1.0),         # extended-precision trigonometry, as LinuxCNC
    ("[EXP[1]]", math.e), ("[LN[EXP[2]]]", 2.0), ("[SQRT[2]]", math.sqrt(2.0)),
    ("[FIX[-2.5]]", -3.0), ("[FUP[-2.5]]", -2.0), ("[FUP[2.1]]", 3.0),
    ("[ROUND[2.5]]", 3.0), ("[ROUND[-2.5]]", -3.0), ("[ROUND[2.4999]]", 2.0),
    ("SIN[90]", 1.0),                    # a function right after the letter
    ("-[1 + 1]", -2.0),
    ("[ 1 . 5 + 1 ]", 2.5),              # blanks are removed everywhere, as LinuxCNC does
    ("[1MODSIN[90]]", 0.0),              # operators are read by their letters, not by words
])
def test_expression_closed_forms(expr, expected):
    assert value(expr) == pytest.approx(expected, abs=1e-12)


def test_full_precision_numbers():
    # the flat text carries every bit: the value reads back as the same float
    assert value("[0.1 + 0.2]") == 0.1 + 0.2
    assert value("[1 / 3]") == 1 / 3
    assert value("[1e-7 + 0]".replace("1e-7", "0.0000001")) == 1e-7
    out = flat("G1 X[0.0000001 * 0.001]\nM2")[0]
    assert "e" not in out and float(out[3:]) == 1e-10


def test_exists():
    assert value("[EXISTS[#<abc>]]") == 0.0
    assert value("[EXISTS[#<abc>]]", "#<abc> = 1") == 1.0
    assert value("[EXISTS[#<_metric>]]") == 1.0


# ------------------------------------------------------------------ parameters
def test_settings_take_effect_after_the_line():
    out = flat("#1=1\n#1=5 #2=#1\nG1 X#2 Y#1\n#3=2 #3=3\nG1 Z#3\nM2")
    assert out[:2] == ["G1X1.0Y5.0", "G1Z3.0"]


def test_named_parameter_is_created_when_its_setting_is_read():
    # LinuxCNC: '#<b> = [#<b> + 1]' on a fresh name reads 0
    assert value("#<b>", "#<b> = [#<b> + 1]") == 1.0


def test_indirect_parameters():
    assert value("##3", "#3 = 4\n#4 = 7") == 7.0
    assert value("#[1 + 2]", "#3 = 9") == 9.0


def test_parameters_given_by_the_caller():
    assert flat("G1 X#5221 Y#<_probe_z>\nM2", parameters={5221: 2.5, "_probe_z": -1}) == \
        ["G1X2.5Y-1.0", "M2"]


def test_system_parameters_follow_the_modes():
    out = flat("G1 X#<_metric> Y#<_imperial> Z#<_absolute> A#<_incremental>\n"
               "G20 G91\nG1 X#<_metric> Y#<_imperial> Z#<_absolute> A#<_incremental>\nM2")
    assert out[0] == "G1X1.0Y0.0Z1.0A0.0" and out[2] == "G1X0.0Y1.0Z0.0A1.0"
    assert value("#5399") == 0.0


def test_global_and_local_scope():
    prog = """
o100 sub
  G1 X#1 Y#2 Z#<_g>
  #<loc> = 3
  #<_g> = 7
  #31 = 5
o100 endsub
#<_g> = 2
#1 = 11
#<loc> = 9
o100 call [1] [2 + 3]
G1 X#1 Y#31 Z#<_g> A#<loc>
o100 call [#1 * 2]
M2"""
    # arguments in #1.. of a fresh scope, #2 is 0 when not given; the caller's #1 and
    # locals come back; #31 and #<_g> are global
    assert flat(prog) == ["G1X1.0Y5.0Z2.0", "G1X11.0Y5.0Z7.0A9.0", "G1X22.0Y0.0Z7.0", "M2"]


def test_main_program_locals_are_not_visible_in_a_sub():
    with pytest.raises(GCodeError, match=r"^<program>:3:5: Named parameter #<loc> not defined"):
        flat("#<loc> = 3\no1 sub\nG1 X#<loc>\no1 endsub\no1 call\nM2")


# ------------------------------------------------------------------ control flow
def test_if_elseif_else():
    prog = """#1 = {v}
o1 if [#1 LT 0]
  G1 X-1
o1 elseif [#1 EQ 0]
  G1 X0
o1 elseif [#1 LT 5]
  G1 X1
o1 else
  G1 X5
o1 endif
M2"""
    assert [flat(prog.format(v=v))[0] for v in (-3, 0, 2, 9)] == ["G1 X-1", "G1 X0", "G1 X1",
                                                                  "G1 X5"]


def test_while_continue_do_break_repeat():
    prog = """F100
#1 = 0
o1 while [#1 LT 3]
  G1 X#1
  #1 = [#1+1]
  o2 if [#1 EQ 2]
    o1 continue
  o2 endif
  G1 Y#1
o1 endwhile
o3 do
  G1 Z#1
  #1 = [#1 - 1]
  o4 if [#1 LT 1]
    o3 break
  o4 endif
o3 while [#1 GT 0]
o5 repeat [2]
  G1 A#1
  #1 = [#1 + 10]
o5 endrepeat
o6 repeat [0]
  G1 B1
o6 endrepeat
M2"""
    assert flat(prog) == ["F100", "G1X0.0", "G1Y1.0", "G1X1.0", "G1X2.0", "G1Y3.0", "G1Z3.0",
                          "G1Z2.0", "G1Z1.0", "G1A0.0", "G1A10.0", "M2"]


def test_nested_repeat_and_break_out_of_repeat():
    prog = """o1 repeat [3]
  o2 repeat [2]
    G1 X1
  o2 endrepeat
  G1 Y1
o1 endrepeat
o3 repeat [5]
  G1 Z1
  o3 break
o3 endrepeat
M2"""
    assert flat(prog) == ["G1 X1", "G1 X1", "G1 Y1"] * 3 + ["G1 Z1", "M2"]


def test_return_value_named_sub_forward_definition_and_lines():
    prog = """F100
o<fw> call [5]
G1 X#<_value> Y#<_value_returned>
M2
o<fw> sub
  G1 Y#1
  o<fw> return [#1 + 1]
  G1 Z99
o<fw> endsub"""
    assert list(expand(prog)) == [(1, "F100"), (6, "G1Y5.0"), (3, "G1X6.0Y1.0"), (4, "M2")]


def test_recursion_and_its_limit():
    prog = """o1 sub
  #<_n> = [#<_n> + 1]
  G1 X#<_n>
  o2 if [#<_n> LT #<_stop>]
    o1 call
  o2 endif
o1 endsub
#<_n> = 0
#<_stop> = {stop}
o1 call
M2"""
    assert flat(prog.format(stop=9))[-2] == "G1X9.0"
    with pytest.raises(GCodeError, match=r":5:5: Too many subroutine levels"):
        flat(prog.format(stop=10))


def test_m2_inside_a_sub_ends_the_program():
    prog = "o<s> sub\nG1 X#1\nM2\no<s> endsub\no<s> call [3]\nG1 Y1\nM30"
    assert list(expand(prog)) == [(2, "G1X3.0"), (3, "M2")]


def test_percent_framing_ends_the_program():
    assert flat("%\n#1=1\nG1 X#1\n%\nG1 X[1/0]") == ["G1X1.0"]


def test_runaway_loop_is_refused_in_one_line():
    with pytest.raises(GCodeError, match=r"^<program>:\d:1: the program runs more than 1,000 "
                                         r"lines"):
        flat("o1 while [1]\n#1 = [#1 + 1]\no1 endwhile", max_lines=1000)


def test_streaming_memory_stays_flat():
    # a million executed lines through a generator: memory does not grow with them
    prog = "#1 = 0\no1 while [#1 LT 250000]\nG1 X[#1 * 0.001] Y#1\n#1 = [#1 + 1]\no1 endwhile\nM2"
    tracemalloc.start()
    n = 0
    for _ in expand(prog):
        n += 1
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert n == 250001
    assert peak < 2 * 2**20


# ------------------------------------------------------------------ errors
@pytest.mark.parametrize("text, where, message", [
    ("G1 F100 X#<foo>\nM2", "1:10", "Named parameter #<foo> not defined"),
    ("G1 F100 X[1/0]\nM2", "1:12", "Attempt to divide by zero"),
    ("G1 X[1 FOO 2]", "1:8", "Unknown operation"),
    ("G1 X[FOO[2]]", "1:6", "Unknown word starting with F"),
    ("G1 X[QQQ[2]]", "1:6", "Unknown word where unary operation could be"),
    ("G1 X[SQRT[-1]]", "1:6", "Negative argument to sqrt"),
    ("G1 X[LN[0]]", "1:6", "Zero or negative argument to ln"),
    ("G1 X[ACOS[2]]", "1:6", "Argument to acos out of range"),
    ("G1 X[[-2] ** 0.5]", "1:11", "Attempt to raise negative to non-integer power"),
    ("G1 X#0", "1:6", "Parameter number out of range"),
    ("G1 X#5602", "1:6", "Parameter number out of range"),
    ("G1 X#[1.5]", "1:6", "Non integer value for integer"),
    ("G1 X[1 + 2", "1:5", "Unclosed expression"),
    ("#1 G1", "1:4", "Equal sign missing in parameter setting"),
    ("\no100 call\nM2", "2:1", "EOF in file seeking o-word: o<100>"),
    ("o100 endsub\nM2", "1:1", "not in a subroutine definition"),
    ("o1 if [1]\nG1 X1", "1:1", "o<1> if is never closed"),
    ("o1 break", "1:1", "o<1> break: not inside an o<1> loop"),
    ("O7997A(NestedShtCutoff)\n#1=1", "1:1", "Unknown control command in o word"),
    ("G1 X#5420\nM2", "1:5", "parameter #5420 (current position) is not known offline"),
    ("#5221 = 3\nM2", "1:1", "setting #5221 is not supported"),
    ("G92 Z[25 - #<_hal[plasmac.travel]>]", "1:12", "Named parameter #<_hal[plasmac.travel]> "
                                                     "not defined (HAL pins"),
    ("  #1 = 1 (a comment\n", "1:10", "Unclosed comment found"),
])
def test_errors_are_one_line_with_linuxcnc_text(text, where, message):
    with pytest.raises(GCodeError) as info:
        flat(text)
    text_of = str(info.value)
    assert "\n" not in text_of
    assert text_of.startswith(f"<program>:{where}: {message}"), text_of


def test_flat_parse_errors_name_the_source_line_and_column():
    prog = "#1 = 2\no1 repeat [2]\n  G1 X[#1 * 2] Q#1 F100 E5\no1 endrepeat\nM2"
    with pytest.raises(GCodeError, match=r"^prog.ngc:3:25: unknown word E"):
        parse_ngc(prog, name="prog.ngc")


def test_polar_words_reach_the_parser_through_the_expansion():
    """``^[360/17]`` is expanded to a number, and the front end reads the polar word (a
    canned cycle repeated 17 times, every move from source line 2)."""
    prog = parse_ngc("G1 X1 F100\nG91 G81 @1 ^[360/17] R.1 Z-0.5 L17")
    assert set(prog.line[1:].tolist()) == {2}
    assert len(prog) > 17


# ------------------------------------------------------------------ parse_ngc
def test_parse_ngc_maps_moves_to_source_lines():
    prog = """G21 G90 F600
G0 X0 Y0 Z0
o10 sub
  G1 X[#1 + 10] Y#2
  G1 Y[#2 + 5]
o10 endsub
#<i> = 0
o20 while [#<i> LT 3]
  o10 call [#<i> * 20] [#<i>]
  #<i> = [#<i> + 1]
o20 endwhile
M2"""
    p = parse_ngc(prog)
    assert len(p) == 7
    assert p.line.tolist() == [2, 4, 5, 4, 5, 4, 5]
    np.testing.assert_allclose(p.end[1:, :2], [[10, 0], [10, 5], [30, 1], [30, 6], [50, 2],
                                               [50, 7]])
    assert p.lines == 12


def test_parse_ngc_without_the_language_is_the_vectorised_parse():
    from trajgen import gcode
    text = "G21 G1 X1 Y2 F100\nG2 X3 Y2 I1 J0\nM2\n"
    a, b = parse_ngc(text), gcode.parse(text)
    np.testing.assert_array_equal(a.end, b.end)
    np.testing.assert_array_equal(a.line, b.line)


# ------------------------------------------------------------------ LinuxCNC itself
RS274 = shutil.which("rs274")

_DIFF_PROGRAMS = {
    "subs_and_loops": """G21 G90 G17 F500
G0 X0 Y0 Z2
o<square> sub
  (#1 size, #2 depth, #3 x0)
  G1 Z[-#2]
  G1 X[#3 + #1] Y0
  G1 Y#1
  G1 X#3
  G1 Y0
  G0 Z2
o<square> endsub
#<k> = 0
o1 while [#<k> LT 4]
  o<square> call [5 + #<k> * 1.25] [0.5 * [#<k> + 1]] [#<k> * 12]
  #<k> = [#<k> + 1]
o1 endwhile
o2 repeat [3]
  G91 G1 X1.5 Y[SIN[30] * 2]
o2 endrepeat
G90
M2
""",
    "arcs_and_functions": """G21 G90 F300
#<r> = 7.5
#<n> = 12
G0 X[#<r>] Y0 Z0
#1 = 1
o1 do
  #<a> = [360 / #<n> * #1]
  #<b> = [360 / #<n> * [#1 - 1]]
  G3 X[#<r> * COS[#<a>]] Y[#<r> * SIN[#<a>]] I[-#<r> * COS[#<b>]] J[-#<r> * SIN[#<b>]]
  #1 = [#1 + 1]
o1 while [#1 LE #<n>]
G1 X[SQRT[2] * 3] Y[ATAN[1]/[2]] Z[EXP[0.5] - LN[3]]
G1 X[FIX[7.9] + FUP[0.1] + ROUND[2.5]] Y[ABS[-3] MOD 2] Z[2 ** 3 ** 0.5]
G1 X[[3 GT 2] + [2 GE 2] + [1 EQ 1.00005] + [1 NE 2] + [1 AND 0] + [1 OR 0] + [1 XOR 1]]
M2
""",
    "scope_and_return": """G20 G90 F20
G0 X0 Y0 Z0
o<f> sub
  #<t> = [#1 * 2]
  o<f> if [#<t> GT 5]
    o<f> return [#<t> - 5]
  o<f> endif
  G1 Z[-#<t> / 10]
o<f> endsub [#<t>]
#1 = 0.4
o3 repeat [4]
  o<f> call [#1]
  G1 X#<_value> Y[#1 * 3]
  #1 = [#1 * 2.2]
o3 endrepeat
#1 = 0 #2 = 1
o4 do
  o5 if [#2 GT 3]
    o4 break
  o5 endif
  G1 X[#2 * 0.25] Y#1
  #1 = #2 #2 = [#2 + 1]
o4 while [1]
M30
""",
}


def _rs274_points(path: Path) -> np.ndarray:
    tools = path.parent / "tools.tbl"
    tools.write_text("T1 P1 D0.25 Z0 ;\n")
    r = run_rs274([RS274, "-t", str(tools), "-g", str(path)], capture_output=True,
                       text=True, timeout=60, cwd=path.parent, stdin=subprocess.DEVNULL)
    assert r.returncode == 0, r.stdout[-500:] + r.stderr[-500:]
    scale, pts = 1.0, []
    for m in re.finditer(r"(STRAIGHT_TRAVERSE|STRAIGHT_FEED|ARC_FEED|USE_LENGTH_UNITS)\((.*)\)",
                         r.stdout):
        name, args = m.groups()
        if name == "USE_LENGTH_UNITS":
            scale = 25.4 if "INCH" in args else 1.0
            continue
        v = [float(x) for x in args.split(",")]
        if name == "ARC_FEED":   # XY plane: first end, second end, ..., axis end
            pts.append([v[0] * scale, v[1] * scale, v[5] * scale])
        else:
            pts.append([v[0] * scale, v[1] * scale, v[2] * scale])
    return np.array(pts)


@pytest.mark.skipif(RS274 is None, reason="LinuxCNC's rs274 (Debian package "
                                          "linuxcnc-uspace) is not installed")
@pytest.mark.parametrize("name", sorted(_DIFF_PROGRAMS))
def test_end_points_agree_with_linuxcnc(name, tmp_path):
    path = tmp_path / f"{name}.ngc"
    path.write_text(_DIFF_PROGRAMS[name])
    ref = _rs274_points(path)
    prog = parse_ngc(path)
    ours = prog.end[prog.kind != 4][:, :3]
    # LinuxCNC starts at the origin: its first traverse may go from there; compare the moves
    assert len(ours) == len(ref), (len(ours), len(ref))
    np.testing.assert_allclose(ours, ref, atol=2e-3)


def test_parse_ngc_notes_digest_and_file(tmp_path):
    import hashlib
    path = tmp_path / "p.ngc"
    text = "#1 = 2 (debug, one is #1)\nG1 X#1 F100\nM2\n"
    path.write_text(text)
    p = parse_ngc(path)
    assert p.source == str(path)
    assert p.sha256 == hashlib.sha256(text.encode()).hexdigest()
    assert "(DEBUG, ...) comments ignored (offline)" in p.notes
    assert p.line.tolist() == [2]
