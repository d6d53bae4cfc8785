"""The stages: the headroom loop converges (bounded, ratios falling as the law slows), the
check stage finds what differences find, and the import direction holds."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

import trajgen
from trajgen.retime import stretched
from trajgen.options import ConvertOptions
from trajgen.stages.headroom import JERK_FLOOR, JERK_ROUNDS, MARGIN, MAX_ROUNDS, peak_ratios, reserve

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
    np.testing.assert_allclose(a2, a / 1.5 ** 2, atol=1e-9)       # mm/s^2


@pytest.mark.slow
def test_headroom_converges_on_the_xc_circle(monkeypatch):
    """The X-C circle pre-warped on the full limits exceeds C's jerk. The pipeline retimes on
    a reduced jerk first (the header records the limits, the commands keep every limit, the
    cycle is shorter than the stretch alone gives); the stretch loop alone, from the full
    limits, is within every limit in its second round (the ratio falls at least as the law's
    own jerk, c^-3)."""
    # jerk-optimal's law, at the limits (the default jerk-fir's has room on this circle: its
    # first round is within them already, 0.985)
    import trajgen.pipeline

    built = []            # the reference convert builds first: the retimer's law, full limits

    real = trajgen.pipeline.reference

    def reference_spy(*args, **kwargs):
        built.append(real(*args, **kwargs))
        return built[-1]

    monkeypatch.setattr(trajgen.pipeline, "reference", reference_spy)
    r = trajgen.convert(toolpath("sato_xc_circle"), retime="jerk-optimal", compensate="inverse",
                        period=0.002)
    rounds = r.summary["headroom_rounds"]
    assert 2 <= rounds <= MAX_ROUNDS + JERK_ROUNDS + 1
    machine = r.machine
    promised = frozenset((n, o) for n in machine.axis_names for o in (1, 2, 3))
    assert max(peak_ratios(r.trajectory.values, 0.002, machine, promised).values()) <= 1.0
    # the jerk reserved by retiming: every axis on the same share of its limit, below it
    timed = r.summary["timing_limits"]
    assert set(timed) == {f"{n}.j_max" for n in machine.axis_names}
    shares = [timed[f"{n}.j_max"] / machine.axes[n].in_file_units()["j_max"]
              for n in machine.axis_names]
    assert JERK_FLOOR <= min(shares) and max(shares) < 1.0
    assert np.ptp(shares) < 1e-3                  # rounded to 4 digits
    assert ConvertOptions.from_metadata(r.metadata).timing_limits == timed
    assert r.summary["time_scale"] < 1.1           # the stretch takes what is left, if any
    # the stretch loop alone, from the retimer's law on the full limits (the reference the
    # conversion built before it reserved any headroom: solved once, not again here)
    from trajgen.stages.compensate import compensate
    from trajgen.stages.sample import sample

    assert len(built) == 1
    ref = built[0]
    assert ref.law_at(1.0).duration < r.summary["duration_s"]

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
    # the jerk reserved costs less cycle time than the stretch
    assert r.summary["duration_s"] < room.law.duration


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


class _Law:
    period = 0.001


class _Reference:
    """A stand-in for a Reference: the share of the jerk limits its law was timed on."""

    period = _Law.period

    def __init__(self, share: float):
        self.share, self.raw = share, _Law()

    def law_at(self, factor: float):
        assert factor == 1.0
        return self


def _jerk_pulse(peaks: np.ndarray, period: float) -> np.ndarray:
    """Samples at rest before and after whose largest third difference / period^3 is
    ``peaks`` (per axis): jerk +p, -p, -p, +p."""
    shape = np.array([0, 0, 1, 2, 2, 2, 2, 2], float)
    return shape[:, None] * peaks[None, :] * period ** 3


def _reserve_with(correction, share=1.0):
    """reserve_jerk on the Sato machine with a command whose jerk / limit per axis is
    ``correction(timing share, axis index)``."""
    from trajgen.stages.headroom import reserve_jerk

    machine = trajgen.load_machine(ROOT / "data" / "machines" / "sato_xyc.toml")
    promised = frozenset((n, 3) for n in machine.axis_names)
    _, _, j = machine.limit_arrays()
    limit_file = {n: machine.axes[n].in_file_units()["j_max"] for n in machine.axis_names}

    def retime(limits):
        shares = {limits[f"{n}.j_max"] / limit_file[n] for n in machine.axis_names}
        assert max(shares) - min(shares) < 1e-3        # every axis on the same share
        return _Reference(shares.pop())

    def run(law):
        ratio = np.array([correction(law.share, i) for i in range(j.size)])
        return None, _jerk_pulse(ratio * j, law.period)

    return reserve_jerk(_Reference(1.0), retime, machine, promised, run, share=share), limit_file


def test_jerk_reserve_times_on_the_share_the_correction_leaves():
    # the correction grows with the law: C's command at twice its limit on the full limits
    grows = lambda s, i: s * (2.0 if i == 2 else 0.5)
    res, limit = _reserve_with(grows)
    assert len(res.rounds) == 2 and res.ref.share == pytest.approx(1 / (2 * MARGIN), rel=1e-3)
    assert res.timing_limits["C.j_max"] == float(f"{limit['C'] / (2 * MARGIN):.4g}")
    assert max(res.rounds[-1][1].values()) <= 1.0
    # sizing a costlier strategy: down to 75 %
    res, _ = _reserve_with(grows, share=0.75)
    assert max(res.rounds[-1][1].values()) <= 0.75
    assert res.ref.share == pytest.approx(0.75 / (2 * MARGIN), rel=1e-3)
    # within the limits already: no retime, nothing recorded
    res, _ = _reserve_with(lambda s, i: 0.9 * s, share=0.75)
    assert res.timing_limits == {} and len(res.rounds) == 1 and res.ref.share == 1.0


def test_jerk_reserve_undoes_a_retime_that_buys_nothing_and_keeps_the_floor():
    from trajgen.stages.headroom import JERK_FLOOR

    # a correction whose jerk does not fall with the law's (a friction step): undone
    res, _ = _reserve_with(lambda s, i: 2.0)
    assert res.timing_limits == {} and res.ref.share == 1.0 and len(res.rounds) == 2
    # a correction ten times over: never timed below the floor
    res, limit = _reserve_with(lambda s, i: 10.0 * s)
    assert res.ref.share == pytest.approx(JERK_FLOOR, rel=1e-3)
    assert res.timing_limits["X.j_max"] == pytest.approx(JERK_FLOOR * limit["X"], rel=1e-3)
