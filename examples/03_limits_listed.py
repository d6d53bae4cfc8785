"""3. A method that does not keep a limit: LimitError, or asked for by name, the file with
every exceeded limit listed."""

import trajgen

PROGRAM = "G21 G90\nG0 X0 Y0 C0\nG1 X20 C90 F3000\nG1 X0 C0\nM2"

try:
    trajgen.convert(PROGRAM, retime="feed", compensate="none", period=0.002)
except trajgen.LimitError as exc:
    print("refused:", exc)
result = trajgen.convert(PROGRAM, retime="feed", compensate="none", period=0.002,
                         allow_limit_exceed=True)
for e in result.exceeded:
    print("  exceeded:", e.text())
assert result.exceeded and "limits_exceeded" in result.metadata
