"""Corner blending within a tolerance (G64): every join inside a span made curvature-continuous.

RS274NGC's default path mode is G64 (continuous): a corner between two moves is not an exact
stop but is rounded within a tolerance. Here every join between two feed segments of a span
(a run of segments between exact stops: G61 / G61.1 moves, dwells, reversals, the edges of
rapids, the program end) that has a tangent change, or a change of curvature (a join with an
arc), is replaced by a short quintic blend over ``s`` in ``[c - d, c + d]`` around the join at
``c``: the quintic Hermite curve that matches the path's pose, first and second derivative by
``s`` at both ends (so the path stays continuous in curvature, on the linear and on the rotary
axes, and so for the tool axis of a 5-axis program), with ``d`` chosen per corner from an
analytic tolerance (for two lines meeting at ``theta`` the blend passes the corner at
``0.1875 d |t2 - t1| = 0.375 d sin(theta / 2)``) and capped at half of each neighbouring
segment; where two blends so capped leave less than ``_MIN_SEG`` (1e-6 mm or rad) of the
segment between them, they take it up (each grows by half of it on that side, checked again),
so no sub-nanometre segment remains between back-to-back blends. Each blend is then checked at
15 points against the original path at the same ``s`` (a distance at least that to the
original path): where it is off by more than ``tol`` mm on X Y Z or ``tol_rot`` rad on A B C,
``d`` is shrunk and checked again. A join that cannot be blended (a segment too short, joins
between a rotary-only and a linear move, whose ``s`` counts different units) stays a corner:
an exact stop.

The path parameter ``s`` is unchanged (the blend is parameterised by the original ``s``, so
``|dq/ds|`` is a little below 1 in a blend): the programmed feed at each ``s`` is still the
original path's, and the cost is a handful of array operations per join, linear in the
program.
"""

from __future__ import annotations

import numpy as np

from ..path import SEG_ARC, SEG_BLEND, SEG_RAPID, Path, poly_eval

__all__ = ["blend_path", "DEFAULT_TOL_ROT", "CORNER_CUT"]

#: rotary tolerance when neither a rotary tolerance nor a default is given: 1e-4 rad
DEFAULT_TOL_ROT = 1e-4
#: the quintic blend of two lines passes their corner at CORNER_CUT * d * |t2 - t1|
CORNER_CUT = 0.1875
_MAX_HALF = 5.0       # widest blend half-width, s units (mm or rad)
_TRANSITION = 50.0    # a join with a tangent change under 0.5 deg blends over 2 x 50 tol at most
_MIN_HALF = 1e-6      # narrower than this: the join stays a corner (an exact stop)
_MIN_SEG = 1e-6       # no segment shorter than this left between two blends, s units
_CHECK = np.linspace(0.0, 1.0, 17)[1:-1]   # where each blend is checked, fraction of 2 d
_SHRINK_ROUNDS = 8
_MARGIN = 0.97     # checked at 15 points: aim a little inside the tolerance between them


