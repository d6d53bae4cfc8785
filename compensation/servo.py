"""Axis servo models: transfer functions for analysis, fast discrete simulation for the twin.

Two models, each built from the ``[servo.<axis>]`` table of a machine file by
:func:`from_config`:

``cascade`` (Sato & Tsutsumi, Fig. 3): P position loop ``Kpp``, the velocity loop simplified
to ``wn^2 / (s + wn)^2`` (``wn = Kvp / J``, eq. 1, when ``wn`` is not given), ball-screw
constant ``R`` (1 for a rotary axis in semi-closed loop) and an optional feed-forward
``Kff(s) = s (s + wn)^2 / (wn^2 R)`` (eq. 4), ideal (``feedforward = "ideal"``, analysis
only: it is improper) or times a 3rd-order Butterworth low-pass at ``wn``
(``feedforward = "butterworth"``)::

    x / Xref = (Kff(s) + Kpp) R wn^2 / (s (s + wn)^2 + Kpp R wn^2)          (eq. 3)

The controller closes the position loop at the servo period on a feedback that arrives
``delay`` seconds late (the motor encoder passed through the amplifier), so the delay is
inside the loop: simulated as whole cycles, ``exp(-delay s)`` as a first-order Pade term in
:meth:`ServoModel.tf` with ``pade=True``.

``three-loop`` (Wen et al., eq. 4): current gain ``Kt``, velocity PI ``Kvp (1 + Kvi/s)``,
position PI ``Kpp (1 + Kpi/s)``, feed-forwards ``Kvff`` and ``Kaff``, plant ``1/(J s + b)``
then ``1/s``::

    G(s) = Kt [Cv (Cp + Kvff s) + Kaff s^2] / [s (J s + b) + Kt Cv (s + Cp)]

The drive closes these loops itself; the controller reads the feedback ``delay`` seconds late
(Wen's t1 + t2), so the delay is outside the loop: it only shifts the feedback the
controller logs. Gains that a drive scales have set-to-actual coefficients ``Kpp_scale``,
``Kpi_scale`` (``Kpi x 6.34`` in the paper): the model uses ``set x scale``.

Units: gains in SI with angles in rad (``Kpp`` 1/s or rad/(mm s) with ``R``, ``Kpi`` 1/s^2,
``wn`` rad/s, ``J`` kg m^2, ``b`` N m s/rad), ``R`` in axis units per loop radian (mm/rad;
1 for a rotary axis whose loop runs in table angle), ``delay`` in s.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Annotated, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError

from .errors import table_error

__all__ = ["ServoModel", "Cascade", "ThreeLoop", "from_config", "MODELS", "ServoConfigError",
           "CascadeConfig", "ThreeLoopConfig", "SERVO_CONFIG", "servo_config"]


class ServoConfigError(ValueError):
    """A ``[servo.<axis>]`` table that does not describe a model (``field: message``)."""

    def __init__(self, field: str, msg: str):
        self.field = field
        self.msg = msg
        super().__init__(f"{field}: {msg}")


#: the discretisations of equal models (see ``ServoModel._cached``), keyed by their fields
_DISCRETE: dict = {}


def _series(num: np.ndarray, den: np.ndarray, terms: int) -> np.ndarray:
    """The first ``terms`` Taylor coefficients at s = 0 of num(s)/den(s) (highest power first
    in, lowest order first out)."""
    n = np.asarray(num, float)[::-1]
    d = np.asarray(den, float)[::-1]
    n = np.concatenate([n, np.zeros(terms)])[:terms]
    d = np.concatenate([d, np.zeros(terms)])[:terms]
    if d[0] == 0:
        raise ZeroDivisionError("the transfer function has a pole at s = 0")
    c = np.zeros(terms)
    for k in range(terms):   # long division, a handful of terms
        c[k] = (n[k] - np.dot(c[:k], d[k:0:-1])) / d[0]
    return c


@dataclass
class ServoModel:
    """Base of the models: the transfer functions, poles, error coefficients and the discrete
    simulation. Subclasses define :meth:`tf` and :meth:`_discrete`."""

    delay: float = 0.0

    model: str = field(default="", init=False)

    # --- analysis -----------------------------------------------------------------------
    def tf(self, pade: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Closed loop from command to position, (num, den) in descending powers of s;
        without the delay, or with its first-order Pade term where it acts (``pade``)."""
        raise NotImplementedError

    def actual_tf(self) -> tuple[np.ndarray, np.ndarray]:
        """Closed loop from command to the axis's actual position, with the delay where it
        acts on it (inside the loop: its Pade term; on the feedback only: not at all)."""
        return self.tf(pade=self.delay_in_loop)

    delay_in_loop = False

    def poles(self, pade: bool = False) -> np.ndarray:
        """Closed-loop poles, rad/s, sorted by real part then imaginary part."""
        p = np.roots(self.tf(pade)[1])
        return p[np.lexsort((p.imag, p.real))]

    def error_coefficients(self, terms: int = 3, actual: bool = False) -> np.ndarray:
        """``c`` with the steady tracking error ``e = c0 r + c1 r' + c2 r'' + ...``: the Taylor
        coefficients of ``1 - G(s)`` at s = 0 (type I: ``c1 = 1/(Kpp R)``; type II: ``c1 = 0``,
        ``c2 = (1 - Kvff) / (Kpp Kpi)``); of :meth:`actual_tf` with ``actual`` (an in-loop
        delay ``L`` then takes ``L`` off ``c1``)."""
        num, den = self.actual_tf() if actual else self.tf()
        den = np.asarray(den, float)
        num = np.concatenate([np.zeros(den.size - len(num)), num])
        return _series(den - num, den, terms)

    def disturbance_tf(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis position (axis units) per unit torque (N m) at the motor, closed loop."""
        raise NotImplementedError

    # --- simulation ---------------------------------------------------------------------
    def delay_cycles(self, period: float) -> int:
        """The delay in whole servo cycles (rounded)."""
        return int(round(self.delay / period))

    def simulate(self, command: np.ndarray, period: float, initial: float | None = None
                 ) -> np.ndarray:
        """Position (n,) or (n, k) for the command (n,) or (n, k) sampled at ``period`` s,
        starting at rest at ``initial`` (default the first command). Vectorised over samples
        (and columns) by scipy's ``lfilter`` on :meth:`discrete`."""
        from scipy.signal import lfilter, lfilter_zi

        r = np.asarray(command, float)
        x0 = r[0] if initial is None else np.broadcast_to(np.asarray(initial, float), r[0].shape)
        num, den = self.discrete(period)
        zi = lfilter_zi(num, den)
        zi = zi.reshape((-1,) + (1,) * (r.ndim - 1)) * x0
        y, _ = lfilter(num, den, r, axis=0, zi=zi)
        return y

    def discrete(self, period: float) -> tuple[np.ndarray, np.ndarray]:
        """The discrete closed loop at ``period`` (command -> position, with an in-loop delay),
        (num, den) in ascending powers of z^-1, of equal length; cached."""
        return self._cached("_discrete_cache", period, lambda: self._discrete(period))

    def disturbance_discrete(self, period: float) -> tuple[np.ndarray, np.ndarray]:
        """The discrete response of the axis position to a motor torque (N m) held over each
        period (zero-order hold of :meth:`disturbance_tf`), as :meth:`discrete`; cached."""
        return self._cached("_disturbance_cache", period,
                            lambda: _zoh(*self.disturbance_tf(), period))

    def _cached(self, name: str, period: float, make):
        """(num, den) from ``make()``, padded to equal length and scaled to ``den[0] = 1``,
        kept per period in the attribute ``name``."""
        cache = self.__dict__.setdefault(name, {})
        key = float(period)
        if key not in cache:
            # shared between equal models too: every strategy call builds its models afresh
            # from the machine (``axis_models``), and a discretisation (``cont2discrete``)
            # cost about 0.1 s, 2.5 s of the RTCP sweep's compensation
            try:
                shared = (type(self), name, key, tuple((f.name, getattr(self, f.name))
                                                       for f in fields(self)))
                hash(shared)
            except TypeError:
                shared = None
            if shared is not None and shared in _DISCRETE:
                cache[key] = _DISCRETE[shared]
                return cache[key]
            num, den = make()
            size = max(len(num), len(den))
            num = np.concatenate([num, np.zeros(size - len(num))])
            den = np.concatenate([den, np.zeros(size - len(den))])
            cache[key] = (num / den[0], den / den[0])
            if shared is not None:
                if len(_DISCRETE) > 256:
                    _DISCRETE.clear()
                _DISCRETE[shared] = cache[key]
        return cache[key]

    def disturbance_response(self, torque: np.ndarray, period: float) -> np.ndarray:
        """Axis displacement (n,) for a motor torque (n,) in N m held over each period."""
        from scipy.signal import lfilter

        return lfilter(*self.disturbance_discrete(period), np.asarray(torque, float))

    def _discrete(self, period: float):
        raise NotImplementedError


def _zoh(num, den, period, method="zoh"):
    from scipy.signal import cont2discrete

    numd, dend, _ = cont2discrete((num, den), period, method=method)
    numd = np.atleast_1d(np.squeeze(numd))
    return numd, np.asarray(dend, float)


def _butter3(wn: float) -> np.ndarray:
    """Denominator of the 3rd-order Butterworth low-pass at ``wn`` (numerator ``wn^3``)."""
    return np.array([1.0, 2 * wn, 2 * wn ** 2, wn ** 3])


@dataclass
class Cascade(ServoModel):
    """Sato's cascade loop (see the module docstring)."""

    Kpp: float = 0.0
    wn: float = 0.0
    R: float = 1.0
    feedforward: str = "none"      # none | butterworth | ideal (analysis only)
    Kvp: float | None = None
    Kvi: float | None = None
    J: float | None = None

    delay_in_loop = True

    def __post_init__(self):
        self.model = "cascade"

    @property
    def loop_gain(self) -> float:
        """``Kpp R``, 1/s."""
        return self.Kpp * self.R

    def _velocity_den(self):
        return np.polymul([1.0, 0.0], np.polymul([1.0, self.wn], [1.0, self.wn]))  # s (s+wn)^2

    def tf(self, pade: bool = False):
        wn, k = self.wn, self.loop_gain
        base = self._velocity_den()
        char = np.polyadd(base, [k * wn ** 2])
        if pade and self.delay > 0:   # the delayed feedback: K R wn^2 (1 - tau s/2)/(1 + tau s/2)
            tau = self.delay
            char = np.polyadd(np.polymul(base, [tau / 2, 1.0]), k * wn ** 2 * np.array(
                [-tau / 2, 1.0]))
            lead = np.array([tau / 2, 1.0])
        else:
            lead = np.array([1.0])
        if self.feedforward == "none":
            num = np.polymul(lead, [k * wn ** 2])
            return num, char
        if self.feedforward == "ideal":   # (Kff + Kpp) R wn^2 = s (s + wn)^2 + Kpp R wn^2
            return np.polymul(lead, np.polyadd(base, [k * wn ** 2])), char
        bw = _butter3(wn)                 # Kff(s) B(s) R wn^2 = wn^3 s (s+wn)^2
        num = np.polyadd(wn ** 3 * base, k * wn ** 2 * bw)
        return np.polymul(lead, num), np.polymul(char, bw)

    def disturbance_tf(self):
        # a torque d on the inertia under the velocity PI (Kvp, Kvi, J) moves the axis by
        # -R d / (J s^2 + Kvp s + Kvp Kvi) in open position loop; the position loop's
        # sensitivity s (s+wn)^2 / (s (s+wn)^2 + Kpp R wn^2) closes it
        J = self.J if self.J else 1.0
        kvp = self.Kvp if self.Kvp else self.wn * J
        kvi = self.Kvi if self.Kvi is not None else self.wn / 4
        base = self._velocity_den()
        char = np.polyadd(base, [self.loop_gain * self.wn ** 2])
        return -self.R * base, np.polymul([J, kvp, kvp * kvi], char)

    def _plant(self, period):
        """ZOH discretisation of the path from velocity command to position,
        R wn^2 / (s (s + wn)^2)."""
        return _zoh([self.R * self.wn ** 2], self._velocity_den(), period)

    def _discrete(self, period):
        # sampled position loop: u_k = Kpp (r_k - y_(k-d)) + f_k, y = P(z) u, so that
        # Y = P (Kpp R + F) / (1 + Kpp z^-d P)
        b, a = self._plant(period)
        b = np.concatenate([np.zeros(a.size - b.size), b])
        d = self.delay_cycles(period)
        fb = np.concatenate([np.zeros(d), self.Kpp * b])
        den = np.polyadd(np.concatenate([a, np.zeros(d)]), fb) if d else np.polyadd(a, fb)
        num = self.Kpp * b
        if self.feedforward == "butterworth":
            # f = Kff(s) B(s) r, discretised on its own (ZOH) and added to Kpp r
            bw = _butter3(self.wn)
            fnum, fden = _zoh(self.wn * self._velocity_den() / self.R, bw, period)
            fnum = np.concatenate([np.zeros(fden.size - fnum.size), fnum])
            num = np.polymul(b, np.polyadd(self.Kpp * fden, fnum))
            den = np.polymul(den, fden)
        elif self.feedforward == "ideal":
            raise ServoConfigError("feedforward", "'ideal' is improper; simulate 'butterworth'")
        num = np.concatenate([num, np.zeros(max(den.size - num.size, 0))])
        return num, den



@dataclass
class ThreeLoop(ServoModel):
    """Wen's three-loop drive (see the module docstring). Gains are the actual ones (set
    values times their coefficients)."""

    Kpp: float = 0.0
    Kpi: float = 0.0
    Kvp: float = 0.0
    Kvi: float = 0.0
    Kt: float = 1.0
    J: float = 1.0
    b: float = 0.0
    Kvff: float = 0.0
    Kaff: float = 0.0
    R: float = 1.0

    def __post_init__(self):
        self.model = "three-loop"

    def _char(self):
        # s^2 [s (J s + b) + Kt Cv (s + Cp)] = s^3 (J s + b) + Kt Kvp (s + Kvi)(s^2 + Kpp s + Kpp Kpi)
        loop = self.Kt * self.Kvp * np.polymul([1.0, self.Kvi],
                                               [1.0, self.Kpp, self.Kpp * self.Kpi])
        return np.polyadd([self.J, self.b, 0.0, 0.0, 0.0], loop)

    def tf(self, pade: bool = False):
        # s^2 Kt [Cv (Cp + Kvff s) + Kaff s^2]
        #   = Kt [Kvp (s + Kvi)(Kvff s^2 + Kpp s + Kpp Kpi) + Kaff s^4]
        num = self.Kt * np.polyadd(
            self.Kvp * np.polymul([1.0, self.Kvi], [self.Kvff, self.Kpp, self.Kpp * self.Kpi]),
            [self.Kaff, 0.0, 0.0, 0.0, 0.0])
        den = self._char()
        while num[-1] == 0 and den[-1] == 0:   # Kpi = 0 or Kvi = 0: cancel the s^2 we added
            num, den = num[:-1], den[:-1]
        if pade and self.delay > 0:   # the controller's view: the feedback tau late
            tau = self.delay
            num = np.polymul(num, [-tau / 2, 1.0])
            den = np.polymul(den, [tau / 2, 1.0])
        return np.trim_zeros(num, "f"), den

    def disturbance_tf(self):
        # (J s + b) s y = u - d  ->  Y/D = -s^2 / (s^2 [s (J s + b) + Kt Cv (s + Cp)])
        num, den = -self.R * np.array([1.0, 0.0, 0.0]), self._char()
        while num[-1] == 0 and den[-1] == 0:
            num, den = num[:-1], den[:-1]
        return num, den

    def _discrete(self, period):
        # the drive interpolates the controller's set points linearly (its loops run much
        # faster than the servo period): a first-order hold, with no half-period lag
        num, den = self.tf()
        return _zoh(num, den, period, method="foh")



MODELS = {"cascade": Cascade, "three-loop": ThreeLoop}

# -- the [servo.<axis>] table, typed: one model per servo model, discriminated by ``model``.
# A key left out takes the default of the model's dataclass above (the one place for them).
Number = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Positive = Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0)]
NonNegative = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0)]


