"""Same inputs, same bytes, across separate processes: the solver methods (TOPP-RA,
jerk-optimal by IPOPT, the optimal compensation) in two fresh interpreters with different hash
seeds, run at the same time, written as CSV and NPZ. (test_io.py writes twice in one process;
test_pipeline.py and test_batch.py cover the feed law only.) Short programs keep it cheap."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

#: (name, program, retime, compensate, options): short, so both processes take seconds
CASES = [
    ("toppra", "G21 G90 G0 X50 Y0 C0\nG1 X60 Y5 C20 F900\nG2 X70 Y5 I5 J0 C30\nG1 X60 Y0 C0\nM2",
     "toppra", "none", {}),     # toppra leaves the jerk: written by allow_limit_exceed
    ("jerk", "G21 G90 G0 X50 Y0 C0\nG1 X60 Y5 C20 F900\nG2 X70 Y5 I5 J0 C30\nG1 X60 Y0 C0\nM2",
     "jerk-optimal", "none", {}),
    ("optimal", "G21 G90 G0 X50 Y0 C0\nG1 X58 C10 F900\nM2", "jerk-optimal", "optimal",
     {"optimal_passes": 1}),
]

SCRIPT = """
import sys
from pathlib import Path
import trajgen
out = Path(sys.argv[1])
for name, program, retime, compensate, options in {cases!r}:
    r = trajgen.convert(program, retime=retime, compensate=compensate,
                        compensate_options=options or None,
                        allow_limit_exceed=retime == "toppra")
    r.write(out / f"{{name}}.csv")
    r.write(out / f"{{name}}.npz", "npz")
"""


@pytest.mark.slow
def test_solver_outputs_are_byte_identical_across_processes(tmp_path):
    script = SCRIPT.format(cases=CASES)
    procs = []
    for k, seed in enumerate(("1", "2")):
        out = tmp_path / f"run{k}"
        out.mkdir()
        env = {**os.environ, "PYTHONHASHSEED": seed, "PYTHONPATH": str(ROOT)}
        procs.append(subprocess.Popen([sys.executable, "-c", script, str(out)], env=env,
                                      cwd=out, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                      text=True))
    for p in procs:
        _, err = p.communicate(timeout=600)
        assert p.returncode == 0, err
    names = sorted(f.name for f in (tmp_path / "run0").iterdir())
    assert names == sorted(f"{c[0]}.{ext}" for c in CASES for ext in ("csv", "npz"))
    for name in names:
        a = (tmp_path / "run0" / name).read_bytes()
        b = (tmp_path / "run1" / name).read_bytes()
        assert a == b, f"{name} differs between two processes"
    # and they are what they claim: the optimal one was compensated by optimal
    assert b"# compensate: optimal" in (tmp_path / "run0" / "optimal.csv").read_bytes()
    assert b"# retime: jerk-optimal" in (tmp_path / "run0" / "jerk.csv").read_bytes()
