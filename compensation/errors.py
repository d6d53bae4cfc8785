"""Errors of :mod:`compensation` (which imports nothing of trajgen's).

:class:`LogError`: what a run log's content can cause; :class:`trajgen.errors.LogError`, what
trajgen's reader raises, is a subclass, and ``trajgen.errors.USER_ERRORS`` names this base so
that the CLI prints it as one line. :func:`table_error`: the one translation of a machine-file
table's pydantic error (``[servo.<axis>]``, ``[twin.<axis>]``, ``[compensation.<axis>]``) into
``(field, message)``, which trajgen's machine loader prefixes with the section and axis.
"""

from __future__ import annotations

__all__ = ["LogError", "table_error"]


class LogError(ValueError):
    """A log that does not hold what a test needs (``file: message``)."""


def table_error(exc, what: str, known, tag: str | None = None) -> tuple[str, str]:
    """``(field, message)`` of a table's pydantic ``ValidationError``: an unknown key first,
    then a missing one, then a bad value; the field path is the table's own (``tag``, the
    discriminated union's member, ``cascade``, is left out). ``what`` names the table's kind
    in messages (``"cascade model"``), ``known`` its keys (its tags for a tag error)."""
    errors = exc.errors()
    err = next((e for kind in ("union_tag_invalid", "union_tag_not_found", "extra_forbidden",
                               "missing") for e in errors if e["type"] == kind), errors[0])
    kind, ctx, value = err["type"], err.get("ctx") or {}, err.get("input")
    loc = [str(x) for x in err["loc"]]
    if tag is not None and loc[:1] == [tag]:
        loc = loc[1:]
    field = ".".join(loc)
    if kind in ("union_tag_invalid", "union_tag_not_found"):
        tag = ctx.get("discriminator", "").strip("'")
        value = value.get(tag) if isinstance(value, dict) else value
        return tag, f"unknown {what} {value!r} (known: {', '.join(known)})"
    if kind == "extra_forbidden":
        return field, f"not a key of the {what} (known: {', '.join(sorted(known))})"
    if kind == "missing":
        return field, f"missing (the {what} needs it)"
    if kind == "greater_than" and ctx.get("gt") == 0:
        return field, f"must be positive, got {value:g}"
    if kind == "greater_than_equal" and ctx.get("ge") == 0:
        return field, f"must not be negative, got {value:g}"
    if kind == "literal_error":
        return field, f"must be one of {ctx.get('expected')}, got {value!r}"
    if kind in ("float_type", "float_parsing", "finite_number", "int_type", "int_parsing"):
        return field, f"must be a finite number, got {value!r}"
    return field, err.get("msg", "invalid").removeprefix("Value error, ")
