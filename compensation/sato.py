"""Sato & Tsutsumi's compensators for a geared rotary axis, and their gain tuning.

- :func:`tune_cascade`: matched gains (partial model matching), eqs. 1-2.
- :func:`s1_delay_backlash`: ``S1 = sign(dCref/dt) (B + A |dCref/dt|)`` (eq. 8), one signal for
  the backlash ``B`` between motor and table and the feedback delay whose error grows with
  speed (inclination ``A``, s).
- :func:`s2_fluctuation`: ``S2 = -W sin(N Cref)`` with ``W = W_ccw`` turning CCW and ``W_cw``
  turning CW (eq. 9), against the worm-gear fluctuation at ``N`` times the table angle.

Both are added to the C command on top of any pre-warp strategy when the machine file's
``[compensation.<axis>]`` table has their parameters (``backlash``, ``inclination``,
``worm_teeth``, ``worm_ccw``, ``worm_cw``; deg and s). ``sign`` switches at each reversal of
the reference; offline the switch is spread over ``switch_time`` seconds by a quintic step
centred on it, so that the signal does not jump (a jump in a command is an infinite
acceleration). The backlash step is measured from the side of the first motion, where the axis
was referenced (the twin's convention, :func:`compensation.twin.play`).
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from .errors import table_error
from .servo import NonNegative, Number, ServoConfigError

__all__ = ["tune_cascade", "s1_delay_backlash", "s2_fluctuation", "smooth_direction",
           "sato_compensation", "SATO_KEYS", "SatoConfig", "sato_config"]


class SatoConfig(BaseModel):
    """The ``[compensation.<axis>]`` table: S1 where ``backlash`` or ``inclination`` is given,
    S2 where ``worm_teeth`` and a worm amplitude are (file units: deg or mm, s)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    backlash: NonNegative | None = Field(None, description="S1's B, deg or mm")
    inclination: Number | None = Field(None, description="S1's A, s")
    worm_teeth: NonNegative | None = Field(None, description="S2's N, teeth of the worm wheel")
    worm_ccw: Number | None = Field(None, description="S2's W turning CCW, deg or mm")
    worm_cw: Number | None = Field(None, description="S2's W turning CW, deg or mm")
    switch_time: NonNegative = Field(0.1, description="s over which a reversal switches")


SATO_KEYS = set(SatoConfig.model_fields)


def sato_config(table) -> SatoConfig:
    """The typed ``[compensation.<axis>]`` table; :class:`ServoConfigError` naming the key."""
    if isinstance(table, SatoConfig):
        return table
    if not isinstance(table, dict):
        raise ServoConfigError("", "must be a table")
    try:
        return SatoConfig.model_validate(table)
    except ValidationError as exc:
        raise ServoConfigError(*table_error(exc, "compensation table", SATO_KEYS)) from None


def tune_cascade(wn: float, R: float, J: float | None = None) -> dict:
    """Sato's gains for one common velocity-loop response ``wn`` (rad/s).

    ``Kpp = (1/R)(4/27) wn`` (eq. 2: critical damping, a double pole at ``-wn/3``),
    ``Kvp = wn J`` (eq. 1) and ``Kvi = wn / 4``, which makes the PI velocity loop on ``1/(J s)``
    critically damped (the paper does not print its rule for ``Kvi``; this is ours).
    """
    gains = {"model": "cascade", "wn": float(wn), "R": float(R),
             "Kpp": float(4.0 * wn / (27.0 * R))}
    if J is not None:
        gains["J"] = float(J)
        gains["Kvp"] = float(wn * J)
        gains["Kvi"] = float(wn / 4.0)
    return gains


