"""Digital twin: axis commands through each axis's servo model and its drive train.

For every axis with a ``[servo.<axis>]`` table the twin runs, on the whole command at once:

1. the servo model's discrete closed loop (:mod:`compensation.servo`): the position the loop
   controls (the motor, in a semi-closed loop; the table, in a full-closed one), with the
   feedback delay inside the loop where the controller closes it (``cascade``);
2. friction, Coulomb ``coulomb`` (N m) and viscous ``viscous`` (N m s/rad) at the motor, as a
   torque through the loop's disturbance response. The torque follows the commanded velocity
   (known before the run, so the whole response is one linear filter), the Coulomb part as
   ``tanh(v / coulomb_velocity)`` (rad/s at the motor, default 0.05: a step at a reversal, and
   no full torque flipping with the noise of a command at rest); the quadrant glitch at a
   reversal is the loop's response to the torque's jump;
3. for a semi-closed axis (one with a ``backlash`` or a worm), the drive train between motor and
   table: backlash ``backlash`` as a play of that total width (the table in contact on the side
   of the first motion, where the axis was referenced: it follows the motor exactly until the
   first reversal, and lags it by the backlash after it), and the worm-gear fluctuation ``worm_ccw sin(worm_teeth theta)`` turning
   CCW, ``worm_cw sin(worm_teeth theta)`` turning CW (Sato eq. 9);
4. the feedback the controller reads: the loop position ``delay`` seconds (whole cycles) late and
   quantised to ``quantum`` (encoder resolution), and the following errors: the controller's
   (command minus that feedback, as the Wen paper's controller computes it) and the drive's
   (command minus its own undelayed encoder).

The nonlinearities come from the ``[twin.<axis>]`` table (lengths in mm, angles in deg, as the
axis limits); all of them are optional. With none given the twin is the linear model exactly.
Quantisation acts on what is measured, not inside the loop: at encoder steps of 0.1 um or
0.0001 deg the loop's own response to its quantised feedback is far below the step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from .errors import table_error
from .servo import NonNegative, ServoConfigError, ServoModel, from_config

__all__ = ["AxisTwin", "Twin", "TwinResult", "axis_twin", "twin_from_machine", "play",
           "TWIN_KEYS", "TwinConfig", "twin_config"]

COULOMB_VELOCITY = 0.05    # rad/s at the motor: the default width of the Coulomb friction's
                           # tanh (0.08 mm/s on a 10 mm lead)
_ANGLES = {"backlash", "worm_cw", "worm_ccw", "quantum"}   # deg in the file for a rotary axis


@dataclass
class AxisTwin:
    """One axis of the twin, internal units (mm or rad)."""

    name: str
    model: ServoModel
    backlash: float = 0.0
    worm_cw: float = 0.0
    worm_ccw: float = 0.0
    worm_teeth: float = 0.0
    coulomb: float = 0.0
    viscous: float = 0.0
    quantum: float = 0.0
    coulomb_velocity: float = COULOMB_VELOCITY

    @property
    def semi_closed(self) -> bool:
        """Whether the loop measures the motor (a drive train between motor and table)."""
        return bool(self.backlash or self.worm_cw or self.worm_ccw)

    @property
    def linear(self) -> bool:
        return not (self.semi_closed or self.coulomb or self.viscous or self.quantum)


class TwinConfig(BaseModel):
    """The ``[twin.<axis>]`` table (file units: mm, or deg on a rotary axis for the lengths
    marked so), every key optional: a key left out takes :class:`AxisTwin`'s default."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    backlash: NonNegative | None = Field(None, description="play, mm or deg")
    worm_cw: NonNegative | None = Field(None, description="worm fluctuation turning CW, deg")
    worm_ccw: NonNegative | None = Field(None, description="... turning CCW, deg")
    worm_teeth: NonNegative | None = Field(None, description="teeth of the worm wheel")
    coulomb: NonNegative | None = Field(None, description="Coulomb friction, N m")
    viscous: NonNegative | None = Field(None, description="viscous friction, N m s/rad")
    quantum: NonNegative | None = Field(None, description="encoder step, mm or deg")
    coulomb_velocity: NonNegative | None = Field(None, description="tanh width, rad/s")


TWIN_KEYS = set(TwinConfig.model_fields)


def twin_config(table) -> TwinConfig:
    """The typed ``[twin.<axis>]`` table; :class:`ServoConfigError` naming the key (its field
    is the key in the table, ``worm_teeth``)."""
    if not isinstance(table, dict):
        raise ServoConfigError("", "must be a table")
    try:
        config = TwinConfig.model_validate(table)
    except ValidationError as exc:
        raise ServoConfigError(*table_error(exc, "twin table", TWIN_KEYS)) from None
    if (config.worm_cw or config.worm_ccw) and not config.worm_teeth:
        raise ServoConfigError("worm_teeth", "missing (the worm fluctuation needs the "
                               "number of teeth of the worm wheel)")
    return config