def blend_path(path: Path, tol: float | None = None, tol_rot: float | None = None, *,
               default_tol: float | None = None, default_tol_rot: float | None = None):
    """The path with its corners blended (see the module docstring).

    Parameters
    ----------
    path : Path
    tol : float, optional
        Linear tolerance, mm, for every span (overrides the program's G64 P; ``--blend-tol``).
        0 blends nothing (every corner an exact stop).
    tol_rot : float, optional
        Rotary tolerance, rad, for every span (default ``default_tol_rot``, else
        ``DEFAULT_TOL_ROT``).
    default_tol : float, optional
        Linear tolerance, mm, where the program sets none (G64 without P, or P0: LinuxCNC's
        "best possible speed", here the machine's ``[path] blend_tol``). None: segments
        without a G64 P are not blended (their corners are exact stops).
    default_tol_rot : float, optional
        Rotary tolerance, rad, when ``tol_rot`` is None (the machine's ``blend_tol_rot``).

    Returns
    -------
    (Path, list of str)
        The blended path (the input itself when nothing was blended) and warnings.
    """
    if tol_rot is None:
        tol_rot = DEFAULT_TOL_ROT if default_tol_rot is None else default_tol_rot
    tol_rot = float(tol_rot)
    m = len(path)
    warnings: list[str] = []
    if m < 2 or path.poly is not None:     # nothing to join, or blended already
        return path, warnings
    seg_tol = np.full(m, np.nan) if path.blend_tol is None else \
        np.asarray(path.blend_tol, dtype=float).copy()
    if default_tol is not None and default_tol > 0:
        seg_tol = np.where(np.isfinite(seg_tol) & (seg_tol > 0), seg_tol, float(default_tol))
    if tol is not None:
        seg_tol[:] = float(tol)
    j = np.arange(m - 1)                  # join j: the end of segment j, the start of j + 1
    jt = np.fmin(seg_tol[:-1], seg_tol[1:])
    feed_kind = path.kind != SEG_RAPID
    arc = path.kind == SEG_ARC
    cand = (~path.stop_after[:-1] & feed_kind[:-1] & feed_kind[1:]
            & (path.rotary_only[:-1] == path.rotary_only[1:])
            & np.isfinite(jt) & (jt > 0)
            & ((path.corner_deg[:-1] > 1e-6) | arc[:-1] | arc[1:]))
    j = j[cand]
    if not j.size:
        return path, warnings
    jt = jt[cand]
    c = path.s0[j + 1]
    half = np.minimum(np.minimum(0.5 * path.length[j], 0.5 * path.length[j + 1]), _MAX_HALF)
    # analytic start: two lines with the tangents at the join, cut by CORNER_CUT d |t2 - t1|
    _, t_in, k_in = path.evaluate(c, 2, segment=j)
    _, t_out, k_out = path.evaluate(c, 2, segment=j + 1)
    # a join already continuous in curvature (an arc going on as the same arc) needs nothing
    jump = np.abs(k_out - k_in).max(axis=1)
    tangent = path.corner_deg[j] <= 1e-6
    need = ~tangent | (jump > 1e-9 * np.maximum(np.abs(k_in).max(axis=1), 1e-3))
    j, jt, c, half = j[need], jt[need], c[need], half[need]
    t_in, t_out, tangent = t_in[need], t_out[need], tangent[need]
    # a change of curvature alone: a short transition (its length sets the jerk there)
    half = np.where(tangent, np.minimum(half, _TRANSITION * jt), half)
    gap_lin = np.linalg.norm(t_out[:, :3] - t_in[:, :3], axis=1)
    gap_rot = np.abs(t_out[:, 3:] - t_in[:, 3:]).max(axis=1)
    with np.errstate(divide="ignore"):
        d = np.minimum(jt / (CORNER_CUT * gap_lin), tol_rot / (CORNER_CUT * gap_rot))
    d = np.minimum(d, half)
    ok = np.zeros(j.size, dtype=bool)
    coef = np.zeros((j.size, 6, 6))
    todo = np.flatnonzero(d >= _MIN_HALF)
    for _ in range(_SHRINK_ROUNDS):
        if not todo.size:
            break
        coef[todo] = _hermite(path, j[todo], c[todo] - d[todo], c[todo] + d[todo])
        ratio = _deviation(path, j[todo], c[todo], d[todo], d[todo], coef[todo], jt[todo],
                           tol_rot)
        good = ratio <= _MARGIN
        ok[todo[good]] = True
        bad = todo[~good]
        d[bad] *= 0.9 * _MARGIN / ratio[~good]   # the cut grows at least linearly with d
        todo = bad[d[bad] >= _MIN_HALF]
    d_in, d_out = d.copy(), d.copy()
    consumed = _absorb_stubs(path, j, c, d_in, d_out, coef, ok, jt, tol_rot)
    sharp = (~ok) & (path.corner_deg[j] > 1e-6)
    if sharp.any():
        first = int(j[np.flatnonzero(sharp)[0]])
        warnings.append(f"line {path.line[first + 1]}: {int(sharp.sum())} corner(s) could "
                        f"not be blended within {float(jt[sharp][0]):g} mm / "
                        f"{np.degrees(tol_rot):g} deg "
                        f"(a segment too short, or a blend under {_MIN_HALF:g} mm wide) and are "
                        f"exact stops")
    j, c, d_in, d_out, coef = j[ok], c[ok], d_in[ok], d_out[ok], coef[ok]
    if not j.size:
        return path, warnings
    return _rebuild(path, j, c, d_in, d_out, coef, consumed), warnings


