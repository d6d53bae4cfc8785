"""The options of a conversion as one frozen, validated object, and its header form.

:class:`ConvertOptions` holds every option :func:`trajgen.convert` takes (unknown keys are
refused, values checked on construction); the retime and compensation options are validated by
the options model of the method's and the strategy's registry spec
(:data:`trajgen.retime.METHODS`, :data:`compensation.strategies.STRATEGIES`).
:meth:`ConvertOptions.to_metadata` gives the command-file header lines that record them and
:meth:`ConvertOptions.from_metadata` reads them back: a command file's header alone rebuilds
its run (``simulate`` does).

Example
-------
>>> from trajgen.options import ConvertOptions
>>> o = ConvertOptions(retime="toppra", blend_tol=0.05)
>>> ConvertOptions.from_metadata(o.to_metadata()) == o
True
"""

from __future__ import annotations

import json
import math
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, \
    model_validator

from .errors import TrajgenError
from .retime import DEFAULT_METHOD, METHODS, method_spec
from .resolve import format_limits, parse_limits

__all__ = ["ConvertOptions", "OptionsError", "AUTO", "MAX_SAMPLES", "options_from_kwargs"]

#: ``compensate`` that picks the default strategy when the machine has servo models
AUTO = "auto"
#: refuse to make command files longer than this by default (about 28 h at 1 kHz)
MAX_SAMPLES = 100_000_000
_PROGRAM_BLEND = "program (G64 P)"


class OptionsError(TrajgenError, ValueError):
    """An option that does not validate: ``option: message``."""


def _strategies():
    from compensation.strategies import STRATEGIES

    return STRATEGIES


class ConvertOptions(BaseModel):
    """Every option of a conversion (see :func:`trajgen.convert` for their meaning).

    Units: ``period`` s, ``chord_tol`` and ``blend_tol`` mm, ``blend_tol_rot`` rad, limits in
    the machine file's units (``{"C.j_max": 3600.0}``), ``smooth`` widths s.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    period: float = Field(1e-3, gt=0, allow_inf_nan=False)
    retime: str = DEFAULT_METHOD
    retime_options: dict[str, Any] = {}
    compensate: str = AUTO
    compensate_options: dict[str, Any] = {}
    chord_tol: float = Field(0.5e-3, gt=0, allow_inf_nan=False)
    limits: dict[str, float] = {}
    timing_limits: dict[str, float] = {}
    blend_tol: float | None = Field(None, ge=0, allow_inf_nan=False)
    blend_tol_rot: float | None = Field(None, ge=0, allow_inf_nan=False)
    max_samples: int = Field(MAX_SAMPLES, ge=1)
    smooth: bool | tuple[float, ...] | None = None
    time_scale: float = Field(1.0, ge=1.0, allow_inf_nan=False)
    allow_limit_exceed: bool = False
    allow_limit_scale: bool = False

    @field_validator("retime")
    @classmethod
    def _known_method(cls, value):
        method_spec(value)
        return value

    @field_validator("compensate")
    @classmethod
    def _known_strategy(cls, value):
        if value != AUTO and value not in _strategies():
            raise ValueError(f"unknown compensation {value!r} (known: {AUTO}, "
                             f"{', '.join(_strategies())})")
        return value

    @field_validator("smooth")
    @classmethod
    def _widths(cls, value):
        if isinstance(value, tuple) and not all(math.isfinite(w) and w >= 0 for w in value):
            raise ValueError("smoothing widths must be finite and >= 0 s")
        return value

    @model_validator(mode="after")
    def _method_options(self):
        # the method's and the strategy's own models validate their options (and fill in
        # their defaults, so that the header records every value used)
        models = [("retime_options", METHODS[self.retime].options)]
        if self.compensate != AUTO:
            models.append(("compensate_options", _strategies()[self.compensate].options))
        for name, model in models:
            try:
                value = model.model_validate(getattr(self, name)).model_dump()
            except ValidationError as exc:
                raise ValueError(f"{name}.{_message(exc)}") from None
            object.__setattr__(self, name, value)
        return self

    # -- the header form ------------------------------------------------------------------

    def to_metadata(self) -> dict:
        """Header entries recording every option (``compensate`` as resolved by the run)."""
        return {
            "period_s": float(self.period),
            "retime": self.retime,
            "blend_tol_mm": _PROGRAM_BLEND if self.blend_tol is None else float(self.blend_tol),
            "compensate": self.compensate,
            "blend_tol_rot_deg": "default" if self.blend_tol_rot is None
            else math.degrees(self.blend_tol_rot),
            "chord_tol_mm": float(self.chord_tol),
            "retime_options": json.dumps(self.retime_options, sort_keys=True),
            "compensate_options": json.dumps(self.compensate_options, sort_keys=True),
            "limit_overrides": format_limits(self.limits),
            "timing_limits": format_limits(self.timing_limits),
            "time_scale": float(self.time_scale),
            "smooth": _smooth_text(self.smooth),
            "max_samples": int(self.max_samples),
            "allow_limit_exceed": bool(self.allow_limit_exceed),
        }

    @classmethod
    def from_metadata(cls, meta: dict, **overrides) -> "ConvertOptions":
        """The options recorded in a command file's header (values as text or typed);
        ``overrides`` replace some. Keys the header lacks (older files) keep their default
        but ``retime`` and ``compensate``, which default to ``feed`` and ``none`` there."""
        meta = {k: v for k, v in (meta or {}).items()}
        out: dict[str, Any] = {"retime": str(meta.get("retime", "feed")),
                               "compensate": str(meta.get("compensate", "none"))}
        if out["compensate"] == "learned":
            out["compensate"] = "none"
        if "period_s" in meta:
            out["period"] = float(meta["period_s"])
        blend = meta.get("blend_tol_mm")
        if blend not in (None, "", _PROGRAM_BLEND):
            out["blend_tol"] = float(blend)
        rot = meta.get("blend_tol_rot_deg")
        if rot not in (None, "", "default"):
            out["blend_tol_rot"] = math.radians(float(rot))
        if meta.get("chord_tol_mm") not in (None, ""):
            out["chord_tol"] = float(meta["chord_tol_mm"])
        for key in ("retime_options", "compensate_options"):
            value = meta.get(key)
            if value not in (None, ""):
                out[key] = json.loads(value) if isinstance(value, str) else dict(value)
        for key, name in (("limit_overrides", "limits"), ("timing_limits", "timing_limits")):
            if meta.get(key):
                out[name] = parse_limits(meta[key])
        if meta.get("time_scale") not in (None, ""):
            out["time_scale"] = float(meta["time_scale"])
        smooth = meta.get("smooth")
        if smooth not in (None, ""):
            out["smooth"] = _parse_smooth(smooth)
        if meta.get("max_samples") not in (None, ""):
            out["max_samples"] = int(meta["max_samples"])
        if meta.get("allow_limit_exceed") not in (None, ""):
            out["allow_limit_exceed"] = str(meta["allow_limit_exceed"]).lower() == "true"
        for key in ("retime", "compensate"):
            if key in overrides and f"{key}_options" not in overrides:
                out.pop(f"{key}_options", None)     # the recorded ones were another's
        out.update(overrides)
        return build(**out)

def _smooth_text(smooth) -> str:
    if smooth is None:
        return "auto"
    if isinstance(smooth, bool):
        return str(smooth).lower()
    return ",".join(repr(float(w)) for w in smooth) or "0"


def _parse_smooth(text):
    if isinstance(text, (list, tuple)):
        return tuple(float(w) for w in text)
    text = str(text).strip().lower()
    if text in ("auto", "none"):
        return None
    if text in ("true", "false"):
        return text == "true"
    return tuple(float(w) for w in text.split(",") if w.strip() and float(w) > 0)


def _message(exc: ValidationError) -> str:
    """``where: message`` of a pydantic error's first entry."""
    err = exc.errors()[0]
    where = ".".join(str(x) for x in err["loc"])
    msg = err.get("msg", "invalid").removeprefix("Value error, ")
    if err.get("type") == "extra_forbidden":
        msg = "unknown option"
    return f"{where}: {msg}" if where else msg


