"""trajgen's G-code front end against LinuxCNC's own interpreter, construct by construct.

Each test writes a small program (never a copy of a corpus file), runs it through ``rs274 -g``
(LinuxCNC's standalone interpreter, Debian package ``linuxcnc-uspace``) and through
``trajgen.parse``, and compares the move end points (2 um, 1e-3 deg) and the arcs (direction and
centre). rs274 prints the canonical calls in the coordinates of the work system in effect at each
call; its ``SET_G5X_OFFSET`` / ``SET_G92_OFFSET`` / ``SET_XY_ROTATION`` calls give the offsets, so
its points are taken back to the machine and expressed in the frame the program starts in, the
frame of trajgen's coordinates. The standalone rs274 reads tool tables and parameter files in
inches; trajgen reads them in mm: the tests write one file for each.
"""

from __future__ import annotations

import math
import re
import shutil
import subprocess

import numpy as np
import pytest

import trajgen
from trajgen.gcode import CCW, CW, DWELL
from trajgen.gcode.linuxcnc import run_rs274  # rs274 processes at once crash: one at a time

pytestmark = pytest.mark.skipif(shutil.which("rs274") is None,
                                reason="rs274 (LinuxCNC's interpreter, apt package "
                                       "linuxcnc-uspace) is not installed")

TOL_MM = 2e-3
TOL_DEG = 1e-3
_CALL = re.compile(r"^\s*\d+ N[.0-9]+\s+([A-Z_0-9]+)\((.*)\)\s*$", re.M)


def _nums(args: str) -> list[float]:
    return [float(x) for x in re.findall(r"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?", args)]


def rs274(tmp_path, text, tools=None, params=None):
    """LinuxCNC's moves: list of (kind, end[6] mm/deg, centre[3] or None) in the start frame."""
    prog = tmp_path / "prog.ngc"
    prog.write_text(text)
    tbl = tmp_path / "rs274.tbl"
    tbl.write_text("".join(f"T{t} P{t} Z{z / 25.4!r} D{d / 25.4!r}\n"
                           for t, (z, d) in (tools or {1: (0.0, 0.0)}).items()))
    cmd = ["rs274", "-t", str(tbl)]
    if params:
        var = tmp_path / "rs274.var"
        var.write_text("".join(f"{k}\t{v / 25.4 if _linear(k) else v!r}\n"
                               for k, v in sorted(params.items())))
        cmd += ["-v", str(var)]
    r = run_rs274(cmd + ["-g", str(prog)], capture_output=True, text=True, timeout=60,
                       cwd=tmp_path, stdin=subprocess.DEVNULL)
    assert r.returncode == 0, r.stdout[-500:] + r.stderr[-500:]
    scale, plane = 1.0, "XY"
    g5x, g92, rot = [0.0] * 6, [0.0] * 6, 0.0
    frame = None
    moves = []
    for name, args in _CALL.findall(r.stdout):
        v = _nums(args)
        if name == "USE_LENGTH_UNITS":
            scale = 25.4 if "INCH" in args else 1.0
        elif name == "SELECT_PLANE":
            plane = "XZ" if "XZ" in args else ("YZ" if "YZ" in args else "XY")
        elif name == "SET_G5X_OFFSET":
            g5x = [v[1 + k] * (1 if k > 2 else scale) for k in range(6)]
        elif name == "SET_G92_OFFSET":
            g92 = [v[k] * (1 if k > 2 else scale) for k in range(6)]
        elif name == "SET_XY_ROTATION":
            rot = v[0]
        elif name in ("STRAIGHT_TRAVERSE", "STRAIGHT_FEED", "ARC_FEED", "STRAIGHT_PROBE"):
            if frame is None:
                frame = (list(g5x), rot, list(g92))

            def machine(p):
                x, y = _rot(p[0] + g92[0], p[1] + g92[1], rot)
                return [x + g5x[0], y + g5x[1]] + [p[k] + g92[k] + g5x[k] for k in range(2, 6)]

            def start_frame(m):
                off, r0, n92 = frame
                x, y = _rot(m[0] - off[0], m[1] - off[1], -r0)
                return [x - n92[0], y - n92[1]] + [m[k] - off[k] - n92[k] for k in range(2, 6)]

            if name == "ARC_FEED":
                e1, e2, c1, c2, turn, axis_end = v[:6]
                idx = {"XY": (0, 1, 2), "XZ": (2, 0, 1), "YZ": (1, 2, 0)}[plane]
                end = [0.0] * 6
                centre = [0.0] * 6
                end[idx[0]], end[idx[1]], end[idx[2]] = e1 * scale, e2 * scale, axis_end * scale
                end[3:] = v[6:9]
                centre[idx[0]], centre[idx[1]], centre[idx[2]] = c1 * scale, c2 * scale, 0.0
                kind = CCW if turn > 0 else CW
                c = start_frame(machine(centre))
                plane_axes = sorted(idx[:2])
                moves.append((kind, start_frame(machine(end)), [c[k] for k in plane_axes]))
            else:
                end = [v[k] * (scale if k < 3 else 1.0) for k in range(6)]
                moves.append((0 if name == "STRAIGHT_TRAVERSE" else 1,
                              start_frame(machine(end)), None))
                if name == "STRAIGHT_PROBE" and len(moves) > 1:
                    # rs274's standalone canon (saicanon.cc) then puts the tool 0.254 mm
                    # (0.01 in) back toward the start along X Y Z: the next move starts there
                    target, before = np.array(moves[-1][1]), np.array(moves[-2][1])
                    d = before[:3] - target[:3]
                    if np.linalg.norm(d) > 0:
                        back = target.copy()
                        back[:3] += 0.254 * d / np.linalg.norm(d)
                        moves.append((1, back.tolist(), None))
    return moves


