"""The output-format registry: the writer, the suffix inference, the reader and the CLI's
choices all read ``trajgen.io.FORMATS``."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

from trajgen import io as tio
from trajgen.io import FORMATS, FormatSpec, format_for
from trajgen.trajectory import Trajectory


def traj(n=200):
    t = np.arange(n) * 1e-3
    values = np.column_stack([np.sin(t * 7), np.cos(t * 5), 0.01 * t])
    return Trajectory(t=t, values=values, names=("X", "Y", "C"), units=("mm", "mm", "rad"),
                      metadata={"source": "x.nc", "period_s": 1e-3})


def test_cli_choices_are_the_registry():
    import cli.main as cli

    assert cli.FORMAT_CHOICES == list(FORMATS)
    for spec in FORMATS.values():
        assert spec.name in cli.FORMAT_HELP
        for x in spec.all_suffixes:                  # -o NAME.ext names the format
            assert cli._output_target(Path(f"a{x}"), None, 1) == (Path(f"a{x}"), spec.name)
    assert cli._output_target(Path("out"), None, 1) == (None, "csv")


def test_extensions_are_unique_and_name_their_format():
    suffixes = [x for s in FORMATS.values() for x in s.all_suffixes]
    assert len(suffixes) == len(set(suffixes))
    for spec in FORMATS.values():
        assert tio.extension(spec.name) == spec.extension
        for x in spec.all_suffixes:
            assert format_for(f"a/b{x.upper()}") == spec.name
    assert format_for("a.txt") == "csv" and format_for("a.txt", None) is None


@pytest.mark.parametrize("name", list(FORMATS))
def test_write_by_name_equals_write_by_suffix_and_by_the_writer(name, tmp_path):
    """The registry dispatch is the format's own writer: the same bytes three ways."""
    spec = FORMATS[name]
    a = tio.write(traj(), tmp_path / "n" / f"a{spec.extension}", name)
    b = tio.write(traj(), tmp_path / "s" / f"a{spec.extension}")
    c = tio._load(spec.writer)(traj(), tmp_path / "w" / f"a{spec.extension}")
    digests = {hashlib.sha256(p.read_bytes()).hexdigest() for p in (a, b, c)}
    assert len(digests) == 1
    written = {p.suffix for p in (tmp_path / "n").iterdir()}
    assert written == {spec.extension, *spec.siblings}


@pytest.mark.parametrize("name", [n for n, s in FORMATS.items() if s.reader])
def test_read_back_through_the_registry(name, tmp_path):
    a = traj()
    back = tio.read(tio.write(a, tmp_path / f"a{FORMATS[name].extension}"))
    np.testing.assert_allclose(back.values, a.values, atol=1e-9)
    np.testing.assert_allclose(back.t, a.t, atol=1e-12)


def test_unknown_format_is_one_line_error(tmp_path):
    with pytest.raises(tio.WriteError, match=r"unknown format 'xls' \(known: csv, npz, gcode, "
                                             r"halstreamer\)"):
        tio.write(traj(), tmp_path / "a.csv", "xls")
    assert not any(tmp_path.iterdir())


def test_a_format_without_reader_says_so(tmp_path):
    f = tio.write(traj(), tmp_path / "a.ngc")
    with pytest.raises(tio.InputFileError, match="gcode format is not read back"):
        FORMATS["gcode"].read(f)


def test_a_registered_format_is_written_and_chosen_by_suffix(tmp_path):
    """Adding a format is one entry: write() and the suffix inference find it."""
    FORMATS["tsv"] = FormatSpec("tsv", ".tsv", "test_io_formats:_write_tsv")
    try:
        out = tio.write(traj(3), tmp_path / "a.tsv")
        assert out.read_text().splitlines()[0] == "0.000\t0.000\t1.000\t0.000"
    finally:
        del FORMATS["tsv"]
    assert format_for("a.tsv") == "csv"


def _write_tsv(traj, path):
    with tio.atomic_write(path) as fh:
        for t, row in zip(traj.t, traj.values):
            fh.write("\t".join(f"{v:.3f}" for v in (t, *row)) + "\n")
    return path
