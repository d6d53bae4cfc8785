"""The ``optimal`` pre-warp: the command that minimises the predicted contour error of the tool
point, under every axis's velocity, acceleration and jerk limit (CasADi + IPOPT).

Start: the ``inverse`` command ``u0`` and its predicted actual axes ``y0`` (each axis's
discrete servo model, plus the friction response where the model knows it). In the task space
the contour error of a sample is linearised about the reference: with ``J`` the Jacobian of
the tool point by the axes at the reference pose (the forward kinematics, through the inverse
kinematics' Jacobian) and ``P = I - t t^T`` the projection across the path tangent ``t``::

    e_k = P_k J_k (y_k - q_ref_k)            (contour error, mm)

and one Gauss-Newton step over a window solves the QP::

    min  sum_k |e_k|^2 + mu_k (t_k . J_k (y_k - q_ref_k))^2 + lambda |D3 du|^2
    s.t. y = y0 + G du + F (f'(v0) D du)   (the model's difference equations, exact, and
                                             the friction response's change, linearised),
         |D1 u| <= v T, |D2 u| <= a T^2, |D3 u| <= j T^3   with u = u0 + du,
         sign(D1 u) = sign(D1 u0) on an axis with backlash or a worm

in ``du`` over the window (and ``y`` over the window plus a short tail, so that a change near
the window's end is paid for after it). ``mu_k`` is small where the path runs straight (a
tangential lag stays on the path) and 1 near a corner (:func:`corner_weights`: there the
tracking error, which bounds the contour error, is the safe measure). The direction
constraint keeps the drive train's play where Sato's S1/S2 expect it: a new reversal would
move the table by the backlash. Windows overlap by a third and are solved in order, each from
the command the previous ones left; later passes solve again the windows near the largest
error left. A window keeps its last three commands: it joins the command after it, and the
last one ends as ``u0`` does, at rest (the machine holds the last sample after the file).

A step is kept only when it keeps the limits and the directions and the full (nonlinear:
friction) prediction agrees that it helps, by the contour error :func:`trajgen.simulate`
measures (forward kinematics, distance to the reference path): less squared and no larger
maximum over the window and the models' settling length after it; else half and a quarter of
it are tried. That prediction is updated over the window and the settling length only: the
models are linear filters of the command and of a pointwise friction of its velocity, so the
update is exact but for the tail beyond the settling length (below 1e-10 of the impulse
responses), and a long program costs in proportion to its length, not to its square. A window
whose error is already below ``tolerance`` and meets the limits is left as it is (with the
same model in the compensator and the machine, that is most of a program: the inverse is
exact there).
"""

from __future__ import annotations

from contextlib import contextmanager

import numpy as np

__all__ = ["optimise", "contour_jacobians", "corner_weights"]

_SOLVERS: dict = {}
#: how far the reference may exceed a limit (relative) before a window is left alone: the
#: limit check's margin (``trajgen.stages.check``), beyond which the time law has failed it
REFERENCE_MARGIN = 0.01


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


@contextmanager
def _one_blas_thread():
    """CasADi's own OpenBLAS (which IPOPT's MUMPS factorises with) on one thread while the
    windows are solved, its thread count restored after (the retimers' IPOPT runs keep
    theirs). The windows' KKT systems are small: the threads only spin, and on this 2-core
    machine the PMM rabbit spent 81 of its 173 s in the kernel that way (108 s on one
    thread). One thread also makes the result independent of the machine's core count. The
    library is found among the loaded ones (/proc/self/maps); elsewhere nothing changes."""
    import ctypes

    import casadi

    def loaded():
        with open("/proc/self/maps") as maps:
            return sorted({line.split()[-1] for line in maps
                           if "libcasadi-tp-openblas" in line})

    libs = []
    try:
        paths = loaded()
        if not paths:                  # IPOPT not loaded yet (a second load would warn)
            casadi.load_nlpsol("ipopt")
            paths = loaded()
        for path in paths:
            lib = ctypes.CDLL(path)
            libs.append((lib, lib.openblas_get_num_threads()))
            lib.openblas_set_num_threads(1)
    except (OSError, AttributeError, RuntimeError):
        pass
    try:
        yield
    finally:
        for lib, threads in libs:
            lib.openblas_set_num_threads(threads)


