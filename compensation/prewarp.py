"""Pre-warp strategies: commands shifted and shaped so that the real axes land on the path.

Each strategy has a name in ``STRATEGIES`` and the same signature::

    new_values = strategy(t, values, context)

with ``t`` (n,) in s, ``values`` (n, m) the axis commands in mm/rad, and ``context`` a
:class:`Context` (the machine as plain data, a :class:`compensation.plant.Plant`, whose
``[servo.<axis>]`` tables are the compensator's model and whose ``[twin.<axis>]`` friction it
also knows; the period; the reference poses; a run log).
Axes without a servo model keep their commands.

- ``none``: the commands unchanged.
- ``static`` (Wen's precompensation): ``r + e_est(r)``, the steady-state error terms of the
  model (:mod:`compensation.tracking`).
- ``corrected`` (Wen's correction factor): ``r + k e_est(r)``, ``k = TE_act / TE_est`` per axis
  from the run log when there is one, else from a twin run of ``r`` on the model; constant, or
  time-varying with ``k_window`` (samples).
- ``inverse``: exact stable inversion of the model over the whole command
  (:mod:`compensation.inversion`: the delay undone by a shift, zero-phase ZPETC where the
  discrete model has zeros outside the unit circle), aimed at ``r`` minus the friction
  response the model predicts; with ``inverse_method = "feedforward"`` instead Sato's
  feed-forward of eq. 4 times the Butterworth, as a prefilter (cascade axes).
- ``optimal``: :mod:`compensation.optimal`, warm-started from ``inverse``.

Sato's S1 and S2 (:mod:`compensation.sato`) are added to the reference of any strategy but
``none`` on the axes whose ``[compensation.<axis>]`` table gives their parameters (the
strategy then shapes ``r + S``, the motor target that puts the table on ``r``). The correction
a strategy adds is band-limited (``correction_cutoff_hz``, zero-phase).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .plant import Plant, as_plant
from .strategies import STRATEGIES, strategy_spec

__all__ = ["STRATEGIES", "prewarp", "Context", "axis_models", "predict", "loop_target",
           "ContourMeasure"]


@dataclass
class Context:
    """What a strategy may use. ``machine`` is a :class:`compensation.plant.Plant` (an object
    shaped like trajgen's ``Machine`` is turned into one, deprecated)."""

    machine: Plant
    period: float
    poses: np.ndarray | None = None       # reference poses (n, k) at every sample
    polyline: np.ndarray | None = None    # the reference path's tool points (m, 3), mm
    reference: np.ndarray | None = None   # the commands before S1/S2 (set by prewarp)
    run_log: dict | None = None           # {axis: {"command", "feedback", "fe_drive", ...}}
    options: object = None                # the strategy's options model (set by prewarp)
    info: dict = field(default_factory=dict)


def axis_models(machine) -> dict:
    """``{axis: AxisTwin}`` of the compensator (``machine`` a :class:`Plant`): the servo
    models and known friction."""
    from .twin import twin_from_machine

    return twin_from_machine(as_plant(machine)).axes


def _friction(axis, r: np.ndarray, period: float, coulomb: bool = True) -> np.ndarray:
    """The displacement the model's friction causes along the command ``r`` (0 without it;
    the viscous part only without ``coulomb``)."""
    c = axis.coulomb if coulomb else 0.0
    if not (c or axis.viscous):
        return np.zeros_like(r)
    from dataclasses import replace

    from .twin import friction_torque

    v = np.gradient(r, period) / getattr(axis.model, "R", 1.0)
    torque = friction_torque(replace(axis, coulomb=c), v)
    return axis.model.disturbance_response(torque, period)


def predict(models: dict, names, values: np.ndarray, period: float,
            friction_of: np.ndarray | None = None) -> np.ndarray:
    """The model's actual axes (n, m) for the commands ``values``: each servo model's
    response plus the friction response along ``friction_of`` (default: the commands)."""
    out = np.array(values, float)
    ref = values if friction_of is None else friction_of
    for i, name in enumerate(names):
        axis = models.get(name)
        if axis is None:
            continue
        out[:, i] = axis.model.simulate(values[:, i], period) + _friction(axis, ref[:, i],
                                                                           period)
    return out


def _each_axis(values, context, fn):
    names = context.machine.axis_names
    models = axis_models(context.machine)
    out = np.array(values, float)
    for i, name in enumerate(names):
        if name in models:
            out[:, i] = fn(models[name], values[:, i], i)
    return out


def _static(t, values, context):
    from .tracking import estimate

    return _each_axis(values, context, lambda axis, r, i: r + estimate(r, axis.model,
                                                                      context.period))


def _corrected(t, values, context):
    from .tracking import correction_factor, estimate

    period = context.period
    names = context.machine.axis_names
    models = axis_models(context.machine)
    if context.run_log is None:
        actual = predict(models, names, values, period)
    window = context.options.k_window
    factors = {}

    def one(axis, r, i):
        est = estimate(r, axis.model, period)
        if context.run_log is not None and names[i] in context.run_log:
            log = context.run_log[names[i]]
            te_act = log["fe_drive"] if "fe_drive" in log else r - log["feedback"]
        else:
            te_act = r - actual[:, i]
        k = correction_factor(te_act, est, window)
        factors[names[i]] = float(np.mean(k))
        return r + k * est

    out = _each_axis(values, context, one)
    context.info["correction_factor"] = factors
    return out


def _inverse(t, values, context):
    from .inversion import feedforward_prefilter, stable_inverse

    period = context.period
    method = context.options.inverse_method
    coulomb = context.options.coulomb_friction

    def invert(axis, target, i):
        if method != "feedforward":
            return stable_inverse(target, *axis.model.discrete(period))
        if axis.model.model != "cascade":
            raise ValueError(f"inverse_method 'feedforward' needs a cascade model; "
                             f"{context.machine.axis_names[i]} is {axis.model.model}")
        return feedforward_prefilter(target, axis.model, period)

    def one(axis, r, i):
        # the friction response along the reference is aimed off (the drive meets it along
        # the command, a little earlier); its Coulomb step at a reversal would need an
        # impulse in the command, which the band limit spreads (``coulomb_friction = False``:
        # the viscous part only)
        target = r - _friction(axis, r, period, coulomb=coulomb)
        return r + _band_limited(invert(axis, target, i) - r, context)

    return _each_axis(values, context, one)


def _optimal(t, values, context):
    from .optimal import contour_jacobians, corner_weights, optimise

    if context.poses is None:
        raise ValueError("the optimal strategy needs the reference poses")
    period = context.period
    machine = context.machine
    names = machine.axis_names
    models = axis_models(machine)
    u0 = _inverse(t, values, context)
    poses = context.poses
    pj, tj = contour_jacobians(machine.kinematics, poses, period)
    discrete = [models[n].model.discrete(period) if n in models else None for n in names]
    v, a, j = machine.limit_arrays()
    opts = context.options
    mu = opts.optimal_mu
    # the machine's axes are the loop's less Sato's S1/S2 (what the loop adds for them)
    offset = None if context.reference is None else values - context.reference
    measure = ContourMeasure(machine.kinematics, poses, context.polyline, offset, models, names,
                             predict(models, names, u0, period))
    tolerance = opts.optimal_tolerance
    if opts.optimal_fraction:
        plain = predict(models, names, values, period)
        error = ContourMeasure(machine.kinematics, poses, context.polyline, offset, models,
                               names, plain)(plain, slice(0, plain.shape[0]))
        tolerance = min(tolerance, opts.optimal_fraction * float(np.max(error)))
    context.info["optimal_tolerance_mm"] = tolerance
    return optimise(u0, lambda u: predict(models, names, u, period),
                    discrete, values, pj, tj, (v, a, j), period,
                    friction=_friction_slopes(models, names, period),
                    held=[n in models and models[n].semi_closed for n in names],
                    window=opts.optimal_window, tolerance=tolerance,
                    passes=opts.optimal_passes,
                    mu=corner_weights(poses[:, :3], mu), settle=_settling_samples(models, period),
                    measure=measure, law=context.reference, info=context.info)


class ContourMeasure:
    """``measure(axes, rows) -> (k,)``: the contour error (mm) of predicted loop positions
    (k, m) at the samples ``rows``, as :func:`trajgen.simulate` measures it: through the
    forward kinematics (started from the reference poses (n, k) of those samples), the
    distance of the tool point to the reference path (``polyline`` (p, 3), mm; default the
    reference points).

    An axis whose model has a drive train (``models[name].semi_closed``: backlash, worm) goes
    through it (:func:`compensation.twin.drive_train`), continued from the table of the
    accepted command ``loop`` (n, m) before ``rows``; :meth:`accept` records a step taken. A
    change whose table has not come back to the accepted one by the end of ``rows`` (the
    backlash taken up on the other side) or that changes the side the play first closes on
    measures infinite. Other axes have ``offset`` (n, m) taken off (Sato's S1/S2: the loop's
    target less the table's)."""

    def __init__(self, kinematics, poses: np.ndarray, polyline: np.ndarray | None = None,
                 offset: np.ndarray | None = None, models: dict | None = None, names=(),
                 loop: np.ndarray | None = None):
        from .contour import PathDistance
        from .twin import contact_side, drive_train

        self.kinematics, self.poses, self.offset = kinematics, poses, offset
        self.distance = PathDistance(poses[:, :3] if polyline is None else polyline)
        models = models or {}
        self.loop = None if loop is None else np.array(loop, float)
        self.trains = {} if loop is None else {
            i: models[name] for i, name in enumerate(names)
            if name in models and models[name].semi_closed}
        self.table, self.first, self.scale, self.far = {}, {}, {}, {}
        for i, axis in self.trains.items():
            x = self.loop[:, i]
            self.scale[i] = float(np.max(np.abs(x)))
            self.first[i] = contact_side(x, axis.backlash, self.scale[i])
            far = np.flatnonzero(np.abs(x - x[0]) > axis.backlash / 2)
            self.far[i] = int(far[0]) if far.size else x.size
            self.table[i] = drive_train(axis, x, scale=self.scale[i])[0]

    def __call__(self, axes: np.ndarray, rows: slice) -> np.ndarray:
        table = np.array(axes, float)
        if self.offset is not None:
            table -= self.offset[rows]
        for i in self.trains:
            train = self._train(i, axes[:, i], rows)
            if train is None:
                return np.full(axes.shape[0], np.inf)
            table[:, i] = train[1]
        return self.distance(self.kinematics.forward(table, guess=self.poses[rows])[:, :3]).size

    def accept(self, axes: np.ndarray, rows: slice) -> None:
        """Record that the loop positions ``axes`` at ``rows`` are the accepted ones now."""
        for i in self.trains:
            self.table[i][rows] = self._train(i, axes[:, i], rows)[0]
        if self.loop is not None:
            self.loop[rows] = axes

    def _train(self, i: int, x: np.ndarray, rows: slice):
        """``(table, actual)`` of the drive train of axis ``i`` for loop positions ``x`` at
        ``rows``, continued from the accepted table; None if the change would outlast
        ``rows`` or move the side of first contact."""
        from .twin import contact_side, drive_train

        axis, n = self.trains[i], self.loop.shape[0]
        lo, hi = rows.start or 0, min(rows.stop, n)
        if lo <= self.far[i]:
            head = np.concatenate([self.loop[:lo, i], x])
            if contact_side(head, axis.backlash, self.scale[i]) != self.first[i]:
                return None
        before = [self.loop[lo - 1, i]] if lo > 0 else []
        after = [self.loop[hi, i]] if hi < n else []
        run = np.concatenate([before, x, after])
        start = self.table[i][lo - 1] if lo > 0 else None
        table, actual = drive_train(axis, run, start=start, first=self.first[i],
                                    scale=self.scale[i])
        keep = slice(len(before), len(before) + x.size)
        table, actual = table[keep], actual[keep]
        if hi < n and abs(table[-1] - self.table[i][hi - 1]) > 1e-12 * max(self.scale[i], 1.0):
            return None
        return table, actual


def _friction_slopes(models: dict, names, period: float):
    """``(filters, gain)`` for :func:`compensation.optimal.optimise`: the model's friction
    response filters and the slope of its friction torque along a command, per command
    change ``u[k+1] - u[k-1]`` (the central difference that gives the velocity)."""
    from .twin import friction_torque

    filters = [models[name].model.disturbance_discrete(period)
               if name in models and (models[name].coulomb or models[name].viscous) else None
               for name in names]
    if all(f is None for f in filters):
        return None

    def gain(u):
        out = np.zeros_like(u)
        for i, name in enumerate(names):
            if filters[i] is None:
                continue
            axis = models[name]
            ratio = getattr(axis.model, "R", 1.0)
            v = np.gradient(u[:, i], period) / ratio
            step = 1e-6 * max(axis.coulomb_velocity, 1e-9)
            slope = (friction_torque(axis, v + step)
                     - friction_torque(axis, v - step)) / (2 * step)
            out[:, i] = slope / (2 * period * ratio)
        return out

    return filters, gain


def _settling_samples(models: dict, period: float, probe: int = 1 << 15,
                      rel: float = 1e-10) -> int | None:
    """Samples after which every axis's impulse responses (to the command and to a friction
    torque) stay below ``rel`` of their peak; None when one has not settled within ``probe``."""
    impulse = np.zeros(probe)
    impulse[0] = 1.0
    longest = 1
    for axis in models.values():
        for h in (axis.model.simulate(impulse, period, initial=0.0),
                  axis.model.disturbance_response(impulse, period)):
            peak = np.max(np.abs(h))
            if peak == 0:
                continue
            last = int(np.flatnonzero(np.abs(h) > rel * peak)[-1])
            if last >= probe - 2:
                return None
            longest = max(longest, last + 1)
    return longest


def _sato(values, context):
    """``values`` plus S1 + S2 of them on the axes with a ``[compensation.<axis>]`` table."""
    from .sato import sato_compensation

    plant = context.machine
    tables = plant.compensation
    names = plant.axis_names
    units = plant.axis_units
    _, _, j = plant.limit_arrays()
    out = np.array(values, float)
    for axis, table in tables.items():
        if axis in names and isinstance(table, dict):
            i = names.index(axis)
            out[:, i] += sato_compensation(values[:, i], context.period, table,
                                           rotary=units[i] == "rad", j_max=float(j[i]))
    return out


def loop_target(values: np.ndarray, machine, period: float) -> np.ndarray:
    """What each axis's loop must follow for the axis to be at ``values``: the values plus
    Sato's S1/S2 where the machine configures them (a semi-closed loop sees the motor, on the
    other side of the backlash and the worm)."""
    return _sato(values, Context(machine=as_plant(machine), period=period))


def _band_limited(correction: np.ndarray, context: Context) -> np.ndarray:
    """The correction through the zero-phase low-pass at ``correction_cutoff_hz``
    (:data:`compensation.inversion.CUTOFF_HZ` by default; None or 0: unfiltered)."""
    from .inversion import CUTOFF_HZ, zero_phase_lowpass

    return zero_phase_lowpass(correction, context.period,
                              getattr(context.options, "correction_cutoff_hz", CUTOFF_HZ))


def prewarp(t: np.ndarray, values: np.ndarray, method: str = "none",
            context: Context | dict | None = None) -> np.ndarray:
    """Apply the named strategy (then Sato's S1/S2 where configured); see the module
    docstring. ``context.options`` may be a dict or the strategy's options model: it is
    validated by the model (unknown keys refused)."""
    import importlib

    spec = strategy_spec(method)
    if isinstance(context, dict) or context is None:
        context = Context(**(context or {}))
    if context.machine is not None and not isinstance(context.machine, Plant):
        context.machine = as_plant(context.machine)
    if not isinstance(context.options, spec.options):
        context.options = spec.options.model_validate(dict(context.options or {}))
    values = np.asarray(values, float)
    if spec.target is None:
        return values
    missing = [need for need in sorted(spec.needs) if getattr(context, need) is None]
    if missing:
        raise ValueError(f"the {method} strategy needs the reference {', '.join(missing)}")
    # Sato's S1/S2 first: the loop must bring the motor to ``r + S`` for the table to be at
    # ``r``, so the strategies shape that target
    target = _sato(values, context)
    context.reference = values
    module, name = spec.target.split(":")
    out = getattr(importlib.import_module(module), name)(t, target, context)
    if not spec.band_limits_itself:
        out = target + _band_limited(out - target, context)
    if not np.all(np.isfinite(out)):
        raise ValueError(f"the {method} compensation produced non-finite commands")
    return out
