"""The command line as a new user meets it: one-line errors with exit 2 and no traceback,
output naming, the header against the data, --version, help texts, the README's examples."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT, toolpath

EXE = shutil.which("trajgen") or str(Path(sys.executable).parent / "trajgen")
SHORT = "G21 G90\nG0 X0 Y0 Z0 C0\nG1 X10 Y5 F600\nG1 X20 C30\nM2\n"
#: for the tests of naming, errors and the terminal: no pre-warp (the defaults are tested by
#: the tests of the default run, tests/test_defaults.py, and the README's commands here)
FAST = ("--compensate", "none")


def run(*args, cwd=None, env=None):
    return subprocess.run([EXE, *map(str, args)], capture_output=True, text=True, cwd=cwd,
                          timeout=300, env=env)


def one_line_error(r, code: int = 2) -> str:
    """The single stderr line of a failed run (asserting the exit code and no traceback)."""
    assert r.returncode == code, (r.returncode, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert not re.search(r"[╭╰│─]", lines[0]), lines[0]
    return lines[0]


@pytest.fixture
def short(tmp_path) -> Path:
    p = tmp_path / "short.nc"
    p.write_text(SHORT)
    return p


def test_batch_output_folder_that_cannot_be_made_is_one_line(tmp_path, short):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    line = one_line_error(run("batch", short, "-o", blocker / "sub", "-q"))
    assert line.startswith(str(blocker / "sub") + ": cannot create the output folder")
    line = one_line_error(run("batch", short, "-o", blocker, "-q"))
    assert line == f"{blocker}: exists and is not a folder (choose another -o)"
    assert blocker.read_text() == "x"


def test_a_stroke_error_names_its_input(tmp_path, short):
    far = tmp_path / "far.nc"
    far.write_text("G21 G90\nG1 X0 Y0 F600\nG1 X900 F600\nM2\n")
    r = run("convert", far, short, "-o", tmp_path / "out", "--period", "0.01", *FAST)
    line = one_line_error(r)
    assert line.startswith(f"{far}: axis X: position 900 mm exceeds the limit 200 mm")
    assert (tmp_path / "out" / "short.csv").exists()      # the other input went on
    assert not (tmp_path / "out" / "far.csv").exists()


@pytest.mark.parametrize("args,expected", [
    (["--blend-tol", "-1"], "trajgen convert: --blend-tol -1: must be >= 0"),
    (["--blend-tol-rot", "-0.5"], "trajgen convert: --blend-tol-rot -0.5: must be >= 0"),
    (["--period", "0"], "trajgen convert: --period 0: must be a number of seconds > 0"),
    (["--period", "nan"], "trajgen convert: --period nan: must be a number of seconds > 0"),
    (["--retime", "toppa"], "trajgen convert: --retime 'toppa': choose one of feed, toppra, "
                            "sato, jerk-optimal, jerk-fir"),
    (["--limit", "C.j_max=-5"], "trajgen convert: --limit C.j_max=-5: must be > 0"),
    (["--limit", "Q.j_max=5"], "trajgen convert: --limit Q.j_max=5: no such axis (the machine "
                               "has X, Y, Z, C)"),
    (["--limit", "C.j_max=fast"], "trajgen convert: --limit 'C.j_max=fast': expected "
                                  "AXIS.QUANTITY=NUMBER"),
    (["--no-such-option"], "trajgen convert: No such option: --no-such-option"),
])
def test_usage_errors_are_one_line_exit_2(tmp_path, short, args, expected):
    line = one_line_error(run("convert", short, "-o", tmp_path / "out", *args))
    assert line.startswith(expected), line
    assert "machine" not in line.split(":")[0]          # never blamed on the machine file
    assert not (tmp_path / "out").exists()


def test_missing_argument_is_one_line():
    line = one_line_error(run("convert"))
    assert line.startswith("trajgen convert: Missing argument 'PROGRAM'")


def test_convert_to_a_file_name_writes_that_file(tmp_path, short):
    for name, head in (("new.csv", b"# format"), ("new.npz", b"PK"), ("new.ngc", b"(format")):
        r = run("convert", short, "-o", tmp_path / name, "--period", "0.01", *FAST, "-q")
        assert r.returncode == 0, r.stderr
        target = tmp_path / name
        assert target.is_file() and target.read_bytes().startswith(head)
    line = one_line_error(run("convert", short, short, "-o", tmp_path / "two.csv"))
    assert "names one file, but there are 2 programs" in line
    line = one_line_error(run("convert", short, "-o", tmp_path / "x.csv", "--format", "npz"))
    assert "the extension .csv is csv, not --format npz" in line
    r = run("convert", short, "-o", tmp_path / "folder", "--period", "0.01", *FAST, "-q")
    assert (tmp_path / "folder" / "short.csv").is_file()


def test_no_empty_output_folder_after_an_input_error(tmp_path):
    out = tmp_path / "out"
    line = one_line_error(run("batch", tmp_path / "missing.nc", "-o", out, "-q"))
    assert line.startswith(str(tmp_path / "missing.nc"))
    assert not out.exists()
    one_line_error(run("convert", tmp_path / "missing.nc", "-o", out))
    assert not out.exists()
    out.mkdir()                                         # a folder the user made stays
    one_line_error(run("convert", tmp_path / "missing.nc", "-o", out))
    assert out.is_dir()


@pytest.fixture(scope="module")
def default_circle(tmp_path_factory) -> Path:
    """The X-C circle converted by the CLI with every default, once for this module."""
    out = tmp_path_factory.mktemp("default") / "c.csv"
    r = run("convert", toolpath("sato_xc_circle"), "-o", out, "-q")
    assert r.returncode == 0, r.stderr
    return out


def test_header_duration_and_samples_match_the_data(default_circle):
    import trajgen

    traj = trajgen.read(default_circle)
    assert int(traj.metadata["samples"]) == traj.t.size
    assert float(traj.metadata["duration_s"]) == pytest.approx(traj.t[-1], abs=1e-9)
    period = float(traj.metadata["period_s"])
    assert np.allclose(np.diff(traj.t), period)


def test_max_samples_counts_what_the_file_would_have(tmp_path, default_circle):
    out = default_circle
    n = sum(1 for line in out.read_text().splitlines()
            if line and not line.startswith(("#", "t,")))
    line = one_line_error(run("convert", toolpath("sato_xc_circle"), "-o", tmp_path / "o",
                              "--max-samples", "1000"))
    # the bound is the retimed law's, counted before the smoothing and the compensation's
    # headroom (which only lengthen it): a lower bound of the uncompensated and the
    # compensated file's samples
    bound = int(re.search(r"would have at least ([\d,]+) samples", line)[1].replace(",", ""))
    plain = tmp_path / "plain.csv"
    assert run("convert", toolpath("sato_xc_circle"), "-o", plain, "-q", "--compensate",
               "none").returncode == 0
    assert bound <= sum(1 for x in plain.read_text().splitlines()
                        if x and not x.startswith(("#", "t,"))) <= n, (bound, n, line)
    assert run("convert", toolpath("sato_xc_circle"), "-o", tmp_path / "ok.csv",
               "--max-samples", str(n), "-q").returncode == 0


def test_version():
    import trajgen

    r = run("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"trajgen {trajgen.__version__}"


COMMANDS = ["convert", "check", "simulate", "tune", "batch", "identify", "learn"]


def test_help_texts_are_clean():
    # in process (the texts are typer's, the same in a subprocess): 8 interpreter starts saved
    from typer.testing import CliRunner

    from cli.main import app

    runner = CliRunner(env={"COLUMNS": "100"})
    top = runner.invoke(app, ["--help"], terminal_width=100, prog_name="trajgen")
    assert top.exit_code == 0
    for cmd in COMMANDS:
        line = next(x for x in top.stdout.splitlines() if x.strip().startswith(cmd + " "))
        assert not line.rstrip().endswith("..."), line        # no sentence cut short
    for cmd in COMMANDS:
        r = runner.invoke(app, [cmd, "--help"], terminal_width=100, prog_name="trajgen")
        assert r.exit_code == 0, r.output
        text = r.stdout
        assert "<bool>" not in text, (cmd, text)                # flags take no value
        assert "``" not in text and "[bold" not in text and "╭" not in text, (cmd, text)
        usage = text.splitlines()[0]
        assert re.fullmatch(r"Usage: trajgen \w+ \[OPTIONS\]( \{[A-Z]+\}(\.\.\.)?)+", usage), usage
    # and once as a user runs it
    real = run("convert", "--help", env={**os.environ, "COLUMNS": "100"})
    assert real.returncode == 0 and real.stdout.splitlines()[0].startswith("Usage: trajgen convert")


# -- progress ---------------------------------------------------------------------------------

class _Tty:
    """A text stream that says it is a terminal."""

    def __init__(self):
        import io

        self.buffer = io.StringIO()

    def write(self, text):
        return self.buffer.write(text)

    def flush(self):
        pass

    def isatty(self):
        return True

    def fileno(self):
        raise OSError("not a real terminal")


def test_progress_bar_appears_only_after_the_delay_on_a_terminal():
    import time

    from trajgen.progress import conversion_progress, null_progress

    tty = _Tty()
    with conversion_progress("part.nc", stream=tty, delay=0.05) as progress:
        progress("retime", 0, 1)
        time.sleep(0.5)
        progress("compensate", 3, 10)
        time.sleep(0.3)
        assert progress.shown
    assert "part.nc: compensate" in tty.buffer.getvalue()
    quick = _Tty()
    with conversion_progress("part.nc", stream=quick, delay=30) as progress:
        progress("retime", 1, 1)
    assert not progress.shown and quick.buffer.getvalue() == ""
    with conversion_progress("part.nc", stream=_Tty(), enabled=False) as progress:
        assert progress is null_progress
    import io

    with conversion_progress("part.nc", stream=io.StringIO()) as progress:
        assert progress is null_progress                    # not a terminal


def test_convert_reports_its_stages():
    import trajgen

    calls = []
    trajgen.convert(SHORT, period=0.01, progress=lambda *a: calls.append(a))
    assert calls[0] == ("retime", 0, 1) and ("retime", 1, 1) in calls
    calls.clear()
    trajgen.convert(SHORT, period=0.002, retime="toppra", compensate="static",
                    allow_limit_exceed=True, progress=lambda *a: calls.append(a))
    stages = [c[0] for c in calls]
    assert "compensate" in stages and stages.index("retime") < stages.index("compensate")


def _run_on_a_terminal(*args, delay="0"):
    """stderr on a pseudo-terminal (as a user's shell has it), stdout piped."""
    import pty

    master, slave = pty.openpty()
    env = {**os.environ, "TRAJGEN_PROGRESS_DELAY": delay, "COLUMNS": "100"}
    proc = subprocess.Popen([EXE, *map(str, args)], stdout=subprocess.PIPE, stderr=slave,
                            env=env)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 65536)
        except OSError:
            break
        if not data:
            break
        chunks.append(data)
    out = proc.stdout.read().decode()
    proc.wait(timeout=300)
    os.close(master)
    return proc.returncode, out, b"".join(chunks).decode(errors="replace")


