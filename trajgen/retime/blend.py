"""Corner blending within a tolerance: the path between two exact stops smoothed into a curve
with continuous curvature and jerk.

Where a blending tolerance is set (G64 P in the program, or ``blend_tol``), every run of
segments between exact stops (a span) is replaced by a moving average of itself: the pose
q(s) is sampled on a fine grid and convolved with the compact kernel ``(1 - x^2)^4`` (its first
three derivatives vanish at its edges, so the result has continuous second and third
derivatives), separately for the linear axes (X Y Z, tolerance ``tol`` mm) and the rotary axes
(A B C, tolerance ``tol_rot`` rad), at every point with the widest kernel whose result stays
within the tolerance of the original pose at the same s (see ``_widest``: wide kernels on
gentle stretches, narrow ones in tight loops). On a straight line the average is the
line itself; at a corner it cuts the corner; on an arc it is an arc within the tolerance. The
ends of the span are kept (the path is reflected about them), so exact stops stay exact. The
smoothed span is a quintic spline in the original s. A corner too sharp for the narrowest
kernel becomes an exact stop, and the pieces on either side are blended on their own.
"""

from __future__ import annotations

import numpy as np

from ..path import SEG_BLEND, SEG_RAPID, Path

__all__ = ["blend_path", "DEFAULT_TOL_ROT", "smooth"]

#: rotary tolerance when only a linear one is given: 1e-4 rad (0.0057 deg)
DEFAULT_TOL_ROT = 1e-4
_GRID = 0.02          # finest sampling step, s units (mm or rad)
_SAMPLES = 400        # at least this many samples over a span
_MAX_WIDTH = 25.0     # widest kernel half-width, s units


def _kernel(m: int) -> np.ndarray:
    x = np.arange(-m, m + 1) / (m + 1)
    k = (1 - x * x) ** 4
    return k / k.sum()


def smooth(x: np.ndarray, m: int) -> np.ndarray:
    """Moving average of the rows of ``x`` (n, c) with the kernel of half-width ``m`` samples,
    the ends held by reflecting the data through them."""
    from scipy.ndimage import convolve1d

    if m < 1:
        return x.copy()
    m = min(m, x.shape[0] - 1)
    head = 2 * x[0] - x[m:0:-1]
    tail = 2 * x[-1] - x[-2:-m - 2:-1]
    ext = np.concatenate([head, x, tail])
    return convolve1d(ext, _kernel(m), axis=0, mode="nearest")[m:m + x.shape[0]]


def _widest(q: np.ndarray, h: float, tol: float, norm) -> tuple[np.ndarray, float]:
    """The columns smoothed as widely as the tolerance allows at every point.

    The moving averages for kernel half-widths w0, w0/2, ... down to 4 grid steps are
    computed; at each point the widest one whose deviation there (and that of every narrower
    one) is within ``tol`` is admissible. The admissible level is spread to the neighbours a
    kernel away and smoothed, and the result is the mix of the two nearest levels at each
    point: a convex mix, so it stays within the tolerance, and a smooth one, so curvature and
    jerk stay continuous. Returns ``(smoothed, bad)``: ``bad`` marks the points where even the
    narrowest kernel cuts a corner by more than ``tol``.
    """
    from scipy.ndimage import maximum_filter1d

    none_bad = np.zeros(q.shape[0], dtype=bool)
    if np.ptp(q, axis=0).max() == 0.0:
        return q, none_bad
    span = h * (q.shape[0] - 1)
    widths = []
    w = min(_MAX_WIDTH, span / 4)
    while w >= 4 * h:
        widths.append(w)
        w /= 2
    if not widths:
        return q, ~none_bad
    levels = [smooth(q, int(round(w / h))) for w in widths]
    dev = np.array([norm(lv - q) for lv in levels])           # (K, n)
    ok = dev <= tol
    # all narrower levels ok too: admissible from the first level where the rest hold
    ok_rest = np.flip(np.logical_and.accumulate(np.flip(ok, axis=0), axis=0), axis=0)
    if not ok_rest[-1].all():
        return q, ~ok_rest[-1]
    first = np.argmax(ok_rest, axis=0).astype(float)          # widest admissible level
    reach = int(round(widths[0] / h))
    spread = maximum_filter1d(first, size=2 * reach + 1, mode="nearest")
    level = np.clip(smooth(spread[:, None], reach)[:, 0], spread.min(), len(widths) - 1)
    level = np.maximum(level, first)
    lo = np.floor(level).astype(int)
    hi = np.minimum(lo + 1, len(widths) - 1)
    frac = (level - lo)[:, None]
    stack = np.stack(levels)                                  # (K, n, c)
    rows = np.arange(q.shape[0])
    out = (1 - frac) * stack[lo, rows] + frac * stack[hi, rows]
    return out, none_bad


