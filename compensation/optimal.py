"""The ``optimal`` pre-warp: the command that minimises the predicted contour error of the tool
point, under every axis's velocity, acceleration and jerk limit (CasADi + IPOPT).

Start: the ``inverse`` command ``u0`` and its predicted actual axes ``y0`` (each axis's
discrete servo model, plus the friction response where the model knows it). In the task space
the contour error of a sample is linearised about the reference: with ``J`` the Jacobian of
the tool point by the axes at the reference pose (the forward kinematics, through the inverse
kinematics' Jacobian) and ``P = I - t t^T`` the projection across the path tangent ``t``::

    e_k = P_k J_k (y_k - q_ref_k)            (contour error, mm)

and one Gauss-Newton step over a window solves the QP::

    min  sum_k |e_k|^2 + mu (t_k . J_k (y_k - q_ref_k))^2 + lambda |D3 du|^2
    s.t. y = y0 + G du  (the model's difference equations, exact),
         |D1 u| <= v T, |D2 u| <= a T^2, |D3 u| <= j T^3   with u = u0 + du

in ``du`` over the window (and ``y`` over the window plus a short tail, so that a change near
the window's end is paid for after it). Windows overlap by a third and are solved in order,
each from the command the previous ones left. A step is kept only when it keeps the limits and
the full (nonlinear: friction) prediction agrees that it helps: less squared and no larger
maximum contour error over the window and the models' settling length after it.

That prediction is updated over the window and the settling length only: the models are
linear filters of the command and of a pointwise friction of its velocity, so the update is
exact but for the tail beyond the settling length (below 1e-10 of the impulse responses), and
a long program costs in proportion to its length, not to its square. A window whose start
point already predicts less than ``tolerance`` of contour error and meets the limits is left
as it is (with the same model in the compensator and the machine, that is most of a program:
the inverse is exact there).
"""

from __future__ import annotations

import numpy as np

__all__ = ["optimise", "contour_jacobians"]

_SOLVERS: dict = {}


def contour_jacobians(kinematics, poses: np.ndarray, period: float):
    """``(P J, t^T J)`` per sample: (n, 3, m) and (n, m), for the linearised contour and
    tangential errors of the tool point (see the module docstring)."""
    jac = kinematics.jacobian(poses)                       # d axes / d pose, (n, m, k)
    jx = np.linalg.pinv(jac)[:, :3, :]                     # d tool point / d axes, (n, 3, m)
    x = poses[:, :3]
    tangent = np.gradient(x, period, axis=0)
    norm = np.linalg.norm(tangent, axis=1, keepdims=True)
    tangent = np.divide(tangent, norm, out=np.zeros_like(tangent), where=norm > 1e-12)
    proj = np.eye(3)[None] - tangent[:, :, None] * tangent[:, None, :]
    return proj @ jx, np.einsum("ni,nim->nm", tangent, jx)


