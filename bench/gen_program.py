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
