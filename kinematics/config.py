"""The whole ``[kinematics]`` table as one typed model: the discriminated union (by ``type``)
of the config models that the kinematics classes carry (``XYC.Config``, ``TRT.Config``, ...),
assembled from :data:`kinematics.base.REGISTRY`, so that adding a type is one module plus one
registry line.

:func:`kinematics.from_config` validates a table with its class's own model (the error path is
then the table's own, with no union tag in it); :class:`KinematicsConfig` is the same union for
the JSON schema of a machine file's ``[kinematics]`` (``KinematicsConfig.model_json_schema()``)
and for validating a table without building the machine (``KinematicsConfig.validate_table``).
"""

from __future__ import annotations

from typing import Annotated, Union

from pydantic import Field, RootModel

from .base import REGISTRY, model_class
from .errors import KinematicsConfigError
from .fields import KinematicsTable

__all__ = ["KinematicsConfig", "CONFIGS"]

#: kinematics type -> its config model
CONFIGS: dict[str, type[KinematicsTable]] = {kind: model_class(kind).Config for kind in REGISTRY}

_MEMBERS = tuple(dict.fromkeys(CONFIGS.values()))   # one entry a model (trt-ac, trt-bc share)


class KinematicsConfig(RootModel[Annotated[Union[_MEMBERS], Field(discriminator="type")]]):
    """Any ``[kinematics]`` table, discriminated by ``type`` (file units: mm and deg)."""

    @classmethod
    def validate_table(cls, table: dict) -> KinematicsTable:
        """The typed config of ``table``, validated by its type's own model (so that the
        error's path is the table's, with no union tag in it); :class:`KinematicsConfigError`
        naming the field."""
        kind = table.get("type") if isinstance(table, dict) else None
        if kind not in CONFIGS:
            known = ", ".join(f'"{k}"' for k in CONFIGS)
            raise KinematicsConfigError("type", f"unknown kinematics {kind!r} (known: {known})")
        return model_class(kind).config(table)