def _absorb_stubs(path: Path, j, c, d_in, d_out, coef, ok, tol, tol_rot) -> np.ndarray:
    """Segment indices left shorter than ``_MIN_SEG`` between two back-to-back blends,
    taken up by those blends (their ``d_in`` / ``d_out`` and ``coef`` updated in place).

    Blends capped at half of each neighbouring segment leave a stub of half the difference
    of two segment lengths: on a CAM polyline or a chain of arcs, nanometres or less. A
    segment that short carries nothing of the path, but its third derivative by s jumps
    against the blends' on both sides and its differences are rounding noise: the retimers'
    grids (and a minimum-time NLP) cannot be scaled around it. Each blend grows by half the
    stub (under ``_MIN_SEG / 2``), rechecked against the tolerance; one that would leave it
    keeps the stub."""
    good = np.flatnonzero(ok)
    pair = good[:-1][np.diff(j[good]) == 1]      # blend i and i + 1 around segment j[i] + 1
    if not pair.size:
        return np.zeros(0, dtype=int)
    k = j[pair] + 1
    stub = path.length[k] - d_out[pair] - d_in[pair + 1]
    small = stub < _MIN_SEG
    pair, k, stub = pair[small], k[small], np.maximum(stub[small], 0.0)
    if not pair.size:
        return np.zeros(0, dtype=int)
    saved = d_in.copy(), d_out.copy(), coef.copy()
    d_out[pair] += 0.5 * stub
    # the blend after the stub starts exactly where the one before it ends
    d_in[pair + 1] = c[pair + 1] - (c[pair] + d_out[pair])
    moved = np.unique(np.concatenate([pair, pair + 1]))
    coef[moved] = _hermite(path, j[moved], c[moved] - d_in[moved], c[moved] + d_out[moved])
    ratio = _deviation(path, j[moved], c[moved], d_in[moved], d_out[moved], coef[moved],
                       tol[moved], tol_rot)
    back = moved[ratio > 1.0]
    if back.size:  # a blend pushed outside the tolerance (none on the shipped paths): the
        # stubs around it stay, and so do those of every pair that shares a blend restored
        undo = np.zeros(pair.size, dtype=bool)
        while True:
            grow = ~undo & (np.isin(pair, back) | np.isin(pair + 1, back))
            if not grow.any():
                break
            undo |= grow
            back = np.union1d(back, np.concatenate([pair[grow], pair[grow] + 1]))
        for now, was in zip((d_in, d_out, coef), saved):
            now[back] = was[back]
        k = k[~undo]
    return k


def _hermite(path: Path, j, a, b) -> np.ndarray:
    """(n, 6, 6) coefficients [power of sigma, pose coordinate] of the quintic on
    ``sigma in [0, b - a]`` matching the path at ``s = a`` (segment j) and ``b`` (j + 1)."""
    p0, v0, a0 = path.evaluate(a, 2, segment=j)
    p1, v1, a1 = path.evaluate(b, 2, segment=j + 1)
    L = (b - a)[:, None]
    V0, V1, A0, A1 = v0 * L, v1 * L, a0 * L ** 2, a1 * L ** 2
    dp = p1 - p0
    cs = [p0, V0, A0 / 2,
          10 * dp - 6 * V0 - 4 * V1 - (3 * A0 - A1) / 2,
          -15 * dp + 8 * V0 + 7 * V1 + (3 * A0 - 2 * A1) / 2,
          6 * dp - 3 * (V0 + V1) - (A0 - A1) / 2]
    return np.stack([ck / L ** k for k, ck in enumerate(cs)], axis=1)


