"""1. Convert with the defaults: jerk-limited, pre-warped with the machine's servo models,
every limit checked. Prints the summary line and what the header records."""

import trajgen

PROGRAM = "G21 G90\nG0 X0 Y0 C0\nG1 X8 Y2 C20 F1200\nG1 X2 Y6 C-10\nM2"

result = trajgen.convert(PROGRAM, period=0.002)
s = result.summary
print(f"{s['samples']} samples, {s['duration_s']:.3f} s ({s['retime']}, {s['compensate']}: "
      f"{s['compensate_reason']}; time scale {s['time_scale']:.3f})")
assert result.exceeded == []
for key in ("retime", "compensate", "time_scale", "smooth", "timing_limits"):
    print(f"  {key}: {result.metadata[key]}")
