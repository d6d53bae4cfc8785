"""jerk-optimal never fails on a valid path and is never slower than jerk-fir.

The NLP starts from the span's jerk-fir law (TOPP-RA, a moving average, local slowing), and
that law is the span's answer wherever the NLP cannot do better: IPOPT does not converge on a
window, the NLP's law stays over a limit after refinement, or its local optimum is slower.
Limits are checked independently, by differences of the written file at the servo period.
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path

import pytest

import trajgen

import oracles
from conftest import MACHINES

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "bench"))
from bench_retime import cam_polyline  # noqa: E402

MACHINE = MACHINES / "vmc_xyc.toml"
#: a dense CAM contour: 0.5 mm chords at 3 m/min, blended within 0.01 mm (1.2 s of motion)
PROGRAM = cam_polyline(120)


@functools.lru_cache(maxsize=None)
def converted(method: str, **options):
    # toppra (v, a only) is written although it leaves the jerk behind: only its time is used
    return trajgen.convert(PROGRAM, MACHINE, retime=method, compensate="none",
                           allow_limit_exceed=method == "toppra", **options)


def test_a_window_ipopt_cannot_solve_gives_the_jerk_fir_law(tmp_path):
    # one IPOPT iteration per window converges nowhere: every feed span (and every stretch
    # of a long one) takes its jerk-fir law, says so with its line, and keeps every limit
    r = converted("jerk-optimal", max_iter=1)
    info = r.time_law.info
    assert info["fir_spans"] >= 1
    assert any("IPOPT did not converge" in w and "jerk-fir law is used" in w
               and w.startswith("line ") for w in r.warnings), r.warnings
    assert r.time_law.duration == pytest.approx(converted("jerk-fir").time_law.duration,
                                                rel=1e-12)
    oracles.assert_within_limits(r.write(tmp_path / "fallback.csv"), MACHINE)


def test_never_slower_than_jerk_fir_nor_faster_than_toppra(tmp_path):
    t_opt = converted("jerk-optimal").time_law.duration
    t_fir = converted("jerk-fir").time_law.duration
    t_toppra = converted("toppra").time_law.duration
    assert t_toppra <= t_opt * 1.0001          # TOPP-RA's v/a-only time is a lower bound
    assert t_opt <= t_fir + 1e-9               # the start point is never given away
    assert t_opt < t_fir * 0.995, (t_opt, t_fir)   # and the NLP does better here
    # the span is long: the NLP solved only the stretches where jerk-fir loses time, the law
    # joined to jerk-fir's at their ends (a joint off by a hair would show as jerk below)
    share = converted("jerk-optimal").time_law.info["nlp_share"]
    assert 0 < max(share) < 1, share
    oracles.assert_within_limits(converted("jerk-optimal").write(tmp_path / "opt.csv"),
                                 MACHINE)


def test_the_start_points_warnings_only_when_it_is_used():
    # the jerk-fir law is computed for every span; its own warnings (a span it slowed) are
    # the user's only where that law is the answer
    r = converted("jerk-optimal")
    assert not r.time_law.info.get("fir_spans")
    assert not any("jerk-fir" in w for w in r.warnings), r.warnings
