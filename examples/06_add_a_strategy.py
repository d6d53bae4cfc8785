"""6. Adding a compensation strategy: a function ``(t, values, context) -> values`` plus one
registry entry with its options model."""

import numpy as np

import trajgen
from compensation.strategies import STRATEGIES, StrategyOptions, StrategySpec


class ShiftOptions(StrategyOptions):
    samples: int = 1


def shift(t, values, context):
    """The command one sample early (a crude delay compensation)."""
    k = context.options.samples
    return np.vstack([values[k:], np.repeat(values[-1:], k, axis=0)])


STRATEGIES["shift"] = StrategySpec("shift", "__main__:shift", ShiftOptions,
                                   summary="the command k samples early")
try:
    r = trajgen.convert("G21 G0 X0 Y0 C0\nG1 X10 F600\nM2", compensate="shift",
                        compensate_options={"samples": 2}, period=0.002)
    print("shift:", r.metadata["compensate"], r.metadata["compensate_options"])
finally:
    del STRATEGIES["shift"]
