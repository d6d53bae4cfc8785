"""7. Adding an output format: a writer (and a reader if the format is read back) plus one
``FormatSpec`` entry in ``trajgen.io.FORMATS``. ``trajgen.io.write``, the suffix inference,
``trajgen.read`` and ``ConvertResult.write`` then know it (the CLI's ``--format`` choices are
the registry's names when ``cli.main`` is imported: put the entry in trajgen/io.py for them)."""

import tempfile
from pathlib import Path

import numpy as np

import trajgen
from trajgen.io import FORMATS, FormatSpec, WriteError, atomic_write

DEG = 180.0 / np.pi


def write_tsv(traj, path):
    """Tab-separated t and the axes in file units (mm, deg), 9 decimals; a units row first.
    Atomic like every writer, and nothing written for a non-finite value."""
    scale = np.array([DEG if u == "rad" else 1.0 for u in traj.units])
    with atomic_write(path) as fh:
        fh.write("\t".join(["t", *traj.names]) + "\n")
        fh.write("\t".join(["s", *("deg" if u == "rad" else u for u in traj.units)]) + "\n")
        for t, values in traj.chunks(20000):
            if not np.all(np.isfinite(values)):
                raise WriteError(path, "a value is not finite; nothing written")
            block = np.column_stack([t, values * scale])
            fh.write("".join("\t".join(f"{v:.9f}" for v in r) + "\n" for r in block.tolist()))
    return Path(path)


def read_tsv(path):
    """The file back in mm and rad."""
    lines = Path(path).read_text().splitlines()
    names, units = tuple(lines[0].split("\t")[1:]), lines[1].split("\t")[1:]
    data = np.loadtxt(lines[2:], delimiter="\t", ndmin=2)
    scale = np.array([1 / DEG if u == "deg" else 1.0 for u in units])
    return trajgen.Trajectory(t=data[:, 0], values=data[:, 1:] * scale, names=names,
                              units=tuple("rad" if u == "deg" else u for u in units))


FORMATS["tsv"] = FormatSpec("tsv", ".tsv", "__main__:write_tsv", "__main__:read_tsv",
                            summary="tab-separated, mm and deg")
try:
    r = trajgen.convert("G21 G0 X0 Y0 C0\nG1 X10 C30 F600\nM2", period=0.002)
    with tempfile.TemporaryDirectory() as folder:
        out = r.write(Path(folder) / "part.tsv")          # the format follows the suffix
        back = trajgen.read(out)
        err = np.abs(back.values - r.trajectory.values).max(axis=0)
        print(f"tsv: {out.name}, {len(back)} samples, largest round-trip error per axis "
              + ", ".join(f"{n} {e:.1e}" for n, e in zip(back.names, err)))
        assert back.units == r.trajectory.units and np.all(err < 1e-9)
finally:
    del FORMATS["tsv"]
