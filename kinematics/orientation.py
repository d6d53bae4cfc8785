"""Orientation conventions, vectorised over samples (angles in rad).

- Tilt-and-torsion (T&T) angles (Bonev): azimuth ``phi``, tilt ``theta``, torsion ``sigma``,
  ``R = Rz(phi) Ry(theta) Rz(sigma - phi)``; the tool axis is the third column,
  ``(sin theta cos phi, sin theta sin phi, cos theta)``.
- Rotation vectors (axis times angle), ``R = exp([r]x)``: well defined at theta = 0, where the
  azimuth is not. A torsion-free T&T rotation is the rotation by ``theta`` about the horizontal
  axis ``(-sin phi, cos phi, 0)``, so its rotation vector ``theta * (-sin phi, cos phi, 0)``
  has no z component.
- Roll-pitch-yaw ``R = Rz(c) Ry(b) Rx(a)``.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "rz", "ry", "rx", "tt_matrix", "tt_from_matrix", "tool_axis", "tt_from_axis",
    "rotvec_from_tt", "tt_from_rotvec", "rotvec_to_matrix", "matrix_to_rotvec",
    "left_jacobian", "rpy_matrix", "rpy_from_matrix", "skew",
]


def _stack(rows) -> np.ndarray:
    """(n, 3, 3) from nested rows of (n,) arrays."""
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def rz(a):
    a = np.asarray(a, dtype=float)
    c, s, z, o = np.cos(a), np.sin(a), np.zeros_like(a), np.ones_like(a)
    return _stack([[c, -s, z], [s, c, z], [z, z, o]])


def ry(a):
    a = np.asarray(a, dtype=float)
    c, s, z, o = np.cos(a), np.sin(a), np.zeros_like(a), np.ones_like(a)
    return _stack([[c, z, s], [z, o, z], [-s, z, c]])


def rx(a):
    a = np.asarray(a, dtype=float)
    c, s, z, o = np.cos(a), np.sin(a), np.zeros_like(a), np.ones_like(a)
    return _stack([[o, z, z], [z, c, -s], [z, s, c]])


def skew(v: np.ndarray) -> np.ndarray:
    """(n, 3, 3) cross-product matrices of the vectors (n, 3)."""
    v = np.asarray(v, dtype=float)
    z = np.zeros(v.shape[:-1])
    return _stack([[z, -v[..., 2], v[..., 1]], [v[..., 2], z, -v[..., 0]],
                   [-v[..., 1], v[..., 0], z]])


def tt_matrix(phi, theta, sigma=0.0) -> np.ndarray:
    """``Rz(phi) Ry(theta) Rz(sigma - phi)``, shape (n, 3, 3)."""
    phi, theta = np.broadcast_arrays(np.asarray(phi, float), np.asarray(theta, float))
    sigma = np.broadcast_to(np.asarray(sigma, float), phi.shape)
    return rz(phi) @ ry(theta) @ rz(sigma - phi)


def tt_from_matrix(R: np.ndarray, eps: float = 1e-12):
    """(phi, theta, sigma) of rotation matrices; phi = 0 where theta = 0 (and sigma the angle).

    theta in [0, pi]; phi and sigma in (-pi, pi].
    """
    R = np.asarray(R, dtype=float)
    theta = np.arccos(np.clip(R[..., 2, 2], -1.0, 1.0))
    st = np.hypot(R[..., 0, 2], R[..., 1, 2])
    phi = np.where(st > eps, np.arctan2(R[..., 1, 2], R[..., 0, 2]), 0.0)
    gamma = np.arctan2(R[..., 2, 1], -R[..., 2, 0])  # third ZYZ angle = sigma - phi
    sigma = np.where(st > eps, gamma + phi, np.arctan2(R[..., 1, 0], R[..., 0, 0]))
    return phi, theta, np.angle(np.exp(1j * sigma))


def tool_axis(phi, theta) -> np.ndarray:
    """Unit tool-axis vectors (n, 3) for T&T azimuth and tilt."""
    phi, theta = np.broadcast_arrays(np.asarray(phi, float), np.asarray(theta, float))
    st = np.sin(theta)
    return np.stack([st * np.cos(phi), st * np.sin(phi), np.cos(theta)], axis=-1)


def tt_from_axis(v: np.ndarray, eps: float = 1e-12):
    """(phi, theta) of tool-axis vectors (normalised here); phi = 0 where theta = 0."""
    v = np.asarray(v, dtype=float)
    v = v / np.linalg.norm(v, axis=-1, keepdims=True)
    theta = np.arccos(np.clip(v[..., 2], -1.0, 1.0))
    st = np.hypot(v[..., 0], v[..., 1])
    phi = np.where(st > eps, np.arctan2(v[..., 1], v[..., 0]), 0.0)
    return phi, theta


def rotvec_from_tt(phi, theta) -> np.ndarray:
    """Rotation vectors (n, 3) of torsion-free T&T rotations: ``theta (-sin phi, cos phi, 0)``."""
    phi, theta = np.broadcast_arrays(np.asarray(phi, float), np.asarray(theta, float))
    return np.stack([-theta * np.sin(phi), theta * np.cos(phi), np.zeros_like(phi)], axis=-1)


def tt_from_rotvec(r: np.ndarray, eps: float = 1e-15):
    """(phi, theta) of torsion-free rotation vectors (their z component is ignored)."""
    r = np.asarray(r, dtype=float)
    theta = np.hypot(r[..., 0], r[..., 1])
    phi = np.where(theta > eps, np.arctan2(-r[..., 0], r[..., 1]), 0.0)
    return phi, theta


def _sinc_terms(angle):
    """sin(t)/t, (1 - cos t)/t^2 and (t - sin t)/t^3, with their series near 0."""
    t = np.asarray(angle, dtype=float)
    t2 = t * t
    small = t < 1e-4
    ts = np.where(small, 1.0, t)
    a = np.where(small, 1 - t2 / 6 + t2 * t2 / 120, np.sin(ts) / ts)
    b = np.where(small, 0.5 - t2 / 24 + t2 * t2 / 720, (1 - np.cos(ts)) / ts ** 2)
    c = np.where(small, 1 / 6 - t2 / 120 + t2 * t2 / 5040, (ts - np.sin(ts)) / ts ** 3)
    return a, b, c


def _identity_skew_outer(r: np.ndarray, d: np.ndarray, e: np.ndarray, f: np.ndarray):
    """``d I + e [r]x + f r r^T`` elementwise (no batched matrix products), shape (n, 3, 3)."""
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    M = np.empty(r.shape[:-1] + (3, 3))
    M[..., 0, 0] = d + f * x * x
    M[..., 1, 1] = d + f * y * y
    M[..., 2, 2] = d + f * z * z
    fxy, fxz, fyz = f * x * y, f * x * z, f * y * z
    M[..., 0, 1] = fxy - e * z
    M[..., 1, 0] = fxy + e * z
    M[..., 0, 2] = fxz + e * y
    M[..., 2, 0] = fxz - e * y
    M[..., 1, 2] = fyz - e * x
    M[..., 2, 1] = fyz + e * x
    return M


def rotvec_to_matrix(r: np.ndarray) -> np.ndarray:
    """Rodrigues: ``exp([r]x)`` for rotation vectors (n, 3) -> (n, 3, 3).

    With ``[r]x^2 = r r^T - |r|^2 I``: ``R = (1 - b t^2) I + a [r]x + b r r^T``.
    """
    r = np.asarray(r, dtype=float)
    t2 = np.einsum("...i,...i->...", r, r)
    a, b, _ = _sinc_terms(np.sqrt(t2))
    return _identity_skew_outer(r, 1.0 - b * t2, a, b)


def matrix_to_rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (n, 3) of rotation matrices (angle in [0, pi])."""
    R = np.asarray(R, dtype=float)
    cos = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1) / 2, -1.0, 1.0)
    angle = np.arccos(cos)
    w = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                  R[..., 1, 0] - R[..., 0, 1]], axis=-1) / 2  # sin(angle) * axis
    a, _, _ = _sinc_terms(angle)
    r = w / a[..., None]
    near_pi = angle > np.pi - 1e-6
    if np.any(near_pi):  # axis from the symmetric part: R + I = 2 a a^T near pi
        Rp = R[near_pi]
        S = (Rp + np.eye(3)) / 2
        k = np.argmax(np.diagonal(S, axis1=-2, axis2=-1), axis=-1)
        col = S[np.arange(len(k)), :, k]
        axis = col / np.linalg.norm(col, axis=-1, keepdims=True)
        sign = np.sign(np.einsum("ij,ij->i", axis, w[near_pi]))
        sign[sign == 0] = 1.0
        r[near_pi] = axis * sign[:, None] * angle[near_pi][:, None]
    return r