@dataclass
class TwinResult:
    """What the twin predicts, arrays (n, m) in internal units, columns in ``names`` order."""

    t: np.ndarray
    names: tuple
    command: np.ndarray
    actual: np.ndarray          # table (or limb) position
    loop: np.ndarray            # the position the loop controls (motor, in semi-closed loop)
    feedback: np.ndarray        # what the controller reads: late and quantised
    fe_controller: np.ndarray   # command - feedback
    fe_drive: np.ndarray        # command - the drive's own (undelayed) encoder
    velocity: np.ndarray        # the loop's velocity, units / s


def play(x: np.ndarray, width: float, *, start: float | None = None,
         first: float | None = None, scale: float | None = None) -> np.ndarray:
    """The table behind a backlash of total ``width`` driven by the motor position ``x`` (n,):
    ``y_k = clip(y_k-1, x_k - width/2, x_k + width/2)``, in contact on the side of the first
    motion that exceeds half the play and offset so that ``y_0 = x_0``.

    ``start``, ``first``: continue a run instead: the table was at ``start`` at the sample
    ``x[0]``, in contact on the side ``first`` (+1, -1; :func:`contact_side` of the whole
    run). ``scale``: the size whose 1e-12 is a step too small to count as motion (default the
    largest ``|x|``; give the whole run's to continue it exactly).

    Within a run of one direction the recursion is a running maximum (or minimum), so the
    loop is over the reversals of ``x``, not its samples.
    """
    x = np.asarray(x, float)
    if width <= 0 or x.size == 0:
        return x.copy()
    half = width / 2
    filled = _steps(x, scale)
    if first is None:
        first = contact_side(x, width, scale)
    if filled is None:
        return np.full_like(x, x[0] if start is None else start)
    y = np.empty_like(x)
    y[0] = (x[0] if start is None else start) - half * first
    starts = np.concatenate(([0], np.flatnonzero(np.diff(filled)) + 1))
    stops = np.concatenate((starts[1:], [filled.size]))
    for a, b in zip(starts, stops):     # one numpy call per run of one direction
        seg = x[a + 1:b + 1]
        if filled[a] > 0:
            y[a + 1:b + 1] = np.maximum.accumulate(np.maximum(seg - half, y[a]))
        else:
            y[a + 1:b + 1] = np.minimum.accumulate(np.minimum(seg + half, y[a]))
    return y + half * first            # measured from that contact: the table starts at x[0]


def step_signs(x: np.ndarray, scale: float | None = None) -> np.ndarray:
    """The sign (-1, 0, +1) of every step of ``x`` (n - 1,), a step below 1e-12 of ``scale``
    (default the largest ``|x|``) counting as none: the twin's threshold for motion."""
    dx = np.diff(x)
    tiny = 1e-12 * max(float(np.max(np.abs(x))) if scale is None else scale, 1.0)
    return np.sign(np.where(np.abs(dx) > tiny, dx, 0.0))


def _steps(x: np.ndarray, scale: float | None = None) -> np.ndarray | None:
    """The direction (+1, -1) of every step of ``x``, carried over steps without motion (and
    the first motion's back to the start); None when ``x`` does not move."""
    direction = step_signs(x, scale)
    moving = np.flatnonzero(direction)
    if moving.size == 0:
        return None
    filled = direction[moving][np.maximum(np.searchsorted(moving, np.arange(direction.size),
                                                          side="right") - 1, 0)]
    filled[:moving[0]] = direction[moving[0]]
    return filled


def contact_side(x: np.ndarray, width: float, scale: float | None = None) -> float:
    """The side (+1, -1) the backlash of ``width`` is in contact on over the run ``x``: that of
    the first motion that exceeds half the play (a motion smaller than the play, noise of a
    pre-warp at rest, does not decide the side), else of the first motion at all."""
    x = np.asarray(x, float)
    far = np.flatnonzero(np.abs(x - x[0]) > width / 2)
    if far.size:
        return float(np.sign(x[far[0]] - x[0]))
    filled = _steps(x, scale)
    return 1.0 if filled is None else float(filled[0])


def drive_train(axis: AxisTwin, loop: np.ndarray, *, start: float | None = None,
                first: float | None = None, scale: float | None = None):
    """``(table, actual)`` (n,) of a semi-closed axis driven by the motor ``loop`` (n,): the
    table behind the backlash (:func:`play`; ``start``, ``first`` and ``scale`` continue a run)
    and the actual position with the worm fluctuation of the turning direction."""
    table = play(loop, axis.backlash, start=start, first=first, scale=scale)
    actual = table
    if axis.worm_teeth and (axis.worm_cw or axis.worm_ccw):
        turning = np.sign(np.gradient(loop)) if loop.size > 1 else np.ones_like(loop)
        ccw = _carry(turning) >= 0
        amp = np.where(ccw, axis.worm_ccw, axis.worm_cw)
        actual = table + amp * np.sin(axis.worm_teeth * table)
    return table, actual


