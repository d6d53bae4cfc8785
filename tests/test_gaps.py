"""Claims of the README that had no test: the CLI's one-line errors per error type and its
internal-error contract, --gcode-tol, the "corner too sharp" warning, inch scaling of G64 P, an
end-to-end convert on every kinematics type, and the compensation options through the
pipeline. Checked by the tests' own means (tests/oracles.py, closed forms, re-reading files)."""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import trajgen

import oracles
from conftest import MACHINES, ROOT, TOOLPATHS, toolpath

EXE = shutil.which("trajgen") or str(Path(sys.executable).parent / "trajgen")


def cli(*args, env=None, timeout=300):
    return subprocess.run([EXE, *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env={**os.environ, **(env or {})})


# ------------------------------------------------------------------ one-line errors, exit codes

ERRORS = {
    # error type: (program, extra options, what the line says)
    "LimitError": ("G21 G90 G0 X0 Y0 C0\nG0 X300\nM2\n", ["--retime", "toppra"],
                   r"^.*p\.nc: axis X: position 300 mm exceeds the limit 200 mm "
                   r"\(the path at line 2 leaves the stroke\)$"),
    "KinematicsError": ("G21 G90 G0 X0 Y0 Z800\nG1 X500 F1200\nM2\n",
                        ["--retime", "feed", "-m", MACHINES / "hexapod.toml"],
                        r"sample \d+: pose outside the workspace: x = 500 mm"),
    "RetimeError": ("G21 G1 X0 Y0 C0 F600\nG0 X100\nM2\n",
                    ["--retime", "toppra", "--limit", "X.v_max=0.01", "--max-samples", "200000"],
                    r"line 2: the rapid takes at least 1e\+04 s .*more than max_samples 200,000"),
    "ProgramTooLongError": ("G21 G0 X0\nG1 X100 F1\nM2\n",
                            ["--retime", "feed", "--max-samples", "1000"],
                            r"^.*p\.nc: the command would have (at least )?[\d,]+ samples "
                            r".*more than "
                            r"max_samples 1,000"),
}


@pytest.mark.parametrize("kind", sorted(ERRORS))
def test_cli_user_error_is_one_line_exit_2_and_no_file(kind, tmp_path):
    program, options, pattern = ERRORS[kind]
    source = tmp_path / "p.nc"
    source.write_text(program)
    out = tmp_path / "out"
    r = cli("convert", source, "-o", out, "--compensate", "none", "-q", *options)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and re.search(pattern, lines[0]), r.stderr
    assert "Traceback" not in r.stderr and r.stdout == ""
    assert not out.exists() or not any(out.iterdir()), list(out.iterdir())


SCRIPT = """
import sys
import trajgen
def boom(*a, **k):
    raise ZeroDivisionError("an internal bug")
trajgen.convert = boom
from cli.main import main
sys.argv = ["trajgen", "convert", sys.argv[1], "-o", sys.argv[2], "--retime", "feed",
            "--compensate", "none"]
main()
"""


@pytest.mark.parametrize("debug", [False, True])
def test_cli_internal_error_exit_1_and_traceback_only_with_debug(debug, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("TRAJGEN_DEBUG", None)
    if debug:
        env["TRAJGEN_DEBUG"] = "1"
    r = subprocess.run([sys.executable, "-c", SCRIPT, str(toolpath("sato_ellipse")),
                        str(tmp_path / "out")], capture_output=True, text=True, env=env,
                       timeout=120)
    assert r.returncode == 1, r.stderr
    last = r.stderr.splitlines()[-1]
    assert last == ("trajgen: internal error: ZeroDivisionError: an internal bug "
                    "(set TRAJGEN_DEBUG=1 for the traceback)")
    if debug:
        assert r.stderr.startswith("Traceback (most recent call last):")
        assert "in boom" in r.stderr
    else:
        assert len(r.stderr.splitlines()) == 1
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


# ---------------------------------------------------------------------------- --gcode-tol

def _read_ngc(path):
    """(t, values) of a written G93 program: the block ends and their times (F = 1/min)."""
    t, rows, clock, inverse = [], [], 0.0, False
    for line in path.read_text().splitlines():
        if line.startswith("("):
            continue
        inverse = inverse or line.startswith("G93")
        m = re.match(r"^G1 ((?:[A-Z]-?[\d.]+ )+)F([\d.e+-]+)$", line)
        if not m:
            continue
        words = dict((w[0], float(w[1:])) for w in m[1].split())
        if inverse:
            clock += 60.0 / float(m[2])
        t.append(clock)
        rows.append([words[k] for k in "XYZC"])
    return np.array(t), np.array(rows)


def test_gcode_tol_merges_blocks_within_the_tolerance(tmp_path):
    args = ["convert", toolpath("sato_xc_circle"), "--format", "gcode", "--period", "0.01",
            "--retime", "feed", "--compensate", "none", "-q", "--allow-limit-exceed"]
    assert cli(*args, "-o", tmp_path / "fine").returncode == 0
    r = cli(*args, "-o", tmp_path / "merged", "--gcode-tol", "0.01")
    assert r.returncode == 0, r.stderr
    fine_t, fine = _read_ngc(tmp_path / "fine" / "sato_xc_circle.ngc")
    t, merged = _read_ngc(tmp_path / "merged" / "sato_xc_circle.ngc")
    assert len(merged) < 0.5 * len(fine)                 # merging did something
    assert fine_t[-1] == pytest.approx(t[-1], abs=1e-6)  # same duration
    # every servo sample lies within 0.01 mm / deg of the merged straight-line motion
    between = np.column_stack([np.interp(fine_t, t, merged[:, k]) for k in range(4)])
    assert np.max(np.abs(between - fine)) <= 0.01 + 1e-6
    assert "merge tolerance 0.01 mm or deg" in (tmp_path / "merged" /
                                                "sato_xc_circle.ngc").read_text()


# --------------------------------------------------------------- blending: warnings and inches

SHARP = "G21 G90 G0 X0 Y0 C0\nG64 P0.0000001\nG1 X20 F3000\nY20\nX0\nM2"
SHARP_WARNING = ("line 4: 2 corner(s) could not be blended within 1e-07 mm / 0.01 deg (a "
                 "segment too short, or a blend under 1e-06 mm wide) and are exact stops")


def test_corner_too_sharp_to_blend_is_a_warning_and_an_exact_stop(tmp_path):
    # 1e-7 mm at a right angle: a quintic blend 2 x 0.38 nm wide, under the narrowest one.
    # jerk-optimal keeps jerk-fir's law where the NLP is not faster: the exact stops are
    # Ruckig's time-optimal straight moves, 1.428 s; blended within 0.05 mm the NLP gives
    # 1.445 s (jerk-fir's blended law 1.641 s: an open defect of jerk-fir, see the note)
    r = trajgen.convert(SHARP, retime="jerk-optimal", compensate="none")
    assert r.warnings == [SHARP_WARNING]
    poses = r.machine.kinematics.forward(r.trajectory.values)
    for corner in ([20.0, 0.0], [20.0, 20.0]):           # the tool goes through both corners
        assert np.linalg.norm(poses[:, :2] - corner, axis=1).min() < 1e-9
    blended = trajgen.convert(SHARP.replace("P0.0000001", "P0.05"), retime="jerk-optimal",
                              compensate="none")
    assert not any("blended" in w for w in blended.warnings)
    assert blended.summary["duration_s"] < 1.02 * r.summary["duration_s"]
    fir = trajgen.convert(SHARP.replace("P0.0000001", "P0.05"), retime="jerk-fir",
                          compensate="none")
    assert blended.summary["duration_s"] < 0.9 * fir.summary["duration_s"]


def test_cli_prints_the_corner_too_sharp_warning(tmp_path):
    source = tmp_path / "sharp.nc"
    source.write_text(SHARP)
    res = cli("convert", source, "-o", tmp_path, "--compensate", "none")
    assert res.returncode == 0 and (tmp_path / "sharp.csv").exists(), res.stderr
    # on stderr as "PATH: warning: ...", one line
    assert res.stderr.splitlines() == [f"{source}: warning: {SHARP_WARNING}"]


def test_g64_p_in_inches_is_scaled_to_mm():
    # G20 G64 P0.001: 0.0254 mm. The corner at X2 (50.8 mm) is cut by more than 0.001 mm
    # (so P was not read as mm) and by no more than 0.0254 mm
    text = "G20 G90 G0 X0 Y0 C0\nG64 P0.001\nG1 X2 F120\nY2\nX0\nM2"
    r = trajgen.convert(text, retime="jerk-optimal", compensate="none")
    assert r.path.original is not None
    poses = r.machine.kinematics.forward(r.trajectory.values)
    dist = np.linalg.norm(poses[:, :2] - [50.8, 0.0], axis=1).min()
    assert 0.002 < dist <= 0.0254 + 1e-9, dist


# ----------------------------------------------------------- end to end on every kinematics

KINEMATICS = {
    "trt_ac.toml": "G21 G90 G0 X0 Y0 Z0 A0 C0\nG1 X20 Y10 A-20 C45 F1200\nG1 X-10 A-5 C90\nM2",
    "trt_bc.toml": "G21 G90 G0 X0 Y0 Z0 B0 C0\nG1 X20 Y10 B-20 C45 F1200\nG1 X-10 B10 C90\nM2",
    "hexapod.toml": "G21 G90 G0 X0 Y0 Z800 A0 B0 C0\nG1 X50 F1200\nG1 Y50 A5 C-5\nM2",
    "xyc_urdf.toml": "G21 G90 G0 X50 Y0 Z0 C0\nG1 X60 C45 F1200\nG3 X40 Y0 I-10 J0\nM2",
}


@pytest.mark.parametrize("machine", sorted(KINEMATICS))
def test_end_to_end_convert_on_every_kinematics(machine, tmp_path):
    source = tmp_path / "p.nc"
    source.write_text(KINEMATICS[machine])
    # jerk-fir (the default) keeps v, a and j: the oracle checks all three on the written file
    r = cli("convert", source, "-m", MACHINES / machine, "-o", tmp_path, "--retime",
            "jerk-fir", "--compensate", "none", "-q")
    assert r.returncode == 0, r.stderr
    cmds = oracles.assert_within_limits(tmp_path / "p.csv", MACHINES / machine)
    m = trajgen.load_machine(MACHINES / machine)
    assert cmds.names == list(m.axis_names)
    # the written axes map back onto the programmed path: the tool tip at the last sample is
    # the program's end point, and every sample is within 1 um of the path's poses
    values = cmds.values * np.array([math.pi / 180 if m.axes[n].units == "deg" else 1.0
                                     for n in cmds.names])
    result = trajgen.convert(source, m, retime="jerk-fir", compensate="none")
    ref = m.poses(result.path.evaluate(result.time_law.s, 0)[0])
    poses = m.kinematics.forward(values, guess=ref)
    assert len(poses) == len(ref)
    assert np.abs(poses[:, :3] - ref[:, :3]).max() < 1e-5
    assert np.abs(poses[:, 3:] - ref[:, 3:]).max() < 1e-6