def _linear(param: int) -> bool:
    slot = (param - 5161) % 20 if param < 5211 else (param - 5211) % 10 \
        if param < 5221 else (param - 5221) % 20
    return param != 5220 and slot < 3


def _rot(x, y, deg):
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return c * x - s * y, s * x + c * y


def trajgen_moves(tmp_path, text, tools=None, params=None):
    kw = {}
    if tools:
        tbl = tmp_path / "trajgen.tbl"
        tbl.write_text("".join(f"T{t} P{t} Z{z!r} D{d!r}\n" for t, (z, d) in tools.items()))
        kw["tool_table"] = tbl
    if params:
        var = tmp_path / "trajgen.var"
        var.write_text("".join(f"{k}\t{v!r}\n" for k, v in sorted(params.items())))
        kw["var_file"] = var
    prog = trajgen.parse(text, **kw)
    out = []
    for i in range(len(prog)):
        if prog.kind[i] == DWELL:
            continue
        end = prog.end[i].copy()
        end[3:] = np.degrees(end[3:])
        centre = None
        if prog.kind[i] in (CW, CCW):
            axes = sorted({0: (0, 1), 1: (0, 2), 2: (1, 2)}[int(prog.plane[i])])
            centre = [prog.center[i][k] for k in axes]
        out.append((int(prog.kind[i]), end.tolist(), centre))
    return out, prog


def _dedupe(moves):
    out = []
    for m in moves:
        if out and m[2] is None and out[-1][2] is None and \
                np.allclose(m[1], out[-1][1], atol=1e-7):
            continue
        out.append(m)
    return out


