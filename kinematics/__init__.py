"""Machine models: poses in the workpiece frame <-> machine axes, vectorised over samples.

This package imports nothing from the rest of trajgen. See :mod:`kinematics.base` for the
protocol; ``from_config`` builds a model from its ``[kinematics]`` TOML table.
"""

from .base import REGISTRY, Kinematics, KinematicsConfigError, from_config
from .errors import KinematicsError

__all__ = ["Kinematics", "KinematicsConfigError", "KinematicsError", "from_config", "REGISTRY"]
