"""2. Options as one object: build, convert, write, and rebuild the run from the header."""

import tempfile
from pathlib import Path

import trajgen
from trajgen.options import ConvertOptions

PROGRAM = "G21 G90 G64 P0.02\nG0 X0 Y0 C0\nG1 X6 Y1 C10 F900\nG1 X8 Y4 C-5\nM2"

options = ConvertOptions(retime="toppra", compensate="none", blend_tol=0.05, period=0.005,
                         allow_limit_exceed=True)
with tempfile.TemporaryDirectory() as tmp:
    result = trajgen.convert(PROGRAM, options=options)
    path = result.write(Path(tmp) / "a.csv")
    back = ConvertOptions.from_metadata(trajgen.read(path).metadata)
    again = trajgen.convert(PROGRAM, options=back).write(Path(tmp) / "b.csv")
    # the run's options as it resolved them (smoothing off, the headroom factor 1)
    assert back == result.options and again.read_bytes() == path.read_bytes()
print("the header rebuilt the same file:", back.retime, back.blend_tol)
