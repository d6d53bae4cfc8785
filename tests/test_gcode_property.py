"""Property tests: random valid programs parse to the moves they describe; random bytes raise
nothing but GCodeError."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import trajgen
from trajgen import GCodeError
from trajgen.gcode import CCW, CW, DWELL, LINE, RAPID

AXES = "XYZABC"
coord = st.integers(-50000, 50000).map(lambda k: k / 1000)  # 3 decimals, exact in text


@st.composite
def programs(draw):
    """(text, expected kinds, expected end positions in mm/rad) of a random valid program."""
    inch = draw(st.booleans())
    unit = 25.4 if inch else 1.0
    lines = ["G20" if inch else "G21", "G0 X0 Y0 Z0 A0 B0 C0"]
    pos = np.zeros(6)
    kinds = [RAPID]
    ends = [pos.copy()]
    incremental = False
    feed_set = False
    n = draw(st.integers(1, 25))
    for _ in range(n):
        step = draw(st.sampled_from(["rapid", "line", "arc", "dwell", "mode", "comment"]))
        if step == "mode":
            incremental = draw(st.booleans())
            lines.append("G91" if incremental else "G90")
            continue
        if step == "comment":
            lines.append(draw(st.sampled_from(["(note)", "; remark", "", "M3 S1000"])))
            continue
        if step == "dwell":
            lines.append(f"G4 P{draw(st.integers(0, 3))}")
            kinds.append(DWELL)
            ends.append(pos.copy())
            continue
        if step == "arc":
            r = draw(st.integers(10, 20000)) / 1000
            g = draw(st.sampled_from(["G2", "G3"]))
            f = "" if feed_set else " F100"
            feed_set = True
            target_x = pos[0] / unit + 2 * r
            x_word = f"{2 * r:.3f}" if incremental else f"{target_x:.3f}"
            lines.append(f"G17 {g} X{x_word} I{r:.3f} J0{f}")
            pos = pos.copy()
            pos[0] = float(f"{target_x:.3f}") * unit if not incremental else pos[0] + 2 * r * unit
            kinds.append(CW if g == "G2" else CCW)
            ends.append(pos.copy())
            continue
        axes = draw(st.lists(st.sampled_from(AXES), min_size=1, max_size=4, unique=True))
        words = []
        new = pos.copy()
        for a in sorted(axes, key=AXES.index):
            v = draw(coord)
            words.append(f"{a}{v:.3f}")
            i = AXES.index(a)
            scale = math.pi / 180 if i >= 3 else unit
            new[i] = new[i] + v * scale if incremental else v * scale
        spaced = draw(st.booleans())
        body = (" " if spaced else "").join(words)
        if step == "rapid":
            lines.append(f"G0 {body}")
            kinds.append(RAPID)
        else:
            f = "" if feed_set and draw(st.booleans()) else f" F{draw(st.integers(1, 5000))}"
            feed_set = True
            lines.append(f"G1 {body}{f}")
            kinds.append(LINE)
        pos = new
        ends.append(pos.copy())
    lines.append("M2")
    return "\n".join(lines) + "\n", kinds, np.array(ends)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(programs())
def test_random_valid_programs_parse_to_their_moves(case):
    text, kinds, ends = case
    p = trajgen.parse(text)
    assert p.kind.tolist() == kinds
    np.testing.assert_allclose(p.end, ends, atol=1e-9)
    np.testing.assert_allclose(p.start[1:], p.end[:-1], atol=0)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200))
def test_random_bytes_raise_only_gcode_errors(data):
    try:
        trajgen.parse(data)
    except GCodeError:
        pass


gcode_alphabet = st.sampled_from(list("GXYZABCFIJKRPMN0123456789.-+ ()[];%/#\n\t") + ["G1 ", "X1"])


@settings(max_examples=300, deadline=None)
@given(st.lists(gcode_alphabet, max_size=60).map("".join))
def test_gcode_like_noise_raises_only_gcode_errors(text):
    try:
        trajgen.parse(text)
    except GCodeError:
        pass
