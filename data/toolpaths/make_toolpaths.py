"""Generate the shipped toolpaths: ``python data/toolpaths/make_toolpaths.py``.

Sato & Tsutsumi (CIRP HPC 2012), section 4, on the XYC apparatus (programs in the table frame,
X Y Z the tool point on the table, C the table angle; machine X, Y follow by the kinematics):

- ``sato_3axis_nonuniform.nc``: the ball-bar point at radius 50 mm stays under the tool while C
  turns one turn CW then one CCW at V_C = V_r + A_V sin(N C), V_r = 1800 deg/min,
  A_V = 720 deg/min, N = 3 (eq. 10); 1-degree blocks, each at the mean of V_C over the block.
- ``sato_xc_circle.nc``: a circle of radius 50 mm whose centre is 55 mm from the C axis, traced
  CCW at 1000 mm/min with only X and C moving (C keeps the tool point on the machine's Y = 0
  line); G3 arcs on the circle with C at each block end, blocks split until the C
  interpolation error moves the machine Y by less than 0.1 um.
- ``sato_ellipse.nc``: the cutter centre (radius 5 mm) on the outward offset of an ellipse of
  length 100 mm (semi-axes 50 and 25 mm, the minor axis is our assumption), centred on the C
  axis, with C turning the ellipse normal onto the machine +Y axis (the tool stays normal to the
  ellipse, Fig. 13 run as X, Y, C); 1000 mm/min (our choice: the paper gives no feed); chords
  within 0.5 um of the offset curve.

Wen et al., on the PMM (``data/machines/pmm.toml``: X Y Z the TCP, A the azimuth phi, B the
tilt theta of the tool axis):

- ``pmm_rtcp_sweep.nc``: the tool tip fixed at home (0, 0, -1150) mm while the tool axis tilts
  to 10 deg and sweeps one azimuth turn at 800, 1200 and 1500 deg/min, then tilts to 15 deg and
  sweeps again at the three speeds (the RTCP tests, section 2 of METHODS.md).
- ``pmm_rabbit.nc``: a closed planar rabbit outline at z = -1150 mm (body, head and two ears:
  arcs of radius 60, 30, 8 and 7 mm joined by lines at sharp corners), 3000 mm/min, the tool
  tilted 10 deg toward azimuth 45 deg.

The three Sato programs are dense point programs (the C axis is piecewise linear between
blocks), so they set ``G64 P0.001``: the retimers blend the blocks within 1 um (and 1e-4 rad)
instead of stopping at every block end. The PMM rabbit keeps its sharp corners as exact stops.

Run it again after a change and commit the programs with the regenerated golden files.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def _fmt(v: float, digits: int = 6) -> str:
    text = f"{v:.{digits}f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def sato_3axis_nonuniform() -> str:
    v_r, a_v, n = 1800.0, 720.0, 3
    lines = [
        "(Sato & Tsutsumi 2012, sec. 4.1: non-uniform simultaneous 3-axis motion, X Y C)",
        "(table point at radius 50 mm under the tool; V_C = 1800 + 720 sin 3C deg/min)",
        "(one turn CW, then one turn CCW; made by data/toolpaths/make_toolpaths.py)",
        "G21 G90 G94 G17 G64 P0.001 (blend within 1 um where the retimers need it)",
        "G0 X50 Y0 Z0 C0",
    ]
    for direction in (-1, 1):
        start = 0.0 if direction < 0 else -360.0
        for k in range(360):
            c0 = start + direction * k
            c1 = c0 + direction
            cc = np.linspace(c0, c1, 201)
            v = v_r + a_v * np.sin(np.radians(n * cc))  # deg/min at the reference angle
            minutes = np.trapezoid(1.0 / v, cc) * direction
            feed = 1.0 / minutes  # deg/min: one degree in that many minutes
            words = f"G1 C{_fmt(c1)} F{_fmt(feed, 4)}" if k == 0 else f"C{_fmt(c1)} F{_fmt(feed, 4)}"
            lines.append(words)
    lines.append("M2")
    return "\n".join(lines) + "\n"


def _c_of(x, y):
    """Table angle that brings the table point (x, y) onto the machine's +X axis (Y = 0)."""
    return -np.degrees(np.arctan2(y, x))


