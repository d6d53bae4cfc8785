"""The typed ``[kinematics]`` table: the field types every model's config shares, its base
class, and :func:`parse`, the one translation of a pydantic error into
:class:`~kinematics.errors.KinematicsConfigError` with the true field path.

Each kinematics class carries its own config model (``XYC.Config``, ``TRT.Config``, ...; see
:mod:`kinematics.config` for the discriminated union of all of them). Values are in the file's
units, mm and deg; the class's ``from_model`` converts angles to rad. Paths name nested tables
with dots and list items with brackets: ``limbs[2].base``, ``workspace.x``, ``pivot[1]``.
"""

from __future__ import annotations

import typing
from typing import Annotated, Any

import numpy as np
from pydantic import (AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field,
                      ValidationError)
from pydantic_core import PydanticCustomError

from .errors import KinematicsConfigError

__all__ = ["KinematicsTable", "Number", "Positive", "Sign", "Vec2", "Vec3", "Range", "vector",
           "parse"]


def _finite_float(value):
    # strict: a bool or a string is no number (as the hand-written checks had it)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not np.isfinite(value):
        raise PydanticCustomError("finite", "must be a finite number")
    return float(value)


#: a finite number (an int is taken as a float; a bool or a string is refused)
Number = Annotated[float, BeforeValidator(_finite_float)]


def _positive(value: float) -> float:
    if not value > 0:
        raise PydanticCustomError("positive", "must be > 0")
    return value


Positive = Annotated[Number, AfterValidator(_positive)]


def _sign(value: float) -> int:
    if value not in (1, -1):
        raise PydanticCustomError("sign", "must be 1 or -1")
    return int(value)


#: a rotation direction, +1 or -1 (``1.0`` is taken as ``1``)
Sign = Annotated[Number, AfterValidator(_sign)]


def vector(size: int) -> Any:
    """A list of ``size`` finite numbers (a tuple of floats in the model)."""
    def length(value):
        if not isinstance(value, (list, tuple)) or len(value) != size:
            raise PydanticCustomError("vector", "must be a list of {size} numbers",
                                      {"size": size})
        return value
    return Annotated[tuple[(Number,) * size], BeforeValidator(length)]


Vec2 = vector(2)
Vec3 = vector(3)


def _ordered(value):
    if not value[0] < value[1]:
        raise PydanticCustomError("range", "must be [min, max] with min < max")
    return value


#: ``[min, max]`` with min < max
Range = Annotated[Vec2, AfterValidator(_ordered)]


class KinematicsTable(BaseModel):
    """Base of every ``[kinematics]`` config: frozen, unknown keys refused; ``program`` (program
    word -> pose coordinate) is checked against the built model by
    :meth:`kinematics.base.Kinematics.check_program_mapping`."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    program: dict[str, str] = Field(default_factory=dict, description=(
        "program word (X Y Z A B C) -> pose coordinate, for the words that differ from the "
        "model's default"))


class SubTable(BaseModel):
    """Base of a table inside ``[kinematics]`` (a limb, the workspace)."""

    model_config = ConfigDict(extra="forbid", frozen=True)


# ------------------------------------------------------------------ errors
def parse(model: type[BaseModel], table, what: str) -> BaseModel:
    """``table`` validated as ``model``; :class:`KinematicsConfigError` with the field's path
    (an unknown key first, then the first error in the table's order). ``what`` names the
    table in messages (``"trt-ac kinematics"``)."""
    if not isinstance(table, dict):
        raise KinematicsConfigError("", "must be a table")
    try:
        return model.model_validate(table)
    except ValidationError as exc:
        raise config_error(exc, model, what) from None


def config_error(exc: ValidationError, model: type[BaseModel], what: str) -> KinematicsConfigError:
    """The one-line :class:`KinematicsConfigError` of a ``[kinematics]`` validation error."""
    errors = exc.errors()
    # an unknown key first: a misspelt key explains the missing one it also causes
    err = next((e for e in errors if e["type"] == "extra_forbidden"), errors[0])
    path, owner, name = _path(model, err["loc"])
    kind, ctx = err["type"], err.get("ctx") or {}
    if kind == "extra_forbidden":
        where = what if owner is model else f"kinematics.{path.rsplit('.', 1)[0]}"
        known = ", ".join(sorted(owner.model_fields)) if owner else ""
        return KinematicsConfigError(path, f"unknown field for {where} (known: {known})")
    if kind == "missing":
        info = owner.model_fields.get(name) if owner is not None else None
        hint = f" ({info.description})" if info is not None and info.description else ""
        return KinematicsConfigError(path, f"missing{hint}")
    if kind == "literal_error":
        return KinematicsConfigError(path, f"must be {_choices(ctx.get('expected', ''))}")
    if kind == "union_tag_invalid":     # a limb's kind (a callable discriminator: no name)
        tag = ctx.get("discriminator", "").strip("'")
        tag = tag if tag.isidentifier() else "kind"
        return KinematicsConfigError(f"{path}.{tag}",
                                     f"must be {_choices(ctx.get('expected_tags', ''))}")
    message = _MESSAGES.get(kind)
    if message is None and kind == "too_short" and ctx.get("min_length") == 1:
        message = "must not be empty"
    return KinematicsConfigError(path, message or
                                 err.get("msg", "invalid").removeprefix("Value error, "))


_MESSAGES = {"bool_type": "must be true or false", "bool_parsing": "must be true or false",
             "string_type": "must be a string", "dict_type": "must be a table",
             "model_type": "must be a table", "model_attributes_type": "must be a table",
             "union_tag_not_found": "must be a table", "list_type": "must be a list",
             "tuple_type": "must be a list"}


def _choices(expected: str) -> str:
    """pydantic's ``"'a', 'b' or 'c'"`` as ``one of "a", "b", "c"`` (``"a" or "b"`` for two)."""
    values = [v.strip().strip("'") for v in expected.replace(" or ", ", ").split(",")]
    quoted = [f'"{v}"' for v in values if v]
    return " or ".join(quoted) if len(quoted) == 2 else "one of " + ", ".join(quoted)


def _tag(model) -> object:
    field = model.model_fields.get("kind")
    return None if field is None else field.default


def _path(model, loc) -> tuple[str, type[BaseModel] | None, str]:
    """``(path, the model whose key the path ends at, that key)`` of a pydantic ``loc``; the
    tag of a discriminated union (a limb's ``"ring"``) is left out of the path."""
    text, here, owner, name = "", model, model, ""
    for item in loc:
        if isinstance(item, int):
            text += f"[{item}]"
            continue
        candidates = here if isinstance(here, tuple) else (() if here is None else (here,))
        holder = next((c for c in candidates if item in c.model_fields), None)
        if holder is None:
            tagged = [c for c in candidates if _tag(c) == item]
            if tagged:
                here = tagged[0]
                continue
            holder = candidates[0] if len(candidates) == 1 else None   # an unknown key's table
        owner, name = holder, str(item)
        text += f".{item}" if text else str(item)
        here = _models_in(holder.model_fields[item].annotation) \
            if holder is not None and item in holder.model_fields else None
    return text, owner, name


def _models_in(annotation):
    """The config model(s) an annotation holds (inside lists, unions, Annotated)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    found = []
    for arg in typing.get_args(annotation):
        inner = _models_in(arg)
        if isinstance(inner, tuple):
            found.extend(inner)
        elif inner is not None:
            found.append(inner)
    if not found:
        return None
    return found[0] if len(found) == 1 else tuple(found)
