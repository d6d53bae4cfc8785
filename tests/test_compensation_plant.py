"""compensation receives plain data: a Plant that trajgen builds (Machine.plant()), not
trajgen's Machine; compensation's modules import nothing of trajgen's."""

from __future__ import annotations

import ast
import tomllib

import numpy as np
import pytest

import kinematics
import trajgen
from compensation.plant import Plant, as_plant
from compensation.prewarp import Context, axis_models, prewarp
from compensation.strategies import STRATEGIES, StrategySpec
from compensation.twin import twin_from_machine

from conftest import MACHINES, ROOT

PROGRAM = "G21 G90 G0 X50 Y0 C0\nG1 X20 C90 F600\nG1 X60 C-30\nM2"


def test_compensation_imports_nothing_of_trajgen():
    """Only the deprecated ``compensation.identify.read_log`` reaches trajgen, inside it."""
    for path in sorted((ROOT / "compensation").glob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            for name in names:
                if name.split(".")[0] == "trajgen":
                    func = next(f for f in ast.walk(tree) if isinstance(f, ast.FunctionDef)
                                and f.lineno <= node.lineno <= f.end_lineno)
                    assert (path.name, func.name) == ("identify.py", "read_log"), (path, name)


def _hand_made_plant():
    """A Plant from the machine file's tables and kinematics alone: no trajgen object."""
    table = tomllib.loads((MACHINES / "sato_xyc.toml").read_text())
    kin = kinematics.from_config(table["kinematics"])
    f = {"mm": 1.0, "deg": np.pi / 180}
    axes = [table["axes"][n] for n in kin.axis_names]
    lim = {k: np.array([a[k] * f[a["units"]] for a in axes]) for k in ("v_max", "a_max",
                                                                        "j_max")}
    return Plant(axis_names=tuple(kin.axis_names), axis_units=tuple(kin.axis_units),
                 kinematics=kin, servo=table["servo"], twin=table["twin"],
                 compensation=table["compensation"], name=table["name"], **lim)


def test_a_plant_made_by_hand_is_what_trajgen_builds():
    machine = trajgen.default_machine()
    built, hand = machine.plant(), _hand_made_plant()
    assert built is machine.plant()                     # built once per machine
    assert built.axis_names == hand.axis_names == ("X", "Y", "Z", "C")
    assert built.axis_units == hand.axis_units
    for a, b in zip(built.limit_arrays(), hand.limit_arrays()):
        np.testing.assert_allclose(a, b, rtol=1e-15)
    assert built.servo == hand.servo and built.twin == hand.twin
    assert built.compensation == hand.compensation
    # the same pre-warp and the same twin from either
    r = trajgen.convert(PROGRAM, machine, retime="feed", compensate="none", period=0.002,
                        allow_limit_exceed=True).trajectory
    outs = [prewarp(r.t, r.values, "inverse", Context(machine=p, period=0.002))
            for p in (built, hand)]
    assert np.array_equal(outs[0], outs[1]) and not np.array_equal(outs[0], r.values)
    runs = [twin_from_machine(p).run(r.t, r.values).actual for p in (built, hand)]
    assert np.array_equal(runs[0], runs[1])


def test_convert_hands_the_strategies_a_plant():
    seen = []

    def spy(t, values, context):
        seen.append(context.machine)
        return values

    import compensation.prewarp as pw

    pw._spy = spy
    STRATEGIES["spy"] = StrategySpec("spy", "compensation.prewarp:_spy",
                                     STRATEGIES["static"].options)
    try:
        trajgen.convert(PROGRAM, compensate="spy", retime="feed", period=0.002,
                        allow_limit_exceed=True)
    finally:
        del STRATEGIES["spy"], pw._spy
    assert len(seen) == 1 and isinstance(seen[0], Plant)
    assert not isinstance(seen[0], trajgen.Machine)


def test_a_machine_object_still_works_deprecated():
    machine = trajgen.default_machine()
    with pytest.warns(DeprecationWarning, match="Machine.plant"):
        models = axis_models(machine)
    assert set(models) == {"X", "Y", "C"}
    with pytest.warns(DeprecationWarning):
        plant = as_plant(machine)
    assert plant.axis_names == machine.axis_names