def sato_xc_circle() -> str:
    r, xc, feed = 50.0, 55.0, 1000.0
    lines = [
        "(Sato & Tsutsumi 2012, sec. 4.2: simultaneous 2-axis motion of X and C)",
        "(circle R50 centred 55 mm from the C axis, CCW, 1000 mm/min, machine Y stays 0)",
        "(made by data/toolpaths/make_toolpaths.py)",
        "G21 G90 G94 G17 G91.1 G64 P0.001 (blend within 1 um where the retimers need it)",
        f"G0 X{_fmt(xc + r)} Y0 Z0 C0",
    ]
    # block ends on the circle, split until linear C moves the machine Y by < 0.1 um
    phis = list(np.linspace(0.0, 2 * np.pi, 73))
    out = [phis[0]]
    stack = [(phis[i], phis[i + 1]) for i in range(len(phis) - 1)][::-1]
    while stack:
        a, b = stack.pop()
        f = np.linspace(a, b, 33)
        x, y = xc + r * np.cos(f), r * np.sin(f)
        c_true = np.unwrap(np.radians(_c_of(x, y)))
        c_lin = c_true[0] + (c_true[-1] - c_true[0]) * (f - a) / (b - a)
        err = np.max(np.hypot(x, y) * np.abs(np.sin(c_lin - c_true)))
        if err > 1e-4 or abs(np.degrees(c_true[-1] - c_true[0])) > 2.0:
            m = 0.5 * (a + b)
            stack.append((m, b))
            stack.append((a, m))
        else:
            out.append(b)
    phi = np.array(out)
    x, y = xc + r * np.cos(phi), r * np.sin(phi)
    c = np.degrees(np.unwrap(np.radians(_c_of(x, y))))
    for k in range(1, len(phi)):
        i, j = xc - x[k - 1], -y[k - 1]
        g = "G3 " if k == 1 else ""
        f = f" F{_fmt(feed)}" if k == 1 else ""
        lines.append(f"{g}X{_fmt(x[k])} Y{_fmt(y[k])} C{_fmt(c[k])} I{_fmt(i)} J{_fmt(j)}{f}")
    lines.append("M2")
    return "\n".join(lines) + "\n"


def sato_ellipse() -> str:
    a, b, tool, feed, tol = 50.0, 25.0, 5.0, 1000.0, 0.5e-3
    lines = [
        "(Sato & Tsutsumi 2012, sec. 4.3: ellipse machining, tool normal to the ellipse)",
        "(ellipse 100 x 50 mm on the C axis, cutter centre offset 5 mm, 1000 mm/min, CW)",
        "(C turns the ellipse normal onto machine +Y; made by data/toolpaths/make_toolpaths.py)",
        "G21 G90 G94 G17 G64 P0.001 (blend within 1 um where the retimers need it)",
    ]

    def point(t):
        ex, ey = a * np.cos(t), b * np.sin(t)
        nx, ny = b * np.cos(t), a * np.sin(t)  # outward normal (unnormalised)
        nn = np.hypot(nx, ny)
        return ex + tool * nx / nn, ey + tool * ny / nn, np.degrees(np.arctan2(ny, nx))

    # CW from the top of the ellipse (t = 90 deg), split until chords are within tol
    ts = list(np.linspace(np.pi / 2, np.pi / 2 - 2 * np.pi, 65))
    out = [ts[0]]
    stack = [(ts[i], ts[i + 1]) for i in range(len(ts) - 1)][::-1]
    while stack:
        t0, t1 = stack.pop()
        f = np.linspace(t0, t1, 33)
        x, y, _ = point(f)
        dx, dy = x[-1] - x[0], y[-1] - y[0]
        dev = np.abs((x - x[0]) * dy - (y - y[0]) * dx) / np.hypot(dx, dy)
        if dev.max() > tol:
            m = 0.5 * (t0 + t1)
            stack.append((m, t1))
            stack.append((t0, m))
        else:
            out.append(t1)
    t = np.array(out)
    x, y, beta = point(t)
    c = 90.0 - np.degrees(np.unwrap(np.radians(beta)))
    lines.append(f"G0 X{_fmt(x[0])} Y{_fmt(y[0])} Z0 C{_fmt(c[0])}")
    for k in range(1, len(t)):
        g = "G1 " if k == 1 else ""
        f = f" F{_fmt(feed)}" if k == 1 else ""
        lines.append(f"{g}X{_fmt(x[k])} Y{_fmt(y[k])} C{_fmt(c[k])}{f}")
    lines.append("M2")
    return "\n".join(lines) + "\n"


