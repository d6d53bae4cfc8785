"""Realistic programs of the project's own (tests/programs, made by make_programs.py): CAM-like
dense G1 with arcs in every plane, inch and mm, tool changes with M0, offsets, canned cycles, a
five-axis G93 part. Through the CLI as a user runs it: each converts (and the written file keeps
the limits toppra promises) or stops with one located line, exit 2, no file, never a traceback.
This is the check test_corpus.py makes on the shared corpus, which a fresh clone lacks."""

from __future__ import annotations

import importlib.util
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import trajgen

import oracles
from conftest import MACHINES

HERE = Path(__file__).resolve().parent / "programs"
EXE = shutil.which("trajgen") or str(Path(sys.executable).parent / "trajgen")
_spec = importlib.util.spec_from_file_location("make_programs", HERE / "make_programs.py")
gen = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(gen)
LOCATED = re.compile(r"^(?P<file>[^:]+\.nc):(?P<line>\d+):(?P<col>\d+): \S.*$")


def test_the_programs_are_what_the_generator_makes():
    for name, (make, _) in gen.PROGRAMS.items():
        assert (HERE / name).read_text() == make(), f"{name}: run {HERE / 'make_programs.py'}"


def _by_machine():
    out: dict = {}
    for name, (_, machine) in gen.PROGRAMS.items():
        out.setdefault(machine, []).append(HERE / name)
    return out


@pytest.mark.parametrize("machine", sorted(_by_machine(), key=str), ids=str)
def test_cli_converts_each_or_gives_one_located_line(machine, tmp_path):
    programs = _by_machine()[machine]
    args = [EXE, "convert", *map(str, programs), "-o", str(tmp_path), "--retime", "toppra",
            "--compensate", "none", "-q", "--allow-limit-exceed"]   # toppra leaves the jerk
    if machine:
        args += ["-m", str(MACHINES / machine)]
    r = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr, r.stderr
    failed = {}
    for line in r.stderr.splitlines():
        if re.match(r"^\S+\.nc: warning: limit exceeded \(allow_limit_exceed\): ", line):
            continue                    # printed even with -q: what the file was let exceed
        m = LOCATED.match(line)
        assert m, f"not a located one-line error: {line!r}"
        failed[Path(m["file"]).name] = line
    assert r.returncode == (2 if failed else 0), r.stderr
    for program in programs:
        out = tmp_path / (program.stem + ".csv")
        if program.name in failed:
            assert not out.exists(), f"{out} written for a failed program"
            continue
        assert out.exists(), program
        oracles.assert_within_limits(out, MACHINES / (machine or "sato_xyc.toml"),
                                     orders=(1, 2))
    # canned cycles, G10 offsets and M0 pauses are LinuxCNC's language: every program converts
    assert not failed, failed


@pytest.mark.parametrize("name", sorted(gen.PROGRAMS))
def test_api_converts_or_raises_one_documented_line(name):
    machine = gen.PROGRAMS[name][1]
    try:
        result = trajgen.convert(HERE / name, machine and MACHINES / machine, retime="feed",
                                 compensate="none", period=0.01, allow_limit_exceed=True)
    except trajgen.USER_ERRORS as err:
        assert "\n" not in str(err) and str(err).startswith(f"{HERE / name}:"), str(err)
        return
    # a program whose moves go on after an M0 / M1: all of them, or a warning that says some
    # lines were not run (never a silent truncation)
    text = (HERE / name).read_text()
    moves = len(re.findall(r"^(?:G[0-3]\b|X|Y|Z|[^(]*\bG[0-3] )", text, flags=re.M))
    if result.summary["moves"] < moves - 3:
        assert any("ignored" in w and "line" in w for w in result.warnings), result.warnings


def test_m0_pauses_and_the_program_goes_on():
    """M0 / M1 are pauses (LinuxCNC): every move after them is converted, the move before each
    is an exact stop, and the Program records where it pauses."""
    program = trajgen.parse(HERE / "tool_changes_m0.nc")
    paused = np.flatnonzero(program.pause >= 0)
    assert program.pause[paused].tolist() == [0, 1]            # M0 then M1
    assert program.exact_stop[paused].all()
    assert paused[0] < len(program) - 4           # the second tool's moves follow the M0


def test_inch_program_is_scaled_to_mm():
    result = trajgen.convert(HERE / "inch_part.nc", retime="feed", compensate="none",
                             period=0.01, allow_limit_exceed=True)
    x = result.trajectory.column("X")
    assert x.max() == pytest.approx(2.5 * 25.4, abs=1e-6)       # G3 X2.5: 63.5 mm
    # G1 X2.0 F40 (in/min): 40 x 25.4 / 60 = 16.93 mm/s on the first cut
    speed = oracles.peaks(oracles.Commands(result.trajectory.t, result.trajectory.values[:, :1],
                                           ["X"], {"period_s": "0.01"}))["X"][1]
    assert speed == pytest.approx(40 * 25.4 / 60, rel=1e-3)


def test_cli_check_never_prints_a_traceback():
    files = [str(HERE / n) for n in sorted(gen.PROGRAMS)]
    # compensate none: the optimal default takes minutes on these programs (see the report)
    r = subprocess.run([EXE, "check", "-q", *files, "--retime", "feed", "--compensate", "none"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode in (0, 2)
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr
    for line in r.stderr.splitlines():
        # a located error, or a limit the feed method leaves, named with axis and sample
        assert LOCATED.match(line) or re.match(
            r"^\S+\.nc: limit exceeded: \S+ (velocity|acceleration|jerk) .* at sample \d+",
            line), line


def test_m0_pauses_are_marked_in_the_command_file_at_rest(tmp_path):
    """Each pause is listed in the header with its sample, and the machine is at rest there
    (an exact stop: the time law restarts from rest after the operator's cycle start)."""
    result = trajgen.convert(HERE / "tool_changes_m0.nc", compensate="none")
    text = result.write(tmp_path / "m0.csv").read_text()
    header = next(line for line in text.splitlines() if line.startswith("# pauses: "))
    marks = re.findall(r"M(\d+) after line (\d+) at [0-9.]+ s \(sample (\d+)\)", header)
    assert [m[0] for m in marks] == ["0", "1"], header
    values = result.trajectory.values
    for _, _, sample in marks:
        k = int(sample)
        # at rest there: the speeds into and out of the sample are those of a jerk-limited
        # stop and start one period away (under 0.01 mm/s), not a feed of 100s of mm/s
        step = np.abs(np.diff(values[k - 1:k + 2], axis=0)).max() / 1e-3     # 1 ms period
        assert step < 0.01, (k, step)


def test_cli_check_with_the_default_compensation_never_prints_a_traceback():
    # optimal on the dense CAM contour once accepted a step the drive train refuses: an
    # internal TypeError. On the feed law (far over the jerk limits) it took 281 s until its
    # windows over the law were left alone and MUMPS's scaling turned off (6 s)
    r = subprocess.run([EXE, "check", "-q", str(HERE / "cam_contour_mm.nc"), "--retime", "feed"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode in (0, 2), r.stderr
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr, r.stderr