def blend_path(path: Path, tol: float | None = None, tol_rot: float | None = None):
    """The path with its spans blended (see the module docstring).

    Parameters
    ----------
    path : Path
    tol : float, optional
        Linear tolerance, mm, for every span (overrides the program's G64 P); None: use G64 P
        where the program set it.
    tol_rot : float, optional
        Rotary tolerance, rad (default ``DEFAULT_TOL_ROT``).

    Returns
    -------
    (Path, list of str)
        The blended path (the input itself when nothing was blended) and warnings.
    """
    from scipy.interpolate import make_interp_spline

    tol_rot = DEFAULT_TOL_ROT if tol_rot is None else float(tol_rot)
    warnings: list[str] = []
    hard = path.stop_after.copy()
    hard[:-1] |= (path.kind[:-1] == SEG_RAPID) | (path.kind[1:] == SEG_RAPID)
    ends = np.flatnonzero(hard)
    starts = np.concatenate(([0], ends[:-1] + 1))
    pieces = []   # (first, last, spline or None)
    splines = []
    work = list(zip(starts, ends))[::-1]
    while work:
        a, b = work.pop()
        if path.kind[a] == SEG_RAPID:
            pieces.append((a, b, None))
            continue
        span_tol = tol if tol is not None else np.nanmin(path.blend_tol[a:b + 1]) \
            if np.any(np.isfinite(path.blend_tol[a:b + 1])) else None
        # one segment alone has no corner and no change of curvature to smooth
        if span_tol is None or not np.isfinite(span_tol) or span_tol <= 0 or b == a:
            pieces.append((a, b, None))
            continue
        s0, s1 = path.s0[a], path.s0[b] + path.length[b]
        n = int(max(_SAMPLES, np.ceil((s1 - s0) / _GRID))) + 1
        s = np.linspace(s0, s1, n)
        h = (s1 - s0) / (n - 1)
        (q,) = path.evaluate(s, 0)
        q_lin, bad_lin = _widest(q[:, :3], h, span_tol, lambda d: np.sqrt((d * d).sum(axis=1)))
        q_rot, bad_rot = _widest(q[:, 3:], h, tol_rot, lambda d: np.abs(d).max(axis=1))
        bad = bad_lin | bad_rot
        if bad.any():
            # corners too sharp for the narrowest kernel: exact stops there, and the pieces
            # between them blended on their own
            ends_s = path.s0[a:b] + path.length[a:b]
            at = np.unique(np.clip(np.searchsorted(ends_s, s[bad]), 0, b - a - 1))
            near = np.abs(ends_s[at] - s[bad][np.searchsorted(s[bad], ends_s[at]).clip(
                0, bad.sum() - 1)]) < np.inf
            cuts = np.unique(a + at[near])
            warnings.append(f"line {path.line[a]}: {cuts.size} corner(s) too sharp to blend "
                            f"within {span_tol:g} mm / {tol_rot:g} rad are exact stops")
            bounds = np.concatenate(([a - 1], cuts, [b]))
            for lo, hi in reversed(list(zip(bounds[:-1] + 1, bounds[1:]))):
                if lo <= hi:
                    work.append((int(lo), int(hi)))
            continue
        qs = np.column_stack([q_lin, q_rot])
        qs[0], qs[-1] = q[0], q[-1]
        splines.append(make_interp_spline(s, qs, k=5))
        pieces.append((a, b, len(splines) - 1))
    if not splines:
        return path, warnings
    pieces.sort(key=lambda p: p[0])
    return _rebuild(path, pieces, splines), warnings


def _rebuild(path: Path, pieces, splines) -> Path:
    """A path whose blended pieces are single SEG_BLEND segments."""
    spline_index = []
    fields = {name: [] for name in ("kind", "s0", "length", "q0", "q1", "center", "r0", "r1",
                                    "theta0", "sweep", "plane", "feed", "duration",
                                    "rotary_only", "stop_after", "dwell_after", "corner_deg",
                                    "move", "line", "blend_tol")}
    for a, b, j in pieces:
        if j is None:
            idx = np.arange(a, b + 1)
            for name in fields:
                value = getattr(path, name)[idx]
                if name == "stop_after":   # every piece ends at a stop (or a forced one)
                    value = value.copy()
                    value[-1] = True
                fields[name].append(value)
            spline_index.append(np.full(idx.size, -1))
            continue
        one = {
            "kind": [SEG_BLEND], "s0": [path.s0[a]],
            "length": [path.s0[b] + path.length[b] - path.s0[a]],
            "q0": path.q0[a:a + 1], "q1": path.q1[b:b + 1], "center": path.center[a:a + 1],
            "r0": [0.0], "r1": [0.0], "theta0": [0.0], "sweep": [0.0], "plane": [0],
            "feed": [np.nan], "duration": [np.nan],
            "rotary_only": [bool(np.all(path.rotary_only[a:b + 1]))],
            "stop_after": [True], "dwell_after": [path.dwell_after[b]],
            "corner_deg": [path.corner_deg[b]], "move": [path.move[a]], "line": [path.line[a]],
            "blend_tol": [np.nanmin(path.blend_tol[a:b + 1])
                          if np.any(np.isfinite(path.blend_tol[a:b + 1])) else np.nan],
        }
        for name in fields:
            fields[name].append(np.asarray(one[name], dtype=getattr(path, name).dtype))
        spline_index.append(np.array([j]))
    arrays = {name: np.concatenate(v) for name, v in fields.items()}
    return Path(**arrays, dwell_before=path.dwell_before, chord_tol=path.chord_tol,
                splines=tuple(splines), spline_index=np.concatenate(spline_index),
                original=path)