def pmm_rtcp_sweep() -> str:
    lines = [
        "(Wen et al.: RTCP test on the PMM, tool tip fixed at home, tool axis sweeping)",
        "(A = azimuth phi, B = tilt theta of the tool axis; made by make_toolpaths.py)",
        "G21 G90 G94 G17",
        "G0 X0 Y0 Z-1150 A0 B0",
    ]
    phi = 0.0
    for tilt in (10.0, 15.0):
        lines.append(f"G1 B{_fmt(tilt)} F600 (tilt to {_fmt(tilt)} deg)")
        for feed in (800, 1200, 1500):
            phi += 360.0
            lines.append(f"G1 A{_fmt(phi)} F{feed} (one turn at {feed} deg/min)")
    lines.append("M2")
    return "\n".join(lines) + "\n"


def pmm_rabbit() -> str:
    """Rabbit outline: arcs (centre, radius, start and end angle in deg, CCW) and lines."""
    shift = np.array([-12.0, -50.0])
    arcs = {
        "body": ((0.0, 0.0), 60.0, 110.0, 390.0),
        "head": ((55.0, 75.0), 30.0, -60.0, 100.0),
        "ear1": ((50.0, 150.0), 8.0, 0.0, 180.0),
        "ear2": ((18.0, 145.0), 7.0, 0.0, 180.0),
    }

    def point(name, which):
        (cx, cy), r, a0, a1 = arcs[name]
        a = np.radians(a0 if which == 0 else a1)
        return np.array([cx + r * np.cos(a), cy + r * np.sin(a)])

    # the outline, CCW from the back of the body
    pieces = [("arc", "body"), ("line", point("head", 0)), ("arc", "head"),
              ("line", point("ear1", 0)), ("arc", "ear1"), ("line", np.array([38.0, 106.0])),
              ("line", point("ear2", 0)), ("arc", "ear2"), ("line", np.array([22.0, 95.0])),
              ("line", point("body", 0))]
    start = point("body", 0) + shift
    lines = [
        "(Wen et al.: rabbit-shaped outline on the PMM, variable curvature and sharp corners)",
        "(3000 mm/min at z -1150, tool tilted 10 deg toward azimuth 45 deg; make_toolpaths.py)",
        "G21 G90 G94 G17 G91.1",
        f"G0 X{_fmt(start[0])} Y{_fmt(start[1])} Z-1150 A45 B10",
    ]
    here = point("body", 0)
    first = True
    for kind, what in pieces:
        feed = " F3000" if first else ""
        first = False
        if kind == "line":
            end = what + shift
            lines.append(f"G1 X{_fmt(end[0])} Y{_fmt(end[1])}{feed}")
            here = what
        else:
            (cx, cy), r, a0, a1 = arcs[what]
            end = point(what, 1)
            i, j = cx - here[0], cy - here[1]
            e = end + shift
            lines.append(f"G3 X{_fmt(e[0])} Y{_fmt(e[1])} I{_fmt(i)} J{_fmt(j)}{feed}")
            here = end
    lines.append("M2")
    return "\n".join(lines) + "\n"


#: one folder per machine (``trajgen batch data/toolpaths/sato_xyc -m
#: data/machines/sato_xyc.toml`` converts a folder on its machine)
PROGRAMS = {
    "sato_xyc/sato_3axis_nonuniform.nc": sato_3axis_nonuniform,
    "sato_xyc/sato_xc_circle.nc": sato_xc_circle,
    "sato_xyc/sato_ellipse.nc": sato_ellipse,
    "pmm/pmm_rtcp_sweep.nc": pmm_rtcp_sweep,
    "pmm/pmm_rabbit.nc": pmm_rabbit,
}


def main() -> None:
    for name, make in PROGRAMS.items():
        text = make()
        (HERE / name).parent.mkdir(exist_ok=True)
        (HERE / name).write_text(text)
        print(f"{name}: {text.count(chr(10))} lines")


if __name__ == "__main__":
    main()
