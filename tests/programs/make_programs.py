"""Realistic programs for the tests, written for trajgen (not copied from anywhere): what CAM
output and hand-written shop programs look like, small enough for CI.

``python tests/programs/make_programs.py`` rewrites the ``*.nc`` files beside it;
``tests/test_programs.py`` checks that they are what this makes, and runs them through the CLI.
Each program names the machine it is for (``MACHINES``). Constructs trajgen does not support
(yet) are here on purpose: they must give a one-line error or convert, never a traceback.
"""

from __future__ import annotations

import math
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _f(x: float) -> str:
    return f"{x:.4f}"


def cam_contour_mm() -> str:
    """A CAM finishing pass in mm: a rounded-rectangle pocket wall as dense G1 chords (0.2 mm),
    then arcs in G17, G18 and G19, with a tool change, spindle and coolant words, G54."""
    out = ["%", "(CAM-like finishing pass, mm, made by tests/programs/make_programs.py)",
           "G21 G90 G17 G94 G40 G49 G80", "G54", "T1 M6", "S12000 M3", "M8",
           "G0 X0 Y-30 Z5", "G1 Z-2 F300"]
    # rounded rectangle 80 x 50 mm, corner radius 8, walked as chords of <= 0.2 mm
    w, h, r = 40.0, 25.0, 8.0
    pts = []
    for cx, cy, a0 in ((w - r, -h + r, -90), (w - r, h - r, 0), (-w + r, h - r, 90),
                       (-w + r, -h + r, 180)):
        for k in range(0, 32):
            a = math.radians(a0 + 90.0 * k / 31)
            pts.append((cx + r * math.cos(a), cy + r * math.sin(a)))
    pts.append(pts[0])
    dense = []
    for (x0, y0), (x1, y1) in zip(pts, pts[1:]):
        n = max(1, int(math.hypot(x1 - x0, y1 - y0) / 0.2))
        dense += [(x0 + (x1 - x0) * i / n, y0 + (y1 - y0) * i / n) for i in range(1, n + 1)]
    out.append(f"G1 X{_f(pts[0][0])} Y{_f(pts[0][1])} F1200")
    out += [f"X{_f(x)} Y{_f(y)}" for x, y in dense]
    out += ["G0 Z5", "G0 X10 Y0",
            "G1 Z0 F300",
            "G17 G2 X30 Y0 I10 J0 F900",          # XY
            "G18 G3 X10 Z0 I-10 K0",              # XZ (over the top: Z up to 10)
            "G19 G2 Y20 Z0 J10 K0",               # YZ
            "G17 G3 X10 Y0 R-10.0",               # R form, the long way round
            "G0 Z20", "M9", "M5", "M30", "%"]
    return "\n".join(out) + "\n"


def inch_part() -> str:
    """A small part in inches with G64 P blending, arcs by I J and by R, G91 moves."""
    return "\n".join([
        "(inch part, G20, made by tests/programs/make_programs.py)",
        "G20 G90 G17 G94 G64 P0.0005",
        "G0 X0 Y0 Z0.2", "G1 Z-0.05 F20",
        "G1 X2.0 Y0 F40", "G3 X2.5 Y0.5 I0 J0.5", "G1 Y2.0",
        "G2 X2.0 Y2.5 R0.5", "G1 X0.5", "G3 X0 Y2.0 R0.5", "G1 Y0",
        "G91 G1 X0.25 Y0.25 F30", "X0.25", "Y-0.25", "G90",
        "G18 G2 X1.0 Z-0.05 I0.25 K0", "G17",
        "G0 Z0.5", "M2"]) + "\n"