def assert_same(tmp_path, text, tools=None, params=None, start_at_origin=True, lead=0):
    """rs274's moves and trajgen's agree; ``lead``: up to this many leading moves of either
    may be left out (where the start conventions differ: rs274 starts at the origin, trajgen
    at each axis's first absolute coordinate)."""
    ref = _dedupe(rs274(tmp_path, text, tools, params))
    ours, prog = trajgen_moves(tmp_path, text, tools, params)
    ours = _dedupe(ours)
    # trajgen drops zero-length moves; rs274 prints them
    ref = [m for i, m in enumerate(ref) if m[2] is not None or i == 0 or
           not np.allclose(m[1], ref[i - 1][1], atol=1e-7)]
    for i in range(lead):
        for j in range(lead):
            if len(ref) - i == len(ours) - j and _close(ref[i:], ours[j:]):
                ref, ours = ref[i:], ours[j:]
                break
        else:
            continue
        break
    assert len(ref) == len(ours), f"{len(ref)} LinuxCNC moves, {len(ours)} trajgen moves"
    for i, (a, b) in enumerate(zip(ref, ours)):
        d = np.abs(np.array(a[1]) - np.array(b[1]))
        assert np.all(d[:3] <= TOL_MM) and np.all(d[3:] <= TOL_DEG), \
            f"move {i}: LinuxCNC {np.round(a[1], 4)} trajgen {np.round(b[1], 4)}"
        is_arc = a[2] is not None
        assert (b[2] is not None) == is_arc, f"move {i}: arc in one only"
        if is_arc:
            assert a[0] == b[0], f"move {i}: arc direction"
            assert np.allclose(a[2], b[2], atol=TOL_MM), f"move {i}: centre {a[2]} vs {b[2]}"
    return prog


def _close(ref, ours) -> bool:
    if not ref:
        return not ours
    ends = np.abs(np.array([m[1] for m in ref]) - np.array([m[1] for m in ours]))
    return bool(np.all(ends[:, :3] <= TOL_MM) and np.all(ends[:, 3:] <= TOL_DEG))


HEAD = "G21 G90 G17 G94\nG0 X0 Y0 Z0\n"


@pytest.mark.parametrize("body", [
    "G1 X10 Y5 F600\nG2 X20 Y5 I5 J0\nG3 X10 Y5 R5\nG2 X10 Y5 I5 J0 Z-2 P2\n",
    "G18 G1 X1 Z1 F100\nG2 X3 Z1 I1 K0\nG19 G3 Y2 Z1 J1 K0\n",
    "G91 G1 X1 Y1 F100\nX1\nG2 X2 Y0 I1 J0\nG90 G1 X0 Y0\n",
    "G20 G1 X1 Y1 F10\nG2 X2 Y1 I0.5 J0\nG21 G1 X1\n",
    "G90.1 G1 X10 F100\nG2 X20 Y0 I15 J0\n",
], ids=["arcs", "planes", "incremental", "inch", "absolute-centre"])
def test_plain_moves(tmp_path, body):
    assert_same(tmp_path, HEAD + body + "M2\n")


@pytest.mark.parametrize("body", [
    "G1 X5 Y5 F100\nG92 X0 Y0\nG1 X1\nG92.1\nG1 Y1\n",
    "G1 X5 F100\nG92 X1\nG1 X2\nG92.2\nG1 X3\nG92.3\nG1 X4\n",
    "G52 X10 Y-3\nG1 X1 Y1 F100\nG2 X3 Y1 I1 J0\nG52 X0 Y0\nG1 X1\n",
    "G91 G92 X2\nG90 G1 X5 F100\n",
], ids=["g92", "g92.2-g92.3", "g52", "g92-in-g91"])
def test_axis_offsets(tmp_path, body):
    assert_same(tmp_path, HEAD + body + "M2\n")


@pytest.mark.parametrize("body", [
    "G10 L2 P1 X10 Y20 Z1\nG1 X1 Y2 F100\nG2 X3 Y2 I1 J0\n",
    "G10 L2 P2 X10 Y20 R30\nG55 G1 X1 Y2 F100\nG2 X3 Y2 I1 J0\nG3 X1 Y2 R1\nG54 G1 X0\n",
    "G1 X3 Y4 F100\nG10 L20 P3 X0 Y0\nG56 G1 X1\nG10 L20 P0 Z5\nG1 Z1\nG59.3 G1 X2\n",
    "G10 L2 P1 R45\nG1 X1 F100\nG91 G1 X1 Y1\nG90 G10 L2 P0 R0\nG1 X2\n",
], ids=["g10-l2", "rotation", "g10-l20", "rotation-incremental"])
def test_work_offsets(tmp_path, body):
    assert_same(tmp_path, HEAD + body + "M2\n")