def left_jacobian(r: np.ndarray) -> np.ndarray:
    """Left Jacobian of SO(3) (n, 3, 3): ``d exp([r]x) = [J_l(r) dr]x exp([r]x)``.

    ``J_l = I + b [r]x + c [r]x^2 = (1 - c t^2) I + b [r]x + c r r^T``.
    """
    r = np.asarray(r, dtype=float)
    t2 = np.einsum("...i,...i->...", r, r)
    _, b, c = _sinc_terms(np.sqrt(t2))
    return _identity_skew_outer(r, 1.0 - c * t2, b, c)


def rpy_matrix(a, b, c) -> np.ndarray:
    """Roll-pitch-yaw ``Rz(c) Ry(b) Rx(a)``, shape (n, 3, 3), in closed form."""
    a, b, c = np.broadcast_arrays(np.asarray(a, float), np.asarray(b, float),
                                  np.asarray(c, float))
    ca, sa, cb, sb, cc, sc = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(c), np.sin(c)
    R = np.empty(a.shape + (3, 3))
    R[..., 0, 0] = cc * cb
    R[..., 0, 1] = cc * sb * sa - sc * ca
    R[..., 0, 2] = cc * sb * ca + sc * sa
    R[..., 1, 0] = sc * cb
    R[..., 1, 1] = sc * sb * sa + cc * ca
    R[..., 1, 2] = sc * sb * ca - cc * sa
    R[..., 2, 0] = -sb
    R[..., 2, 1] = cb * sa
    R[..., 2, 2] = cb * ca
    return R


