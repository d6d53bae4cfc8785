"""The short way of trajgen.gcode.canon (``_Canon.fast_line``) against its full reading.

Plain G0 / G1 lines of a program that needs the sequential front end (work offsets, G92, G43,
G28, canned cycles) take ``fast_line``; every other line, and every line when it is switched
off, takes ``_Canon.block``. Both must give the same Program, bit for bit, and the same error.
"""

from __future__ import annotations

import sys
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from trajgen import GCodeError
from trajgen.gcode import MachineSetup, Tool, parse
from trajgen.gcode import canon
from trajgen.gcode.setup import G5X_BASE

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from gen_program import offsets_program  # noqa: E402


def _both(text, monkeypatch, **kw):
    fast = parse(text, **kw)
    with monkeypatch.context() as m:
        m.setattr(canon._Canon, "fast_line", lambda self, raw: False)
        slow = parse(text, **kw)
    return fast, slow


def _assert_same(a, b):
    for f in fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            np.testing.assert_array_equal(x, y, err_msg=f.name)  # NaN == NaN here, no tolerance
            assert x.dtype == y.dtype, f.name
        else:
            assert x == y, f.name


def _setup():
    """Non-zero G54-G57 offsets (one with an XY rotation) and tool lengths."""
    params = {}
    for n, off in enumerate([(1.5, -2.25, 0.5), (10.125, 3.3, -1.7), (-7.1, 0.2, 2.0),
                             (0.3, 0.4, 0.5)], start=1):
        for k, v in enumerate(off):
            params[G5X_BASE + 20 * (n - 1) + k] = v
    params[G5X_BASE + 20 * 3 + 9] = 30.0  # G57 rotated by 30 deg
    tools = {2: Tool(2, (0.0, 0.0, 12.7, 0.0, 0.0, 0.0), 6.0)}
    return MachineSetup(params, tools, [])


@pytest.mark.parametrize("seed", [2, 3, 4])
def test_generated_offsets_program_is_the_same_on_both_paths(seed, monkeypatch):
    text = offsets_program(3000, seed)
    fast, slow = _both(text, monkeypatch)
    _assert_same(fast, slow)
    fast, slow = _both(text, monkeypatch, setup=_setup())
    _assert_same(fast, slow)
    # the offsets do move the program: the test compares something
    assert not np.array_equal(fast.end, parse(text).end)


def test_inch_incremental_rotary_and_comments_are_the_same_on_both_paths(monkeypatch):
    text = ("G20 G90 G0 X0 Y0 Z1 A0\nG55 G1 X1.1 Y2.2 F10 (MSG, hi)\nX1.3 A45 ; rotary\n"
            "G91 X0.1\nX0.1 Y-0.2\nG90 G21 G1 X3 Y4\nN10 G0 Z5\nG1 Z-1 F300\nG54 X0 Y0\n"
            "G92 X1\nX2\nG92.1\nX2 Y2\nG28\nX1 Y1\nM2\n")
    fast, slow = _both(text, monkeypatch, setup=_setup())
    _assert_same(fast, slow)


@pytest.mark.parametrize("bad", ["G55\nG1 X1 X2 F100\nM2\n", "G55\nG1 X1\nM2\n",
                                 "G55\nX1 Y1\nM2\n", "G55 G1 F100 X1\nG81 X1 Y1 Z-1 R1\nX2\nM2\n"])
def test_errors_are_the_same_on_both_paths(bad, monkeypatch):
    def message(**kw):
        try:
            parse(bad, setup=_setup(), **kw)
        except GCodeError as err:
            return str(err)
        return None
    with monkeypatch.context() as m:
        m.setattr(canon._Canon, "fast_line", lambda self, raw: False)
        slow = message()
    assert message() == slow
