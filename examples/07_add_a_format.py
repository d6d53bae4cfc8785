"""7. Adding an output format: a writer (and a reader if the format is read back) plus one
``FormatSpec`` entry in ``trajgen.io.FORMATS``. ``trajgen.io.write``, the suffix inference,
``trajgen.read`` and ``ConvertResult.write`` then know it (the CLI's ``--format`` choices are
the registry's names when ``cli.main`` is imported: put the entry in trajgen/io.py for them)."""

import tempfile
from pathlib import Path

import numpy as np

import trajgen
from trajgen.io import FORMATS, FormatSpec, atomic_write


def write_tsv(traj, path):
    """Tab-separated t and the axes, internal units, 9 decimals; atomic like every writer."""
    with atomic_write(path) as fh:
        fh.write("\t".join(("t", *traj.names)) + "\n")
        for t, row in traj.chunks(20000):
            block = np.column_stack([t, row])
            fh.write("".join("\t".join(f"{v:.9f}" for v in r) + "\n" for r in block.tolist()))
    return Path(path)


def read_tsv(path):
    lines = Path(path).read_text().splitlines()
    names = tuple(lines[0].split("\t")[1:])
    data = np.loadtxt(lines[1:], delimiter="\t", ndmin=2)
    return trajgen.Trajectory(t=data[:, 0], values=data[:, 1:], names=names,
                              units=tuple("rad" if n in "ABC" else "mm" for n in names))


FORMATS["tsv"] = FormatSpec("tsv", ".tsv", "__main__:write_tsv", "__main__:read_tsv",
                            summary="tab-separated, internal units")
try:
    r = trajgen.convert("G21 G0 X0 Y0 C0\nG1 X10 C30 F600\nM2", period=0.002)
    with tempfile.TemporaryDirectory() as folder:
        out = r.write(Path(folder) / "part.tsv")          # the format follows the suffix
        back = trajgen.read(out)
        err = np.max(np.abs(back.values - r.trajectory.values))
        print(f"tsv: {out.name}, {len(back)} samples, largest round-trip error {err:.1e}")
        assert err < 1e-9
finally:
    del FORMATS["tsv"]