def test_work_offsets_from_a_parameter_file(tmp_path):
    params = {5220: 2, 5221: 10.0, 5222: 20.0, 5241: -5.0, 5242: 7.5, 5243: 1.0,
              5261: 3.0, 5161: 100.0, 5162: 50.0, 5163: 25.0, 5181: 1.0, 5182: 2.0, 5183: 3.0}
    body = "G1 X1 Y1 F100\nG54 G1 X2\nG56 G1 Y3\nG28\nG30 Z4\nG55 G1 X0 Y0\n"
    assert_same(tmp_path, HEAD + body + "M2\n", params=params)


@pytest.mark.parametrize("body", [
    "G1 X5 Y5 Z5 F100\nG28\n",
    "G1 X5 Y5 Z5 F100\nG28 G91 Z0\nG90 G28 X1 Y1\n",
    "G1 X5 Y5 Z5 F100\nG28.1\nG1 X1\nG28\nG30.1\nG1 X2\nG30 Y3\n",
    "G1 X5 F100\nG53 G0 X1 Y2\nG53 G1 Z-1\nG1 X0\n",
], ids=["g28", "g28-intermediate", "g28.1-g30.1", "g53"])
def test_home_returns_and_machine_coordinates(tmp_path, body):
    assert_same(tmp_path, HEAD + body + "M2\n")


def test_tool_length_offsets(tmp_path):
    tools = {1: (10.0, 6.0), 2: (25.0, 4.0)}
    body = ("T1 M6\nG43 H1\nG0 X2\nG28 Z5\nG53 G0 Z0\nG43.2 H2\nG0 X3\nG49\nG0 X4\n"
            "G43.1 Z-5\nG0 X5\nG10 L1 P2 Z7\nG43 H2\nG0 X6\nG10 L10 P1 Z1\nT1 M6\nG43\nG0 X7\n")
    assert_same(tmp_path, HEAD + body + "M2\n", tools=tools)


@pytest.mark.parametrize("body", [
    "G0 Z10\nG98 G81 X5 Y5 Z-2 R2 F100\nX10\nG99 X15 Z-3\nG91 G81 X5 Y0 Z-4 R-1 L3\nG90 G80\n",
    "G0 Z5\nG99 G82 X1 Y1 Z-1 R1 P0.5 F50\nG83 X2 Z-10 R1 Q3\nG73 X3 Z-10 R1 Q3\nG85 X4 Z-1 R1\n"
    "G89 X5 Z-1 R1 P1\nG80\n",
    "M3 S1000\nG0 Z5\nG86 X1 Y1 Z-1 R1 P1 F50\nG84 X2 Z-1 R1\nG87 X3 Z-5 R1 I1 J0 K-3\n"
    "G88 X4 Z-1 R1 P1\nM4\nG74 X5 Z-1 R1\nG80\n",
    "G0 X0 Y0 Z0\nG18 G0 Y10\nG81 X1 Z1 Y-2 R2 F100\nG19 G81 Y3 Z3 X-2 R2\nG80\n",
    "G0 Z1\nG99 G81 X5 Z-1 R3 F100\nG91 X5 Z-4 R-1 L2\nG90 G0 Z20\nG98 G81 X1 Z-1 R3\nX2\n",
    "G20 G0 Z1\nG98 G83 X1 Y1 Z-0.5 R0.1 Q0.2 F10\nG80\n",
], ids=["g81-g98-g99-repeats", "dwell-peck-bore", "spindle-cycles", "planes", "levels",
        "inch-peck"])
def test_canned_cycles(tmp_path, body):
    assert_same(tmp_path, HEAD + body + "M2\n")


