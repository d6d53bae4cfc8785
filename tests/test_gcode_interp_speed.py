"""The run path of trajgen.gcode.canon (``_Canon.verbatim_run``) against the line-by-line one.

``verbatim_run`` lowers whole runs of lines (G0 / G1 moves, S / F / M3-M5 / M7-M9 lines, blank
and comment lines) by copy (the start frame, or a frame whose offsets cancel, in mm) or by one
vectorised shift of the axis words (frames without XY rotation); everything else takes
``_Canon.block``. Switching ``fast_line`` off switches the runs off too (a run starts only after
a fast line), so ``_both`` compares the run path with the block path: the same Program, bit
for bit, and the same error. No timing here: bench/bench_interp.py measures the speed.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from trajgen import GCodeError
from trajgen.gcode import canon, parse
from test_gcode_fastpath import _assert_same, _both, _setup

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from bench_interp import program as bench_program  # noqa: E402

# a frame whose offsets cancel: G55 is X10 Y5 from G54 and the G92 at X0 Y0 (G54) undoes it
_CANCEL = "G21 G90 G17 G0 X0 Y0 Z5\nG10 L2 P2 X10 Y5\nG55\nG92 X0 Y0\n"
_BODY = ("G1 X1.25 Y-0.5 F1000\nX-0 Y2.125 Z-1.000\n(a comment line)\n\n  \n"
         "N20 G1 X3.5 Y0.1 F1200 (MSG, Hello)\nS1200 M3\nX0.1234 Y-9.8766\nM8 M3 S1300\n"
         "F300\nX0.0007 Y0.0002 Z0.0004\nG0 Z5.0 ; retract\ng1 x0.3 y0.7 f250\nX0.2 Y0.3 A12.5\n"
         "M9\nG0 X0.0001 Y0\n")


# arcs of each plane: I J K centre offsets, R, a full circle, a modal arc line (no G code: an arc,
# block() reads it), an arc before a line without G code, one of several turns (P: block())
_ARCS = {"G17": "G2 X1.5 Y1.5 I1.5 J0\nG3 X0.5 Y2.5 R1.25 F800\nG2 I0.5\nX1.5 Y2.5 I0.5 J0\n"
                "G1 X2 Y2\nG3 X3.1 Y2 J0.6 I0.55\nS900\nG1 X1 Y1\nG2 X2 Y1 I0.5 P2\nG1 X0 Y0\n",
         "G18": "G2 X1.5 Z1.5 I1.5 K0\nG3 X0.5 Z2.5 R1.25\nG1 X1 Z0\nG2 X2 Z0 I0.5\nG0 Z5\n",
         "G19": "G2 Y1.5 Z1.5 J1.5 K0\nG3 Y0.5 Z2.5 R-1.25\nG1 Y1 Z0\nG2 Y2 K0 J0.5\nG0 Z5\n"}


def _block_lines(text, monkeypatch, **kw):
    """How many source lines take ``_Canon.block`` on the run path."""
    calls = []
    block = canon._Canon.block
    with monkeypatch.context() as m:
        m.setattr(canon._Canon, "block", lambda self, b: (calls.append(b.line), block(self, b)))
        parse(text, **kw)
    return len(calls)


def _error(text, **kw):
    try:
        parse(text, **kw)
    except GCodeError as err:
        return str(err)
    return None


def _same_error(text, monkeypatch, **kw):
    with monkeypatch.context() as m:
        m.setattr(canon._Canon, "fast_line", lambda self, raw: False)
        slow = _error(text, **kw)
    assert slow is not None
    assert _error(text, **kw) == slow


def test_bench_program_is_the_same_on_both_paths_and_takes_the_runs(monkeypatch):
    text = bench_program(5000)
    fast, slow = _both(text, monkeypatch)
    _assert_same(fast, slow)
    fast, slow = _both(text, monkeypatch, setup=_setup())
    _assert_same(fast, slow)
    # only the cycle lines (G81, G80) and the set-up lines leave the runs: 2 of every ~1000
    assert _block_lines(text, monkeypatch) < 20


@pytest.mark.parametrize("head", [
    _CANCEL,                                            # copy: offsets that cancel
    "G21 G90 G0 X0 Y0 Z5\nG10 L2 P2 X10.125 Y3.3 Z-1.7\nG55\n",   # shift: every axis moves
    "G21 G90 G0 X1 Y2 Z5\nG92 X0 Y0\n",                 # shift of X Y, Z keeps its text
    "G20 G90 G0 X0 Y0 Z0.2\nG55\n",                     # inch: shift by 1 / 25.4
    "G20 G90 G0 X0 Y0 Z0.2\n",                          # inch in the start frame: shift too
    "G21 G90 G0 X0 Y0 Z5\nG57\n",                       # G57 rotated 30 deg: block lines
    "G21 G90 G0 X0 Y0 Z5\nG52 X2.5 Y-1\n",              # G52 local offsets
])
def test_runs_in_every_frame_are_the_same_on_both_paths(head, monkeypatch):
    text = head + _BODY + "G91 X1 Y1\nX0.5\nG90 X0 Y0\n" + _BODY + "M2\n"
    for kw in ({}, {"setup": _setup()}):
        fast, slow = _both(text, monkeypatch, **kw)
        _assert_same(fast, slow)


def test_a_frame_whose_offsets_cancel_is_copied_and_keeps_the_numbers(monkeypatch):
    text = _CANCEL + _BODY + "M2\n"
    fast, slow = _both(text, monkeypatch)
    _assert_same(fast, slow)
    assert _block_lines(text, monkeypatch) == 5  # the four set-up lines and M2 only
    # the lowered coordinates are the program's own numbers, bit for bit (no 1e-15 of a shift)
    assert np.any((fast.end[:, 0] == 0.1234) & (fast.end[:, 1] == -9.8766))


def test_a_translated_frame_moves_the_run_lines(monkeypatch):
    text = "G21 G90 G0 X0 Y0 Z5\nG10 L2 P2 X10 Y5\nG55\n" + _BODY + "M2\n"
    fast, slow = _both(text, monkeypatch)
    _assert_same(fast, slow)
    # G55 is +10 +5 from G54 (the start frame): X0.1234 Y-9.8766 of G55 is X10.1234 Y-4.8766
    row = fast.end[np.argmin(np.abs(fast.end[:, 0] - 10.1234))]
    np.testing.assert_allclose(row[:2], [10.1234, -4.8766], atol=1e-12)


def test_spindle_words_in_a_run_reach_the_tapping_cycle(monkeypatch):
    tap = "G0 Z5\nG99 G84 X1 Y1 Z-2 R1 F100\nG80\nM2\n"
    good = _CANCEL + "G1 X1 Y1 F500\nS500 M4\nX2\nS500 M3\nX3\n" + tap
    fast, slow = _both(good, monkeypatch)
    _assert_same(fast, slow)
    _same_error(_CANCEL + "G1 X1 Y1 F500\nS500 M3\nX2\nM4 S400\nX3\n" + tap, monkeypatch)
    _same_error(_CANCEL + "G1 X1 Y1 F500\nS500 M3\nX2\nM5\n" + tap, monkeypatch)


def test_a_cycle_after_a_straight_line_starts_from_its_own_level(monkeypatch):
    # G1 right after a cycle line (no G80) takes fast_line: it ends the cycle as block() does
    text = (_CANCEL + "G1 X1 F500\nG98 G81 X2 Y2 Z-1 R1\nG1 Z8\nX4 Y4\n"
            "G98 G81 X5 Y5 Z-1 R1\nG80\nM2\n")
    fast, slow = _both(text, monkeypatch)
    _assert_same(fast, slow)


@pytest.mark.parametrize("bad", [
    "G1 X1 F500\nX2 Y1\nX3 X4\nX5 Y2\nX6\nM2\n",           # a repeated axis word inside a run
    "G1 X1 F500\nX2 Y1\nS100 S200\nX5 Y2\nX6\nM2\n",       # S twice: copied, the same error
    "G1 X1 F500\nX2 F10 F20\nX5 Y2\nX6\nM2\n",             # a repeated F word inside a run
    # F twice: block() keeps the feed of before the line (0), so the cycle refuses first
    "G1 X1 F0\nX2 F0 F20\nX3\nG0 Z5\nG81 X1 Y1 Z-1 R1\nM2\n",
    "G1 X1 F500\nX2\nY3 I1\nM2\n",              # a word the run does not take: block's error
])
def test_errors_inside_runs_are_the_same_on_both_paths(bad, monkeypatch):
    _same_error(_CANCEL + bad, monkeypatch, setup=_setup())


def test_non_ascii_comments_and_tool_changes_between_runs(monkeypatch):
    text = (_CANCEL + "G1 X1 F500\n(Maße: ß)\nX2 Y2\nT2 M6\nG43 H2\nX3 Y3\nM0\nX4\n(ﬁn) X5\n"
            "X6 Y6\nM2\n")
    for kw in ({}, {"setup": _setup()}):
        fast, slow = _both(text, monkeypatch, **kw)
        _assert_same(fast, slow)


@pytest.mark.parametrize("head", [
    _CANCEL,
    "G21 G90 G0 X0 Y0 Z5\nG10 L2 P2 X10.125 Y3.3 Z-1.7\nG55\n",
    "G20 G90 G0 X0 Y0 Z0.2\nG55\n",
    "G21 G90 G0 X0 Y0 Z5\nG57\n",                       # rotated: block lines
])
def test_arcs_in_runs_are_the_same_on_both_paths(head, monkeypatch):
    # (G57's XY rotation would tilt the G18 / G19 arcs out of their plane: refused on both)
    planes = ["G17"] if "G57" in head else list(_ARCS)
    body = "".join(f"{plane}\nG1 X0 Y0 Z0 F500\n{_ARCS[plane]}" for plane in planes)
    text = head + body + "G17\n" + _BODY + "M2\n"
    for kw in ({}, {"setup": _setup()}):
        fast, slow = _both(text, monkeypatch, **kw)
        _assert_same(fast, slow)
        arcs = sum({"G17": 6, "G18": 3, "G19": 3}[plane] for plane in planes)
        assert np.isfinite(fast.center[:, 0]).sum() == arcs  # they are arcs


def test_absolute_arc_centres_are_the_same_on_both_paths(monkeypatch):
    text = _CANCEL + "G90.1 G1 X0 Y0 F500\nG2 X2 Y0 I1 J0\nG1 X3\nG3 X5 Y0 I4 J0\nG1 X0\nM2\n"
    for kw in ({}, {"setup": _setup()}):
        fast, slow = _both(text, monkeypatch, **kw)
        _assert_same(fast, slow)


def test_arcs_take_the_runs(monkeypatch):
    text = _CANCEL + "G1 X0 Y0 F500\n" + _ARCS["G17"] + "M2\n"
    # block(): the set-up, the arcs before a line without G code and that line (twice), the
    # arc of two turns, M2
    assert _block_lines(text, monkeypatch) == 4 + 4 + 1 + 1


@pytest.mark.parametrize("bad", [
    "G1 X0 Y0 F500\nG2 X1 Y1 I0.5 R1\nG1 X0\nM2\n",     # mixed R and I J
    "G1 X0 Y0 F500\nG2 X1 Y1 I0.5 K1\nG1 X0\nM2\n",     # K in the XY plane
    "G1 X0 Y0 F500\nG2 X1 Y1 I0.5 I0.7\nG1 X0\nM2\n",   # I twice
    # I twice: block() keeps the point of before the line (the origin), where polar
    # coordinates in G91 are refused
    "G1 X0 Y0 F500\nG2 X1 Y0 I0.5 I0.5\nG1 Z1\nG91 G1 @1 ^10\nM2\n",
    "G1 X0 Y0 F500\nG2 X1 Y1 I3 J3\nG1 X0\nM2\n",       # radius to end differs
    "G1 X0 Y0 F500\nG2 X1 Y1\nG1 X0\nM2\n",             # neither centre nor R
])
def test_arc_errors_are_the_same_on_both_paths(bad, monkeypatch):
    _same_error(_CANCEL + bad, monkeypatch, setup=_setup())


@pytest.mark.parametrize("inch", [False, True], ids=["translated", "inch"])
@pytest.mark.parametrize("chunk", [None, 4096], ids=["one-chunk", "small-chunks"])
def test_translated_and_inch_runs_are_moved_in_the_arrays_as_block_lowers_them(
        inch, chunk, monkeypatch):
    # bench_interp's programs: G55 and G92 X1 Y2 leave a real translation (X-1 Y-2 mm), in mm
    # or in inch; the runs are copied and their ranges moved by the vectorised passes
    # (canon.Shifts), to the same bits as block() writes each line; small chunks put range
    # ends inside chunks and ranges across chunk ends
    from trajgen.gcode import parser

    if chunk is not None:
        monkeypatch.setattr(parser, "_CHUNK_BYTES", chunk)
    text = bench_program(3000, inch)
    fast, slow = _both(text, monkeypatch)
    _assert_same(fast, slow)
    ranges = []
    apply = canon.Shifts.apply
    with monkeypatch.context() as m:
        m.setattr(canon.Shifts, "apply",
                  lambda self, *a: (ranges.append(len(self.start)), apply(self, *a))[1])
        parse(text)
    assert ranges and min(ranges) >= 3  # the body between the cycles: one range each
    assert _block_lines(text, monkeypatch) < 20
    # the translation is real: G55's X10 Y5 and the G92 leave X-1 Y-2 mm against the source
    first = next(i for i in range(len(fast)) if fast.line[i] > 8)
    src = text.split("\n")[fast.line[first] - 1]
    words = dict((w[0], float(w[1:])) for w in src.split() if w[0] in "XY")
    scale = 25.4 if inch else 1.0
    np.testing.assert_allclose(fast.end[first, 0], words["X"] * scale - 1.0 * scale, atol=1e-9)