class _ServoTable(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    Kpp: Positive = Field(description="position gain, 1/s (rad/(mm s) with R)")
    R: Positive | None = Field(None, description="axis units per loop radian, mm/rad")
    Kvp: Positive | None = None
    Kvi: NonNegative | None = None
    J: Positive | None = Field(None, description="inertia, kg m^2")
    delay: NonNegative | None = Field(None, description="feedback delay, s")
    Kpp_scale: Number | None = Field(None, description="Kpp's set-to-actual coefficient")


class CascadeConfig(_ServoTable):
    """``[servo.<axis>]`` of :class:`Cascade` (Sato's loop)."""

    model: Literal["cascade"]
    wn: Positive | None = Field(None, description="velocity-loop response, rad/s "
                                                  "(default Kvp / J)")
    feedforward: Literal["none", "butterworth", "ideal"] | None = None


class ThreeLoopConfig(_ServoTable):
    """``[servo.<axis>]`` of :class:`ThreeLoop` (Wen's drive)."""

    model: Literal["three-loop"]
    Kvp: Positive
    J: Positive
    Kpi: NonNegative | None = None
    Kt: Positive | None = None
    b: NonNegative | None = None
    Kvff: Number | None = None
    Kaff: Number | None = None
    Kpi_scale: Number | None = None


CONFIGS = {"cascade": CascadeConfig, "three-loop": ThreeLoopConfig}
#: validates any ``[servo.<axis>]`` table into its model's config
SERVO_CONFIG = TypeAdapter(Annotated[Union[CascadeConfig, ThreeLoopConfig],
                                     Field(discriminator="model")])


def servo_config(table) -> CascadeConfig | ThreeLoopConfig:
    """The typed ``[servo.<axis>]`` table; :class:`ServoConfigError` naming the key."""
    if not isinstance(table, dict):
        raise ServoConfigError("model", "the servo section must be a table")
    try:
        return SERVO_CONFIG.validate_python(table)
    except ValidationError as exc:
        kind = table.get("model")
        config = CONFIGS.get(kind) if isinstance(kind, str) else None
        if config is None:
            raise ServoConfigError(*table_error(exc, "servo model", MODELS)) from None
        known = set(config.model_fields) - {"model"}
        raise ServoConfigError(*table_error(exc, f"{kind} model", known, tag=kind)) from None


def from_config(table: dict) -> ServoModel:
    """A servo model from its ``[servo.<axis>]`` table (``model`` and the keys named in the
    module docstring). Raises :class:`ServoConfigError` naming the key."""
    config = servo_config(table)
    kind = config.model
    values = config.model_dump(exclude_none=True, exclude={"model", "feedforward"})
    kpp_scale = values.pop("Kpp_scale", 1.0)
    values["Kpp"] *= kpp_scale
    if kind == "cascade":
        ff = config.feedforward or Cascade.feedforward
        if "wn" not in values:
            if "Kvp" not in values or "J" not in values:
                raise ServoConfigError("wn", "missing (give wn, or Kvp and J: wn = Kvp / J)")
            values["wn"] = values["Kvp"] / values["J"]
        model = Cascade(feedforward=ff, **values)
    else:
        values["Kpi"] = values.get("Kpi", 0.0) * values.pop("Kpi_scale", 1.0)
        model = ThreeLoop(**values)
    if np.any(model.poles().real >= 0):
        raise ServoConfigError("model", f"the closed loop is unstable (poles "
                               f"{np.array2string(model.poles(), precision=3)})")
    return model
