"""5. Adding a retime method: one function plus one registry entry (here at run time; in the
project, a module under trajgen/retime/ and one line in METHODS)."""

import trajgen
from trajgen.retime import METHODS, MethodOptions, MethodSpec, stretched


def retime_half_feed(path, machine, period):
    """The programmed feed at half speed (keeps no limit)."""
    from trajgen.retime.feed import retime_feed

    return stretched(retime_feed(path, machine, period), 2.0)


METHODS["half-feed"] = MethodSpec(
    "half-feed", "__main__:retime_half_feed", MethodOptions, jerk_limited=False, blends=False,
    keeps=lambda machine, options=None: frozenset(), summary="half the programmed feed")
try:
    r = trajgen.convert("G21 G0 X0 Y0 C0\nG1 X10 F600\nM2", retime="half-feed",
                        compensate="none", allow_limit_exceed=True, period=0.01)
    print(f"half-feed: {r.summary['duration_s']:.2f} s (feed: 1 s)")
    assert abs(r.summary["duration_s"] - 2.0) < 0.02
finally:
    del METHODS["half-feed"]
