"""Inputs in any accepted form made into trajgen's types, and the ``AXIS.q=V;...`` limit text.

A neutral module: the pipeline, simulate, learning and the CLI all use it, and it imports none
of them.
"""

from __future__ import annotations

from .gcode import Program, parse
from .machine import Machine, default_machine, load_machine

__all__ = ["resolve_machine", "resolve_program", "format_limits", "parse_limits"]


def resolve_machine(machine) -> Machine:
    """A :class:`Machine` from None (the default), a path, or a Machine."""
    if machine is None:
        return default_machine()
    if isinstance(machine, Machine):
        return machine
    return load_machine(machine)


def resolve_program(program) -> Program:
    """A :class:`Program` from a Program, a path or program text."""
    return program if isinstance(program, Program) else parse(program)


def format_limits(limits: dict | None) -> str:
    """``"C.j_max=1200;X.a_max=1800"`` (sorted; 17 significant digits, so that
    :func:`parse_limits` gives the same floats back), "" for none."""
    return ";".join(f"{k}={float(v):.17g}" for k, v in sorted((limits or {}).items()))


def parse_limits(text: str) -> dict:
    """The inverse of :func:`format_limits`."""
    out = {}
    for item in filter(None, str(text or "").split(";")):
        key, _, value = item.partition("=")
        out[key.strip()] = float(value)
    return out
