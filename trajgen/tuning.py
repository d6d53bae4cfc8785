"""tune(): Sato's matched servo gains for every axis of a machine, and writing them back.

Every axis gets the same velocity-loop response ``wn`` (partial model matching: the axes then
answer a command alike, so their errors do not distort the path) and the position gain of
critical damping, ``Kpp = (1/R)(4/27) wn`` (:func:`compensation.servo.tune_cascade`). ``R``
and ``J`` come from the axis's ``[servo.<axis>]`` table (``R`` defaults to 1 for a rotary
axis, whose loop runs in table angle).
"""

from __future__ import annotations

from pathlib import Path as FsPath

import numpy as np

from .errors import InputFileError, MachineConfigError
from .io import atomic_write
from .machine import Machine

__all__ = ["tune", "write_gains"]


def tune(machine: Machine, wn: float, axes=None) -> dict:
    """Gains per axis: ``{axis: {"model", "wn", "R", "Kpp", ["J", "Kvp", "Kvi"], "poles"}}``.

    Parameters
    ----------
    machine : Machine
    wn : float
        The common velocity-loop response, rad/s.
    axes : iterable of str, optional
        The axes to tune (default: every axis with a servo table, or every axis when the
        machine has none).
    """
    from compensation.servo import from_config, tune_cascade

    if not (np.isfinite(wn) and wn > 0):
        raise ValueError(f"wn must be a positive number of rad/s, got {wn!r}")
    names = list(axes) if axes else (list(machine.servo) or list(machine.axis_names))
    units = dict(zip(machine.axis_names, machine.kinematics.axis_units))
    out = {}
    for name in names:
        if name not in units:
            raise MachineConfigError(machine.source, f"servo.{name}",
                                     "not an axis of this machine")
        table = machine.servo.get(name, {})
        if table.get("model", "cascade") != "cascade":
            raise MachineConfigError(machine.source, f"servo.{name}.model", "tune matches "
                                     f"Sato's cascade loops; this axis is {table['model']!r}")
        if "R" in table:
            R = float(table["R"])
        elif units[name] == "rad":
            R = 1.0
        else:
            raise MachineConfigError(machine.source, f"servo.{name}.R", "missing (the "
                                     "ball-screw constant, mm/rad, is needed to tune Kpp)")
        gains = tune_cascade(wn, R, table.get("J"))
        model = from_config({k: v for k, v in gains.items()})
        out[name] = {**gains, "poles": model.poles()}
    return out


def write_gains(path, gains: dict) -> FsPath:
    """Write tuned gains into the ``[servo.<axis>]`` tables of the machine file at ``path``,
    keeping its comments and every other key (tomlkit), atomically."""
    import tomlkit

    path = FsPath(path)
    try:
        doc = tomlkit.parse(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputFileError(str(path), f"cannot read: {exc.strerror or exc}") from None
    servo = doc.setdefault("servo", tomlkit.table(is_super_table=True))
    for axis, g in gains.items():
        table = servo.setdefault(axis, tomlkit.table())
        for key in ("model", "wn", "R", "Kpp", "J", "Kvp", "Kvi"):
            if key in g:
                value = g[key]
                item = tomlkit.item(float(f"{value:.9g}") if isinstance(value, float) else value)
                if key in ("Kpp", "Kvp", "Kvi"):   # the old value's comment would be stale
                    item.comment(f"trajgen tune, wn = {g['wn']:g} rad/s")
                table[key] = item
    with atomic_write(path) as fh:
        fh.write(tomlkit.dumps(doc))
    return path
