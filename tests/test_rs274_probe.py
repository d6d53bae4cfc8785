"""G38.2-G38.5 probing against LinuxCNC's standalone interpreter (``rs274``).

Offline no probe trips; rs274 (its standalone canon, ``saicanon.cc``) takes each probe move to
its target, sets the probe results #5061-#5069 to the target (#5070 to 0) and leaves the tool
0.254 mm (0.01 in) back toward the start, where the next move starts. trajgen writes the same
as two feed moves (target, back-off). The end points are compared with rs274's, the probe
targets included (see ``test_rs274_diff.rs274``); moves after a probe that use its results or
the position it left (G91, G10 L20) check the results and the back-off independently.
"""

from __future__ import annotations

import numpy as np
import pytest

import trajgen
from trajgen.gcode.canon import PROBE_BACKOFF_MM, PROBE_NOTE
from test_rs274_diff import HEAD, assert_same, pytestmark  # noqa: F401 (skips without rs274)


@pytest.mark.parametrize("body", [
    # every code, a modal probe line (X3 alone probes again), a probe of A only (no back-off)
    "G0 X1 Y2 Z5 A0\nG38.2 Z-3 F100\nG1 X3\nG38.3 X10 Y4 F50\nG38.4 Z2\nG38.5 X0\nX3\n"
    "G0 Z7\nG38.3 A20\nG1 X4\nG38.5 X4 F10\nG1 Y1\n",
    # inch, a work offset, incremental moves after a probe and G10 L20 at the probed point
    "G20 G10 L2 P1 X10 Y20 Z30\nG0 X0.1 Y0.2 Z0.5\nG38.2 Z-0.3 F4\nG91 G1 X0.5\nG90\n"
    "G10 L20 P0 Z0\nG1 Z0.2\nG91 G38.3 X-1 Y0.5\nG90 G1 Y0\n",
    # the results in later moves: #5061-#5063 the target, #5070 0
    "G0 X1 Y2 Z5 A0 B0\nG38.2 X4 Y-1 Z-2 F100\nG1 X[#5061 + 1] Y[#5062 * 2] Z[#5063 + #5070 + 3]\n"
    "G38.3 A15 B-2 X1 Y1 Z1\nG1 A[#5064 * 2] B[#5065 - 1] X0\n",
], ids=["codes", "inch-offsets-g91", "results"])
def test_probe_moves_match_linuxcnc(tmp_path, body):
    prog = assert_same(tmp_path, HEAD + body + "M2\n")
    assert PROBE_NOTE in prog.notes


def test_probe_is_a_feed_to_the_target_then_the_back_off_each_an_exact_stop():
    prog = trajgen.parse("G21 G90 G0 X1 Y2 Z5\nG38.2 X4 Y6 Z5 F120\nG0 Z9\nM2\n")
    probe, back = prog.end[1], prog.end[2]
    np.testing.assert_array_equal(probe[:3], [4.0, 6.0, 5.0])
    # 0.254 mm from the target toward the start (1, 2, 5): along (-3, -4, 0) / 5
    np.testing.assert_allclose(back[:3], [4 - 0.6 * PROBE_BACKOFF_MM,
                                          6 - 0.8 * PROBE_BACKOFF_MM, 5.0], atol=1e-12)
    assert prog.kind[1:3].tolist() == [1, 1]
    assert prog.exact_stop[1:3].tolist() == [True, True]
    np.testing.assert_allclose(prog.feed[1:3], 2.0)  # F120 mm/min in mm/s


@pytest.mark.parametrize("body", [
    # results of axes not on the probe line and of an incremental probe: the machine state
    "G0 X1 Y2 Z5 A0\nG38.2 Z-3 F100\nG1 X[#5061 + 1] Y#5062\nG91 G38.3 Z-1\n"
    "G90 G1 X[#5063 + 2] Y[#5061]\n",
    # the current position after a probe is the back-off point
    "G0 X1 Y2 Z5\nG38.2 Z-3 F100\nG1 X[#5420 + 1] Y[#5422]\n",
    # a tiled program: a subroutine run at G92 shifts taken from the current position, the
    # shift read back from #5211 (machine units: rs274's are inch, so an inch program)
    "G20 G0 X0 Y0 Z0.1\no1 sub\nG1 X[0.5 + #5211] Y0.25 F10\nG1 X1 Y[0.5 - #5212]\no1 endsub\n"
    "o1 call\nG92 X[#5420 - 2]\no1 call\nG92 Y[#5421 + 1.5]\no1 call\nG92.1\n"
    "G1 X[#5420] Y[#5211 + 0.1]\n",
    # work offsets, G28 home and the tool (inch: machine units)
    "G20 G0 X0.5 Y0.25 Z0.1\nG10 L2 P2 X1 Y2 R0\nG55 G1 X[#5241 + #5242] F10\n"
    "G28.1\nG1 Y[#5162 + #5220] Z[#5400 + 0.2]\nG54 G1 X[#5161]\n",
], ids=["probe-results", "position-after-probe", "tiles", "offsets-homes"])
def test_machine_parameters_read_as_linuxcnc_holds_them(tmp_path, body):
    assert_same(tmp_path, HEAD + body + "M2\n")


def test_probe_results_before_any_probe_are_refused_by_name():
    with pytest.raises(trajgen.GCodeError) as info:
        trajgen.parse("G21 G90\nG0 X1 Z5\nG1 X#5063 F100\nM2\n")
    assert "#5063 (probe result)" in info.value.msg and info.value.line == 3


def test_linuxcnc_back_end_reads_probes_as_the_native_front_end(tmp_path):
    path = tmp_path / "probe.ngc"
    path.write_text(HEAD + "G0 X1 Y2 Z5 A0\nG38.2 X4 Y6 Z-1 F100\nG91 G1 X1\nG90 G38.3 A10\n"
                    "G1 Y0\nM2\n")
    a, b = trajgen.parse(path, interpreter="linuxcnc"), trajgen.parse(path)
    assert a.kind.tolist() == b.kind.tolist()
    np.testing.assert_allclose(a.end, b.end, atol=1e-4)
    assert a.exact_stop.tolist() == b.exact_stop.tolist()
