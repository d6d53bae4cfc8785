"""The stages: the headroom loop converges (bounded, ratios falling as the law slows), the
check stage finds what differences find, and the import direction holds."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

import trajgen
from trajgen.retime import stretched
from trajgen.stages.headroom import MARGIN, MAX_ROUNDS, peak_ratios, reserve

from conftest import ROOT, TOOLPATHS, toolpath


def test_stretch_scales_the_derivatives():
    r = trajgen.convert("G21 G0 X0 Y0 C0\nG1 X10 Y3 F600\nM2", retime="jerk-optimal", compensate="none",
                        period=0.002)
    law = r.time_law
    slow = stretched(law, 1.5)
    assert slow.duration == law.duration * 1.5
    t = np.linspace(0, law.duration, 50)
    s, v, a = law.evaluate(t)
    s2, v2, a2 = slow.evaluate(t * 1.5)
    np.testing.assert_allclose(s2, s, atol=1e-12)
    np.testing.assert_allclose(v2, v / 1.5, atol=1e-12)
    np.testing.assert_allclose(a2, a / 1.5 ** 2, atol=1e-12)


@pytest.mark.slow
def test_headroom_converges_on_the_xc_circle():
    """The X-C circle pre-warped on the full limits exceeds C's jerk; the loop's second round
    is within every limit (the ratio falls at least as the law's own jerk, c^-3)."""
    # jerk-optimal's law, at the limits (the default jerk-fir's has room on this circle: its
    # first round is within them already, 0.985)
    r = trajgen.convert(toolpath("sato_xc_circle"), retime="jerk-optimal", compensate="inverse",
                        period=0.002)
    rounds = r.summary["headroom_rounds"]
    assert 1 <= rounds <= MAX_ROUNDS
    machine = r.machine
    promised = frozenset((n, o) for n in machine.axis_names for o in (1, 2, 3))
    assert max(peak_ratios(r.trajectory.values, 0.002, machine, promised).values()) <= 1.0
    # the loop itself, from the retimer's law (the options of the run but its factor)
    from trajgen.stages.compensate import compensate
    from trajgen.stages.reference import reference
    from trajgen.stages.sample import sample

    options = r.options.model_copy(update={"time_scale": 1.0})
    ref = reference(toolpath("sato_xc_circle"), machine, options, compensating=True)

    def run(law):
        whole = sample(ref.path, law, machine, {}, whole=True)
        return whole, compensate(whole, ref.path, law, machine, "inverse", {})

    room = reserve(ref.law_at, machine, promised, run)
    ratios = [max(x.values()) for _, x in room.rounds]
    assert ratios[0] > 1.0             # the full limits leave the correction no room
    assert ratios[-1] <= 1.0 and all(b < a for a, b in zip(ratios, ratios[1:]))
    # a step of (rho * MARGIN)^(1/k) assumes the jerk falls as c^-3; the correction's
    # friction and backlash terms do not scale with the speed, so jerk-optimal's law of the
    # blended circle (C's jerk bound in the blends) takes two steps: 3.65, 1.23, 0.93. The
    # last round is within the limits without slowing the law more than it needs.
    assert 2 <= len(ratios) <= MAX_ROUNDS and 0.8 / MARGIN < ratios[-1] < 1.0
    assert np.isclose(room.scale, r.summary["time_scale"], rtol=1e-12)


def test_check_stage_finds_what_differences_find():
    r = trajgen.convert("G21 G0 X0 Y0 C0\nG1 X20 C90 F3000\nG1 X0 C0\nM2", retime="feed",
                        compensate="none", allow_limit_exceed=True, period=0.002)
    v, a, j = r.machine.limit_arrays()
    for e in r.exceeded:
        i = r.trajectory.names.index(e.axis)
        d = np.abs(np.diff(r.trajectory.values[:, i], n=e.order)) / 0.002 ** e.order
        assert np.isclose(d.max() * r.machine.axes[e.axis].scale, e.peak)
        assert abs(int(np.argmax(d)) - e.sample) <= e.order


def _imports(path: Path) -> set:
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            out.add(("." * node.level) + (node.module or ""))
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return out


def test_pipeline_and_simulate_do_not_import_each_other():
    trajgen_dir = ROOT / "trajgen"
    assert not any("simulate" in m for m in _imports(trajgen_dir / "pipeline.py"))
    assert not any("pipeline" in m for m in _imports(trajgen_dir / "simulate.py"))
    for stage in (trajgen_dir / "stages").glob("*.py"):
        assert not any(m.endswith(("pipeline", "simulate")) for m in _imports(stage)), stage


def test_old_import_paths_still_work():
    from trajgen.pipeline import parse_limits, resolve_machine  # noqa: F401
    from trajgen.simulate import reference_polyline  # noqa: F401

    assert parse_limits("C.j_max=1800;X.a_max=2.5") == {"C.j_max": 1800.0, "X.a_max": 2.5}
