"""The whole ``[kinematics]`` table as one typed model: the discriminated union (by ``type``)
of the config models that the kinematics classes carry (``XYC.Config``, ``TRT.Config``, ...),
assembled from :data:`kinematics.base.REGISTRY`, so that adding a type is one module plus one
registry line.

:func:`kinematics.from_config` validates a table with its class's own model, so that the error
path is the table's own, with no union tag in it. The union is for the JSON schema of a machine
file's ``[kinematics]`` (:func:`kinematics.config_schema`, ``KinematicsConfig.model_json_schema()``)
and for validating any table into its typed config without building the machine
(:func:`validate_table`).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Annotated, Union

from pydantic import Field, RootModel

from .base import REGISTRY, model_class, table_type
from .fields import KinematicsTable

__all__ = ["KinematicsConfig", "kinematics_config", "configs", "validate_table"]


def configs() -> dict[str, type[KinematicsTable]]:
    """Kinematics type -> its config model, for the types registered now."""
    return {kind: model_class(kind).Config for kind in REGISTRY}


def kinematics_config() -> type[RootModel]:
    """The union of the config models of the types registered now, discriminated by
    ``type`` (a ``RootModel``: ``.model_validate(table).root``, ``.model_json_schema()``)."""
    return _union(tuple(REGISTRY.items()))


@lru_cache(maxsize=8)
def _union(entries: tuple) -> type[RootModel]:
    members = tuple(dict.fromkeys(model_class(kind).Config for kind, _ in entries))

    class KinematicsConfig(RootModel[Annotated[Union[members], Field(discriminator="type")]]):
        """Any ``[kinematics]`` table, discriminated by ``type`` (file units: mm and deg)."""

    return KinematicsConfig


def validate_table(table: dict) -> KinematicsTable:
    """The typed config of a ``[kinematics]`` table, validated by its type's own model;
    :class:`~kinematics.errors.KinematicsConfigError` naming the field (as
    :func:`kinematics.from_config`)."""
    return model_class(table_type(table)).config(table)


#: the union of the shipped types (:func:`kinematics_config` follows later registrations)
KinematicsConfig = kinematics_config()
