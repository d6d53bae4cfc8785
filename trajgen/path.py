"""Geometry: a :class:`~trajgen.gcode.Program` as a path q(s) with analytic derivatives.

The path parameter ``s`` is the tool-tip travel in the program (workpiece) frame, in mm, along
moves where X, Y or Z change; along moves where only rotary axes turn it is the rotary travel in
rad (the norm of the A, B, C increments). ``s`` is continuous and strictly increasing over the
whole program; zero-length moves are dropped, and dwells are attached to the end of the move
before them.

A :class:`Path` holds the segments (analytic: lines and arcs, helical arcs included; smoothed
corners, SEG_BLEND, are quintic polynomials in s made by :mod:`trajgen.retime.blend`) and a sample grid
over them: segment ends for lines, and arc points within
the chord tolerance (0.5 um by default). ``Path.evaluate(s)`` gives the pose and its first three
derivatives by ``s`` anywhere, so a time law can be sampled at any servo period without leaving
the programmed geometry.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .gcode import CCW, CW, DWELL, FEED_PER_MINUTE, PLANE_AXES, RAPID, Program

__all__ = ["Path", "build_path", "poly_eval", "SEG_RAPID", "SEG_LINE", "SEG_ARC", "SEG_BLEND"]

SEG_RAPID, SEG_LINE, SEG_ARC, SEG_BLEND = 0, 1, 2, 3
#: corners sharper than this (deg between the tangents) count as direction reversals
REVERSAL_DEG = 170.0


@dataclass(frozen=True, eq=False)
class Path:
    """Segments of a program along ``s``, and a sample grid over them.

    Segment arrays (length m)
    -------------------------
    kind : SEG_RAPID, SEG_LINE, SEG_ARC (SEG_BLEND once corners are blended)
    s0, length : start and length in s units (mm, or rad for rotary-only segments)
    q0, q1 : (m, 6) pose at the start and end, X Y Z mm and A B C rad
    center, r0, r1, theta0, sweep, plane : arc data (centre in XYZ, radius at the start and end,
        start angle and signed sweep in rad, plane index as in ``PLANE_AXES``)
    feed : path-speed limit in s units per second (NaN for rapids)
    duration : programmed duration for G93 moves (NaN otherwise), s
    rotary_only : s counts rad on this segment
    stop_after : an exact stop at the end of the segment (G61, dwell, reversal, rapid edge, end)
    dwell_after : dwell time at the end of the segment, s
    corner_deg : angle between this segment's end tangent and the next one's start tangent
    move, line : program row and source line of each segment
    blend_tol : G64 P of each segment, mm (NaN where none)

    Sample arrays (length n)
    ------------------------
    s, pose (n, 6), d1, d2 (n, 6): samples and their first two derivatives by s
    segment : index of the segment each sample belongs to (its start for a boundary sample)
    exact_stop : the sample is at an exact stop
    """

    kind: np.ndarray
    s0: np.ndarray
    length: np.ndarray
    q0: np.ndarray
    q1: np.ndarray
    center: np.ndarray
    r0: np.ndarray
    r1: np.ndarray
    theta0: np.ndarray
    sweep: np.ndarray
    plane: np.ndarray
    feed: np.ndarray
    duration: np.ndarray
    rotary_only: np.ndarray
    stop_after: np.ndarray
    dwell_after: np.ndarray
    corner_deg: np.ndarray
    move: np.ndarray
    line: np.ndarray
    blend_tol: np.ndarray | None = None
    dwell_before: float = 0.0
    chord_tol: float = 0.5e-3
    poly: np.ndarray | None = None  # (P, 6, 6) quintics of the SEG_BLEND segments: [power of
    #                                 s - s0, pose coordinate]
    poly_index: np.ndarray | None = None  # (m,) row of poly, -1 for other kinds
    original: "Path | None" = None  # the path before blending (same s)
    samples: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.kind.shape[0])

    @property
    def total_length(self) -> float:
        """End of the path in s units."""
        return float(self.s0[-1] + self.length[-1]) if len(self) else 0.0

    @property
    def s(self) -> np.ndarray:
        return self._samples()["s"]

    @property
    def pose(self) -> np.ndarray:
        return self._samples()["pose"]

    @property
    def d1(self) -> np.ndarray:
        return self._samples()["d1"]

    @property
    def d2(self) -> np.ndarray:
        return self._samples()["d2"]

    @property
    def segment(self) -> np.ndarray:
        return self._samples()["segment"]

    @property
    def exact_stop(self) -> np.ndarray:
        return self._samples()["exact_stop"]

    def _samples(self) -> dict:
        if not self.samples:
            self.samples.update(_sample_grid(self))
        return self.samples

    def segment_of(self, s: np.ndarray) -> np.ndarray:
        """Index of the segment that contains each ``s`` (the later one at a boundary)."""
        idx = np.searchsorted(self.s0, s, side="right") - 1
        return np.clip(idx, 0, max(len(self) - 1, 0))

    def evaluate(self, s, order: int = 2, segment: np.ndarray | None = None):
        """Pose and derivatives by ``s`` at the path parameters ``s``.

        Parameters
        ----------
        s : array_like, shape (n,)
            Path parameters (clipped to the path).
        order : int
            Highest derivative returned (0 to 3).
        segment : ndarray of int, optional
            Segment of each ``s`` (default: found by search; pass it to choose the segment
            before a boundary instead of the one after).

        Returns
        -------
        list of ndarray
            ``[q, dq/ds, d2q/ds2, ...]``, each of shape (n, 6), in mm and rad per s unit^k.
        """
        s = np.atleast_1d(np.asarray(s, dtype=float))
        k = self.segment_of(s) if segment is None else np.asarray(segment)
        length = self.length[k]
        u = np.clip((s - self.s0[k]) / length, 0.0, 1.0)
        q0 = self.q0[k]
        dq = self.q1[k] - q0
        out = [q0 + u[:, None] * dq, dq / length[:, None]]
        out += [np.zeros_like(q0) for _ in range(max(order - 1, 0))]
        arcs = np.flatnonzero(self.kind[k] == SEG_ARC)
        if arcs.size:
            self._arc_terms(out, arcs, k[arcs], u[arcs], order)
        blends = np.flatnonzero(self.kind[k] == SEG_BLEND)
        if blends.size:
            s_in = self.s0[k] + u * length
            self._blend_terms(out, blends, k[blends], s_in[blends], order)
        return out[:order + 1]

    def _arc_terms(self, out, rows, k, u, order):
        plane = self.plane[k]
        axes = np.asarray(PLANE_AXES)[plane]
        iu, iv = axes[:, 0], axes[:, 1]
        sweep = self.sweep[k]
        theta = self.theta0[k] + u * sweep
        r = self.r0[k] + u * (self.r1[k] - self.r0[k])
        dr = self.r1[k] - self.r0[k]
        c, s_ = np.cos(theta), np.sin(theta)
        inv = 1.0 / self.length[k]
        cu = self.center[k, iu]
        cv = self.center[k, iv]
        w = sweep
        # derivatives by u of p_u = cu + r cos(theta), p_v = cv + r sin(theta)
        terms_u = [cu + r * c, dr * c - r * w * s_, -2 * dr * w * s_ - r * w * w * c,
                   -3 * dr * w * w * c + r * w ** 3 * s_]
        terms_v = [cv + r * s_, dr * s_ + r * w * c, 2 * dr * w * c - r * w * w * s_,
                   -3 * dr * w * w * s_ - r * w ** 3 * c]
        for d in range(order + 1):
            scale = inv ** d
            out[d][rows, iu] = terms_u[d] * scale
            out[d][rows, iv] = terms_v[d] * scale

    def _blend_terms(self, out, rows, k, s, order):
        terms = poly_eval(self.poly[self.poly_index[k]], s - self.s0[k], order)
        for d in range(order + 1):
            out[d][rows] = terms[d]

    def feed_at(self, s: np.ndarray, segment: np.ndarray | None = None) -> np.ndarray:
        """Programmed path-speed limit at ``s`` (s units/s; NaN on rapids)."""
        seg = self.segment_of(s) if segment is None else segment
        if self.original is None:
            return self.feed[seg]
        feed = self.feed[seg].copy()
        blended = self.kind[seg] == SEG_BLEND
        if blended.any():
            feed[blended] = self.original.feed_at(s[blended])
        return feed


def poly_eval(coef: np.ndarray, sigma: np.ndarray, order: int) -> list[np.ndarray]:
    """Values and the first ``order`` derivatives of the quintics ``coef`` (n, 6 powers, c)
    at ``sigma`` (n,), each (n, c)."""
    out = []
    for nu in range(order + 1):
        acc = np.zeros((sigma.size, coef.shape[2]))
        for p in range(coef.shape[1] - 1, nu - 1, -1):     # Horner on the nu-th derivative
            f = float(np.prod(np.arange(p - nu + 1, p + 1))) if nu else 1.0
            acc = acc * sigma[:, None] + f * coef[:, p, :]
        out.append(acc)
    return out


def _tangents(path_kind, q0, q1, length, center, r0, r1, theta0, sweep, plane):
    """Unit tangents (by s, normalised in the 6-D pose space) at the start and end of segments."""
    m = len(path_kind)
    d_start = (q1 - q0) / np.maximum(length, 1e-300)[:, None]
    d_end = d_start.copy()
    arcs = np.flatnonzero(path_kind == SEG_ARC)
    if arcs.size:
        axes = np.asarray(PLANE_AXES)[plane[arcs]]
        for which, uu in ((d_start, 0.0), (d_end, 1.0)):
            th = theta0[arcs] + uu * sweep[arcs]
            r = r0[arcs] + uu * (r1[arcs] - r0[arcs])
            dr = r1[arcs] - r0[arcs]
            w = sweep[arcs]
            inv = 1.0 / length[arcs]
            which[arcs, axes[:, 0]] = (dr * np.cos(th) - r * w * np.sin(th)) * inv
            which[arcs, axes[:, 1]] = (dr * np.sin(th) + r * w * np.cos(th)) * inv
    norm = lambda v: v / np.maximum(np.linalg.norm(v, axis=1), 1e-300)[:, None]  # noqa: E731
    return norm(d_start), norm(d_end)


def build_path(program: Program, chord_tol: float = 0.5e-3) -> Path:
    """The :class:`Path` of a program.

    Parameters
    ----------
    program : Program
        Parsed program (internal units).
    chord_tol : float
        Largest distance between an arc and the chords of its sample grid, mm (default 0.5 um).

    Returns
    -------
    Path
    """
    kind_p = program.kind
    start, end = program.start, program.end
    n = len(program)
    is_arc = (kind_p == CW) | (kind_p == CCW)
    plane = program.plane.astype(np.int64)
    axes = np.asarray(PLANE_AXES)[plane] if n else np.zeros((0, 3), dtype=np.int64)
    rows = np.arange(n)
    iu, iv, inorm = axes[:, 0], axes[:, 1], axes[:, 2]
    cen = program.center
    with np.errstate(invalid="ignore"):
        r0 = np.where(is_arc, np.hypot(start[rows, iu] - cen[rows, iu],
                                       start[rows, iv] - cen[rows, iv]), 0.0)
        r1 = np.where(is_arc, np.hypot(end[rows, iu] - cen[rows, iu],
                                       end[rows, iv] - cen[rows, iv]), 0.0)
        th0 = np.where(is_arc, np.arctan2(start[rows, iv] - cen[rows, iv],
                                          start[rows, iu] - cen[rows, iu]), 0.0)
        th1 = np.where(is_arc, np.arctan2(end[rows, iv] - cen[rows, iv],
                                          end[rows, iu] - cen[rows, iu]), 0.0)
    two_pi = 2 * np.pi
    ccw_sweep = np.mod(th1 - th0, two_pi)
    cw_sweep = -np.mod(th0 - th1, two_pi)
    sweep = np.where(kind_p == CCW, ccw_sweep, cw_sweep)
    full = is_arc & (np.abs(sweep) < 1e-12)
    sweep = np.where(full, np.where(kind_p == CCW, two_pi, -two_pi), sweep)
    turns = np.maximum(program.turns.astype(float), 1.0)
    sweep = np.where(is_arc, sweep + np.sign(sweep) * two_pi * (turns - 1), 0.0)

    delta = end - start
    lin_len = np.linalg.norm(delta[:, :3], axis=1)
    rot_len = np.linalg.norm(delta[:, 3:], axis=1)
    normal_delta = delta[rows, inorm]
    arc_len = np.hypot(0.5 * (r0 + r1) * np.abs(sweep), normal_delta)
    length = np.where(is_arc, arc_len, np.where(lin_len > 0, lin_len, rot_len))
    rotary_only = ~is_arc & (lin_len == 0) & (rot_len > 0)
    keep = (kind_p != DWELL) & (length > 0)

    # dwells and stops attach to the last kept segment before them
    kept = np.flatnonzero(keep)
    owner = np.searchsorted(kept, rows, side="right") - 1  # kept segment at or before each row
    dwell_rows = np.flatnonzero(kind_p == DWELL)
    dwell_after = np.zeros(len(kept))
    stop_after = np.zeros(len(kept), dtype=bool)
    dwell_before = 0.0
    if dwell_rows.size:
        own = owner[dwell_rows]
        dur = np.nan_to_num(program.duration[dwell_rows])
        dwell_before = float(dur[own < 0].sum())
        np.add.at(dwell_after, own[own >= 0], dur[own >= 0])
        stop_after[own[own >= 0]] = True
    stop_after |= program.exact_stop[kept]

    k = kept
    kind = np.where(is_arc[k], SEG_ARC, np.where(kind_p[k] == RAPID, SEG_RAPID, SEG_LINE))
    length_k = length[k]
    s0 = np.concatenate(([0.0], np.cumsum(length_k)[:-1])) if k.size else np.zeros(0)
    feed = program.feed[k].copy()
    duration = np.where(program.feed_mode[k] == FEED_PER_MINUTE, np.nan, program.duration[k])
    feed = np.where(np.isfinite(duration), length_k / np.where(np.isfinite(duration), duration, 1),
                    feed)
    feed = np.where(kind == SEG_RAPID, np.nan, feed)
    q0, q1 = start[k], end[k]
    # corners: angle between a segment's end tangent and the next segment's start tangent
    t_start, t_end = _tangents(kind, q0, q1, length_k, cen[k], r0[k], r1[k], th0[k],
                               sweep[k], plane[k])
    corner = np.zeros(len(k))
    if len(k) > 1:
        cosang = np.clip(np.einsum("ij,ij->i", t_end[:-1], t_start[1:]), -1.0, 1.0)
        corner[:-1] = np.degrees(np.arccos(cosang))
    if len(k):
        stop_after[-1] = True                              # program end
        stop_after[:-1] |= corner[:-1] >= REVERSAL_DEG     # direction reversals
        stop_after[:-1] |= (kind[:-1] == SEG_RAPID) != (kind[1:] == SEG_RAPID)
        stop_after[:-1] |= kind[:-1] == SEG_RAPID          # rapids end at rest
    return Path(
        kind=kind.astype(np.int8), s0=s0, length=length_k, q0=q0, q1=q1,
        center=np.nan_to_num(cen[k]), r0=r0[k], r1=r1[k], theta0=th0[k], sweep=sweep[k],
        plane=plane[k].astype(np.int8), feed=feed, duration=duration,
        rotary_only=rotary_only[k], stop_after=stop_after, dwell_after=dwell_after,
        corner_deg=corner, move=k.astype(np.int32), line=program.line[k].astype(np.int32),
        blend_tol=program.blend_tol[k].astype(float), dwell_before=dwell_before,
        chord_tol=chord_tol,
    )


def _sample_grid(path: Path) -> dict:
    """Segment ends plus arc points within the chord tolerance; no sample repeated."""
    m = len(path)
    if m == 0:
        z = np.zeros((0, 6))
        return dict(s=np.zeros(0), pose=z, d1=z, d2=z, segment=np.zeros(0, np.int64),
                    exact_stop=np.zeros(0, bool))
    rmax = np.maximum(path.r0, path.r1)
    tol = path.chord_tol
    with np.errstate(divide="ignore", invalid="ignore"):
        step = np.where(rmax > tol, 2 * np.arccos(np.clip(1 - tol / rmax, -1, 1)), np.pi / 2)
    pieces = np.where(path.kind == SEG_ARC,
                      np.maximum(1, np.ceil(np.abs(path.sweep) / step)), 1).astype(np.int64)
    pieces = np.where(path.kind == SEG_BLEND,
                      np.maximum(1, np.ceil(path.length / 0.05)).astype(np.int64), pieces)
    seg = np.repeat(np.arange(m), pieces)
    first = np.concatenate(([0], np.cumsum(pieces)[:-1]))
    j = np.arange(seg.size) - first[seg]
    u = j / pieces[seg]
    s = path.s0[seg] + u * path.length[seg]
    s = np.append(s, path.total_length)
    seg = np.append(seg, m - 1)
    q, d1, d2 = path.evaluate(s, 2, segment=seg)
    stop = np.zeros(s.size, dtype=bool)
    boundary = first[1:]  # sample index where each segment after the first starts
    stop[boundary] = path.stop_after[:-1]
    stop[-1] = True
    stop[0] = True
    return dict(s=s, pose=q, d1=d1, d2=d2, segment=seg, exact_stop=stop)