def _solver(w: int, tail: int, m: int, orders: tuple[int, ...], forders: tuple[int, ...],
            held: tuple[bool, ...]):
    """IPOPT for a window of ``w`` command samples and ``w + tail`` predicted samples, ``m``
    axes whose discrete models have ``orders[i] + 1`` coefficients and whose friction
    responses have ``forders[i] + 1`` (-1: no friction), ``held[i]`` when the axis must keep
    its direction of motion; built once."""
    key = (w, tail, m, orders, forders, held)
    if key in _SOLVERS:
        return _SOLVERS[key]
    import casadi as ca

    n = w + tail
    unit = 1e-3                            # the variables in um (mm in the equations)
    du_um = ca.SX.sym("du", w, m)
    dy_um = ca.SX.sym("dy", n, m)
    du, dy = unit * du_um, unit * dy_um
    rubbing = [i for i in range(m) if forders[i] >= 0]
    dyf_um = ca.SX.sym("dyf", n, len(rubbing))   # the friction response's change
    dyf = unit * dyf_um
    c = ca.SX.sym("c", n, 3)               # P J (y0 - q_ref), mm
    M = [ca.SX.sym(f"M{i}", n, 3) for i in range(m)]   # P J columns per axis
    tj = ca.SX.sym("tj", n, m)
    ct = ca.SX.sym("ct", n)                # t . J (y0 - q_ref)
    coef = [(ca.SX.sym(f"b{i}", o + 1), ca.SX.sym(f"a{i}", o + 1)) for i, o in enumerate(orders)]
    fcoef = [(ca.SX.sym(f"fb{i}", forders[i] + 1), ca.SX.sym(f"fa{i}", forders[i] + 1),
              ca.SX.sym(f"fg{i}", n)) for i in rubbing]
    kept = [i for i in range(m) if held[i]]
    ways = [(ca.SX.sym(f"way{i}", w), ca.SX.sym(f"rest{i}", w)) for i in kept]
    hist = ca.SX.sym("hist", 3, m)         # the three command changes before the window (du)
    base = ca.SX.sym("base", w + 3, m)     # u0 over the window and the three samples before
    lim = ca.SX.sym("lim", 3, m)           # v T, a T^2, j T^3
    weights = ca.SX.sym("weights", 2)      # tangential (1: tj carries sqrt(mu_k)), lambda
    g, lbg, ubg = [], [], []

    def shifted(x, j):
        """``x`` delayed by ``j`` samples (zeros before the window)."""
        return x if j == 0 else ca.vertcat(ca.SX.zeros(min(j, n)), x[:max(n - j, 0)])

    def filtered(out, inp, b, a, order):
        """out = (b / a) inp, as equality constraints (zero initial state), one per sample
        (built as whole columns: the same expressions as sample by sample)."""
        expr = out
        for j in range(1, order + 1):
            expr = expr + a[j] * shifted(out, j)
        for j in range(order + 1):
            expr = expr - b[j] * shifted(inp, j)
        g.append(expr)
        lbg.append(np.zeros(n))
        ubg.append(np.zeros(n))

    scale = 1e3                            # mm -> um in the objective
    moved = dy
    if rubbing:
        moved = ca.horzcat(*[dy[:, i] + dyf[:, rubbing.index(i)] if i in rubbing else dy[:, i]
                             for i in range(m)])
    err = c
    for i in range(m):
        err = err + moved[:, i] @ ca.DM.ones(1, 3) * M[i]
    f = scale ** 2 * ca.sumsqr(err)
    along = ct + ca.sum2(moved * tj)
    f += weights[0] * scale ** 2 * ca.sumsqr(along)
    du_ext = ca.vertcat(hist, du)
    d3 = du_ext[3:, :] - 3 * du_ext[2:-1, :] + 3 * du_ext[1:-2, :] - du_ext[:-3, :]
    f += weights[1] * scale ** 2 * ca.sumsqr(d3)
    for i, o in enumerate(orders):
        b, a = coef[i]
        # the filters in um (linear: the same equations, rows of a better scale)
        u_full = ca.vertcat(du_um[:, i], ca.SX.zeros(tail))  # no change after the window
        filtered(dy_um[:, i], u_full, b, a, o)
        if i in rubbing:
            # the friction torque's change: its slope at the command's velocity (central
            # difference, as the prediction takes it) times the velocity's change
            fb, fa, fg = fcoef[rubbing.index(i)]
            around = ca.vertcat(hist[2, i] / unit, u_full, 0)
            filtered(dyf_um[:, rubbing.index(i)], fg * (around[2:] - around[:-2]), fb, fa,
                     forders[i])
        u = base[:, i] + du_ext[:, i]
        if i in kept:
            # a drive train with play: every step keeps the sign the command had, and a
            # command at rest stays at rest (the twin's backlash and worm follow the
            # motor's direction; a new reversal would move the table by the play)
            way, rest = ways[kept.index(i)]
            step = u[3:] - u[2:-1]
            pairs = ca.horzcat(way * step / lim[0, i],            # in v T: well scaled
                               rest * (du_ext[3:, i] - du_ext[2:-1, i]) / lim[0, i])
            g.append(ca.vec(pairs.T))                             # sample by sample
            lbg.append(np.zeros(2 * w))
            ubg.append(np.tile([np.inf, 0.0], w))
        for order, diff in ((1, u[1:] - u[:-1]), (2, u[2:] - 2 * u[1:-1] + u[:-2]),
                            (3, u[3:] - 3 * u[2:-1] + 3 * u[1:-2] - u[:-3])):
            # IPOPT may overstep a bound by 1e-8: aim inside
            g.append(diff[-w:] / lim[order - 1, i])
            lbg.append(np.full(w, -1.0 + 1e-6))
            ubg.append(np.full(w, 1.0 - 1e-6))
    p = ca.vertcat(ca.vec(c), *[ca.vec(x) for x in M], ca.vec(tj), ct,
                   *[ca.vertcat(b, a) for b, a in coef], *[ca.vertcat(*x) for x in fcoef],
                   *[ca.vertcat(*x) for x in ways], ca.vec(hist), ca.vec(base), ca.vec(lim),
                   weights)
    x = ca.vertcat(ca.vec(du_um), ca.vec(dy_um), ca.vec(dyf_um))
    nlp = {"x": x, "p": p, "f": f, "g": ca.vertcat(*g)}
    # a window that has not converged in 60 iterations seldom does in 200 (PMM windows took 9 s
    # each that way)
    opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-7,
            "ipopt.max_iter": 60, "ipopt.mu_strategy": "adaptive",
            "ipopt.hessian_constant": "yes", "ipopt.jac_c_constant": "yes",
            "ipopt.jac_d_constant": "yes", "ipopt.bound_relax_factor": 0.0,
            # MUMPS's own scalings of the KKT matrix off: the rows are scaled here (um, limits
            # as fractions), and with MUMPS's automatic scaling a window of the 1250-line CAM
            # contour took 47 iterations and 4.4 s, without it 25 and 0.2 s (its objective
            # the same to 1e-9 relative). Whole runs: X-C circle under --compensate optimal
            # 76 s (beside the test suite) -> 25.5 s; PMM rabbit with the defaults 52 -> 34 s
            # (one scaling off alone: 26.7 / 49 s, the other 36 / 13 s), the same errors
            "ipopt.mumps_permuting_scaling": 0, "ipopt.mumps_scaling": 0}
    solver = ca.nlpsol("prewarp_optimal", "ipopt", nlp, opts)
    if len(_SOLVERS) > 16:
        _SOLVERS.clear()
    _SOLVERS[key] = (solver, np.concatenate(lbg), np.concatenate(ubg))
    return _SOLVERS[key]