@pytest.mark.parametrize("body", [
    "G0 X2 Y0\nG1 @3 ^30 F100\n^60\n@1\nG91 G1 @1\n^45\nG90 G1 X0 Y1\n",
    "G20 G0 X2.5 Y0 Z0\nG81 R.1 Z-0.5 F60\n^120\n^240\nG90 @1 ^33\nG91 G81 @1 R.1 Z-0.5 L3\n"
    "G90 G0 X2 Y0\nG91 G81 ^[360/7] R.1 Z-0.5 L7\nG90 G80\n",
], ids=["moves", "cycles"])
def test_polar_coordinates(tmp_path, body):
    assert_same(tmp_path, HEAD + body + "M2\n")


_COMP_PATH = ("G1 X10 F100\nY10\nX-10\nY20\nX10\nY30\nX0\nY40\nG3 Y50 J5\n"
              "G2 X10 Y60 I10 J0\nG1 X20\nG3 X30 Y70 R10\nG1 Y80\n")


@pytest.mark.parametrize("on, off", [
    ("G42.1 D4", "G40 G1 Y90"), ("G41.1 D4", "G40 G1 X0 Y90"), ("G41.1 D-4", "G40 G1 Y90"),
    ("G42 D1", "G40 G1 X40 Y90"), ("G41.1 D0", "G40 G1 Y90"),
], ids=["right", "left", "negative-diameter", "tool-table", "zero-diameter"])
def test_cutter_radius_compensation(tmp_path, on, off):
    text = HEAD + f"{on}\n" + _COMP_PATH + off + "\nM2\n"
    assert_same(tmp_path, text, tools={1: (0.0, 6.0)})


def test_cutter_compensation_in_inch_and_inverse_time(tmp_path):
    body = ("G20 G0 X0 Y0\nG42.1 D0.4\nG93 G1 X1 F30\nY1 F20\nX-1 F20\nY2 F40\nG94\nX1 F33\n"
            "Y3\nX0\nY4\nG93 G3 Y5 J.5 F6\nG40 G94 G1 Y6 F25\n")
    assert_same(tmp_path, HEAD + body + "M2\n")


@pytest.mark.parametrize("text, message", [
    ("G41.1 D4\nG1 X10 F10\nG2 X20 Y0 I5 J0\nG40\nG2 X30 I5 J0\n",
     "The move just after exiting cutter compensation mode must be straight, not an arc"),
    ("G41.1 D4\nG1 X10 F10\nG3 X12 Y0 I1 J0\n", "Tool radius not less than arc radius with comp"),
    ("G41.1 D4\nG42.1 D4\n", "Cannot turn cutter radius comp on when on"),
    ("G41.1 D4\nG81 X1 Z-1 R1 F10\n", "Cannot use canned cycles with cutter compensation on"),
    ("G41.1 D4\nG1 X10 F10\nG18\n", "Cannot change planes with cutter radius compensation on"),
])
def test_cutter_compensation_refusals_match_linuxcnc(tmp_path, text, message):
    prog = tmp_path / "bad.ngc"
    prog.write_text("G21 G90 G0 X0 Y0 Z0\n" + text + "M2\n")
    r = run_rs274(["rs274", "-g", str(prog)], capture_output=True, text=True, timeout=60,
                       cwd=tmp_path, stdin=subprocess.DEVNULL)
    assert message.lower() in (r.stdout + r.stderr).lower(), "LinuxCNC refuses it too"
    with pytest.raises(trajgen.GCodeError) as info:
        trajgen.parse(prog)
    assert message.lower() in info.value.msg.lower()


def test_pauses_keep_the_program_going(tmp_path):
    text = HEAD + "G1 X1 F100\nM0\nG1 X2\nM1\nG1 X3 M60\nG1 X4\nM2\n"
    prog = assert_same(tmp_path, text)
    assert prog.pause.tolist()[-4:] == [0, 1, 60, -1]
    assert prog.exact_stop.tolist()[-4:] == [True, True, True, False]