def _deviation(path: Path, j, c, d_in, d_out, coef, tol, tol_rot) -> np.ndarray:
    """Per blend on ``[c - d_in, c + d_out]``: the largest deviation from the original path
    at the same ``s`` over the check points, over the tolerance (linear and rotary; > 1 is
    outside)."""
    n, k = j.size, _CHECK.size
    frac = np.tile(_CHECK, n)
    rows = np.repeat(np.arange(n), k)
    sigma = frac * np.repeat(d_in + d_out, k)
    s = np.repeat(c - d_in, k) + sigma
    seg = np.where(s < np.repeat(c, k), np.repeat(j, k), np.repeat(j + 1, k))
    (orig,) = path.evaluate(s, 0, segment=seg)
    (mine,) = poly_eval(coef[rows], sigma, 0)
    diff = mine - orig
    lin = np.sqrt((diff[:, :3] ** 2).sum(axis=1)).reshape(n, k).max(axis=1)
    rot = np.abs(diff[:, 3:]).max(axis=1).reshape(n, k).max(axis=1)
    return np.maximum(lin / tol, rot / max(tol_rot, 1e-300))


def _rebuild(path: Path, j, c, d_in, d_out, coef, consumed) -> Path:
    """The path with segments trimmed around each blended join and the blends between
    (blend i over ``[c - d_in, c + d_out]``; the segments ``consumed`` by blends dropped)."""
    m = len(path)
    cut_start = np.zeros(m)
    cut_end = np.zeros(m)
    cut_end[j] = d_in
    cut_start[j + 1] = d_out
    s_a = path.s0 + cut_start
    s_b = path.s0 + path.length - cut_end
    seg = np.arange(m)
    (qa,) = path.evaluate(s_a, 0, segment=seg)
    (qb,) = path.evaluate(s_b, 0, segment=seg)
    ua = cut_start / path.length
    ub = 1.0 - cut_end / path.length
    trim = {
        "kind": path.kind, "s0": s_a, "length": s_b - s_a, "q0": qa, "q1": qb,
        "center": path.center, "r0": path.r0 + ua * (path.r1 - path.r0),
        "r1": path.r0 + ub * (path.r1 - path.r0), "theta0": path.theta0 + ua * path.sweep,
        "sweep": (ub - ua) * path.sweep, "plane": path.plane, "feed": path.feed,
        "duration": path.duration * (ub - ua), "rotary_only": path.rotary_only,
        "stop_after": path.stop_after, "dwell_after": path.dwell_after,
        "corner_deg": np.where(cut_end > 0, 0.0, path.corner_deg), "move": path.move,
        "line": path.line, "blend_tol": path.blend_tol if path.blend_tol is not None
        else np.full(m, np.nan),
    }
    b = j.size
    z = np.zeros(b)
    blend = {
        "kind": np.full(b, SEG_BLEND), "s0": c - d_in, "length": d_in + d_out,
        "q0": coef[:, 0, :], "q1": poly_eval(coef, d_in + d_out, 0)[0],
        "center": np.zeros((b, 3)),
        "r0": z, "r1": z, "theta0": z, "sweep": z, "plane": np.zeros(b),
        "feed": np.fmin(path.feed[j], path.feed[j + 1]), "duration": np.full(b, np.nan),
        "rotary_only": path.rotary_only[j], "stop_after": np.zeros(b, dtype=bool),
        "dwell_after": z, "corner_deg": z, "move": path.move[j + 1], "line": path.line[j + 1],
        "blend_tol": trim["blend_tol"][j],
    }
    # order: trimmed segment k, then the blend after it; trimmed-away segments dropped
    keep = trim["length"] > 1e-12 * np.maximum(np.abs(path.s0) + path.length, 1.0)
    keep[consumed] = False
    order_key = np.concatenate([2 * seg, 2 * j + 1])
    take = np.concatenate([keep, np.ones(b, dtype=bool)])
    idx = np.argsort(order_key, kind="stable")
    idx = idx[take[idx]]
    fields = {}
    for name in trim:
        both = np.concatenate([np.asarray(trim[name]),
                               np.asarray(blend[name], dtype=np.asarray(trim[name]).dtype)])
        fields[name] = both[idx]
    is_blend = idx >= m
    poly_index = np.where(is_blend, idx - m, -1)
    # a segment trimmed away had both ends blended: no stop, dwell or corner of its own
    return Path(**fields, dwell_before=path.dwell_before, chord_tol=path.chord_tol,
                poly=coef, poly_index=poly_index,
                original=path.original if path.original is not None else path)
