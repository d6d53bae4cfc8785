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
        "G21 G90 G94 G17",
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
        "G21 G90 G94 G17 G91.1",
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
        "G21 G90 G94 G17",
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


PROGRAMS = {
    "sato_3axis_nonuniform.nc": sato_3axis_nonuniform,
    "sato_xc_circle.nc": sato_xc_circle,
    "sato_ellipse.nc": sato_ellipse,
}


def main() -> None:
    for name, make in PROGRAMS.items():
        text = make()
        (HERE / name).write_text(text)
        print(f"{name}: {text.count(chr(10))} lines")


if __name__ == "__main__":
    main()
