"""Real programs from other projects (../shared/corpus, not part of trajgen): each parses or
stops with one GCodeError naming its line; the interpreter's bad/good test files are rejected
and accepted. Skipped when the corpus is not beside the checkout; the project's own programs
(tests/programs, tests/test_programs.py) make the same checks on every clone."""

from __future__ import annotations

import subprocess
import shutil
import sys
from pathlib import Path

import pytest

import trajgen
from trajgen import GCodeError

from conftest import MACHINES, corpus_dir

CORPUS = corpus_dir()
pytestmark = pytest.mark.skipif(CORPUS is None, reason="shared corpus not found")
EXTENSIONS = (".ngc", ".nc", ".tap", ".gcode")


def programs():
    if CORPUS is None:
        return []
    return sorted(p for p in CORPUS.rglob("*") if p.suffix.lower() in EXTENSIONS)


@pytest.mark.parametrize("path", programs(), ids=lambda p: p.name)
def test_parses_or_fails_with_one_located_error(path):
    try:
        trajgen.parse(path)
    except GCodeError as err:
        assert err.line >= 1 and err.col >= 1
        assert "\n" not in str(err)
        assert str(err).startswith(f"{path}:{err.line}:{err.col}: ")


def test_reference_interpreter_bad_files_rejected_good_accepted():
    bad = sorted((CORPUS / "interp_reference").rglob("bad/*.ngc"))
    good = sorted((CORPUS / "interp_reference").rglob("good/*.ngc"))
    assert bad and good
    for p in bad:
        with pytest.raises(GCodeError):
            trajgen.parse(p)
    for p in good:
        trajgen.parse(p)


def _machine_for(path) -> str:
    """The shipped machine whose axes fit the program (as bench/bench_corpus_retime.py picks):
    XYZ and XYZC on vmc_xyc, A / AC on trt_ac, B / BC on trt_bc."""
    import numpy as np

    from trajgen.gcode import AXES

    try:
        prog = trajgen.parse(path)
    except GCodeError:
        return "vmc_xyc"
    used = {w for j, w in enumerate(AXES)
            if len(prog) and (np.any(prog.start[:, j] != 0) or np.any(prog.end[:, j] != 0))}
    return "trt_bc" if "B" in used else "trt_ac" if "A" in used else "vmc_xyc"


def test_cli_check_over_the_corpus_never_prints_a_traceback():
    """Every program through the default retimer and the checks on a machine that fits it, or
    one line each naming the program. Bounded to what the suite can afford: programs that
    need over 60,000 samples (a minute of motion at the feed and the axes' limits) are
    refused by --max-samples before retiming (one line each, checked too), and the pre-warp
    is left out (it runs on the project's own programs in tests/test_programs.py;
    bench/bench_corpus_retime.py converts the whole corpus)."""
    exe = shutil.which("trajgen") or str(Path(sys.executable).parent / "trajgen")
    groups: dict[str, list[str]] = {}
    for p in programs():
        groups.setdefault(_machine_for(p), []).append(str(p))
    named, checked = set(), 0
    for machine, files in sorted(groups.items()):
        r = subprocess.run([exe, "check", "-q", "-m", str(MACHINES / f"{machine}.toml"),
                            "--max-samples", "60000", "--compensate", "none", *files],
                           capture_output=True, text=True, timeout=600)
        assert r.returncode in (0, 2), r.stderr
        assert "Traceback" not in r.stderr and "internal error" not in r.stderr
        for line in r.stderr.splitlines():
            assert line.count(": ") >= 1
            mine = [f for f in files if line.startswith(f + ":")]
            assert mine, line                                   # names its program
            named.update(mine)
        checked += len(files)
    assert checked == len(programs())
    assert len(named) <= checked - 3      # several programs pass the check, not all refused


@pytest.mark.slow
def test_jerk_fir_slows_a_feed_held_excess_locally():
    """Heatsink_Bottom.tap on vmc_xyc: three spans had their excess at a point the feed holds
    (the axis limits step 3 lowers do not slow it); their rounds stalled, and each span was
    then slowed whole ("slowed 1.0135x there", cycle 1655.59 s). With the speed bound lowered
    once a round stalls: no span slowed whole, every limit kept, 1652.49 s."""
    from trajgen.retime.core import check_limits

    found = sorted(CORPUS.rglob("Heatsink_Bottom.tap"))
    if not found:
        pytest.skip("Heatsink_Bottom.tap is not in this corpus")
    r = trajgen.convert(found[0], MACHINES / "vmc_xyc.toml", compensate="none")
    assert not [w for w in r.warnings if "slowed" in w], r.warnings
    v, a, j = r.machine.limit_arrays()
    # in memory the commands are in internal units (mm, rad), as the limits
    assert check_limits(r.trajectory.values, r.options.period, v, a, j) is None
    assert r.summary["duration_s"] < 1654.0
