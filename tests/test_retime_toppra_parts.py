"""TOPP-RA's refinement on a pointwise kinematics (XYZ, XYC) computes the axis derivatives of
its new grid points only and merges them: the same law, bit for bit, as the whole grid's."""

from __future__ import annotations

import numpy as np
import pytest

import trajgen
import trajgen.retime.toppra_ as toppra_module
from conftest import MACHINES
from test_retime_sato_axes import _zigzag


@pytest.fixture
def merges(monkeypatch):
    count = [0]
    merged = toppra_module.merged

    def counted(a, b):
        count[0] += 1
        return merged(a, b)

    monkeypatch.setattr(toppra_module, "merged", counted)
    return count


def test_refinement_in_parts_gives_the_whole_grids_law(merges, monkeypatch):
    machine = trajgen.load_machine(MACHINES / "vmc_xyc.toml")
    kinematics = type(machine.kinematics)
    assert kinematics.pointwise
    laws = {}
    for pointwise in (True, False):
        monkeypatch.setattr(kinematics, "pointwise", pointwise)
        merges[0] = 0
        r = trajgen.convert(_zigzag(False), machine, retime="toppra", compensate="none",
                            allow_limit_exceed=True)
        laws[pointwise] = (r.time_law.duration, r.trajectory.values, merges[0])
    assert laws[True][2] >= 1 and laws[False][2] == 0      # the zigzag refines its grid
    assert laws[True][0] == laws[False][0]
    assert np.array_equal(laws[True][1], laws[False][1])


def test_only_closed_form_kinematics_are_pointwise():
    """A model that takes a guess or unwraps along the poses must not be merged in parts."""
    for name, pointwise in (("vmc_xyc", True), ("trt_ac", False), ("pmm", False),
                            ("ur5_robot", False)):
        assert trajgen.load_machine(MACHINES / f"{name}.toml").kinematics.pointwise is pointwise