@pytest.mark.parametrize("text, message", [
    ("G81 X1 Z-1 F10\n", "R clearance plane unspecified in cycle"),
    ("G81 X1 R1 F10\n", "Z value unspecified in xy plane canned cycle"),
    ("G81 X1 Z1 R0 F10\n", "R less than z in cycle in xy plane"),
    ("G81 X1 Z-1 R1 A1 F10\n", "Cannot put an A in canned cycle"),
    ("G81 X1 Z-1 R1 L0 F10\n", "Cannot do zero repeats of cycle"),
    ("G92\n", "All axes missing with G52 or G92"),
    ("G91 G53 G0 X1\n", "Cannot use G53 incremental"),
    ("G2 G53 X1 I1\n", "Must use G0 or G1 with G53"),
    ("G1 G28 X1 F1\n", "Cannot use two G codes that both use axis values"),
    ("M3 G86 X1 Z-1 R1 F1\n", "Dwell time P word missing with G86"),
    ("G86 X1 Z-1 R1 P1 F1\n", "Spindle not turning in G86"),
    ("G83 X1 Z-1 R1 F1\n", "Q word missing with G83"),
    ("G38.2 Z-1\n", "Cannot probe with zero feed rate"),
    ("G38.3 F1\n", "All axes missing with motion code"),
    ("G0 Z1\nG38.2 Z1 F10\n", "Start point too close to probe point"),
    ("G0 X0 Y0 Z0\nG41.1 D2 G1 X5 F100\nG38.2 Z-3\n",
     "Cannot probe with cutter radius comp on"),
])
def test_refusals_match_linuxcnc(tmp_path, text, message):
    prog = tmp_path / "bad.ngc"
    prog.write_text("G21 G90\n" + text + "M2\n")
    r = run_rs274(["rs274", "-g", str(prog)], capture_output=True, text=True, timeout=60,
                       cwd=tmp_path, stdin=subprocess.DEVNULL)
    assert message.lower() in (r.stdout + r.stderr).lower(), "LinuxCNC refuses it too"
    with pytest.raises(trajgen.GCodeError) as info:
        trajgen.parse(prog)
    assert message.lower() in info.value.msg.lower()
    assert info.value.line == 1 + text.count("\n")  # the last line of text


def test_linuxcnc_back_end_reads_what_the_native_front_end_reads(tmp_path):
    text = (HEAD + "G1 X10 Y5 F600\nG2 X20 Y5 I5 J0 P2\nG4 P0.5\nM0\nG61 G1 X0\nG64 P0.05\n"
            "G18 G3 X10 Z0 I5 K0\nG19 G2 Y10 Z0 J2.5 K0\nG0 Z5\nM2\n")
    path = tmp_path / "p.ngc"
    path.write_text(text)
    a, b = trajgen.parse(path, interpreter="linuxcnc"), trajgen.parse(path)
    assert a.kind.tolist() == b.kind.tolist()
    for field in ("end", "start", "feed", "center", "turns", "plane", "exact_stop", "pause",
                  "blend_tol"):
        np.testing.assert_allclose(getattr(a, field).astype(float),
                                   getattr(b, field).astype(float), atol=1e-4, err_msg=field)


def test_linuxcnc_back_end_runs_the_whole_language_and_reports_refusals(tmp_path):
    path = tmp_path / "o.ngc"
    path.write_text("G21 G0 X0 Y0 Z1\no100 sub\nG1 X#1 F100\no100 endsub\n"
                    "o100 call [5]\no100 call [7]\nM2\n")
    p = trajgen.parse(path, interpreter="linuxcnc")
    assert p.end[:, 0].tolist() == [0.0, 5.0, 7.0]
    bad = tmp_path / "bad.ngc"
    bad.write_text("G21\nG1 X1\nM2\n")
    with pytest.raises(trajgen.GCodeError) as info:
        trajgen.parse(bad, interpreter="linuxcnc")
    assert info.value.line == 2 and "zero feed rate" in info.value.msg.lower()
