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

from conftest import corpus_dir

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


def test_cli_check_over_the_corpus_never_prints_a_traceback():
    exe = shutil.which("trajgen") or str(Path(sys.executable).parent / "trajgen")
    files = [str(p) for p in programs()]
    r = subprocess.run([exe, "check", "-q", *files], capture_output=True, text=True, timeout=600)
    assert r.returncode in (0, 2)
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr
    for line in r.stderr.splitlines():
        assert line.count(": ") >= 1
