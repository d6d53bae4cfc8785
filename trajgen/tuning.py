"""tune(): Sato's matched servo gains for every axis of a machine, and writing them back.

Every axis gets the same velocity-loop response ``wn`` (partial model matching: the axes then
answer a command alike, so their errors do not distort the path) and the position gain of
critical damping, ``Kpp = (1/R)(4/27) wn`` (:func:`compensation.sato.tune_cascade`). ``R``
and ``J`` come from the axis's ``[servo.<axis>]`` table (``R`` defaults to 1 for a rotary
axis, whose loop runs in table angle).
"""

from __future__ import annotations

from pathlib import Path as FsPath

import numpy as np

from .errors import InputFileError, LogError, MachineConfigError, TrajgenError
from .io import atomic_write, read_log
from .machine import Machine

__all__ = ["tune", "write_gains", "identify", "IDENTIFY_TESTS"]

IDENTIFY_TESTS = ("ramp", "accel", "delay", "fit")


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
    from compensation.sato import tune_cascade
    from compensation.servo import from_config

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


def write_gains(path, gains: dict, note: str | None = None) -> FsPath:
    """Write gains into the ``[servo.<axis>]`` tables of the machine file at ``path``,
    keeping its comments and every other key (tomlkit), atomically, and only if the result is
    a valid machine file (else ``MachineConfigError`` naming the field, the file untouched);
    ``note`` is the comment on each value written (default: the tune that made them,
    ``trajgen identify`` for values without ``wn``)."""
    import tomlkit

    path = FsPath(path)
    try:
        doc = tomlkit.parse(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputFileError(str(path), f"cannot read: {exc.strerror or exc}") from None
    servo = doc.setdefault("servo", tomlkit.table(is_super_table=True))
    for axis, g in gains.items():
        table = servo.setdefault(axis, tomlkit.table())
        for key in ("model", "wn", "R", "Kpp", "J", "Kvp", "Kvi", "Kpi", "Kvff", "delay"):
            if key in g:
                value = g[key]
                item = tomlkit.item(float(f"{value:.9g}") if isinstance(value, float) else value)
                if key not in ("model", "R", "J"):   # the old value's comment would be stale
                    item.comment(note or (f"trajgen tune, wn = {g['wn']:g} rad/s" if "wn" in g
                                          else "trajgen identify"))
                table[key] = item
    text = tomlkit.dumps(doc)
    _valid(text, path)
    with atomic_write(path) as fh:
        fh.write(text)
    return path


def _valid(text: str, path: FsPath) -> None:
    """Refuse (``MachineConfigError``, the file untouched) gains that would leave an invalid
    machine file, e.g. an accel test's Kpi in a cascade axis's table."""
    import tomllib

    from .machine import machine_from_dict

    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise MachineConfigError(str(path), "", f"TOML syntax: {exc}") from None
    try:
        machine_from_dict(table, path.name, path.resolve().parent)
    except MachineConfigError as exc:
        raise MachineConfigError(str(path), exc.field,
                                 f"{exc.msg}; nothing written") from None


def identify(log, axis: str, test: str, machine=None, *, kpp: float | None = None,
             set_value: float | None = None, counts_per_unit: dict | None = None) -> dict:
    """Identify servo parameters of one axis from a run log (:mod:`compensation.identify`).

    Parameters
    ----------
    log : path or compensation.identify.Log
        A run log (:func:`trajgen.io.read_log`).
    axis : str
    test : "ramp" (Kpp, 1/s), "accel" (Kpi, 1/s; needs ``kpp`` or the machine's), "delay"
        (s) or "fit" (the machine's model for the axis, fitted to the whole run).
    machine : Machine or path, optional
        The axis's ``[servo.<axis>]`` gives the model and start values (fit), Kpp and Kvff
        (accel) and the lag to subtract from a cross-correlation delay.
    set_value : float, optional
        The set value of the tested parameter (prints Wen's actual/set coefficient).

    Returns
    -------
    dict of name -> Estimate in machine-file terms (``Kpp`` of a cascade axis in
    rad/(mm s), divided by its ``R``), and ``"rms"`` for a fit.

    Raises
    ------
    trajgen.errors.LogError
        The log cannot be read or does not hold what the test needs.
    """
    from compensation import identify as ident

    if test not in IDENTIFY_TESTS:
        raise ValueError(f"unknown test {test!r} (known: {', '.join(IDENTIFY_TESTS)})")
    data = log if isinstance(log, ident.Log) else read_log(log, counts_per_unit)
    try:
        return _identify(data, axis, test, machine, kpp, set_value)
    except ident.LogError as exc:        # the estimators' own: one of trajgen's errors
        if isinstance(exc, TrajgenError):
            raise
        raise LogError(str(exc)) from None


def _identify(data, axis, test, machine, kpp, set_value) -> dict:
    from compensation import identify as ident
    from compensation.servo import from_config

    from .pipeline import resolve_machine

    mach = resolve_machine(machine) if machine is not None else None
    table = dict(mach.servo.get(axis, {})) if mach is not None else {}
    if test == "ramp":
        est = ident.ramp(data, axis, set_value)
        R = float(table.get("R", 1.0)) if table.get("model") == "cascade" else 1.0
        if R != 1.0:
            est = ident.Estimate("Kpp", est.value / R, est.stderr / R,
                                 None if set_value is None else set_value / R, est.samples)
        return {"Kpp": est}
    if test == "accel":
        if kpp is None:
            if "Kpp" not in table:
                raise MachineConfigError(getattr(mach, "source", "<machine>"),
                                         f"servo.{axis}.Kpp", "accel needs Kpp (--kpp or "
                                         "the machine file)")
            kpp = float(table["Kpp"]) * float(table.get("R", 1.0) if table.get("model") ==
                                              "cascade" else 1.0)
        return {"Kpi": ident.accel(data, axis, kpp, float(table.get("Kvff", 0.0)), set_value)}
    model = from_config(table) if table else None
    if test == "delay":
        return {"delay": ident.delay(data, axis, model)}
    if not table:
        raise MachineConfigError(getattr(mach, "source", "<machine>"), f"servo.{axis}",
                                 "fit needs the axis's model and start values")
    return ident.fit(data, axis, table.get("model", "cascade"), table)