def tool_changes_m0() -> str:
    """Two tools with an operator stop (M0) and an optional stop (M1) between them."""
    return "\n".join([
        "(two tools with M0 and M1, made by tests/programs/make_programs.py)",
        "G21 G90 G17 G94", "T1 M6", "S8000 M3",
        "G0 X0 Y0 Z5", "G1 Z-1 F200", "G1 X40 F1000", "G1 Y20", "G0 Z5",
        "M5", "M0 (operator: check the first tool)",
        "T2 M6", "S10000 M3", "G0 X-20 Y-20", "G1 Z-0.5 F200",
        "G2 X-20 Y-20 I10 J0 F800", "G0 Z5", "M1", "M5", "M30"]) + "\n"


def work_offsets() -> str:
    """Work offsets (G54/G55, G10 L2), a tool length offset (G43 H) and G92."""
    return "\n".join([
        "(work and tool offsets, made by tests/programs/make_programs.py)",
        "G21 G90 G17 G94",
        "G10 L2 P2 X20 Y10 Z0",
        "G54 G0 X0 Y0 Z5", "G1 Z0 F300", "G1 X10 Y10 F1000",
        "G55 G0 X0 Y0", "G1 X10 F1000",
        "G43 H1 G0 Z5", "G49",
        "G92 X0 Y0", "G1 X5 Y5", "G92.1",
        "G54 G0 X0 Y0", "M30"]) + "\n"


def canned_cycles() -> str:
    """A drilling pattern with G81 and peck drilling G83, retract modes G98/G99, G80."""
    return "\n".join([
        "(drilling, canned cycles, made by tests/programs/make_programs.py)",
        "G21 G90 G17 G94", "T3 M6", "S3000 M3", "G0 X0 Y0 Z10",
        "G99 G81 X10 Y10 Z-5 R2 F200", "X20", "X30",
        "G98 G83 X10 Y30 Z-12 R2 Q3 F150", "X20", "G80",
        "G0 Z20", "M5", "M30"]) + "\n"


def five_axis_g93() -> str:
    """A five-axis swarf-like pass on a trt-ac machine in inverse time (G93): the tool tip on
    a 30 mm arc while A tilts to -30 deg and C turns 90 deg, then back in G94."""
    out = ["(five-axis, inverse time, trt-ac, made by tests/programs/make_programs.py)",
           "G21 G90 G17 G94", "G0 X30 Y0 Z20 A0 C0", "G1 Z0 F600", "G93"]
    n = 36
    for k in range(1, n + 1):
        phi = math.pi / 2 * k / n
        out.append(f"G1 X{30 * math.cos(phi):.4f} Y{30 * math.sin(phi):.4f} Z0 "
                   f"A{-30.0 * k / n:.4f} C{90.0 * k / n:.4f} F240")   # 0.25 s a block
    out += ["G94", "G1 Z20 A0 C90 F1200", "M30"]
    return "\n".join(out) + "\n"


def xc_rotary_mm() -> str:
    """Turning the C table under a moving X on the X-Y-C machine (polar interpolation by
    hand): the kind of program the default machine is for."""
    out = ["(X-C by hand, made by tests/programs/make_programs.py)",
           "G21 G90 G17 G94", "G0 X60 Y0 Z0 C0", "G1 F1500"]
    for k in range(1, 121):
        out.append(f"X{60 - 20 * math.sin(math.pi * k / 60):.4f} C{3.0 * k:.3f}")
    out += ["G0 C0", "M2"]
    return "\n".join(out) + "\n"


#: file name -> (generator, machine file in data/machines, or None for the default)
PROGRAMS = {
    "cam_contour_mm.nc": (cam_contour_mm, None),
    "inch_part.nc": (inch_part, None),
    "tool_changes_m0.nc": (tool_changes_m0, None),
    "work_offsets.nc": (work_offsets, None),
    "canned_cycles.nc": (canned_cycles, None),
    "five_axis_g93.nc": (five_axis_g93, "trt_ac.toml"),
    "xc_rotary_mm.nc": (xc_rotary_mm, None),
}


def main() -> None:
    for name, (make, _) in PROGRAMS.items():
        (HERE / name).write_text(make(), encoding="utf-8", newline="\n")


if __name__ == "__main__":
    main()