def smooth_direction(velocity: np.ndarray, period: float, switch_time: float) -> np.ndarray:
    """``sign(velocity)`` with each switch spread over ``switch_time`` s by a quintic step
    (zero slope and curvature at both ends), the last direction held through stops (+1 before
    the first motion). Vectorised: each sample is placed against its nearest switch."""
    v = np.asarray(velocity, float)
    tiny = 1e-9 * max(float(np.max(np.abs(v))), 1e-300)
    sign = np.sign(np.where(np.abs(v) > tiny, v, 0.0))
    idx = np.where(sign != 0, np.arange(sign.size), 0)
    np.maximum.accumulate(idx, out=idx)
    held = sign[idx]
    first = sign[np.flatnonzero(sign)[0]] if np.any(sign) else 1.0
    held[held == 0] = first
    switches = np.flatnonzero(np.diff(held)) + 0.5        # between samples
    if not switches.size or switch_time <= 0:
        return held
    k = np.arange(v.size)
    near = np.clip(np.searchsorted(switches, k), 1, switches.size) - 1
    other = np.clip(near + 1, 0, switches.size - 1)
    pick = np.where(np.abs(k - switches[other]) < np.abs(k - switches[near]), other, near)
    centre = switches[pick]
    width = switch_time / period
    x = np.clip((k - centre) / width + 0.5, 0.0, 1.0)
    step = x ** 3 * (10 - 15 * x + 6 * x * x)             # 0 -> 1, C2
    before = held[np.clip(np.floor(centre).astype(int), 0, v.size - 1)]
    after = held[np.clip(np.ceil(centre).astype(int), 0, v.size - 1)]
    return before + (after - before) * step


def s1_delay_backlash(c_ref: np.ndarray, period: float, backlash: float, inclination: float,
                      switch_time: float) -> np.ndarray:
    """Sato's S1 (rad) for the reference angle ``c_ref`` (rad): ``sign(v) (B/2 + A |v|)``
    about the side of the first motion (so ``0`` there, ``-B`` after the first reversal)."""
    v = np.gradient(np.asarray(c_ref, float), period)
    direction = smooth_direction(v, period, switch_time)
    first = direction[0] if direction.size else 1.0
    return (direction - first) * backlash / 2 + inclination * v


def s2_fluctuation(c_ref: np.ndarray, period: float, teeth: float, w_ccw: float, w_cw: float,
                   switch_time: float, jerk_budget: float = np.inf) -> np.ndarray:
    """Sato's S2 (rad): ``-W sin(N Cref)``, ``W`` by the turning direction.

    At table speed ``w`` the signal's jerk is ``W (N w)^3``; where that passes
    ``jerk_budget`` (rad/s^3) the amplitude is faded by ``budget / (W (N w)^3)`` (a worm
    fluctuation that fast is beyond the loop's bandwidth, and the signal would break the
    jerk limit), the fade smoothed over ``switch_time``."""
    c = np.asarray(c_ref, float)
    v = np.gradient(c, period)
    direction = smooth_direction(v, period, switch_time)
    amp = w_cw + (w_ccw - w_cw) * (direction + 1) / 2
    if np.isfinite(jerk_budget):
        from scipy.ndimage import minimum_filter1d, uniform_filter1d

        jerk = np.maximum(amp, 1e-300) * (teeth * np.abs(v)) ** 3
        fade = np.minimum(1.0, jerk_budget / np.maximum(jerk, 1e-300))
        width = max(int(round(switch_time / period)), 1)
        if width > 1:       # the lowest fade nearby, then averaged: smooth and never above
            fade = uniform_filter1d(minimum_filter1d(fade, width, mode="nearest"), width,
                                    mode="nearest")
        amp = amp * fade
    return -amp * np.sin(teeth * c)


S2_JERK_SHARE = 0.1     # of the axis's jerk limit, the most S2 may use


def sato_compensation(c_ref: np.ndarray, period: float, table: dict, rotary: bool = True,
                      j_max: float = np.inf) -> np.ndarray:
    """S1 + S2 for one axis from its ``[compensation.<axis>]`` table (a dict or a
    :class:`SatoConfig`; file units: deg, s);
    S2 keeps within ``S2_JERK_SHARE`` of the axis's jerk limit ``j_max`` (internal units)."""
    cfg = sato_config(table)
    f = np.pi / 180.0 if rotary else 1.0
    out = np.zeros(np.asarray(c_ref).shape)
    if cfg.backlash is not None or cfg.inclination is not None:
        out += s1_delay_backlash(c_ref, period, (cfg.backlash or 0.0) * f,
                                 cfg.inclination or 0.0, cfg.switch_time)
    if cfg.worm_teeth and (cfg.worm_ccw is not None or cfg.worm_cw is not None):
        out += s2_fluctuation(c_ref, period, cfg.worm_teeth, (cfg.worm_ccw or 0.0) * f,
                              (cfg.worm_cw or 0.0) * f, cfg.switch_time, S2_JERK_SHARE * j_max)
    return out