def _delayed(x: np.ndarray, cycles: int) -> np.ndarray:
    if cycles <= 0:
        return x
    return np.concatenate([np.repeat(x[:1], cycles, axis=0), x[:-cycles]])


def _quantised(x: np.ndarray, quantum: float) -> np.ndarray:
    return np.round(x / quantum) * quantum if quantum > 0 else x


class Twin:
    """The machine's axes, each an :class:`AxisTwin` (axes without a servo model follow
    their commands exactly)."""

    def __init__(self, names, axes: dict[str, AxisTwin]):
        self.names = tuple(names)
        self.axes = axes

    def run(self, t: np.ndarray, command: np.ndarray) -> TwinResult:
        """Run commands (n, m) sampled at the times ``t`` (a constant period) through the
        twin; see the module docstring."""
        t = np.asarray(t, float)
        r = np.asarray(command, float)
        if r.ndim != 2 or r.shape[1] != len(self.names) or r.shape[0] != t.size:
            raise ValueError(f"commands must be (n, {len(self.names)}) with n = len(t)")
        if t.size < 2:
            raise ValueError("the twin needs at least two samples")
        period = float(t[1] - t[0])
        out = {k: np.empty_like(r) for k in ("actual", "loop", "feedback", "fe_controller",
                                             "fe_drive", "velocity")}
        for i, name in enumerate(self.names):
            cols = self._axis(self.axes.get(name), r[:, i], period)
            for key, value in cols.items():
                out[key][:, i] = value
        return TwinResult(t=t, names=self.names, command=r, **out)

    @staticmethod
    def _axis(axis: AxisTwin | None, r: np.ndarray, period: float) -> dict:
        if axis is None:
            vel = np.gradient(r, period)
            return dict(actual=r, loop=r, feedback=r, fe_controller=np.zeros_like(r),
                        fe_drive=np.zeros_like(r), velocity=vel)
        model = axis.model
        loop = model.simulate(r, period)
        if axis.coulomb or axis.viscous:
            v_ref = np.gradient(r, period) / getattr(model, "R", 1.0)   # motor rad/s
            torque = friction_torque(axis, v_ref)
            loop = loop + model.disturbance_response(torque, period)
        actual = loop
        if axis.semi_closed:
            _, actual = drive_train(axis, loop)
        seen = _quantised(loop, axis.quantum)
        feedback = _delayed(seen, model.delay_cycles(period))
        return dict(actual=actual, loop=loop, feedback=feedback, fe_controller=r - feedback,
                    fe_drive=r - seen, velocity=np.gradient(loop, period))


def friction_torque(axis: AxisTwin, velocity: np.ndarray) -> np.ndarray:
    """Friction torque (N m) at motor velocity ``velocity`` (rad/s): Coulomb, regularised as
    ``coulomb tanh(v / coulomb_velocity)`` (a command at rest whose last digits wiggle meets
    no full Coulomb torque flipping with them), plus viscous."""
    width = max(axis.coulomb_velocity, 1e-12)
    return axis.coulomb * np.tanh(velocity / width) + axis.viscous * velocity


def _carry(direction: np.ndarray) -> np.ndarray:
    """``direction`` with its zeros replaced by the last non-zero value (+1 before any)."""
    idx = np.where(direction != 0, np.arange(direction.size), 0)
    np.maximum.accumulate(idx, out=idx)
    out = direction[idx]
    out[out == 0] = 1.0
    return out


def axis_twin(name: str, servo: dict, twin: dict | None = None, rotary: bool = False
              ) -> AxisTwin:
    """An :class:`AxisTwin` from the ``[servo.<axis>]`` and ``[twin.<axis>]`` tables (file
    units: mm, deg; converted to mm, rad). Raises :class:`ServoConfigError` naming the key
    (``twin.<key>`` for the twin table)."""
    model = from_config(servo)
    try:
        config = twin_config(twin or {})
    except ServoConfigError as exc:
        raise ServoConfigError(f"twin.{exc.field}", exc.msg) from None
    values = config.model_dump(exclude_none=True)
    for key in _ANGLES & set(values) if rotary else ():
        values[key] = np.deg2rad(values[key])
    return AxisTwin(name=name, model=model, **values)


def twin_from_machine(machine) -> Twin:
    """The twin of a machine: a :class:`compensation.plant.Plant` (``trajgen.Machine.plant()``;
    a machine object itself is deprecated)."""
    from .plant import as_plant

    plant = as_plant(machine)
    axes = {}
    for name, unit in zip(plant.axis_names, plant.axis_units):
        if name in plant.servo:
            axes[name] = axis_twin(name, plant.servo[name], plant.twin.get(name),
                                   rotary=unit == "rad")
    return Twin(tuple(plant.axis_names), axes)
