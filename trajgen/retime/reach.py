"""TOPP-RA's reachability analysis in closed form, for axis velocity and acceleration limits.

TOPP-RA (Pham & Pham, IEEE T-RO 2018) finds the time-optimal path velocity on a grid
``s_0 .. s_N`` by two passes over ``x = s_dot^2``: backward, the controllable sets ``[0, K_i]``
(the speeds from which the end is still reachable at rest), then forward, the greedy largest
acceleration that stays inside them. Each step is a linear program in ``(x_i, u_i)``
(``u = s_ddot``, constant over the interval, ``x_i+1 = x_i + 2 ds_i u``); the toppra library
solves it with a general LP solver per grid point (about 50 us a point in Python, and it fails
outright on some long CAM spans: "no parameterization"). With only the box limits of the axes

    |q'_k s_dot| <= v_k,   |q'_k u + q''_k x| <= a_k,   0 <= s_dot <= feed

the step has a closed form: each axis bounds ``u`` to ``[alpha_k + beta_k x, -alpha_k + beta_k x]``
(``alpha_k = -a_k / |q'_k|``, ``beta_k = -q''_k / q'_k``), so with ``b_k = 2 ds |alpha_k|`` and
``c_k = 1 + 2 ds beta_k``::

    forward:   x_i+1 = min(K_i+1, min_k (b_k + c_k x_i))
    backward:  K_i   = min(X_i, min_{k: c_k > 0} (K_i+1 + b_k) / c_k)

(with TOPP-RA's first-order interpolation, the end of each interval is bounded the same way,
``q'_i+1 u + q''_i+1 (x_i + 2 ds u)``, as more rows), where ``X_i`` (vectorised) holds what does not depend on the next point: the velocity limits,
the feed, ``a_k / |q''_k|`` of an axis with ``q'_k = 0``, the pairwise ``L(x) <= H(x)``
(the acceleration limits leave some ``u``) and ``x + 2 ds H(x) >= 0``. ``x = 0`` is always
in every set, so a parameterization always exists. The two passes are plain Python loops over
the grid, compiled by numba when it is installed (about 20 ns a point; plain Python loops,
about 2 us a point, otherwise).

Every term is of one point and its interval to the next, and the backward pass carries a
change to the left only until ``K`` meets its old value, the forward pass to the right until
``x`` does: :func:`reach_terms` and :func:`reach_stretch` solve a stretch of a grid from the
``K`` at its end and the ``x`` at its start, which is the whole grid's solution there when the
stretch's ``K`` at its start and ``x`` at its end come out as the whole grid's (step 3 of
:mod:`trajgen.retime.sato` re-solves only around the limits it lowered that way).
"""

from __future__ import annotations

import numpy as np

__all__ = ["reach_velocity", "reach_terms", "reach_stretch"]


def reach_velocity(s: np.ndarray, q1: np.ndarray, q2: np.ndarray, xmax: np.ndarray,
                   a: np.ndarray) -> np.ndarray:
    """Time-optimal ``x = s_dot^2`` at the grid points ``s`` (N,), from rest to rest.

    Parameters
    ----------
    s : ndarray (N,)
        Strictly increasing grid.
    q1, q2 : ndarray (N, m)
        ``dq/ds`` and ``d2q/ds2`` of the axes that are limited.
    xmax : ndarray (N,)
        Upper bound on ``s_dot^2`` at each point (the feed and the velocity limits).
    a : ndarray (m,)
        Acceleration limits (finite, > 0).
    """
    X, terms = reach_terms(s, q1, q2, xmax, a)
    X[0] = X[-1] = 0.0
    if terms is None:     # the feed alone, no acceleration limit: x is the bound itself
        return X
    bb, cb, bf, cf = terms
    passes = _compiled()
    if passes is not None:
        K = passes[0](X, bb, cb, 0.0)
        return passes[1](K, bf, cf, 0.0)
    return _forward(_backward(X, bb, cb, 0.0), bf, cf, 0.0)