def build(**kwargs) -> ConvertOptions:
    """ConvertOptions from keyword arguments, errors as one :class:`OptionsError` line."""
    if isinstance(kwargs.get("smooth"), list):
        kwargs["smooth"] = tuple(kwargs["smooth"])
    try:
        return ConvertOptions(**kwargs)
    except ValidationError as exc:
        raise OptionsError(_message(exc)) from None


def options_from_kwargs(options: ConvertOptions | None = None, **kwargs) -> ConvertOptions:
    """``options`` with ``kwargs`` replaced (or ConvertOptions from ``kwargs`` alone).

    ``**retime_options`` of the old API (``grid_dt=...``) are accepted as keywords too: any
    key that is not a ConvertOptions field but is one of the method's options goes there."""
    base = options.model_dump() if options is not None else {}
    fields = set(ConvertOptions.model_fields)
    method = kwargs.get("retime", base.get("retime", DEFAULT_METHOD))
    extra = {k: kwargs.pop(k) for k in list(kwargs) if k not in fields}
    if extra:
        spec = METHODS.get(method)
        unknown = [k for k in extra if spec is None or k not in spec.options.model_fields]
        if unknown:
            raise OptionsError(f"{unknown[0]}: unknown option (of convert, and of the "
                               f"{method} method)")
        kwargs["retime_options"] = {**base.get("retime_options", {}),
                                    **kwargs.get("retime_options", {}), **extra}
    if "retime" in kwargs and "retime_options" not in kwargs:
        base.pop("retime_options", None)
    if "compensate" in kwargs and "compensate_options" not in kwargs:
        base.pop("compensate_options", None)
    merged = {**base, **{k: v for k, v in kwargs.items()
                         if v is not None or k in ("blend_tol", "blend_tol_rot", "smooth")}}
    for key in ("compensate_options", "retime_options", "limits", "timing_limits"):
        if merged.get(key) is None:
            merged.pop(key, None)
    return build(**merged)
