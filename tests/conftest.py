"""Shared fixtures: shipped data, the golden-file switch (and its diff), the corpus location."""

from __future__ import annotations

import os
from pathlib import Path

# one BLAS thread per test process (before numpy is imported, here and in every subprocess a
# test starts): xdist already runs a process per core, so OpenBLAS's own threads only
# oversubscribe them, and the results do not depend on the machine's core count
for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import pytest  # noqa: E402
from hypothesis import settings

# CI runs the same examples every time (a red run must be repeatable, and a random blow-up
# must not land one day and fail the next); HYPOTHESIS_PROFILE=explore draws new ones, for a
# robustness run by hand
settings.register_profile("ci", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "data"
TOOLPATHS = DATA / "toolpaths"
#: the shipped toolpaths live in one folder per machine
TOOLPATH_MACHINE_DIRS = {"sato": "sato_xyc", "pmm": "pmm"}


def toolpath(name: str) -> Path:
    """A shipped toolpath by name (``"sato_xc_circle"`` or ``"sato_xc_circle.nc"``), in its
    machine's folder: ``data/toolpaths/sato_xyc/sato_xc_circle.nc``."""
    stem = name[:-3] if name.endswith(".nc") else name
    return TOOLPATHS / TOOLPATH_MACHINE_DIRS[stem.split("_", 1)[0]] / f"{stem}.nc"
MACHINES = DATA / "machines"
GOLDEN = DATA / "golden"


def pytest_addoption(parser):
    parser.addoption("--update-golden", action="store_true", default=False,
                     help="rewrite the golden files under data/golden instead of comparing")


@pytest.hookimpl(tryfirst=True)
def pytest_configure(config):
    # the suite runs on every core (pyproject's addopts: pytest-xdist, -n auto); a rewrite of
    # the golden files runs here, in one process, so that the diff it prints is all of it
    if config.getoption("--update-golden") and getattr(config.option, "dist", "no") != "no":
        config.option.dist, config.option.numprocesses = "no", 0


@pytest.fixture
def update_golden(request) -> bool:
    return bool(request.config.getoption("--update-golden"))


def corpus_dir() -> Path | None:
    """The shared corpus of real programs (TRAJGEN_CORPUS or ../shared/corpus), if present."""
    env = os.environ.get("TRAJGEN_CORPUS")
    for cand in ([Path(env)] if env else []) + [ROOT.parent / "shared" / "corpus"]:
        if cand.is_dir():
            return cand
    return None


def compare_golden(path: Path, text: str, update: bool, method: str = "feed") -> None:
    """Compare a command file with its golden file as numbers within the method's tolerance,
    the header field by field (tests/golden.py); or rewrite it with --update-golden, printing
    what changed at the end of the run."""
    import golden

    golden.compare(path, text, method, update)


#: parametrised cases over 20 s in the full run of 2026-12-15 (`--durations`, 2 cores, load
#: 1-2), marked ``slow`` here because their siblings are fast; plain tests carry the marker
SLOW_CASES = frozenset({
    "tests/test_retime.py::test_limits_at_the_servo_period[sato_xc_circle-jerk-optimal]",
    "tests/test_retime.py::test_limits_at_the_servo_period[sato_ellipse-jerk-optimal]",
    "tests/test_retime.py::test_limits_at_the_servo_period[pmm_rabbit-jerk-optimal]",
    # the same jerk-optimal laws (cached per process: the first test to need one pays)
    "tests/test_retime.py::test_path_unchanged_and_monotone[sato_xc_circle-jerk-optimal]",
    "tests/test_retime.py::test_path_unchanged_and_monotone[sato_ellipse-jerk-optimal]",
    "tests/test_retime.py::test_path_unchanged_and_monotone[pmm_rabbit-jerk-optimal]",
    "tests/test_retime.py::test_jerk_optimal_is_between_toppra_and_sato[sato_xc_circle]",
    "tests/test_retime.py::test_jerk_optimal_is_between_toppra_and_sato[sato_ellipse]",
    "tests/test_retime.py::test_jerk_optimal_is_between_toppra_and_sato[pmm_rabbit]",
    "tests/test_retime.py::test_summary_per_method",
    "tests/test_golden.py::test_golden[sato_xc_circle-jerk-optimal]",
    "tests/test_golden.py::test_golden[sato_ellipse-jerk-optimal]",
    # the PMM's jerk-optimal laws (the fast lane keeps the 3-axis path's)
    "tests/test_retime.py::test_limits_at_the_servo_period[pmm_rtcp_sweep-jerk-optimal]",
    "tests/test_retime.py::test_path_unchanged_and_monotone[pmm_rtcp_sweep-jerk-optimal]",
    "tests/test_golden.py::test_golden[pmm_rtcp_sweep-jerk-optimal]",
    "tests/test_golden.py::test_golden[pmm_rabbit-jerk-optimal]",
    "tests/test_retime.py::test_jerk_optimal_is_between_toppra_and_sato[pmm_rtcp_sweep]",
    # pinocchio's inverse row by row, twice (CLI and API): 14 s of a 3.6 s program
    "tests/test_gaps.py::test_end_to_end_convert_on_every_kinematics[xyc_urdf.toml]",
    # over 7 s each on this 2-core machine (whole shipped toolpaths through the CLI): CI runs
    # them, the fast lane (-m "not slow") stays under 2 minutes with the rest
    "tests/test_corpus.py::test_cli_check_over_the_corpus_never_prints_a_traceback",
    "tests/test_defaults.py::test_default_convert_is_jerk_limited_compensated_and_keeps_every_limit",
    "tests/test_batch.py::test_an_interrupted_batch_resumes_without_redoing_or_half_files",
    "tests/test_cli_ux.py::test_max_samples_counts_what_the_file_would_have",
    "tests/test_examples.py::test_example_runs[01_convert_defaults]",
    "tests/test_kinematics_robot.py::test_a_five_axis_program_converts_on_the_ur5",
    "tests/test_cli_ux.py::test_convert_to_a_file_name_writes_that_file",
    "tests/test_gaps_compensation.py::test_learn_twin_and_start_options",
    "tests/test_learning_fir.py::test_five_runs_on_jerk_fir_never_raise_the_error",
    "tests/test_report.py::test_simulate_command_on_a_compensated_file_compares_too",
    "tests/test_kinematics.py::test_urdf_agrees_with_closed_forms",
    "tests/test_programs.py::test_cli_check_with_the_default_compensation_never_prints_a_traceback",
    "tests/test_cli_ux.py::test_header_duration_and_samples_match_the_data",
    "tests/test_cli_ux.py::test_cli_shows_the_bar_on_a_terminal_only",
    "tests/test_options.py::test_header_round_trip_every_strategy[optimal]",
    "tests/test_kinematics.py::test_shipped_parallel_machines_cover_their_workspace",
    "tests/test_prewarp.py::test_the_optimal_measure_is_the_simulated_contour_error"
    "[sato_xyc-sato_xc_circle]",
})


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.nodeid in SLOW_CASES:
            item.add_marker(pytest.mark.slow)


def pytest_terminal_summary(terminalreporter):
    """--update-golden: print the diff of every golden file the run rewrote."""
    import sys

    golden = sys.modules.get("golden")
    if golden is None or not golden.UPDATES:
        return
    terminalreporter.section("golden files rewritten (review this diff before committing)")
    for _, text in golden.UPDATES:
        terminalreporter.write_line(text)