def test_cli_shows_the_bar_on_a_terminal_only(tmp_path, short):
    code, out, err = _run_on_a_terminal("convert", toolpath("sato_ellipse"), "-o",
                                        tmp_path, "--period", "0.005", *FAST)
    assert code == 0, err
    assert "sato_ellipse.nc: retime" in err               # the bar, on the terminal
    assert out.startswith(str(tmp_path / "sato_ellipse.csv"))   # stdout untouched
    code, out, err = _run_on_a_terminal("convert", toolpath("sato_ellipse"), "-o",
                                        tmp_path, "--period", "0.005", *FAST, "-q")
    assert code == 0 and out == "" and err == ""
    r = run("convert", short, "-o", tmp_path, "--period", "0.01", *FAST,
            env={**os.environ, "TRAJGEN_PROGRESS_DELAY": "0"})
    assert r.returncode == 0 and r.stderr == ""            # piped stderr: no bar


# -- the README's examples ------------------------------------------------------------------

def _readme_python_example() -> str:
    """The README's Python API example (README.md, "## Python API", its first python block):
    the test runs the text a user reads, so the two cannot drift apart."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text[text.index("## Python API"):]
    start = section.index("```python\n") + len("```python\n")
    return section[start:section.index("```", start)]


README_EXAMPLE = _readme_python_example()


def _clone(tmp_path) -> Path:
    """The data a fresh clone has, in a folder of its own."""
    for sub in ("machines", "toolpaths"):
        shutil.copytree(ROOT / "data" / sub, tmp_path / "data" / sub)
    return tmp_path


@pytest.mark.slow
def test_readme_python_example_runs_as_written(tmp_path):
    folder = _clone(tmp_path)
    (folder / "example.py").write_text(README_EXAMPLE)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    r = subprocess.run([sys.executable, "example.py"], cwd=folder, capture_output=True,
                       text=True, timeout=600, env=env)
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    lines = r.stdout.splitlines()
    assert len(lines) == 6, r.stdout
    kpp, kpp_set = map(float, lines[3].split())
    assert kpp == pytest.approx(kpp_set, rel=1e-3)            # the twin's own loop gain
    assert lines[4].startswith("axis X: position 900 mm exceeds the limit 200 mm")
    assert lines[5] == "3 converted, 0 failed"
    assert (folder / "out" / "sato_ellipse.csv").is_file()
    assert (folder / "out" / "ellipse_report" / "index.html").is_file()


def _cli(*args, cwd):
    """The console script as pip installs it (``python -m cli.main`` has the same
    ``__main__`` guard, which batch's spawned workers need)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "cli.main", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=600, env=env)


@pytest.mark.slow
def test_readme_command_line_examples(tmp_path):
    folder = _clone(tmp_path)
    r = _cli("convert", "data/toolpaths/sato_xyc/sato_xc_circle.nc", "-o", "out/", cwd=folder)
    assert r.returncode == 0, r.stderr
    assert (folder / "out" / "sato_xc_circle.csv").is_file()
    for machine in ("sato_xyc", "pmm"):
        # (the default batch's pre-warp and limits: tests/test_batch.py)
        r = _cli("batch", f"data/toolpaths/{machine}", "-m", f"data/machines/{machine}.toml",
                 "-o", f"out/{machine}", "--period", "0.01", "--compensate", "none",
                 cwd=folder)
        assert r.returncode == 0, r.stdout + r.stderr
        assert " 0 failed" in r.stdout
    # halstreamer on the five limbs (the default pre-warp of the rabbit is the bench's)
    r = _cli("convert", "data/toolpaths/pmm/pmm_rabbit.nc", "-m", "data/machines/pmm.toml",
             "-o", "out/rabbit.stream", "--period", "0.01", "--compensate", "none", "-q",
             cwd=folder)
    assert r.returncode == 0, r.stderr
    assert {p.name for p in (folder / "out").glob("rabbit.*")} == {
        "rabbit.stream", "rabbit.hal", "rabbit.json"}
    assert "cfg=fffff" in (folder / "out" / "rabbit.hal").read_text()     # five limbs


def test_batch_workers_start_under_a_launcher_without_a_main_guard(tmp_path):
    """A launcher script that calls main() at top level (no ``__name__`` guard) must not make
    batch's spawned workers run the command again."""
    launcher = tmp_path / "launcher.py"
    launcher.write_text("import sys\nfrom cli.main import main\nsys.exit(main())\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    r = subprocess.run([sys.executable, launcher, "batch", toolpath("sato_ellipse"),
                        toolpath("sato_xc_circle"), "-o", tmp_path / "out", "--workers", "2",
                        "--period", "0.01", "--retime", "sato", "--compensate", "none"],
                       capture_output=True, text=True, timeout=300,
                       env=env)
    assert r.returncode == 0, r.stderr
    assert "2 inputs: 2 ok" in r.stdout and r.stderr == ""
