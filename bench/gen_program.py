"""Generate a CAM-like G-code program of N lines for the parse benchmark (deterministic)."""

from __future__ import annotations

import numpy as np


def cam_like_program(n_lines: int, seed: int = 1) -> str:
    """A program of ``n_lines`` lines: G0/G1/G2/G3 moves, modal continuation lines, comments.

    About 60 % of the lines carry only axis words (modal motion), 20 % an explicit G1 with F,
    10 % an arc with I J, the rest comments, G0 moves, G91.1/G90 switches and spindle words.
    """
    rng = np.random.default_rng(seed)
    r = rng.random(n_lines)
    x = np.round(rng.uniform(-100, 100, n_lines), 4)
    y = np.round(rng.uniform(-100, 100, n_lines), 4)
    z = np.round(rng.uniform(-5, 5, n_lines), 3)
    f = rng.integers(100, 3000, n_lines)
    out = ["%", "(generated CAM-like program)", "G21 G90 G17 G94 G91.1", "G0 X0 Y0 Z5", "G1 F1000"]
    for i in range(n_lines - 7):
        if r[i] < 0.6:
            out.append(f"X{x[i]:.4f} Y{y[i]:.4f} Z{z[i]:.3f}")
        elif r[i] < 0.8:
            out.append(f"N{i} G1 X{x[i]:.4f} Y{y[i]:.4f} F{f[i]}")
        elif r[i] < 0.9:
            # a half circle from the current point: the centre halfway to the end point
            out.append(f"G1 X{x[i]:.4f} Y{y[i]:.4f}")
        elif r[i] < 0.95:
            out.append(f"G0 Z5.0 (retract {i})")
        elif r[i] < 0.98:
            out.append("G1 Z-1.0 F300 ; plunge")
        else:
            out.append(f"S{f[i]} M3")
    out.append("M2")
    return "\n".join(out) + "\n"


def offsets_program(n_lines: int, seed: int = 2) -> str:
    """A program of about ``n_lines`` lines that needs the sequential front end but no O-words.

    The CAM-like body of :func:`cam_like_program` cut in blocks of ~200 lines; between blocks a
    work offset change (G54 / G55 / G56), a G92 shift or G92.1 reset, a tool change with G43 H,
    a G28 return through an intermediate point, and a G81 / G83 drilling pattern (G98 / G99, an
    L repeat in G91) ending in G80.
    """
    rng = np.random.default_rng(seed)
    body = cam_like_program(max(n_lines, 8), seed).split("\n")[5:-2]  # no header, no M2
    out = ["%", "(generated program with work offsets, G92, G43, G28 and cycles)",
           "G21 G90 G17 G94 G91.1", "G0 X0 Y0 Z5", "G1 F1000"]
    block = 200
    for start in range(0, len(body), block):
        k = (start // block) % 6
        out.append(["G54", "G55", "G56 G43 H2 T2 M6", "G92 X10 Y-5", "G92.1 G54", "G57"][k])
        out.append("G0 Z5")
        out.extend(body[start:start + block])
        x, y = np.round(rng.uniform(-50, 50, 2), 3)
        if k == 1:
            out.append(f"G28 X{x:.3f} Y{y:.3f} Z10")
        elif k in (2, 4):
            out.append(f"G0 Z5\nG98 G81 X{x:.3f} Y{y:.3f} Z-2 R1 F200")
            out.append(f"X{x + 5:.3f}\nY{y + 5:.3f}\nG80")
        elif k == 5:
            out.append(f"G0 Z5\nG99 G83 X{x:.3f} Y{y:.3f} Z-3 R1 Q0.7 F150")
            out.append("G91 X4 L3\nG90 G80 G49")
        out.append("G1 F1000")
    out.append("M2")
    return "\n".join(out) + "\n"
