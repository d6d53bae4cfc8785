"""Limbs of parallel machines and the vectorised Newton forward kinematics they share.

Two limb types, between a base joint ``a`` (base frame) and the platform (tool frame, pose
``p``, ``R``):

- ``ups``: platform joint ``b`` (tool frame), ``l = |p + R b - a|``;
- ``ring``: the platform joint slides on a ring of radius ``r`` at height ``h`` on the tool
  axis, so torsion does not change the length: with ``e = R^T (a - p)``,
  ``l = sqrt((e_z - h)^2 + (sqrt(e_x^2 + e_y^2) - r)^2)``.

Derivatives are taken for a left rotation perturbation ``R -> exp([dw]x) R``:
``dl = u . dp + w . dw`` per limb, with for ``ups``: ``u`` the unit limb vector and
``w = (R b) x u``; for ``ring``: ``u = -R g / l`` and ``w = (R g / l) x (a - p)``, ``g`` the
vector whose norm is the length.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Annotated, Literal, Union

import numpy as np
from pydantic import Discriminator, Field, Tag

from .base import Kinematics, KinematicsConfigError, as_poses
from .errors import KinematicsError
from .fields import KinematicsTable, Number, Positive, Range, SubTable, Vec3

__all__ = ["LimbSet", "LimbMachine", "newton", "base_plane", "BLOCK", "STRIDE", "UpsLimb",
           "RingLimb", "Limb", "Workspace", "LimbMachineConfig", "limb_set", "COND_MAX"]

#: largest condition number of the limb Jacobian before a pose counts as singular (default)
COND_MAX = 1e8


# ------------------------------------------------------------------ the typed tables
class UpsLimb(SubTable):
    """``[[kinematics.limbs]]`` of kind ``ups``: a fixed platform joint."""

    kind: Literal["ups"] = Field("ups", description='"ups" (the default) or "ring"')
    base: Vec3 = Field(description="base joint, base frame, mm")
    platform: Vec3 = Field(description="platform joint, tool frame, mm")
    stroke: Range | None = Field(None, description="[min, max] limb length, mm (default: "
                                                   "any positive length)")


class RingLimb(SubTable):
    """``[[kinematics.limbs]]`` of kind ``ring``: the platform joint slides on a ring about the
    tool axis."""

    kind: Literal["ring"] = "ring"
    base: Vec3 = Field(description="base joint, base frame, mm")
    radius: Positive = Field(description="ring radius, mm")
    height: Number = Field(description="ring height on the tool axis from the TCP, mm")
    stroke: Range | None = Field(None, description="[min, max] limb length, mm (default: "
                                                   "any positive length)")


def _limb_kind(value):
    kind = value.get("kind", "ups") if isinstance(value, dict) else getattr(value, "kind", None)
    return kind if isinstance(kind, str) or kind is None else repr(kind)


#: one limb, discriminated by ``kind`` (``ups`` when not given)
Limb = Annotated[Union[Annotated[UpsLimb, Tag("ups")], Annotated[RingLimb, Tag("ring")]],
                 Discriminator(_limb_kind)]


class Workspace(SubTable):
    """``[kinematics.workspace]``: bounds that poses must stay within."""

    x: Range | None = Field(None, description="[min, max] of the TCP's x, mm")
    y: Range | None = Field(None, description="[min, max] of the TCP's y, mm")
    z: Range | None = Field(None, description="[min, max] of the TCP's z, mm")
    tilt_max: Positive | None = Field(None, description="largest tilt of the tool axis, deg")
    a_max: Positive | None = Field(None, description="largest |a| (hexapod), deg")
    b_max: Positive | None = Field(None, description="largest |b| (hexapod), deg")
    c_max: Positive | None = Field(None, description="largest |c| (hexapod), deg")

    def internal(self) -> dict:
        """The bounds given, in internal units: ranges mm, angles rad."""
        out = {}
        for key in ("x", "y", "z"):
            if getattr(self, key) is not None:
                out[key] = tuple(np.asarray(getattr(self, key), dtype=float))
        for key in ("tilt_max", "a_max", "b_max", "c_max"):
            if getattr(self, key) is not None:
                out[key] = np.radians(getattr(self, key))
        return out


class LimbMachineConfig(KinematicsTable):
    """The fields every parallel machine shares (the PMM, the hexapod)."""

    side: Literal["below", "above"] | None = Field(
        None, description="optional check for a horizontal base: the side of the base joints' "
                          "plane where the TCP belongs (the home pose gives it anyway)")
    cond_max: Positive = Field(COND_MAX, description="largest condition number of the limb "
                                                     "Jacobian before a pose counts as singular")
    workspace: Workspace = Field(default_factory=Workspace, description="pose bounds")

    def home_internal(self) -> np.ndarray:
        """``home`` with its angles in rad (x, y, z mm first)."""
        home = np.asarray(self.home, dtype=float)
        home[3:] = np.radians(home[3:])
        return home


def limb_set(limbs) -> tuple[LimbSet, np.ndarray]:
    """Limb geometry and strokes ((L, 2) mm, inf where none) of validated limb tables."""
    ring = np.array([limb.kind == "ring" for limb in limbs])
    base = np.array([limb.base for limb in limbs], dtype=float)
    plat = np.array([np.zeros(3) if r else limb.platform for limb, r in zip(limbs, ring)],
                    dtype=float)
    radius = np.array([limb.radius if r else 0.0 for limb, r in zip(limbs, ring)], dtype=float)
    height = np.array([limb.height if r else 0.0 for limb, r in zip(limbs, ring)], dtype=float)
    stroke = np.array([(0.0, np.inf) if limb.stroke is None else limb.stroke for limb in limbs],
                      dtype=float)
    return LimbSet(base, plat, ring, radius, height), stroke


@dataclass(frozen=True)
class LimbSet:
    """Limb geometry, (L, ...) arrays; ``ring`` marks ring limbs (their ``platform`` unused)."""

    base: np.ndarray       # (L, 3) mm
    platform: np.ndarray   # (L, 3) mm, tool frame (ups)
    ring: np.ndarray       # (L,) bool
    radius: np.ndarray     # (L,) mm (ring)
    height: np.ndarray     # (L,) mm (ring)

    def __len__(self) -> int:
        return int(self.base.shape[0])

    def lengths(self, p: np.ndarray, R: np.ndarray) -> np.ndarray:
        """Limb lengths (n, L) for positions (n, 3) and rotations (n, 3, 3)."""
        F = np.empty((16, p.shape[0]))
        F[1:4] = p.T
        F[7:16] = R.reshape(-1, 9).T
        return self.lengths_rows(F).T

    @cached_property
    def _ups_coefficients(self):
        """(C (U, 16), const (U, 1)) of the ``ups`` limbs for :meth:`lengths_rows`."""
        ups = ~self.ring
        a, b = self.base[ups], self.platform[ups]
        C = np.empty((a.shape[0], 16))
        C[:, 0] = 1.0
        C[:, 1:4] = -2 * a
        C[:, 4:7] = 2 * b
        C[:, 7:16] = -2 * np.einsum("li,lj->lij", a, b).reshape(-1, 9)
        const = (np.einsum("li,li->l", a, a) + np.einsum("li,li->l", b, b))[:, None]
        return C, const

    def lengths_rows(self, F: np.ndarray) -> np.ndarray:
        """Limb lengths (L, n) from the work array ``F`` (16, n), samples along rows.

        On entry rows 1-3 hold the positions and rows 7-15 the rotation matrices (row-major
        entries ``R_00, R_01 .. R_22``); rows 0 and 4-6 are scratch. ``ups`` limbs by the
        expansion ``|p + R b - a|^2 = |p|^2 + |a|^2 + |b|^2 - 2 p.a + 2 (R^T p).b
        - 2 R : (a b^T)``: one (U, 16) x (16, n) matrix product for all samples, every other
        operation a contiguous row; ``ring`` limbs from ``e = R^T a - R^T p`` the same way.
        """
        n = F.shape[1]
        px, py, pz = F[1], F[2], F[3]
        Rr = F[7:16]
        for i in range(3):                                      # rows 4-6: R^T p
            o = F[4 + i]
            np.multiply(Rr[i], px, out=o)
            o += Rr[3 + i] * py
            o += Rr[6 + i] * pz
        ups = ~self.ring
        if ups.any():
            np.multiply(px, px, out=F[0])
            F[0] += py * py
            F[0] += pz * pz
            C, const = self._ups_coefficients
            sq = C @ F
            sq += const
            np.maximum(sq, 0.0, out=sq)
            np.sqrt(sq, out=sq)
            if ups.all():
                return sq
        out = np.empty((len(self), n))
        if ups.any():
            out[ups] = sq
        if self.ring.any():
            idx = np.flatnonzero(self.ring)
            a = self.base[idx]
            e = [a @ Rr[i::3] - F[4 + i] for i in range(3)]     # R^T (a - p), (Lr, n) each
            rho = np.hypot(e[0], e[1])
            rho -= self.radius[idx][:, None]
            e[2] -= self.height[idx][:, None]
            out[idx] = np.hypot(e[2], rho)
        return out

    def jacobian(self, p: np.ndarray, R: np.ndarray, tangent: np.ndarray | None = None):
        """(lengths (n, L), J (n, L, 3 + k)): ``dl = J [dp, dq]`` with ``dw = tangent dq``.

        ``tangent`` (n, 3, k) maps rotation parameter steps to the left perturbation ``dw``
        (identity when None: J is then ``[dl/dp, dl/dw]``).
        """
        if tangent is None:
            tangent = np.broadcast_to(np.eye(3), (p.shape[0], 3, 3))
        return self._terms(p, R, tangent)

    def _terms(self, p, R, tangent):
        """Lengths, and the Jacobian when ``tangent`` is given, component by component.

        Components are separate contiguous (n, L) arrays, so the few dozen multiply-adds per
        limb run at memory speed; the Jacobian is assembled from them in one pass.
        """
        n, L = p.shape[0], len(self)
        Rc = [[R[:, i, j][:, None] for j in range(3)] for i in range(3)]
        px, py, pz = (p[:, i][:, None] for i in range(3))
        parts = []
        ups = np.flatnonzero(~self.ring)
        if ups.size:
            b = self.platform[ups].T
            a = self.base[ups].T
            rb = [Rc[i][0] * b[0] + Rc[i][1] * b[1] + Rc[i][2] * b[2] for i in range(3)]
            v = (px + rb[0] - a[0], py + rb[1] - a[1], pz + rb[2] - a[2])
            lv = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
            u = w = None
            if tangent is not None:
                inv = 1.0 / lv
                u = (v[0] * inv, v[1] * inv, v[2] * inv)
                w = (rb[1] * u[2] - rb[2] * u[1], rb[2] * u[0] - rb[0] * u[2],
                     rb[0] * u[1] - rb[1] * u[0])           # (R b) x u
            parts.append((ups, lv, u, w))
        rings = np.flatnonzero(self.ring)
        if rings.size:
            a = self.base[rings].T
            d = (a[0] - px, a[1] - py, a[2] - pz)             # a - p
            e = [Rc[0][i] * d[0] + Rc[1][i] * d[1] + Rc[2][i] * d[2] for i in range(3)]
            rho = np.maximum(np.hypot(e[0], e[1]), 1e-300)
            scale = 1.0 - self.radius[rings] / rho
            g = (e[0] * scale, e[1] * scale, e[2] - self.height[rings])
            lg = np.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
            u = w = None
            if tangent is not None:
                inv = 1.0 / lg
                wv = [(Rc[i][0] * g[0] + Rc[i][1] * g[1] + Rc[i][2] * g[2]) * inv
                      for i in range(3)]                      # R g / l
                u = (-wv[0], -wv[1], -wv[2])
                w = (wv[1] * d[2] - wv[2] * d[1], wv[2] * d[0] - wv[0] * d[2],
                     wv[0] * d[1] - wv[1] * d[0])           # (R g / l) x (a - p)
            parts.append((rings, lg, u, w))
        if len(parts) == 1:
            _, lengths, u, w = parts[0]
        else:
            lengths = np.empty((n, L))
            u = tuple(np.empty((n, L)) for _ in range(3)) if tangent is not None else None
            w = tuple(np.empty((n, L)) for _ in range(3)) if tangent is not None else None
            for cols, lv, uu, ww in parts:
                lengths[:, cols] = lv
                if tangent is not None:
                    for i in range(3):
                        u[i][:, cols] = uu[i]
                        w[i][:, cols] = ww[i]
        if tangent is None:
            return lengths, None
        cols = list(u)
        for k in range(tangent.shape[2]):
            cols.append(w[0] * tangent[:, 0, k][:, None] + w[1] * tangent[:, 1, k][:, None]
                        + w[2] * tangent[:, 2, k][:, None])
        return lengths, np.stack(cols, axis=2)


BLOCK = 8192  # samples solved together: temporaries stay in cache (about 2x faster than all)


def newton(target: np.ndarray, p: np.ndarray, rot, limbs: LimbSet, model, *, tol: float = 1e-11,
           max_iter: int = 50, max_step_mm: float = 50.0, max_step_rad: float = 0.25):
    """Solve ``limbs.lengths(p, R(rot)) = target`` for every sample, in blocks of samples.

    Parameters
    ----------
    target : (n, L) limb lengths, mm.
    p, rot : starting positions (n, 3) and rotation parameters (model-specific).
    model : object with ``matrix(rot) -> R``, ``tangent(rot) -> (n, 3, k)`` (``dw`` per
        parameter step), and on rows (samples along the last axis) for the iteration:
        ``to_rows(rot) -> (q, n)``, ``from_rows(rows, rot) -> rot`` (``rot`` the samples'
        starts, for what the rows leave out), ``matrix_rows(rows, out (9, n))``,
        ``retract_rows(rows, step (k, n))`` (in place) and ``distance_rows(difference of
        rows) -> (n,)`` (about the rotation angle between two, rad).
    tol : largest allowed |length residual|, mm (1e-11 by default, so that poses come out
        within 1e-9 mm even where the Jacobian is poorly conditioned).
    max_step_mm, max_step_rad : step limits (the whole step is scaled down to respect both).

    Returns
    -------
    (p, rot, converged, cond): ``converged`` (n,) bool, ``cond`` (n,) the infinity-norm
    condition number of each sample's Jacobian near its solution (or near its start, within
    NEAR_MM and NEAR_RAD, for a sample that converged on its anchor's Jacobian).
    """
    p = np.array(p, dtype=float)
    rot = np.array(rot, dtype=float)
    n = target.shape[0]
    converged = np.zeros(n, dtype=bool)
    cond = np.full(n, np.inf)
    for start in range(0, n, BLOCK):
        sl = slice(start, start + BLOCK)
        p[sl], rot[sl], converged[sl], cond[sl] = _newton_block(
            target[sl], p[sl], rot[sl], limbs, model, tol, max_iter, max_step_mm, max_step_rad)
    return p, rot, converged, cond


#: samples of a block start from the Jacobian inverse interpolated between their two anchors
#: (every ANCHOR-th sample and the last) when they start within NEAR_MM and NEAR_RAD of both (a
#: chord method across neighbouring samples of a trajectory: the inverse is the costly part)
ANCHOR = 16
NEAR_MM = 2.0
NEAR_RAD = 0.02


def _newton_block(target, p, rot, limbs, model, tol, max_iter, max_step_mm, max_step_rad):
    """Newton with the Jacobian inverse kept while it works (a chord step), refreshed for a
    sample when its residual falls by less than 20x in a step; the condition number comes
    with each inverse. The first inverse of a sample near its anchor is the anchor's.

    The iteration runs on rows (one contiguous row per coordinate, rotation entry, limb and
    inverse entry, samples along it: every operation is one long vector operation), and only
    on the samples not yet converged: the converged ones leave the working set at once.
    """
    n, L = target.shape
    inv, cond = _first_inverses(p, rot, limbs, model)      # inv (k, L, n)
    k = inv.shape[0]
    p_out, rot_out = p, rot                  # newton's own copies, written in place
    converged = np.ones(n, dtype=bool)
    idx = np.arange(n)                       # block indices of the working set
    P = np.ascontiguousarray(p.T)            # (3, m)
    Q = model.to_rows(rot)                   # rotation parameters, (q, m)
    target_rows = np.ascontiguousarray(target.T)
    previous = np.full(n, np.inf)            # max |residual| at the last iteration
    F = np.empty((16, n))
    step = np.empty((k, n))
    for iterations in range(1, max_iter + 2):  # max_iter steps, then a last residual check
        m = idx.size
        Fm = F[:, :m]
        Fm[1:4] = P
        model.matrix_rows(Q, Fm[7:16])
        res = limbs.lengths_rows(Fm)
        res -= target_rows
        worst = np.abs(res).max(axis=0)
        todo = ~(worst <= tol)
        if not todo.any() or iterations > max_iter:
            converged[idx[todo]] = False
            break
        if iterations > 1:
            refresh = np.flatnonzero(todo & ~(worst <= 0.05 * previous))
            if refresh.size:
                R = Fm[7:16, refresh].T.reshape(-1, 3, 3)
                rr = model.from_rows(Q[:, refresh], rot[idx[refresh]])
                _, Jr = limbs.jacobian(np.ascontiguousarray(P[:, refresh].T), R,
                                       model.tangent(rr))
                inv_r, ok = _inverse_rows(Jr)
                inv[:, :, refresh] = inv_r
                cond[idx[refresh]] = np.where(ok, _cond(Jr, inv_r.transpose(2, 0, 1)), np.inf)
        hold = None
        if not todo.all():
            keep = np.flatnonzero(todo)
            if 2 * keep.size <= m:           # the converged samples leave the working set
                done = np.flatnonzero(~todo)
                p_out[idx[done]] = P[:, done].T
                rot_out[idx[done]] = model.from_rows(Q[:, done], rot[idx[done]])
                idx, P, Q, res = idx[keep], P[:, keep], Q[:, keep], res[:, keep]
                target_rows, inv, worst = target_rows[:, keep], inv[:, :, keep], worst[keep]
                m = idx.size
            else:                            # cheaper than the gathers: a zero step for them
                hold = ~todo
        previous = worst
        st = np.einsum("kln,ln->kn", inv, res, out=step[:, :m])
        np.nan_to_num(st, copy=False)
        if hold is not None:
            st[:, hold] = 0.0
        dp2 = st[0] * st[0] + st[1] * st[1] + st[2] * st[2]
        dr2 = st[3] * st[3]
        for i in range(4, k):
            dr2 += st[i] * st[i]
        if dp2.max() > max_step_mm ** 2 or dr2.max() > max_step_rad ** 2:
            scale = np.minimum(1.0, np.minimum(max_step_mm / np.maximum(np.sqrt(dp2), 1e-300),
                                               max_step_rad / np.maximum(np.sqrt(dr2), 1e-300)))
            st *= scale
        P -= st[:3]
        np.negative(st[3:], out=st[3:])
        model.retract_rows(Q, st[3:])
    p_out[idx] = P.T
    rot_out[idx] = model.from_rows(Q, rot[idx])
    return p_out, rot_out, converged, cond


def _first_inverses(p, rot, limbs, model):
    """Jacobian inverses (k, L, n) and condition numbers (n,) at the starts.

    Computed at the anchors (every ANCHOR-th sample and the last) and at the samples far from
    their two anchors; for the others, the inverse interpolated linearly between the two
    anchors (along the sample index: second order in the distance on a smooth trajectory,
    where the anchor's own inverse is first order, so the chord steps contract about as fast
    as Newton's) and the condition number of the anchor before.
    """
    n = p.shape[0]
    i = np.arange(n)
    anchors = np.unique(np.append(np.arange(0, n, ANCHOR), n - 1))
    lo = np.append(anchors[:-1], anchors[-1])             # the anchors before, a group each
    hi = np.append(anchors[1:], anchors[-1])              # and after
    a0 = np.repeat(lo, ANCHOR)[:n]
    a1 = np.repeat(hi, ANCHOR)[:n]
    near = np.ones(n, dtype=bool)
    P, Q = np.ascontiguousarray(p.T), model.to_rows(rot)
    for a in (lo, hi):
        d = P - np.repeat(P[:, a], ANCHOR, axis=1)[:, :n]
        near &= np.abs(d, out=d).max(axis=0) <= NEAR_MM
        d = Q - np.repeat(Q[:, a], ANCHOR, axis=1)[:, :n]
        near &= model.distance_rows(d) <= NEAR_RAD
    near[anchors] = False
    own = np.flatnonzero(~near)
    R = model.matrix(rot[own])
    _, J = limbs.jacobian(p[own], R, model.tangent(rot[own]))
    inv_o, ok = _inverse_rows(J)
    cond_o = np.where(ok, _cond(J, inv_o.transpose(2, 0, 1)), np.inf)
    if own.size == n:
        return inv_o, cond_o
    cond = np.empty(n)
    cond[own] = cond_o
    Ha = inv_o[:, :, np.searchsorted(own, lo)]           # (k, L, groups)
    D = inv_o[:, :, np.searchsorted(own, hi)] - Ha
    t = np.zeros(lo.size * ANCHOR)
    t[:n] = (i - a0) / np.maximum(a1 - a0, 1)
    inv4 = np.multiply(D[..., None], t.reshape(lo.size, ANCHOR))  # by groups of samples
    inv4 += Ha[..., None]
    inv = inv4.reshape(D.shape[:2] + (-1,))[:, :, :n]
    inv[:, :, own] = inv_o
    shared = np.flatnonzero(near)
    cond[shared] = cond[a0[shared]]
    return inv, cond


def _inverse_rows(J: np.ndarray):
    """Inverses of small square Jacobians (n, k, k), laid out (k, k, n), and which exist.

    Gauss-Jordan elimination with partial pivoting, vectorised over the samples (the matrices
    are laid out as (k, 2k, n) so each row operation is one long vector operation): about 1.5x
    faster than numpy's batched LAPACK inverse for k = 5 or 6, where the per-matrix call
    overhead dominates. A pivot below 1e-300 marks the matrix as singular (its inverse is
    returned as zeros).
    """
    n, k, _ = J.shape
    A = np.empty((k, 2 * k, n))
    A[:, :k, :] = J.transpose(1, 2, 0)
    A[:, k:, :] = np.eye(k)[:, :, None]
    ok = np.ones(n, dtype=bool)
    for c in range(k):
        piv = np.argmax(np.abs(A[c:, c, :]), axis=0) + c
        swap = np.flatnonzero(piv != c)
        if swap.size:
            rows = piv[swap]
            top = A[c][:, swap].copy()
            A[c][:, swap] = A[rows, :, swap].T
            A[rows, :, swap] = top.T
        pivot = A[c, c].copy()
        small = np.abs(pivot) < 1e-300
        if small.any():
            ok &= ~small
            pivot[small] = 1.0
        A[c] *= 1.0 / pivot
        for r in range(k):
            if r != c:
                A[r] -= A[r, c] * A[c]
    inv = A[:, k:, :]
    if not ok.all():
        inv[:, :, ~ok] = 0.0
    return inv, ok


def _cond(J: np.ndarray, inv: np.ndarray) -> np.ndarray:
    """Infinity-norm condition numbers of square Jacobians and their inverses."""
    return np.abs(J).sum(axis=2).max(axis=1) * np.abs(inv).sum(axis=2).max(axis=1)


class LimbMachine(Kinematics):
    """What the PMM and the hexapod share: strokes, workspace box, assembly side, and forward
    kinematics from guesses or along the samples.

    Subclasses give ``rotation(poses) -> R``, ``angles(R_or_params, reference) -> pose angles``,
    a Newton rotation ``model`` and ``start_rotation(poses)`` (the model's parameters).
    """

    model = None
    n_pose = 0
    #: forward kinematics stops when every |length residual| <= fk_tol (mm); 1e-11 keeps poses
    #: within 1e-9 mm over the shipped workspaces (the issue's 1e-9 mm residual is looser)
    fk_tol = 1e-11

    def __init__(self, limbs: LimbSet, home, strokes=None, workspace=None, side=None,
                 cond_max=COND_MAX, base_field: str = "limbs"):
        self.limbs = limbs
        n = len(limbs)
        self.axis_names = tuple(f"L{i + 1}" for i in range(n))
        self.axis_units = ("mm",) * n
        self.home = np.asarray(home, dtype=float)
        self.strokes = (np.tile([0.0, np.inf], (n, 1)) if strokes is None
                        else np.asarray(strokes, dtype=float))
        self.workspace = workspace or {}
        self.cond_max = float(cond_max)
        self.plane_point, self.plane_normal = base_plane(limbs.base, self.home[:3], side,
                                                         base_field)
        self.side = side

    def inverse(self, poses, guess=None) -> np.ndarray:
        """Limb lengths (n, L) of poses (n, k); every check runs block by block with the
        lengths, so that the data is read once from memory."""
        p = np.asarray(poses, dtype=float)
        if p.ndim != 2 or p.shape[1] != self.n_pose:
            p = as_poses(p, self.n_pose)
        out = np.empty((p.shape[0], len(self.limbs)))
        lo, hi = self.strokes[:, :1], self.strokes[:, 1:]
        ones = np.ones(self.n_pose)
        scratch = np.empty((16, min(BLOCK, p.shape[0])))   # reused: no page faults a block
        for start in range(0, p.shape[0], BLOCK):
            q = p[start:start + BLOCK]
            try:
                if not np.isfinite(q @ ones).all():   # one product finds any NaN or inf
                    as_poses(q, self.n_pose)
                self.check_workspace(q)
                self.check_pose_angles(q)
                F = scratch[:, :q.shape[0]]
                F[1:4] = q[:, :3].T
                self.rotation_rows(q, F[7:16])
                lengths = self.limbs.lengths_rows(F)
                if ((lengths < lo) | (lengths > hi)).any():
                    self.check_strokes(lengths.T)
            except KinematicsError as exc:
                raise KinematicsError(start + exc.sample, exc.msg) from None
            out[start:start + BLOCK] = lengths.T
        return out

    def rotation_rows(self, poses: np.ndarray, out: np.ndarray) -> None:
        """Write the rotation matrices of ``poses`` into ``out`` (9, n), row-major entries."""
        out[:] = self.rotation(poses).reshape(-1, 9).T

    # ---------------------------------------------------------------- checks
    def check_workspace(self, p: np.ndarray) -> None:
        """Raise for the first pose outside the x, y, z box of the workspace."""
        for j, name in enumerate("xyz"):
            if name in self.workspace:
                lo, hi = self.workspace[name]
                bad = (p[:, j] < lo) | (p[:, j] > hi)
                if bad.any():
                    k = int(np.argmax(bad))
                    raise KinematicsError(k, f"pose outside the workspace: {name} = "
                                             f"{p[k, j]:.6g} mm, allowed {lo:g} .. {hi:g}")

    def check_angle(self, values: np.ndarray, key: str, name: str) -> None:
        """Raise for the first |angle| above the workspace's ``key`` (rad)."""
        if key in self.workspace:
            bad = np.abs(values) > self.workspace[key] + 1e-12
            if bad.any():
                k = int(np.argmax(bad))
                raise KinematicsError(k, f"pose outside the workspace: {name} "
                                         f"{np.degrees(values[k]):.6g} deg, allowed "
                                         f"{np.degrees(self.workspace[key]):g} deg")

    def check_strokes(self, lengths: np.ndarray) -> None:
        lo, hi = self.strokes[:, 0], self.strokes[:, 1]
        bad = (lengths < lo) | (lengths > hi)
        if bad.any():
            k, i = np.argwhere(bad)[0]
            raise KinematicsError(int(k), f"limb L{i + 1} outside its stroke: "
                                          f"{lengths[k, i]:.6f} mm, stroke {lo[i]:g} .. {hi[i]:g}")

    def check_side(self, p: np.ndarray) -> None:
        """Raise for the first TCP on the other side of the base joints' plane from home: the
        mirrored assembly branch (with coplanar base and platform joints it has the same limb
        lengths as the true pose, so only the side tells them apart)."""
        d = (p - self.plane_point) @ self.plane_normal
        wrong = ~(d > 0)
        if wrong.any():
            k = int(np.argmax(wrong))
            raise KinematicsError(k, "forward kinematics reached the mirrored assembly branch "
                                     f"(TCP {d[k]:.3f} mm from the plane of the base joints, on "
                                     "the other side from the home pose)")

    # ---------------------------------------------------------------- forward
    def forward(self, axes, guess=None) -> np.ndarray:
        """Poses for limb lengths; see the module docstring of the model for the guesses."""
        target = as_poses(axes, len(self.limbs))
        self.check_strokes(target)
        n = target.shape[0]
        if guess is not None and np.ndim(guess) == 2:
            start = as_poses(guess, self.n_pose)
            if start.shape[0] != n:
                raise KinematicsError(None, f"guess has {start.shape[0]} rows for {n} samples")
            p, rot = self.solve(target, start[:, :3], self.start_rotation(start))
            poses = np.column_stack([p, self.angles(rot, start, per_sample=True)])
        else:
            first = self.home if guess is None else as_poses(guess, self.n_pose)[0]
            p, rot = self._chain(target, first)
            poses = np.column_stack([p, self.angles(rot, first[None], per_sample=False)])
        self.check_side(p)
        return poses

    #: a solution farther than this (mm) from its guess has jumped to another assembly mode
    max_jump = 50.0

    def solve(self, target, p0, rot0, check_jump: bool = True):
        """Newton from the given starts; samples that fail are tried again from home.

        With ``check_jump``, a sample whose solution lies more than ``max_jump`` from its start
        is reported: it has left the assembly mode its guess was in."""
        p, rot, ok, cond = newton(target, p0, rot0, self.limbs, self.model, tol=self.fk_tol)
        if not ok.all():
            bad = np.flatnonzero(~ok)
            home = np.repeat(self.home[None], bad.size, axis=0)
            p[bad], rot[bad], ok[bad], cond[bad] = newton(
                target[bad], home[:, :3], self.start_rotation(home), self.limbs, self.model,
                tol=self.fk_tol)
        if not ok.all():
            raise KinematicsError(int(np.argmax(~ok)), "forward kinematics did not converge in "
                                  "50 iterations, from its guess nor from home (lengths no "
                                  "pose can reach)")
        if check_jump:
            jump = np.linalg.norm(p - p0, axis=1)
            far = jump > self.max_jump
            if far.any():
                k = int(np.argmax(far))
                raise KinematicsError(k, f"forward kinematics left the assembly branch of its "
                                         f"guess (solution {jump[k]:.1f} mm away)")
        singular = ~(cond <= self.cond_max)
        if singular.any():
            k = int(np.argmax(singular))
            raise KinematicsError(k, f"singular pose: Jacobian condition number {cond[k]:.3g} "
                                     f"exceeds {self.cond_max:.3g}")
        return p, rot

    def _chain(self, target, first):
        """Samples 0, STRIDE, 2 STRIDE... from the first guess, then every sample from the
        solution of the nearest of those before it, moved by one linearised step."""
        n = target.shape[0]
        coarse = np.arange(0, n, STRIDE)
        p0 = np.repeat(first[None, :3], coarse.size, axis=0)
        r0 = np.repeat(self.start_rotation(first[None]), coarse.size, axis=0)
        pc, rc = self.solve(target[coarse], p0, r0, check_jump=False)
        if n == coarse.size:
            return pc, rc
        owner = np.arange(n) // STRIDE
        p0, r0 = pc[owner], rc[owner]
        lengths, J = self.limbs.jacobian(p0, self.model.matrix(r0), self.model.tangent(r0))
        try:
            step = np.linalg.solve(J, (target - lengths)[..., None])[..., 0]
        except np.linalg.LinAlgError:
            step = np.zeros((n, J.shape[2]))
        return self.solve(target, p0 + step[:, :3], self.model.retract(r0, step[:, 3:]))


STRIDE = 32


def base_plane(base: np.ndarray, home_tcp: np.ndarray, side: str | None = None,
               field: str = "limbs") -> tuple[np.ndarray, np.ndarray]:
    """The plane that tells the assembly branches apart: (point, unit normal toward home).

    The least-squares plane of the base joints (through their centroid, normal along the
    smallest principal direction), which must separate them from the home TCP: the home TCP
    lies farther from it than any base joint. ``side`` ("below" / "above", the older form for
    a horizontal base) is checked against the home pose when given.

    Raises
    ------
    KinematicsConfigError
        ``field``: fewer than three base joints off one line (no plane); ``home``: the home TCP
        on the plane, or not separated from the base joints by it; ``side``: contradicts home.
    """
    base = np.asarray(base, dtype=float)
    centre = base.mean(axis=0)
    _, sv, vt = np.linalg.svd(base - centre)
    scale = max(float(sv[0]), 1e-300)
    if base.shape[0] < 3 or sv[0] <= 0 or sv[1] <= 1e-9 * scale:
        raise KinematicsConfigError(field, "the base joints lie on one line (or one point): "
                                           "they define no plane to tell the assembly "
                                           "branches apart")
    normal = vt[2]
    height = float((home_tcp - centre) @ normal)
    if height < 0:
        normal, height = -normal, -height
    spread = float(np.max(np.abs((base - centre) @ normal)))
    if not height > spread + 1e-6:
        raise KinematicsConfigError("home", f"the home TCP is {height:.3f} mm from the "
                                    "least-squares plane of the base joints, not beyond the "
                                    f"base joints themselves ({spread:.3f} mm from it): no "
                                    "plane through the base separates the platform at home")
    if side is not None:
        if side not in ("below", "above"):
            raise KinematicsConfigError("side", 'must be "below" or "above"')
        if abs(normal[2]) < 0.5:
            raise KinematicsConfigError("side", "the base joints' plane is not horizontal: "
                                        "remove side (the home pose gives the side)")
        actual = "above" if normal[2] > 0 else "below"
        if actual != side:
            raise KinematicsConfigError("side", f"the home TCP is {actual} the base joints' "
                                        f"plane, not {side}")
    return centre, normal