def _solver(w: int, tail: int, m: int, orders: tuple[int, ...]):
    """IPOPT for a window of ``w`` command samples and ``w + tail`` predicted samples, ``m``
    axes whose discrete models have ``orders[i] + 1`` coefficients; built once."""
    key = (w, tail, m, orders)
    if key in _SOLVERS:
        return _SOLVERS[key]
    import casadi as ca

    n = w + tail
    du = ca.SX.sym("du", w, m)
    dy = ca.SX.sym("dy", n, m)
    c = ca.SX.sym("c", n, 3)               # P J (y0 - q_ref), mm
    M = [ca.SX.sym(f"M{i}", n, 3) for i in range(m)]   # P J columns per axis
    tj = ca.SX.sym("tj", n, m)
    ct = ca.SX.sym("ct", n)                # t . J (y0 - q_ref)
    coef = [(ca.SX.sym(f"b{i}", o + 1), ca.SX.sym(f"a{i}", o + 1)) for i, o in enumerate(orders)]
    hist = ca.SX.sym("hist", 3, m)         # the three command changes before the window (du)
    base = ca.SX.sym("base", w + 3, m)     # u0 over the window and the three samples before
    lim = ca.SX.sym("lim", 3, m)           # v T, a T^2, j T^3
    weights = ca.SX.sym("weights", 2)      # mu, lambda
    g, lbg, ubg = [], [], []
    scale = 1e3                            # mm -> um in the objective
    err = c
    for i in range(m):
        err = err + dy[:, i] @ ca.DM.ones(1, 3) * M[i]
    f = scale ** 2 * ca.sumsqr(err)
    along = ct + ca.sum2(dy * tj)
    f += weights[0] * scale ** 2 * ca.sumsqr(along)
    du_ext = ca.vertcat(hist, du)
    d3 = du_ext[3:, :] - 3 * du_ext[2:-1, :] + 3 * du_ext[1:-2, :] - du_ext[:-3, :]
    f += weights[1] * scale ** 2 * ca.sumsqr(d3)
    for i, o in enumerate(orders):
        b, a = coef[i]
        u_full = ca.vertcat(du[:, i], ca.SX.zeros(tail))     # no change after the window
        for k in range(n):                                    # dy_k = sum b_j du_k-j - ...
            expr = dy[k, i]
            for j in range(1, o + 1):
                if k - j >= 0:
                    expr += a[j] * dy[k - j, i]
            for j in range(o + 1):
                if k - j >= 0:
                    expr -= b[j] * u_full[k - j]
            g.append(expr)
            lbg.append(0.0)
            ubg.append(0.0)
        u = base[:, i] + du_ext[:, i]
        for order, diff in ((1, u[1:] - u[:-1]), (2, u[2:] - 2 * u[1:-1] + u[:-2]),
                            (3, u[3:] - 3 * u[2:-1] + 3 * u[1:-2] - u[:-3])):
            diff = diff[-w:]
            for k in range(w):
                g.append(diff[k] / lim[order - 1, i])
                lbg.append(-1.0)
                ubg.append(1.0)
    p = ca.vertcat(ca.vec(c), *[ca.vec(x) for x in M], ca.vec(tj), ct,
                   *[ca.vertcat(b, a) for b, a in coef], ca.vec(hist), ca.vec(base), ca.vec(lim),
                   weights)
    x = ca.vertcat(ca.vec(du), ca.vec(dy))
    nlp = {"x": x, "p": p, "f": f, "g": ca.vertcat(*g)}
    # a window that has not converged in 60 iterations seldom does in 200 (PMM windows took 9 s
    # each that way)
    opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-7,
            "ipopt.max_iter": 60, "ipopt.mu_strategy": "adaptive",
            "ipopt.hessian_constant": "yes", "ipopt.jac_c_constant": "yes",
            "ipopt.jac_d_constant": "yes"}
    solver = ca.nlpsol("prewarp_optimal", "ipopt", nlp, opts)
    if len(_SOLVERS) > 8:
        _SOLVERS.clear()
    _SOLVERS[key] = (solver, np.array(lbg), np.array(ubg))
    return _SOLVERS[key]


