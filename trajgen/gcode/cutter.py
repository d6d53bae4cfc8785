"""Plane geometry of cutter radius compensation (G41 / G42), as LinuxCNC 2.9 does it.

A programmed segment (line or arc, XY plane) is offset by the tool radius to the side of the
tool: ``side`` +1 left of the direction of travel (G41), -1 right (G42). Where two offset
segments meet, LinuxCNC's rules (``interp_convert.cc``, checked against ``rs274``):

- the entry move (the first after G41 / G42) goes straight to the programmed end point offset
  perpendicular to the entry move;
- a convex corner (the tool on the outside) gets an arc of the tool radius about the programmed
  corner;
- at a concave corner (the tool on the inside) both offset segments end at their intersection;
- the exit move (the first after G40) goes straight from the offset point to the programmed end.
"""

from __future__ import annotations

import math

__all__ = ["Segment", "offset", "corner"]

_EPS = 1e-9


class Segment:
    """A programmed segment and its offset: points are (x, y) tuples, mm.

    ``centre`` and ``ccw`` describe an arc (None for a line); ``q0`` / ``q1`` are the offset
    start and end, ``radius`` the offset arc radius.
    """

    def __init__(self, p0, p1, centre=None, ccw=False):
        self.p0, self.p1, self.centre, self.ccw = tuple(p0), tuple(p1), centre, ccw
        self.q0 = self.q1 = None
        self.radius = 0.0

    def tangent(self, at_end: bool):
        """Unit direction of travel at the start or the end."""
        if self.centre is None:
            dx, dy = self.p1[0] - self.p0[0], self.p1[1] - self.p0[1]
        else:
            p = self.p1 if at_end else self.p0
            ux, uy = p[0] - self.centre[0], p[1] - self.centre[1]
            dx, dy = (-uy, ux) if self.ccw else (uy, -ux)
        n = math.hypot(dx, dy)
        return (dx / n, dy / n) if n > 0 else (0.0, 0.0)


def offset(seg: Segment, side: int, r: float) -> str | None:
    """Fill ``seg.q0``, ``seg.q1`` (and the arc radius); an error message if the tool cannot."""
    if seg.centre is None:
        tx, ty = seg.tangent(False)
        nx, ny = -ty * side * r, tx * side * r
        seg.q0 = (seg.p0[0] + nx, seg.p0[1] + ny)
        seg.q1 = (seg.p1[0] + nx, seg.p1[1] + ny)
        return None
    cx, cy = seg.centre
    big = math.hypot(seg.p0[0] - cx, seg.p0[1] - cy)
    # the left of a CCW arc is towards its centre
    inward = side if seg.ccw else -side
    seg.radius = big - inward * r
    if seg.radius <= _EPS:
        return "Tool radius not less than arc radius with comp"

    def at(p):
        ux, uy = p[0] - cx, p[1] - cy
        n = math.hypot(ux, uy)
        return cx + ux / n * seg.radius, cy + uy / n * seg.radius
    seg.q0, seg.q1 = at(seg.p0), at(seg.p1)
    return None


def corner(prev: Segment, nxt: Segment, side: int):
    """How the offset ``prev`` meets the offset ``nxt`` at their programmed common point.

    Returns ``("none", None)`` when they meet already, ``("arc", ccw)`` for a convex corner (an
    arc of the tool radius about the corner, direction ``ccw``), ``("cut", point)`` for a concave
    corner (both end at ``point``), or ``("error", message)``.
    """
    if math.dist(prev.q1, nxt.q0) <= 1e-9:
        return "none", None
    t1, t2 = prev.tangent(True), nxt.tangent(False)
    cross = t1[0] * t2[1] - t1[1] * t2[0]
    dot = t1[0] * t2[0] + t1[1] * t2[1]
    if side * cross < 0 or (abs(cross) < 1e-12 and dot < 0):
        return "arc", side < 0
    point = _intersection(prev, nxt, nxt.p0)
    if point is None:
        return "error", "Straight feed in concave corner cannot be reached by the tool without " \
                        "gouging"
    return "cut", point


def _circle(seg):
    return seg.centre, seg.radius


def _intersection(a: Segment, b: Segment, near):
    """The intersection of the offset curves of ``a`` and ``b`` nearest ``near``."""
    if a.centre is None and b.centre is None:
        (x1, y1), (x2, y2) = a.q0, a.q1
        (x3, y3), (x4, y4) = b.q0, b.q1
        den = (x1 - x2) * (y3 - y4) - (y1 - y2) * (x3 - x4)
        if abs(den) < 1e-15:
            return None
        t = ((x1 - x3) * (y3 - y4) - (y1 - y3) * (x3 - x4)) / den
        return x1 + t * (x2 - x1), y1 + t * (y2 - y1)
    if a.centre is not None and b.centre is not None:
        pts = _circle_circle(_circle(a), _circle(b))
    else:
        line, arc = (a, b) if a.centre is None else (b, a)
        pts = _line_circle(line.q0, line.q1, _circle(arc))
    if not pts:
        return None
    return min(pts, key=lambda p: math.dist(p, near))


def _line_circle(p, q, circle):
    (cx, cy), r = circle
    dx, dy = q[0] - p[0], q[1] - p[1]
    fx, fy = p[0] - cx, p[1] - cy
    a = dx * dx + dy * dy
    b = 2 * (fx * dx + fy * dy)
    c = fx * fx + fy * fy - r * r
    disc = b * b - 4 * a * c
    if a == 0 or disc < 0:
        return []
    s = math.sqrt(disc)
    return [(p[0] + t * dx, p[1] + t * dy) for t in ((-b - s) / (2 * a), (-b + s) / (2 * a))]


def _circle_circle(c1, c2):
    (x1, y1), r1 = c1
    (x2, y2), r2 = c2
    d = math.hypot(x2 - x1, y2 - y1)
    if d == 0 or d > r1 + r2 or d < abs(r1 - r2):
        return []
    a = (r1 * r1 - r2 * r2 + d * d) / (2 * d)
    h = math.sqrt(max(r1 * r1 - a * a, 0.0))
    mx, my = x1 + a * (x2 - x1) / d, y1 + a * (y2 - y1) / d
    return [(mx + h * (y2 - y1) / d, my - h * (x2 - x1) / d),
            (mx - h * (y2 - y1) / d, my + h * (x2 - x1) / d)]
