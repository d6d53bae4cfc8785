"""ConvertOptions: validation, and a command file's header rebuilding its run."""

from __future__ import annotations

import numpy as np
import pytest

import trajgen
from compensation.strategies import STRATEGIES
from trajgen.options import ConvertOptions, OptionsError, build
from trajgen.retime import METHODS

PROGRAM = "G21 G90 G64 P0.02\nG0 X0 Y0 C0\nG1 X6 Y1 C10 F900\nG1 X8 Y4 C-5\nG1 X2 Y5 C0\nM2"


def test_unknown_and_invalid_options_are_refused_in_one_line():
    with pytest.raises(OptionsError, match="retime_options.gridd_dt: unknown option"):
        build(retime="toppra", retime_options={"gridd_dt": 0.01})
    with pytest.raises(OptionsError, match="compensate_options.k_windw: unknown option"):
        build(compensate="corrected", compensate_options={"k_windw": 5})
    with pytest.raises(OptionsError, match="blend_tol"):
        build(blend_tol=-1.0)
    with pytest.raises(OptionsError, match="unknown retime method"):
        build(retime="toppa")
    with pytest.raises(OptionsError, match="magic: unknown option"):
        trajgen.convert(PROGRAM, magic=1)


def test_options_are_frozen_and_record_every_default():
    o = ConvertOptions(retime="jerk-optimal")
    with pytest.raises(Exception):
        o.period = 2e-3
    assert o.retime_options == {"grid_dt": 0.02, "window": 200, "max_iter": 400}
    assert ConvertOptions.from_metadata(o.to_metadata()) == o


def _as_text(meta: dict) -> dict:
    """The header as read back from a CSV: every value a string."""
    return {k: str(v) if not isinstance(v, bool) else str(v) for k, v in meta.items()}


@pytest.mark.parametrize("blend", [None, 0.05])
@pytest.mark.parametrize("method", sorted(METHODS))
def test_header_round_trip_every_method_and_blend(method, blend, tmp_path):
    result = trajgen.convert(PROGRAM, retime=method, compensate="none", blend_tol=blend,
                             blend_tol_rot=None if blend is None else 1e-3, period=0.01,
                             allow_limit_exceed=True)
    path = result.write(tmp_path / "a.csv")
    back = ConvertOptions.from_metadata(trajgen.read(path).metadata)
    assert back == result.options
    again = trajgen.convert(PROGRAM, options=back)
    assert again.write(tmp_path / "b.csv").read_bytes() == path.read_bytes()


@pytest.mark.parametrize("strategy", sorted(STRATEGIES))
def test_header_round_trip_every_strategy(strategy, tmp_path):
    # the header alone rebuilds the compensated file (the same strategy, options, smoothing
    # and headroom factor) and simulate its reference
    program = "G21 G90\nG0 X0 Y0 C0\nG1 X8 Y2 C20 F1200\nG1 X2 Y6 C-10\nM2"
    opts = {"optimal": {"optimal_passes": 1, "optimal_window": 60},
            "corrected": {"k_window": 50}}.get(strategy, {})
    result = trajgen.convert(program, period=0.002, compensate=strategy,
                             compensate_options=opts)
    path = result.write(tmp_path / "a.csv")
    meta = trajgen.read(path).metadata
    back = ConvertOptions.from_metadata(meta)
    assert back == result.options
    assert back.compensate == strategy and back.compensate_options == result.options.compensate_options
    again = trajgen.convert(program, options=back)
    assert again.write(tmp_path / "b.csv").read_bytes() == path.read_bytes()
    sim = trajgen.simulate(path, None, program, plots=False)
    assert sim.metrics["samples"] == result.summary["samples"]


def test_keyword_api_builds_the_options():
    r = trajgen.convert(PROGRAM, retime="toppra", grid_dt=0.004, compensate="none",
                        allow_limit_exceed=True, period=0.01)
    assert r.options.retime_options == {"grid_dt": 0.004}
    assert r.metadata["retime_options"] == '{"grid_dt": 0.004}'
    assert np.isfinite(r.trajectory.values).all()