def optimise(u0: np.ndarray, predict, models, q_ref: np.ndarray, pj: np.ndarray,
             tj: np.ndarray, limits, period: float, *, window: int = 150, tail: int = 30,
             tolerance: float = 1e-5, mu: float = 1e-2, lam: float = 1e-4,
             settle: int | None = None, info=None):
    """Improve ``u0`` (n, m) window by window; see the module docstring.

    Parameters
    ----------
    u0 : (n, m) start command (the ``inverse``), mm/rad.
    predict : callable (n, m) -> (n, m), the model's actual axes for a command, starting at
        rest at the first command: a linear filter of the command plus one of a pointwise
        function of its velocity when ``settle`` is given.
    models : list of (num, den) per axis (discrete, ascending z^-1, den[0] = 1), or None for
        an axis without a model (kept as it is).
    q_ref : (n, m) the reference axes.
    pj, tj : (n, 3, m), (n, m) from :func:`contour_jacobians`.
    limits : (v, a, j) arrays (m,), internal units.
    tolerance : mm of predicted contour error below which a window is left alone.
    settle : samples after which the models' impulse responses have died out: the prediction
        is then updated over a window and this many samples after it (None: the whole
        command again after every window).
    """
    u = np.array(u0, float)
    n, m = u.shape
    if n < window + 8:
        window = max(n - 8, 4)
    tail = min(tail, max(n - window, 0))
    keep = max(window * 2 // 3, 1)
    v, a, j = (np.asarray(x, float) for x in limits)
    lim = np.vstack([v * period, a * period ** 2, j * period ** 3])
    free = [i for i in range(m) if models[i] is not None]
    fixed_lim = np.where(np.isfinite(lim), lim, 1e12)
    y = predict(u)
    solved = 0
    start = 3
    while start < n - 3:
        w = min(window, n - start)
        if w < window:                 # the last window: full size, ending at the last sample
            start = max(n - window, 3)
            w = n - start
        stop = start + w
        ext = min(stop + tail, n)
        err = np.einsum("nim,nm->ni", pj[start:ext], y[start:ext] - q_ref[start:ext])
        over = not _within_limits(u, start, stop, fixed_lim)
        if over or np.max(np.linalg.norm(err, axis=1)) > tolerance:
            du = _window(u, y, q_ref, pj, tj, models, free, fixed_lim, start, w, ext - stop,
                         mu, lam)
            if du is not None:
                # keep the step only if the full (nonlinear: friction) prediction agrees
                trial = u.copy()
                trial[start:stop, free] += du
                y_trial = _repredict(predict, u, y, trial, start, stop, settle)
                # judged over all the change reaches: the window, then the models' settling
                reach = n if settle is None else min(stop + settle, n)
                new = np.einsum("nim,nm->ni", pj[start:reach], y_trial[start:reach]
                                - q_ref[start:reach])
                now = np.einsum("nim,nm->ni", pj[start:reach], y[start:reach]
                                - q_ref[start:reach])
                better = (np.sum(new ** 2) < np.sum(now ** 2)
                          and np.max(np.linalg.norm(new, axis=1))
                          <= np.max(np.linalg.norm(now, axis=1)))
                if over or (better and _within_limits(trial, start, stop, fixed_lim)):
                    u, y = trial, y_trial
                    solved += 1
        if stop >= n:
            break
        start += keep
    if info is not None:
        info["optimal_windows_solved"] = solved
    return u


def _within_limits(command: np.ndarray, start: int, stop: int, lim: np.ndarray) -> bool:
    """Whether the 1st to 3rd differences of ``command`` ending in [start, stop) are within
    ``lim`` (3, m): v T, a T^2, j T^3."""
    return all(np.all(np.abs(np.diff(command[start - 3:stop], k, axis=0))[-(stop - start):]
                      <= lim[k - 1] * (1 + 1e-9)) for k in (1, 2, 3))


def _repredict(predict, u, y, trial, start, stop, settle):
    """The prediction for ``trial``, which differs from ``u`` on [start, stop) only: ``y`` plus
    the difference of the two predictions over the stretch the change reaches. Both start at
    rest at the same sample, so their (linear) start-up cancels; the velocity two samples
    before the change is the same in both."""
    if settle is None:
        return predict(trial)
    lo, hi = max(start - 4, 0), min(stop + settle, u.shape[0])
    out = y.copy()
    out[lo:hi] += predict(trial[lo:hi]) - predict(u[lo:hi])
    return out


def _window(u, y, q_ref, pj, tj, models, free, lim, start, w, tail, mu, lam):
    orders = tuple(len(models[i][0]) - 1 for i in free)
    solver, lbg, ubg = _solver(w, tail, len(free), orders)
    n = w + tail
    rows = slice(start, start + n)
    dev = y[rows] - q_ref[rows]
    c = np.einsum("nim,nm->ni", pj[rows], dev)
    ct = np.sum(tj[rows] * dev, axis=1)
    M = [pj[rows][:, :, i] for i in free]
    coefs = [np.concatenate([models[i][0], models[i][1]]) for i in free]
    hist = np.zeros((3, len(free)))
    base = u[start - 3:start + w][:, free]
    p = np.concatenate([c.ravel(order="F"), *[x.ravel(order="F") for x in M],
                        tj[rows][:, free].ravel(order="F"), ct, *coefs,
                        hist.ravel(order="F"), base.ravel(order="F"),
                        lim[:, free].ravel(order="F"), [mu, lam]])
    size = w * len(free) + n * len(free)
    lbx = np.full(size, -np.inf)
    ubx = np.full(size, np.inf)
    if start + w < u.shape[0]:          # the window joins the command after it unchanged
        for i in range(len(free)):
            lbx[i * w + w - 3:i * w + w] = 0.0
            ubx[i * w + w - 3:i * w + w] = 0.0
    res = solver(x0=np.zeros(size), p=p, lbg=lbg, ubg=ubg, lbx=lbx, ubx=ubx)
    if solver.stats().get("return_status") not in ("Solve_Succeeded",
                                                   "Solved_To_Acceptable_Level"):
        return None
    x = np.asarray(res["x"]).ravel()
    return x[: w * len(free)].reshape(len(free), w).T
