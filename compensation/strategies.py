"""The registry of pre-warp strategies: one :class:`StrategySpec` per name.

A spec carries what the pipeline needs to know of a strategy without naming it: where its
function lives (``"module:function"``, called ``function(t, values, context)``), its options
model (pydantic, frozen, unknown keys refused), the inputs it needs beyond the commands and the
servo models (``poses``: the reference poses of every sample; ``polyline``: the reference
path's tool points; ``run_log``: a measured run, optional for ``corrected``), and whether it
band-limits its own correction. :data:`DEFAULT_STRATEGY` is what a plain ``convert`` uses on a
machine with servo models.

Adding a strategy: its function in a module of this package, its options model and one entry
in :data:`STRATEGIES` below.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from .inversion import CUTOFF_HZ

__all__ = ["StrategySpec", "STRATEGIES", "DEFAULT_STRATEGY", "DEFAULT_OPTIONS", "strategy_spec",
           "StrategyOptions", "CorrectedOptions", "InverseOptions", "OptimalOptions"]


class NoOptions(BaseModel):
    """A strategy without options."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class StrategyOptions(NoOptions):
    """What every correcting strategy takes."""

    correction_cutoff_hz: float | None = Field(
        CUTOFF_HZ, ge=0, description="zero-phase low-pass of the correction, Hz (0/None: off)")


class CorrectedOptions(StrategyOptions):
    k_window: int | None = Field(None, ge=1, description="samples of a time-varying factor")


class InverseOptions(StrategyOptions):
    inverse_method: Literal["zpetc", "feedforward"] = "zpetc"
    coulomb_friction: bool = Field(True, description="aim off the Coulomb friction too")


class OptimalOptions(InverseOptions):
    optimal_window: int = Field(150, ge=8, description="samples per QP window")
    optimal_tolerance: float = Field(1e-5, gt=0, description="mm of predicted contour error "
                                                             "below which a window is kept")
    optimal_fraction: float | None = Field(
        None, gt=0, lt=1, description="the window tolerance at most this fraction of the "
                                      "largest contour error the models predict uncompensated")
    optimal_mu: float = Field(1e-2, ge=0, description="weight of the tangential error")
    optimal_passes: int = Field(3, ge=1, description="sweeps over the command")


@dataclass(frozen=True)
class StrategySpec:
    """A pre-warp strategy: see the module docstring."""

    name: str
    target: str | None              # None: the commands unchanged
    options: type
    needs: frozenset = frozenset()  # of "poses", "polyline"
    uses_run_log: bool = False
    band_limits_itself: bool = False
    summary: str = ""
    #: the strategy whose correction sizes the headroom (None: this one): a costly strategy
    #: that starts from a cheaper one and keeps the limits itself is sized by that one and
    #: run once on the law it leaves room on
    headroom_by: str | None = None


STRATEGIES: dict[str, StrategySpec] = {
    "none": StrategySpec("none", None, NoOptions, summary="the commands unchanged"),
    "static": StrategySpec("static", "compensation.prewarp:_static", StrategyOptions,
                           summary="r + the model's steady-state error (Wen)"),
    "corrected": StrategySpec("corrected", "compensation.prewarp:_corrected", CorrectedOptions,
                              uses_run_log=True,
                              summary="r + k e_est, k from a run log or a twin run (Wen)"),
    "inverse": StrategySpec("inverse", "compensation.prewarp:_inverse", InverseOptions,
                            band_limits_itself=True,
                            summary="exact stable inversion of the servo models (ZPETC)"),
    "optimal": StrategySpec("optimal", "compensation.prewarp:_optimal", OptimalOptions,
                            needs=frozenset({"poses", "polyline"}), band_limits_itself=True,
                            headroom_by="inverse",
                            summary="minimum predicted contour error under the limits "
                                    "(CasADi + IPOPT, from inverse)"),
}

#: the strategy of a plain ``convert`` on a machine with servo models, and its options there.
#: Measured with bench/bench_compensation.py (2026-12-15, stop 16, the default law with its
#: jerk headroom): ``inverse`` cuts the contour error of the same law by 95-99 % RMS but only
#: 73-85 % max on three of the five shipped toolpaths
#: (its residual is the friction glitch at a reversal, which a band-limited inverse cannot
#: cancel); ``optimal`` solving only the windows whose predicted error exceeds 1 um reaches
#: 95 % max / 99 % RMS on the X-C circle for a few seconds more than ``inverse``
#: (``--compensate optimal``: every window down to 0.01 um, several times slower). The
#: tolerance falls to 8 % of the uncompensated error where that is below 12.5 um: the RTCP
#: sweep's 3 um were cut by 87 % only with 1 um (every window left as ``inverse`` made it)
DEFAULT_STRATEGY = "optimal"
DEFAULT_OPTIONS = {"optimal_tolerance": 1e-3, "optimal_fraction": 0.08}


def strategy_spec(name: str) -> StrategySpec:
    """The spec of a strategy, or a ValueError naming the known ones."""
    try:
        return STRATEGIES[name]
    except KeyError:
        raise ValueError(f"unknown compensation {name!r} (known: {', '.join(STRATEGIES)})") \
            from None
