"""Machine models: poses in the workpiece frame <-> machine axes, vectorised over samples.

This package imports nothing from the rest of trajgen. See :mod:`kinematics.base` for the
protocol; ``from_config`` builds a model from its ``[kinematics]`` TOML table, validated by the
typed config model of its class (:mod:`kinematics.fields`, :mod:`kinematics.config`).
"""

from .base import REGISTRY, Kinematics, from_config, model_class
from .errors import KinematicsConfigError, KinematicsError

__all__ = ["Kinematics", "KinematicsConfigError", "KinematicsError", "from_config", "REGISTRY",
           "model_class", "config_schema"]


def config_schema() -> dict:
    """The JSON schema of a ``[kinematics]`` table: the union of every type's config model,
    discriminated by ``type`` (see :mod:`kinematics.config`)."""
    from .config import kinematics_config

    return kinematics_config().model_json_schema()