def corner_weights(points: np.ndarray, mu: float, reach: float = 0.02,
                   angle_deg: float = 2.0) -> np.ndarray:
    """The weight of the tangential error per sample (n,): ``mu`` where the path runs straight
    (or gently curved) for ``reach`` mm on both sides of the reference point, 1 where its
    direction turns by more than ``angle_deg`` within that reach (a corner, an exact stop, an
    arc of radius below about ``reach / angle``).

    Why: a tangential deviation moves the point along the path only where the path is straight
    over that deviation; at a corner it leaves the path, and the same-instant projection
    would call it free. The tracking error (weight 1 on both parts) bounds the contour error
    everywhere, since the reference point lies on the path, so it is the safe measure there.
    """
    x = np.asarray(points, float)
    n = x.shape[0]
    out = np.full(n, float(mu))
    if n < 3:
        return out
    s = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(x, axis=0), axis=1))))
    lo = np.clip(np.searchsorted(s, s - reach, side="right") - 1, 0, n - 1)
    hi = np.clip(np.searchsorted(s, s + reach, side="left"), 0, n - 1)
    before = x - x[lo]
    after = x[hi] - x
    nb = np.linalg.norm(before, axis=1)
    na = np.linalg.norm(after, axis=1)
    ok = (nb > 1e-9) & (na > 1e-9)
    cos = np.ones(n)
    cos[ok] = np.sum(before[ok] * after[ok], axis=1) / (nb[ok] * na[ok])
    out[cos < np.cos(np.radians(angle_deg))] = 1.0
    return out


