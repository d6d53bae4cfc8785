"""Tracking and contour error of the tool centre point, in the task space (mm).

- :func:`tracking_error`: the actual point against the reference point of the same instant.
- :func:`wen_contour_error`: Wen et al.'s estimate (eqs. 30-33). The nearest reference point
  ``B_i`` to the actual point ``B_r`` lies within the sphere of radius ``|B_r - B_s|`` around
  it (``B_s`` the reference of the same instant), so the reference points are searched from
  ``B_s`` both ways until they leave that sphere; then the foot point on the line through
  ``B_i`` along the path tangent ``t`` there: ``B_c = B_i + ((B_r - B_i) . t) t``, the error
  vector ``eps = B_r - B_c``.
- :func:`exact_contour_error`: the distance to the reference path itself, given as a polyline
  dense enough that its chords stay within a tolerance of the geometry (arcs included; the
  caller samples it): a KD-tree over the polyline's vertices finds the candidates and each
  actual point is projected onto the segments next to them.

All vectorised over samples: the bounded search steps every sample one reference point at a
time, so the loop is over the search radius in points, not over the samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ContourError", "PathDistance", "tracking_error", "wen_contour_error",
           "exact_contour_error"]


@dataclass
class ContourError:
    """Contour error of every sample: the vector (n, 3) from the path to the actual point,
    its size (n,), and the index of the nearest reference point or polyline segment."""

    vector: np.ndarray
    size: np.ndarray
    nearest: np.ndarray


def tracking_error(actual: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """``|B_r - B_s|`` (n,): the actual points against the reference of the same instant."""
    return np.linalg.norm(np.asarray(actual, float) - np.asarray(reference, float), axis=1)


def _distinct(points: np.ndarray, tol: float = 1e-12):
    """The reference points without consecutive repeats (a dwell, a stop, a pure rotation of
    a five-axis tool) and, for every original row, the index of its distinct point."""
    step = np.linalg.norm(np.diff(points, axis=0), axis=1)
    keep = np.concatenate(([True], step > tol))
    return points[keep], np.cumsum(keep) - 1


def wen_contour_error(actual: np.ndarray, reference: np.ndarray,
                      max_steps: int = 100_000) -> ContourError:
    """Wen's bounded search and linear estimate (see the module docstring).

    Parameters
    ----------
    actual, reference : (n, 3) arrays, mm
        Actual tool points and the reference points of the same instants.
    max_steps : int
        Bound on the search in reference points each way.
    """
    br = np.asarray(actual, float)
    ref, index = _distinct(np.asarray(reference, float))
    m = ref.shape[0]
    k = index
    d2 = np.sum((ref[k] - br) ** 2, axis=1)          # the sphere: radius |B_r - B_s|
    radius2 = d2.copy()
    best = k.copy()
    best2 = d2.copy()
    for way in (1, -1):
        active = np.ones(br.shape[0], dtype=bool)
        for step in range(1, min(max_steps, m) + 1):
            if not active.any():
                break
            rows = np.flatnonzero(active)
            i = k[rows] + way * step
            inside = (i >= 0) & (i < m)
            rows, i = rows[inside], i[inside]
            dist2 = np.sum((ref[i] - br[rows]) ** 2, axis=1)
            closer = dist2 < best2[rows]
            best[rows[closer]] = i[closer]
            best2[rows[closer]] = dist2[closer]
            still = np.zeros(br.shape[0], dtype=bool)
            still[rows[dist2 <= radius2[rows]]] = True
            active = still
    # the tangent at B_i from its neighbours (one-sided at the ends)
    lo = np.maximum(best - 1, 0)
    hi = np.minimum(best + 1, m - 1)
    tangent = ref[hi] - ref[lo]
    norm = np.linalg.norm(tangent, axis=1, keepdims=True)
    tangent = np.divide(tangent, norm, out=np.zeros_like(tangent), where=norm > 0)
    rel = br - ref[best]
    foot = ref[best] + np.sum(rel * tangent, axis=1, keepdims=True) * tangent
    vector = br - foot
    return ContourError(vector, np.linalg.norm(vector, axis=1), best)


class PathDistance:
    """The distance of points to one polyline (m, 3) of the reference path, mm: its KD-tree
    (scipy's cKDTree over the vertices) is built once, for callers that measure many batches
    of points against the same path (the ``optimal`` pre-warp judges every window by it).

    The ``candidates`` nearest vertices and the segments on both sides of each are tried; the
    projection onto each segment is clipped to it. Exact for the polyline; the caller makes
    the polyline follow the geometry within its tolerance.
    """

    def __init__(self, polyline: np.ndarray, candidates: int = 8):
        from scipy.spatial import cKDTree

        self.line, _ = _distinct(np.asarray(polyline, float))
        self.candidates = min(candidates, self.line.shape[0])
        self.tree = cKDTree(self.line) if self.line.shape[0] > 1 else None

    def __call__(self, actual: np.ndarray) -> ContourError:
        pts = np.asarray(actual, float)
        line = self.line
        if self.tree is None:
            vector = pts - line[0]
            return ContourError(vector, np.linalg.norm(vector, axis=1),
                                np.zeros(pts.shape[0], dtype=int))
        kq = self.candidates
        _, near = self.tree.query(pts, k=kq)
        near = near.reshape(pts.shape[0], kq)
        seg = np.concatenate([near - 1, near], axis=1)        # segments j: line[j] -> line[j+1]
        seg = np.clip(seg, 0, line.shape[0] - 2)
        a = line[seg]                                          # (n, 2k, 3)
        d = line[seg + 1] - a
        dd = np.sum(d * d, axis=2)
        u = np.clip(np.sum((pts[:, None, :] - a) * d, axis=2) / np.where(dd > 0, dd, 1.0), 0, 1)
        foot = a + u[..., None] * d
        dist2 = np.sum((pts[:, None, :] - foot) ** 2, axis=2)
        pick = np.argmin(dist2, axis=1)
        rows = np.arange(pts.shape[0])
        vector = pts - foot[rows, pick]
        return ContourError(vector, np.sqrt(dist2[rows, pick]), seg[rows, pick])


def exact_contour_error(actual: np.ndarray, polyline: np.ndarray, candidates: int = 8
                        ) -> ContourError:
    """The distance of every actual point to a polyline (m, 3) of the reference path: one
    batch through :class:`PathDistance` (see there)."""
    return PathDistance(polyline, candidates)(actual)
