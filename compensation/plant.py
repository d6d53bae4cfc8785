"""What compensation knows of a machine, as plain data: :class:`Plant`.

trajgen builds it (``trajgen.Machine.plant()``) and passes it to every entry point here
(:class:`compensation.prewarp.Context`, :func:`~compensation.prewarp.axis_models`,
:func:`~compensation.prewarp.loop_target`, :func:`~compensation.twin.twin_from_machine`), so that
compensation depends on no type of trajgen's. An object shaped like trajgen's ``Machine``
(``axis_names``, ``kinematics``, ``limit_arrays()``, the tables) is still taken, through
:func:`as_plant`: the old argument, deprecated.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Plant", "as_plant"]


@dataclass(frozen=True, eq=False)
class Plant:
    """A machine as compensation sees it.

    Attributes
    ----------
    axis_names : tuple of str
        Machine axes, in the column order of every command array.
    axis_units : tuple of str
        Each axis's internal unit, ``"mm"`` or ``"rad"``.
    v_max, a_max, j_max : ndarray (m,)
        Each axis's limits, internal units per s^k.
    kinematics : kinematics.Kinematics
        Poses <-> axes (forward, inverse, Jacobians) for the contour-error measure.
    servo, twin, compensation : dict
        ``{axis: table}``: the machine file's ``[servo.<axis>]``, ``[twin.<axis>]`` and
        ``[compensation.<axis>]`` tables as written (file units; typed by
        :func:`compensation.servo.servo_config`, :func:`compensation.twin.twin_config`,
        :func:`compensation.sato.sato_config`).
    name : str
        For messages.
    """

    axis_names: tuple
    axis_units: tuple
    v_max: np.ndarray
    a_max: np.ndarray
    j_max: np.ndarray
    kinematics: object
    servo: dict = field(default_factory=dict)
    twin: dict = field(default_factory=dict)
    compensation: dict = field(default_factory=dict)
    name: str = ""

    def limit_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(v_max, a_max, j_max)`` per axis, internal units."""
        return self.v_max, self.a_max, self.j_max


def as_plant(machine) -> Plant:
    """``machine`` if it is a :class:`Plant`; else one read from an object shaped like
    trajgen's ``Machine`` (deprecated: pass ``Machine.plant()``)."""
    if isinstance(machine, Plant):
        return machine
    warnings.warn("compensation takes a compensation.plant.Plant (trajgen: Machine.plant()); "
                  "a machine object is deprecated", DeprecationWarning, stacklevel=3)
    v, a, j = machine.limit_arrays()
    return Plant(axis_names=tuple(machine.axis_names),
                 axis_units=tuple(machine.kinematics.axis_units), v_max=v, a_max=a, j_max=j,
                 kinematics=machine.kinematics, servo=dict(machine.servo),
                 twin=dict(getattr(machine, "twin", {}) or {}),
                 compensation=dict(getattr(machine, "compensation", {}) or {}),
                 name=str(getattr(machine, "name", "")))
