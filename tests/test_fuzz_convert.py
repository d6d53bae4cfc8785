"""Fuzz: convert on random programs (valid and broken) and random machine files raises only
the documented error types, never returns a NaN, and never runs away with the memory (an
address-space limit turns a runaway allocation into a failing example instead of the OOM
killer ending the whole test run, as it once did on a far-off G3 in inverse time)."""

from __future__ import annotations

import copy
import resource
import tomllib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import trajgen
from conftest import MACHINES

DOCUMENTED = trajgen.USER_ERRORS
BASE = tomllib.loads((MACHINES / "sato_xyc.toml").read_text())
WORDS = ["G0", "G1", "G2", "G3", "G4 P0.1", "G17", "G18", "G19", "G20", "G21", "G90", "G91",
         "G93", "G94", "G61", "G64 P0.01", "M3", "M30", "F500", "F0", "F-5", "(c)", ";x", "%",
         "G1 X", "G2 R0", "Q7", "G99", "N", "X1..2", "(open", "\x00", "é"]
number = st.one_of(st.integers(-300, 300), st.floats(-300, 300, allow_nan=False,
                                                      allow_infinity=False).map(
    lambda x: round(x, 3)), st.sampled_from([1e9, -1e9, 0.0]))


@st.composite
def programs(draw):
    lines = []
    for _ in range(draw(st.integers(0, 12))):
        kind = draw(st.sampled_from(["move", "word", "arc"]))
        if kind == "word":
            lines.append(draw(st.sampled_from(WORDS)))
        elif kind == "move":
            g = draw(st.sampled_from(["G0", "G1", ""]))
            axes = draw(st.lists(st.sampled_from("XYZC"), min_size=1, max_size=3, unique=True))
            words = " ".join(f"{a}{draw(number)}" for a in axes)
            lines.append(f"{g} {words} F{draw(st.integers(1, 5000))}")
        else:
            g = draw(st.sampled_from(["G2", "G3"]))
            lines.append(f"{g} X{draw(number)} Y{draw(number)} I{draw(number)} "
                         f"J{draw(number)} F{draw(st.integers(1, 3000))}")
    return "\n".join(lines) + "\n"


@st.composite
def machines(draw):
    table = copy.deepcopy(BASE)
    for _ in range(draw(st.integers(0, 3))):
        section = draw(st.sampled_from(["axes", "servo", "kinematics", "top"]))
        value = draw(st.one_of(number, st.just(-1.0), st.just("fast"), st.just(float("nan")),
                               st.just([1, 2])))
        if section == "axes":
            axis = draw(st.sampled_from(["X", "Y", "Z", "C", "Q"]))
            key = draw(st.sampled_from(["v_max", "a_max", "j_max", "min", "max", "units",
                                        "speed"]))
            table["axes"].setdefault(axis, {})[key] = value
        elif section == "servo":
            axis = draw(st.sampled_from(["X", "C"]))
            key = draw(st.sampled_from(["Kpp", "wn", "R", "delay", "model", "Kvi"]))
            table["servo"][axis][key] = value
        elif section == "kinematics":
            key = draw(st.sampled_from(["type", "rotation_center", "rotation_sign"]))
            table["kinematics"][key] = value
        else:
            table[draw(st.sampled_from(["name", "extra"]))] = value
    return table


@pytest.fixture(autouse=True)
def memory_cap():
    """At most 8 GiB of address space while a fuzz test runs (a convert needs well under 1)."""
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    cap = 8 << 30
    if hard != resource.RLIM_INFINITY:
        cap = min(cap, hard)
    resource.setrlimit(resource.RLIMIT_AS, (cap, hard))
    yield
    resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def _check(program: str, table: dict, retime: str) -> None:
    try:
        machine = trajgen.machine_from_dict(table)
        # the whole pipeline down to the samples, also where the method leaves a limit
        result = trajgen.convert(program, machine, period=0.01, retime=retime,
                                 compensate="none", max_samples=200_000,
                                 allow_limit_exceed=True)
    except DOCUMENTED as err:
        # the CLI prints str(err) as the user's one line: it must be one, and say something
        text = str(err)
        assert text.strip() and "\n" not in text and "\r" not in text, repr(text)
        assert "Traceback" not in text and not text.startswith(("nan", "None")), text
        return
    # every sample, streamed or held (chunks() walks both without materialising a stream)
    done = 0
    for t, values in result.commands.chunks(1 << 16):
        assert np.all(np.isfinite(values)) and np.all(np.isfinite(t))
        done += len(t)
    assert done == result.summary["samples"] >= 1


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(programs(), machines())
def test_feed_convert_raises_only_documented_errors(program, table):
    _check(program, table, "feed")


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(programs())
def test_toppra_convert_raises_only_documented_errors(program):
    _check(program, BASE, "toppra")
