"""Pre-warp strategies: commands shifted and shaped so that the real axes land on the path.

Each strategy has a name in ``STRATEGIES`` and the same signature::

    new_values = strategy(t, values, context)

with ``t`` (n,) in s, ``values`` (n, m) axis commands in mm/rad, and ``context`` the machine
data a strategy needs. ``none`` returns the commands unchanged.
"""

from __future__ import annotations

import numpy as np

__all__ = ["STRATEGIES", "prewarp"]


def _none(t: np.ndarray, values: np.ndarray, context: dict) -> np.ndarray:
    return values


STRATEGIES = {"none": _none}


def prewarp(t: np.ndarray, values: np.ndarray, method: str = "none", context: dict | None = None):
    """Apply the named strategy; see the module docstring."""
    if method not in STRATEGIES:
        raise ValueError(f"unknown compensation {method!r} (known: {', '.join(STRATEGIES)})")
    return STRATEGIES[method](t, values, context or {})
