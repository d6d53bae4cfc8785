"""Sato's process on a machine with a C table: C alone where C moves, every axis where it does
not (a 3-axis program would otherwise be limited by nothing but its feed)."""

from __future__ import annotations

import numpy as np

import trajgen
from conftest import MACHINES
from trajgen.retime.core import check_limits

PERIOD = 1e-3


def _zigzag(c_words: bool) -> str:
    """A 3-axis zigzag at a feed far over what X and Y can follow at its corners, C turning
    along it when ``c_words``."""
    lines = ["G21 G90 G64 P0.01", "G1 X0 Y0 F30000"]
    for k in range(1, 13):
        c = f" C{3 * k}" if c_words else ""
        lines.append(f"X{4 * k} Y{3 * (k % 2)}{c}")
    return "\n".join(lines + ["M2"]) + "\n"


def test_sato_limits_every_axis_of_a_program_that_does_not_move_c():
    machine = trajgen.load_machine(MACHINES / "vmc_xyc.toml")
    v, a, j = machine.limit_arrays()
    r = trajgen.convert(_zigzag(False), machine, retime="sato", compensate="none",
                        period=PERIOD)     # the check refuses a law over any limit
    assert check_limits(r.trajectory.values, PERIOD, v, a, j) is None
    # C alone limited (the process before): the feed alone bounds the zigzag, X and Y far over
    c_only = trajgen.convert(_zigzag(False), machine, retime="sato", compensate="none",
                             period=PERIOD, retime_options={"sato_axes": ("C",)},
                             allow_limit_exceed=True)
    worst = check_limits(c_only.trajectory.values, PERIOD, v, a, j)
    assert worst is not None and worst[0] > 2.0
    assert c_only.time_law.duration < 0.8 * r.time_law.duration


def test_sato_limits_c_alone_where_c_moves():
    """Where C turns, the process is the paper's: C within its limits, the other axes not
    limited (the zigzag takes X's jerk over its limit at the feed Sato's C law allows)."""
    machine = trajgen.load_machine(MACHINES / "vmc_xyc.toml")
    v, a, j = machine.limit_arrays()
    r = trajgen.convert(_zigzag(True), machine, retime="sato", compensate="none",
                        period=PERIOD, allow_limit_exceed=True)
    c = machine.axis_names.index("C")
    values = r.trajectory.values
    assert check_limits(values[:, [c]], PERIOD, v[[c]], a[[c]], j[[c]]) is None
    assert check_limits(values, PERIOD, v, a, j) is not None