def reach_terms(s, q1, q2, xmax, a):
    """``(X, (bb, cb, bf, cf))`` of :func:`reach_velocity` (the bound on ``x`` at each point
    and the backward and forward passes' terms of each interval; None for them without a
    limited axis), before the ends are set to rest. Every term is of its point and the next,
    so those of a stretch of a grid (with the point after it) are the whole grid's there."""
    n = s.size
    ds = np.diff(s)
    X = np.array(xmax, dtype=float)
    if q1.shape[1]:
        # TOPP-RA's first-order interpolation: the acceleration at the interval's end too,
        # q'_i+1 u + q''_i+1 (x_i + 2 ds u), as more rows of the same form
        nq1 = np.vstack([q1[1:] + 2 * ds[:, None] * q2[1:], q1[-1:]])
        nq2 = np.vstack([q2[1:], q2[-1:]])
        q1, q2, a = np.hstack([q1, nq1]), np.hstack([q2, nq2]), np.concatenate([a, a])
    m = q1.shape[1]
    if m:
        aq = np.abs(q1)
        moving = aq > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            alpha = np.where(moving, -a[None, :] / np.where(moving, aq, 1.0), -np.inf)
            beta = np.where(moving, -q2 / np.where(moving, q1, 1.0), 0.0)
            # an axis that does not move along s but curves: |q'' x| <= a
            still = ~moving & (q2 != 0)
            X = np.minimum(X, np.where(still, a[None, :] / np.abs(np.where(still, q2, 1.0)),
                                       np.inf).min(axis=1))
            # some u in [max lo_k, min hi_l]: (beta_k - beta_l) x <= |alpha_k| + |alpha_l|
            for k in range(m):
                for l in range(m):
                    if k == l:
                        continue
                    gap = beta[:, k] - beta[:, l]
                    ok = moving[:, k] & moving[:, l] & (gap > 0)
                    lim = np.where(ok, (-alpha[:, k] - alpha[:, l]) / np.where(ok, gap, 1.0),
                                   np.inf)
                    X = np.minimum(X, lim)
        b = np.zeros((n, m))
        c = np.ones((n, m))
        b[:-1] = np.where(moving[:-1], 2 * ds[:, None] * -alpha[:-1], np.inf)
        c[:-1] = np.where(moving[:-1], 1 + 2 * ds[:, None] * beta[:-1], 0.0)
        # x_i+1 = x + 2 ds u >= 0 must stay possible with the largest u: b + c x >= 0
        with np.errstate(divide="ignore", invalid="ignore"):
            neg = (c[:-1] < 0) & moving[:-1]
            X[:-1] = np.minimum(X[:-1], np.where(neg, b[:-1] / -np.where(neg, c[:-1], -1.0),
                                                 np.inf).min(axis=1))
    X = np.maximum(np.nan_to_num(X, nan=0.0, posinf=1e300), 0.0)
    if not m:
        return X, None
    big = 1e300           # a term that never binds
    bf = np.where(np.isfinite(b[:-1]), b[:-1], big)
    cf = np.where(np.isfinite(b[:-1]), c[:-1], 0.0)
    back = np.isfinite(b[:-1]) & (c[:-1] > 0)
    bb = np.where(back, b[:-1], big)
    cb = np.where(back, c[:-1], 1.0)
    return X, tuple(np.ascontiguousarray(t) for t in (bb, cb, bf, cf))


def reach_stretch(X, terms, k_end: float, x_start: float):
    """The two passes over a stretch of a grid: ``X`` (M,) and the ``terms`` of its M - 1
    intervals (slices of :func:`reach_terms`' of the whole grid), from ``K = k_end`` at its
    last point and ``x = x_start`` at its first. Returns ``(K, x)`` (M,): the whole grid's
    there when its K at the first point and its x at the last are the whole grid's (a stretch
    between points where the solution did not change; the caller checks)."""
    bb, cb, bf, cf = terms
    passes = _compiled()
    if passes is not None:
        K = passes[0](X, bb, cb, k_end)
        return K, passes[1](K, bf, cf, x_start)
    K = _backward(X, bb, cb, k_end)
    return K, _forward(K, bf, cf, x_start)


def _backward(X, bb, cb, end):
    """Controllable sets' upper ends K (backward pass) from ``end`` at the last point; plain
    loops that numba compiles."""
    n = X.size
    K = np.zeros(n)
    nxt = end
    for i in range(n - 2, -1, -1):
        best = X[i]
        for k in range(bb.shape[1]):
            v = (nxt + bb[i, k]) / cb[i, k]
            if v < best:
                best = v
        if best < 0.0:
            best = 0.0
        K[i] = best
        nxt = best
    K[n - 1] = end
    return K


def _forward(K, bf, cf, start):
    """The greedy largest reachable x within K (forward pass) from ``start`` at the first
    point; plain loops numba compiles."""
    n = K.size
    x = np.zeros(n)
    x[0] = start
    cur = start
    for i in range(n - 1):
        best = K[i + 1]
        for k in range(bf.shape[1]):
            v = bf[i, k] + cf[i, k] * cur
            if v < best:
                best = v
        if best < 0.0:
            best = 0.0
        x[i + 1] = best
        cur = best
    return x


_PASSES: list = []


def _compiled():
    """The two passes compiled by numba (about 100 times faster than the same functions run
    by Python, which is the fallback when numba is not installed); None without numba."""
    if _PASSES:
        return _PASSES[0]
    try:
        import numba
    except ImportError:
        _PASSES.append(None)
        return None

    compile_ = numba.njit(cache=True, nogil=True)
    backward, forward = compile_(_backward), compile_(_forward)
    _PASSES.append((backward, forward))
    return _PASSES[0]