def rpy_from_matrix(R: np.ndarray):
    """(a, b, c) of ``Rz(c) Ry(b) Rx(a)``, b in [-pi/2, pi/2]."""
    R = np.asarray(R, dtype=float)
    a = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    b = np.arctan2(-R[..., 2, 0], np.hypot(R[..., 2, 1], R[..., 2, 2]))
    c = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    return a, b, c


def rotvec_to_matrix_rows(r: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Rodrigues on rows: rotation vectors ``r`` (3, n) (or (2, n): zero z) -> ``out`` (9, n),
    row-major entries ``R_00, R_01 .. R_22``; the same matrices as :func:`rotvec_to_matrix`.

    ``a = sin t / t`` and ``b = (1 - cos t) / t^2 = 2 (sin(t/2) / t)^2`` with no series: below
    about 1e-8 rad ``sin t == t`` in floating point, and ``t = 0`` is replaced by a tiny angle.
    """
    x, y = r[0], r[1]
    z = r[2] if r.shape[0] > 2 else None
    t2 = x * x + y * y
    if z is not None:
        t2 += z * z
    t = np.sqrt(t2)
    np.maximum(t, 1e-150, out=t)
    a = np.sin(t) / t
    b = np.sin(0.5 * t) / t
    b *= b
    b *= 2.0
    bx, by = b * x, b * y
    np.multiply(bx, x, out=out[4])        # b x^2
    np.multiply(by, y, out=out[0])        # b y^2
    np.multiply(bx, y, out=out[1])        # b x y
    ax, ay = a * x, a * y
    if z is None:
        np.subtract(1.0, out[0], out=out[0])
        np.subtract(1.0, out[4], out=out[4])
        out[3] = out[1]
        out[2] = ay
        np.negative(ax, out=out[5])
        np.negative(ay, out=out[6])
        out[7] = ax
        np.multiply(b, t2, out=out[8])
        np.subtract(1.0, out[8], out=out[8])
        return out
    bz, az = b * z, a * z
    bzz = bz * z
    out[8] = 1.0 - (out[0] + out[4])      # 1 - b (x^2 + y^2)
    out[0] = 1.0 - (out[0] + bzz)         # 1 - b (y^2 + z^2)
    out[4] = 1.0 - (out[4] + bzz)         # 1 - b (x^2 + z^2)
    bxy = out[1].copy()
    np.subtract(bxy, az, out=out[1])
    np.add(bxy, az, out=out[3])
    bxz, byz = bx * z, by * z
    np.add(bxz, ay, out=out[2])
    np.subtract(bxz, ay, out=out[6])
    np.subtract(byz, ax, out=out[5])
    np.add(byz, ax, out=out[7])
    return out


def wrap(angle):
    """Angles (rad) wrapped into [-pi, pi) by whole turns (``np.angle(exp(1j angle))`` without
    the complex numbers)."""
    return np.remainder(np.asarray(angle, dtype=float) + np.pi, 2 * np.pi) - np.pi
