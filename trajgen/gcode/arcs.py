"""Arcs (G2 / G3) of a chunk of moves: centres, turns and LinuxCNC's checks, vectorised.

Centre format (I J K, incremental or G90.1 absolute) and radius format (R, negative for the
long way round) as LinuxCNC's ``interp_arc.cc``; its tolerances: the radius to the end may differ
from the radius to the start by 0.0028 in / 0.028 mm, or by 0.1 % up to 100 times that; R arcs
whose chord exceeds the diameter by more than 0.00005 in / 0.00127 mm are refused.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .codes import G
from .collect import ErrorCollector, Priority
from .program import AXES, CCW

__all__ = ["ArcBlock", "arc_centres"]

_PLANE_NAMES = ("XY (G17)", "XZ (G18)", "YZ (G19)")
_PLANE_OFFSETS = ("IJ", "KI", "JK")  # offset letters of the first and second in-plane axes

# Tolerances of the centre-format radius check and of R arcs (LinuxCNC's, in mm; x25.4 in inch).
_ARC_ABS_TOL_MM = 2 * 0.01 * np.sqrt(2.0)      # 0.02828 mm
_ARC_ABS_TOL_IN = 2 * 0.001 * np.sqrt(2.0)     # 0.002828 in
_ARC_REL_TOL = 0.001
_RADIUS_TOL_MM = 0.00127
_RADIUS_TOL_IN = 0.00005


@dataclass(frozen=True)
class ArcBlock:
    """The moves of one chunk and the per-line words their arcs need.

    Attributes
    ----------
    rows : ndarray of int
        Indices of the arcs among the moves.
    lines : ndarray of int
        0-based chunk line of every move.
    start, end : ndarray, shape (n, 6)
        Move end points (mm, rad).
    kind : ndarray of int8
        Move kinds (``CW`` / ``CCW`` for arcs).
    plane, arcdist, scale, inch : ndarray, per line
        Plane index (0 XY, 1 XZ, 2 YZ), arc-distance code (901 absolute centre), unit scale
        (1 or 25.4) and inch flag of every line.
    present, values : dict of str to ndarray
        Per-line presence and raw value of each word letter.
    """

    rows: np.ndarray
    lines: np.ndarray
    start: np.ndarray
    end: np.ndarray
    kind: np.ndarray
    plane: np.ndarray
    arcdist: np.ndarray
    scale: np.ndarray
    inch: np.ndarray
    present: dict
    values: dict


def arc_centres(a: ArcBlock, errors: ErrorCollector, error_at) -> tuple[np.ndarray, np.ndarray]:
    """Centres and turns of the arcs of ``a``; LinuxCNC's arc checks add to ``errors``.

    ``error_at(line0, letter, msg)`` makes the located error of a chunk line. Returns the centre
    (n, 3) and turns (n,) arrays of all the moves of the block (NaN / 0 where not an arc).
    """
    arcs, mlines, start, end, plane, arcdist = a.rows, a.lines, a.start, a.end, a.plane, a.arcdist
    scale, inch, kind, P, V = a.scale, a.inch, a.kind, a.present, a.values
    center = np.full((len(kind), 3), np.nan)
    turns = np.zeros(len(kind), dtype=np.int16)
    ln = mlines[arcs]
    pl = plane[ln]
    iu = np.choose(pl, [0, 2, 1])
    iv = np.choose(pl, [1, 0, 2])
    rows = np.arange(len(arcs))
    s = start[arcs]
    e = end[arcs]
    u0, v0 = s[rows, iu], s[rows, iv]
    u1, v1 = e[rows, iu], e[rows, iv]
    sc = scale[ln]
    off = {c: V[c][ln] * sc for c in "IJK"}
    has = {c: P[c][ln] for c in "IJK"}
    # wrong-plane offset words (e.g. K on a G17 arc)
    for p, letters_ok in enumerate(_PLANE_OFFSETS):
        for c in "IJK":
            if c in letters_ok:
                continue
            hit = np.flatnonzero((pl == p) & has[c])
            if len(hit):
                line0 = int(ln[hit[0]])
                pair = " and ".join(sorted(letters_ok))
                msg = (f"{c} word given for an arc in the {_PLANE_NAMES[p]} plane: that plane "
                       f"takes {pair} (select another plane with G17, G18 or G19)")
                errors.append((line0, Priority.ARC_FORMAT, lambda line0=line0, c=c, msg=msg:
                               error_at(line0, c, msg)))
    has_r = P["R"][ln]
    any_ijk = has["I"] | has["J"] | has["K"]
    _first_rows(errors, error_at, ln, has_r & any_ijk, Priority.ARC_FORMAT, "R",
                     "mixed R and I/J/K on one arc: use one format")
    _first_rows(errors, error_at, ln, ~has_r & ~any_ijk, Priority.ARC_FORMAT, "G",
                     "arc with neither I/J/K nor R")
    # turns
    p_arc = P["P"][ln]
    pv = V["P"][ln]
    bad_p = p_arc & ((pv < 1) | (np.abs(pv - np.rint(pv)) > 1e-9))
    _first_rows(errors, error_at, ln, bad_p, Priority.ARC_FORMAT, "P",
                     "arc P (number of turns) must be an integer of 1 or more")
    turns[arcs] = np.where(p_arc & ~bad_p, np.rint(np.nan_to_num(pv, nan=1)), 1)
    # endpoint words in the plane
    letters = np.array(AXES)
    end_u = P["X"][ln] * (iu == 0) | P["Y"][ln] * (iu == 1) | P["Z"][ln] * (iu == 2)
    end_v = P["X"][ln] * (iv == 0) | P["Y"][ln] * (iv == 1) | P["Z"][ln] * (iv == 2)
    missing = has_r & ~end_u & ~end_v
    hit = np.flatnonzero(missing)
    if len(hit):
        r0 = hit[0]
        msg = (f"arc endpoint words missing: an R arc in the {_PLANE_NAMES[pl[r0]]} plane needs "
               f"{letters[iu[r0]]} or {letters[iv[r0]]}")
        errors.append((int(ln[r0]), Priority.ARC_FORMAT, lambda: error_at(int(ln[r0]), "R", msg)))
    # absolute centre (G90.1): in-plane offsets required
    absc = arcdist[ln] == G.ARC_ABSOLUTE
    ou_letter = np.array([_PLANE_OFFSETS[p][0] for p in range(3)])[pl]
    ov_letter = np.array([_PLANE_OFFSETS[p][1] for p in range(3)])[pl]
    ou = np.select([ou_letter == c for c in "IJK"], [off[c] for c in "IJK"])
    ov = np.select([ov_letter == c for c in "IJK"], [off[c] for c in "IJK"])
    hu = np.select([ou_letter == c for c in "IJK"], [has[c] for c in "IJK"])
    hv = np.select([ov_letter == c for c in "IJK"], [has[c] for c in "IJK"])
    for miss, lett in ((absc & any_ijk & ~hu, ou_letter), (absc & any_ijk & ~hv, ov_letter)):
        hit = np.flatnonzero(miss)
        if len(hit):
            r0 = hit[0]
            msg = f"{lett[r0]} word missing in an absolute-centre (G90.1) arc"
            errors.append((int(ln[r0]), Priority.ARC_CENTRE_WORDS, lambda r0=r0, msg=msg:
                           error_at(int(ln[r0]), "G", msg)))
    ou = np.nan_to_num(ou)
    ov = np.nan_to_num(ov)
    cu = np.where(absc, ou, u0 + ou)
    cv = np.where(absc, ov, v0 + ov)
    in_mm = ~inch[ln]
    unit_name = np.where(in_mm, "mm", "in")
    div = np.where(in_mm, 1.0, 25.4)
    # R format: centre from the radius (negative R: the long way round)
    r_word = V["R"][ln] * sc
    ccw = kind[arcs] == CCW
    du, dv = u1 - u0, v1 - v0
    d = np.hypot(du, dv)
    rtol = np.where(in_mm, _RADIUS_TOL_MM, _RADIUS_TOL_IN * 25.4)
    rf = has_r & ~any_ijk
    same = rf & (d <= rtol)
    _first_rows(errors, error_at, ln, same, Priority.ARC_GEOMETRY, "R",
                     "R arc whose end point equals its start: use I/J/K for a full circle")
    half = np.abs(np.nan_to_num(r_word))
    short = rf & ~same & (half < d / 2 - rtol)
    hit = np.flatnonzero(short)
    if len(hit):
        r0 = hit[0]
        msg = (f"arc radius too small to reach the end point: R {abs(r_word[r0]) / div[r0]:.4f} "
               f"{unit_name[r0]}, half the chord {d[r0] / 2 / div[r0]:.4f} {unit_name[r0]}")
        errors.append((int(ln[r0]), Priority.ARC_GEOMETRY, lambda: error_at(int(ln[r0]), "R", msg)))
    with np.errstate(invalid="ignore", divide="ignore"):
        h = np.sqrt(np.maximum(half ** 2 - (d / 2) ** 2, 0.0))
        nu, nv = -dv / d, du / d  # left normal of the chord
    side = np.where(ccw, 1.0, -1.0) * np.where(np.nan_to_num(r_word) < 0, -1.0, 1.0)
    rcu = (u0 + u1) / 2 + side * h * nu
    rcv = (v0 + v1) / 2 + side * h * nv
    cu = np.where(rf, rcu, cu)
    cv = np.where(rf, rcv, cv)
    # centre format: radius check (LinuxCNC's tolerance)
    r1 = np.hypot(u0 - cu, v0 - cv)
    r2 = np.hypot(u1 - cu, v1 - cv)
    cf = any_ijk & ~has_r
    zero = cf & ((r1 < rtol) | (r2 < rtol))
    hit = np.flatnonzero(zero)
    if len(hit):
        r0 = hit[0]
        msg = (f"zero-radius arc: start radius {r1[r0] / div[r0]:.4f} {unit_name[r0]}, "
               f"end radius {r2[r0] / div[r0]:.4f} {unit_name[r0]}")
        errors.append((int(ln[r0]), Priority.ARC_GEOMETRY, lambda: error_at(int(ln[r0]), "G", msg)))
    abs_err = np.abs(r1 - r2)
    rel_err = abs_err / np.maximum(np.maximum(r1, r2), 1e-300)
    atol = np.where(in_mm, _ARC_ABS_TOL_MM, _ARC_ABS_TOL_IN * 25.4)
    mismatch = cf & ~zero & ((abs_err > 100 * atol) | ((abs_err > atol) &
                                                       (rel_err > _ARC_REL_TOL)))
    hit = np.flatnonzero(mismatch)
    if len(hit):
        r0 = hit[0]
        f = div[r0]
        un = unit_name[r0]
        msg = (f"arc radius mismatch: radius to the start {r1[r0] / f:.4f} {un}, to the end "
               f"{r2[r0] / f:.4f} {un} (difference {abs_err[r0] / f:.5g} {un}, "
               f"{100 * rel_err[r0]:.4g} %; allowed {atol[r0] / f:.5g} {un} or "
               f"{100 * _ARC_REL_TOL:g} %)")
        errors.append((int(ln[r0]), Priority.ARC_GEOMETRY, lambda: error_at(int(ln[r0]), "G", msg)))
    c3 = s[:, :3].copy()
    c3[rows, iu] = cu
    c3[rows, iv] = cv
    center[arcs] = c3
    return center, turns


def _first_rows(errors, error_at, ln, mask, order, letter, msg):
    hit = np.flatnonzero(mask)
    if len(hit):
        line0 = int(ln[hit[0]])
        errors.append((line0, order, lambda: error_at(line0, letter, msg)))