def optimise(u0: np.ndarray, predict, models, q_ref: np.ndarray, pj: np.ndarray,
             tj: np.ndarray, limits, period: float, *, window: int = 150, tail: int = 30,
             tolerance: float = 1e-5, mu=1e-2, lam: float = 1e-4,
             settle: int | None = None, measure=None, friction=None, held=None,
             passes: int = 3, focus: float = 0.5, law=None, info=None):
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
    mu : weight of the tangential error, a number or one per sample (:func:`corner_weights`).
    settle : samples after which the models' impulse responses have died out: the prediction
        is then updated over a window and this many samples after it (None: the whole
        command again after every window).
    measure : callable ``(axes (k, m), rows slice) -> (k,)``, the contour error in mm of
        predicted axes at those samples, by which a step is judged and a window found good
        enough (default: the linearised error ``|P J (y - q_ref)|``); its ``accept(axes,
        rows)``, if it has one, is told of every step taken (a measure with state).
    friction : ``(filters, gain)`` or None: per axis the discrete (num, den) from a friction
        torque to the axis (None: no friction), and ``gain(u) -> (k, m)``, the friction
        torque's change per change of ``u[k+1] - u[k-1]`` at the command ``u`` (k, m): the
        friction's part of the prediction, linearised in the step.
    held : per axis, whether its motion must keep the direction it has in ``u0`` (an axis
        with backlash or a worm: a new reversal would move its table by the play).
    passes, focus : sweeps over the command; after the first, only the windows whose error
        exceeds ``focus`` times the largest one left are solved again.
    law : (n, m) the time law's commands (default ``q_ref``): a window where they exceed a
        limit by more than :data:`REFERENCE_MARGIN` is left as ``u0`` (no command that follows
        the path there can keep the limits; the limit check names the law's peak).
    info : dict, optional
        Receives ``optimal_windows_solved`` (steps kept) and ``optimal_windows_over_the_law``.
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
    held = [False] * m if held is None else list(held)
    fixed_lim = np.where(np.isfinite(lim), lim, 1e12)
    # the tangential term with its weight folded in: sqrt(mu_k) (t . J (y - q_ref))
    root_mu = np.sqrt(np.broadcast_to(np.asarray(mu, float), (n,)))
    tj = tj * root_mu[:, None]
    if measure is None:
        def measure(axes, rows):
            return np.linalg.norm(np.einsum("nim,nm->ni", pj[rows], axes - q_ref[rows]), axis=1)
    # a window where the time law itself exceeds a limit by more than the check's margin
    # cannot be brought within it by a command that follows the path: it is left as the
    # start command, and the check names the law's peak (the feed law of the 1250-line CAM
    # contour of tests/programs: 47 such windows; 21.9 -> 5.1 s, the same peaks reported)
    law = q_ref if law is None else np.asarray(law, float)
    ref_lim = fixed_lim * (1.0 + REFERENCE_MARGIN)
    every = list(_windows(n, window, keep))
    windows = [(a, b) for a, b in every if _within_limits(law, a, b, ref_lim)]
    y = predict(u)
    solved = 0
    with _one_blas_thread():
        for sweep in range(max(int(passes), 1)):
            # the error of the whole command, measured once a pass and patched where a step
            # is taken (the measure is per sample, given the accepted command before it: one
            # call instead of one per window, which on the RTCP sweep's 800 windows was
            # nearly all of the time)
            error = np.array(measure(y, slice(0, n)), float)
            # the first pass visits every window; later ones only those near the peak, which
            # the windows' overlaps and the friction's nonlinearity leave for another step
            floor = tolerance if not sweep else max(tolerance, focus * float(np.max(error)))
            for start, stop in windows:
                ext = min(stop + tail, n)
                over = not _within_limits(u, start, stop, fixed_lim)
                if over or np.max(error[start:ext]) > floor:
                    u, y, kept = _step(u, y, q_ref, pj, tj, models, free, fixed_lim, start,
                                       stop - start, ext - stop, lam, friction, held, predict,
                                       settle, measure, over, error)
                    solved += kept
    if info is not None:
        info["optimal_windows_solved"] = solved
        info["optimal_windows_over_the_law"] = len(every) - len(windows)
    return u


def _windows(n: int, window: int, keep: int):
    """``(start, stop)`` of the windows over n samples: ``window`` long from sample 3, each
    ``keep`` after the last, the last one full size and ending at the last sample."""
    start = 3
    while start < n - 3:
        if n - start < window:
            start = max(n - window, 3)
        stop = min(start + window, n)
        yield start, stop
        if stop >= n:
            return
        start += keep


def _step(u, y, q_ref, pj, tj, models, free, lim, start, w, tail, lam, friction, held,
          predict, settle, measure, over, error):
    """One Gauss-Newton step on the window [start, start + w): ``(u, y, 1)`` with the step
    taken (``error``, the measure of ``y`` per sample, updated over the stretch it reaches),
    or ``(u, y, 0)`` when the prediction and the measure refuse it."""
    n = u.shape[0]
    stop = start + w
    du = _window(u, y, q_ref, pj, tj, models, free, lim, start, w, tail, lam, friction, held)
    if du is None:
        return u, y, 0
    # keep the step only if the full prediction (friction) and the measure agree; a shorter
    # step where the linearisation reached too far (friction's slope at a reversal): within
    # the limits too, between two commands that keep them
    reach = slice(max(start - 4, 0), n if settle is None else min(stop + settle, n))
    now = error[reach]
    for fraction in (1.0, 0.5, 0.25) if not over else (1.0,):
        trial = u.copy()
        trial[start:stop, free] += fraction * du
        y_trial = _repredict(predict, u, y, trial, start, stop, settle)
        new = measure(y_trial[reach], reach)
        better = np.sum(new ** 2) < np.sum(now ** 2) and np.max(new) <= np.max(now)
        if over and not np.all(np.isfinite(new)):
            break       # a step the drive train cannot take (the play taken up on the other side)
        if over or (better and _within_limits(trial, start, stop, lim)
                    and _keeps_directions(trial, u, start, stop, held)):
            if hasattr(measure, "accept"):
                measure.accept(y_trial[reach], reach)
            error[reach] = new
            return trial, y_trial, 1
    return u, y, 0


def _within_limits(command: np.ndarray, start: int, stop: int, lim: np.ndarray) -> bool:
    """Whether the 1st to 3rd differences of ``command`` ending in [start, stop) are within
    ``lim`` (3, m): v T, a T^2, j T^3."""
    return all(np.all(np.abs(np.diff(command[start - 3:stop], k, axis=0))[-(stop - start):]
                      <= lim[k - 1] * (1 + 1e-9)) for k in (1, 2, 3))


def _keeps_directions(trial: np.ndarray, u: np.ndarray, start: int, stop: int, held) -> bool:
    """Whether every step of ``trial`` into [start, stop) on the ``held`` axes has the
    direction ``u``'s step has there (rest: rest), by the twin's threshold over ``u``."""
    from .twin import step_signs

    for i in range(u.shape[1]):
        if held[i]:
            scale = float(np.max(np.abs(u[:, i])))
            if not np.array_equal(step_signs(trial[start - 1:stop, i], scale),
                                  step_signs(u[start - 1:stop, i], scale)):
                return False
    return True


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


def _window(u, y, q_ref, pj, tj, models, free, lim, start, w, tail, lam, friction, held):
    from .twin import step_signs

    orders = tuple(len(models[i][0]) - 1 for i in free)
    n = w + tail
    rows = slice(start, start + n)
    filters, gain = friction if friction is not None else ([None] * u.shape[1], None)
    slope = None
    if gain is not None:
        around = u[start - 1:start + n + 1]
        if start + n + 1 > u.shape[0]:            # the last window: its end held
            around = np.vstack([around, around[-1:]])
        slope = gain(around)[1:-1]
        # the friction's part only where its slope matters: near a reversal (away from one
        # the Coulomb torque is flat, and the small viscous slope is left to the prediction).
        # Elsewhere its slope is zeroed rather than its equations dropped: the same QP, and
        # one solver to build for every window (each build took about 0.6 s)
        steepest = np.abs(gain(np.zeros((3, u.shape[1])))[1])
        flat = np.max(np.abs(slope), axis=0) <= 1e-2 * steepest
        slope[:, flat] = 0.0
    forders = tuple(-1 if filters[i] is None else len(filters[i][0]) - 1 for i in free)
    kept = tuple(bool(held[i]) for i in free)
    solver, lbg, ubg = _solver(w, tail, len(free), orders, forders, kept)
    ways = []
    for i in free:
        if held[i]:
            way = step_signs(u[start - 1:start + w, i], float(np.max(np.abs(u[:, i]))))
            ways.append(np.concatenate([way, (way == 0).astype(float)]))
    fcoefs = [np.concatenate([filters[i][0], filters[i][1], slope[:, i]]) for i in free
              if filters[i] is not None]
    dev = y[rows] - q_ref[rows]
    c = np.einsum("nim,nm->ni", pj[rows], dev)
    ct = np.sum(tj[rows] * dev, axis=1)           # tj carries sqrt(mu) already
    M = [pj[rows][:, :, i] for i in free]
    coefs = [np.concatenate([models[i][0], models[i][1]]) for i in free]
    hist = np.zeros((3, len(free)))
    base = u[start - 3:start + w][:, free]
    p = np.concatenate([c.ravel(order="F"), *[x.ravel(order="F") for x in M],
                        tj[rows][:, free].ravel(order="F"), ct, *coefs, *fcoefs, *ways,
                        hist.ravel(order="F"), base.ravel(order="F"),
                        lim[:, free].ravel(order="F"), [1.0, lam]])
    size = w * len(free) + n * len(free) + n * sum(o >= 0 for o in forders)
    lbx = np.full(size, -np.inf)
    ubx = np.full(size, np.inf)
    # the window joins the command after it unchanged; the last one ends as the start command
    # does, at rest (the machine stays at the last sample after the file: a last window free
    # to move its end made the tiny program of tests/test_defaults.py stop with 224x C's jerk,
    # and the headroom loop then stretched its law 6.1x)
    for i in range(len(free)):
        lbx[i * w + w - 3:i * w + w] = 0.0
        ubx[i * w + w - 3:i * w + w] = 0.0
    res = solver(x0=np.zeros(size), p=p, lbg=lbg, ubg=ubg, lbx=lbx, ubx=ubx)
    # an iterate cut off at the iteration limit is still a proposal: the caller predicts it
    # again and checks its limits exactly before keeping it
    if solver.stats().get("return_status") not in ("Solve_Succeeded",
                                                   "Solved_To_Acceptable_Level",
                                                   "Maximum_Iterations_Exceeded"):
        return None
    x = np.asarray(res["x"]).ravel()
    if not np.all(np.isfinite(x)):
        return None
    return 1e-3 * x[: w * len(free)].reshape(len(free), w).T       # um -> mm
