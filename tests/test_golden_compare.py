"""The golden comparison itself (tests/golden.py): what it lets through and what it does not,
on a shipped golden file edited the way a release, a solver build or a real change edits it."""

from __future__ import annotations

import re

import pytest

import golden
from conftest import GOLDEN, compare_golden

FEED = (GOLDEN / "sato_ellipse.feed.csv").read_text()
JERK = (GOLDEN / "sato_ellipse.jerk-optimal.csv").read_text()


def _header(text, key, value):
    return re.sub(rf"^# {key}: .*$", f"# {key}: {value}", text, count=1, flags=re.M)


def _nudge(text, row, column, delta):
    """Add ``delta`` to one number of a data row (row 0: the first after the column names)."""
    lines = text.split("\n")
    first = next(i for i, x in enumerate(lines) if x.startswith("t,")) + 1
    cells = lines[first + row].split(",")
    cells[column] = f"{float(cells[column]) + delta:.9f}"
    lines[first + row] = ",".join(cells)
    return "\n".join(lines)


def test_version_and_machine_hash_are_ignored_everything_else_is_not():
    assert golden.differences(FEED, FEED, "feed") == []
    moved = _header(_header(FEED, "trajgen_version", "9.9.9"), "machine_sha256", "0" * 64)
    assert golden.differences(FEED, moved, "feed") == []
    for key, value in (("limits", "C v=180 a=360 j=3590 deg/s^k"), ("source_sha256", "1" * 64),
                       ("retime", "sato"), ("period_s", "0.001"), ("machine_file", "x.toml")):
        bad = golden.differences(FEED, _header(FEED, key, value), "feed")
        assert len(bad) == 1 and bad[0].startswith(f"header {key}: "), (key, bad)
    # a field the golden file does not have (the header now writes smooth: false always)
    assert "# gcode_tol_mm:" not in FEED
    extra = FEED.replace("# units:", "# gcode_tol_mm: 0.01\n# units:", 1)
    assert golden.differences(FEED, extra, "feed") == \
        ["header gcode_tol_mm: new (golden None, now '0.01')"]


def test_closed_forms_are_tight_solvers_looser():
    # feed: a change in the 8th decimal is a change of the law
    bad = golden.differences(FEED, _nudge(FEED, 500, 1, 1e-8), "feed")
    assert bad and bad[0].startswith("column X: row 501: ")
    assert golden.differences(FEED, _nudge(FEED, 500, 1, 1e-9), "feed") == []
    # sato: another CPU's or BLAS thread count's last digits carried through its rounds
    # (1.5e-5 mm) pass, 0.3 um does not
    SATO = (GOLDEN / "sato_xc_circle.sato.csv").read_text()
    assert golden.differences(SATO, _nudge(SATO, 900, 4, 1.5e-5), "sato") == []
    bad = golden.differences(SATO, _nudge(SATO, 900, 4, 3e-4), "sato")
    assert bad and bad[0].startswith("column C: row 901: ")
    # jerk-optimal: what another CPU moves (6.2e-4 deg) passes, 5 um does not
    assert golden.differences(JERK, _nudge(JERK, 700, 4, 6.2e-4), "jerk-optimal") == []
    bad = golden.differences(JERK, _nudge(JERK, 700, 4, 5e-3), "jerk-optimal")
    assert bad and bad[0].startswith("column C: row 701: ")


def test_a_solver_law_one_sample_longer_is_compared_at_rest():
    lines = JERK.rstrip("\n").split("\n")
    last = lines[-1].split(",")
    t = float(last[0]) + 0.01
    longer = "\n".join(lines + [",".join([f"{t:.9f}", *last[1:]])]) + "\n"
    longer = _header(longer, "samples", str(int(re.search(r"# samples: (\d+)", JERK)[1]) + 1))
    assert golden.differences(JERK, longer, "jerk-optimal") == []
    assert golden.differences(FEED, FEED.rstrip("\n") + "\n" + lines[-1] + "\n", "feed")


def test_update_golden_rewrites_and_records_the_diff(tmp_path):
    path = tmp_path / "x.feed.csv"
    path.write_text(FEED)
    golden.UPDATES.clear()
    new = _nudge(_header(FEED, "limits", "C v=1"), 10, 2, 0.5)
    compare_golden(path, new, True, "feed")
    assert path.read_text() == new
    (name, text), = golden.UPDATES
    assert name == "x.feed.csv"
    assert "-# limits: X v=250" in text and "+# limits: C v=1" in text
    assert "1 data rows changed" in text and "column Y: row 11" in text
    compare_golden(path, new, True, "feed")          # unchanged: nothing recorded
    assert len(golden.UPDATES) == 1
    golden.UPDATES.clear()
    with pytest.raises(AssertionError, match="header limits"):
        compare_golden(path, FEED, False, "feed")
