"""The shared corpus of real programs (read in place, never copied) against LinuxCNC's ``rs274``.

The issue's measure: every program rs274 runs converts with the same end points (2 um; 2.54 um,
one unit of rs274's 4 decimals, in inch programs) and arcs; every program it refuses is refused
with one line, or accepted for a reason listed in ``LENIENT``. Unlike the shared quick harness
(``../shared/tools/rs274_diff.py``, which compares rs274's printed coordinates as they are and
leaves out its probe moves), rs274's points are taken to the frame the program starts in (the
frame of trajgen's coordinates, continuous across G92 / G10 changes) and its probe moves and
back-offs are counted (``test_rs274_diff.rs274``). Both get the corpus tool table (T1-T99,
diameter 0.1 in).
"""

from __future__ import annotations

import subprocess

import pytest

import trajgen
from conftest import corpus_dir
import test_rs274_diff as diff
from test_rs274_diff import pytestmark as _needs_rs274  # noqa: F401
from trajgen.gcode.linuxcnc import run_rs274

CORPUS = corpus_dir()
EXTENSIONS = (".nc", ".ngc", ".gcode", ".tap", ".cnc", ".g", ".mpf", ".iso", ".txt")
TOOLS = {t: (0.0, 2.54) for t in range(1, 100)}
#: programs rs274 refuses that trajgen accepts (file name: why that does not apply offline)
LENIENT = {
    "top_plate.gcode": "no M2 / M30 and no closing '%': trajgen ends it at the last line (noted)",
    "example.ngc": "M429, a user M code of its vismach configuration (REMAP in its INI file): "
                   "ignored with a note",
    "boat-xyzbc.ngc": "M428 (TCP on), remapped in its configuration's INI: ignored with a note",
    "impeller-7bl-xyzac.ngc": "M428 (TCP on), remapped in its configuration's INI: ignored "
                              "with a note",
    "wiggler-9-back0125mill.gcode": "'% vfd enable' lines, taken as '%' framing lines and "
                                    "dropped with a note",
    "wiggler-8-back0125drill.gcode": "'% vfd enable' lines, taken as '%' framing lines and "
                                     "dropped with a note",
}

pytestmark = [_needs_rs274, pytest.mark.skipif(CORPUS is None, reason="shared corpus not found "
                                               "(TRAJGEN_CORPUS or ../shared/corpus)")]


def _programs():
    if CORPUS is None:
        return []
    skip = ("README", "MANIFEST", "SOURCES", "REFERENCE")
    paths = sorted(p for p in CORPUS.rglob("*") if p.is_file() and p.suffix.lower() in EXTENSIONS
                   and not any(s in p.name for s in skip))
    # a 3 MB program takes 18 s (rs274 itself most of it)
    return [pytest.param(p, id=str(p.relative_to(CORPUS)), marks=[pytest.mark.slow]
                         if p.stat().st_size > 2_000_000 else []) for p in paths]


@pytest.mark.parametrize("path", _programs())
def test_corpus_program_as_linuxcnc_runs_it(path, tmp_path):
    text = path.read_text(encoding="utf-8", errors="replace")
    tbl = tmp_path / "rs274.tbl"
    tbl.write_text("".join(f"T{t} P{t} Z0 D{d / 25.4!r}\n" for t, (_, d) in TOOLS.items()))
    ref = run_rs274(["rs274", "-t", str(tbl), "-g", str(path)], capture_output=True, text=True,
                    timeout=120, cwd=tmp_path, stdin=subprocess.DEVNULL)
    if ref.returncode != 0:
        try:
            trajgen.parse(path, tool_table=_tool_table(tmp_path))
        except trajgen.USER_ERRORS as err:
            assert "\n" not in str(err)  # refused too, in one line
            return
        assert path.name in LENIENT, "LinuxCNC refuses it, trajgen accepts it"
        return
    if "G20" in text.upper().replace(" ", ""):
        monkey = pytest.MonkeyPatch()
        monkey.setattr(diff, "TOL_MM", 2.54e-3)
    else:
        monkey = None
    try:
        diff.assert_same(tmp_path, text, tools=TOOLS, lead=6)
    finally:
        if monkey is not None:
            monkey.undo()


def _tool_table(tmp_path):
    tbl = tmp_path / "trajgen.tbl"
    tbl.write_text("".join(f"T{t} P{t} Z{z!r} D{d!r}\n" for t, (z, d) in TOOLS.items()))
    return tbl

