"""Errors raised by the kinematic models.

`kinematics` imports nothing from the rest of trajgen, so its error types live here and are
re-exported by `trajgen.errors`: :class:`KinematicsError` for poses and axes a machine cannot
take, :class:`KinematicsConfigError` for a ``[kinematics]`` table that describes no machine.
"""

from __future__ import annotations

__all__ = ["KinematicsError", "KinematicsConfigError"]


class KinematicsError(ValueError):
    """A pose or axis vector the machine cannot take, or a solver that failed.

    Parameters
    ----------
    sample : int or None
        Index of the first offending sample (0-based) in the array that was passed, or None when
        the error does not belong to one sample (a bad geometry, say).
    msg : str
        What went wrong, in the user's terms.
    """

    def __init__(self, sample: int | None, msg: str):
        self.sample = None if sample is None else int(sample)
        self.msg = msg
        where = "" if sample is None else f"sample {int(sample)}: "
        super().__init__(f"{where}{msg}")


class KinematicsConfigError(ValueError):
    """A ``[kinematics]`` table that does not describe a valid machine.

    ``field`` is the path inside the table, list indices in brackets (``"limbs[2].base"``);
    the machine loader prefixes it with ``kinematics.``.
    """

    def __init__(self, field: str, msg: str):
        self.field = field
        self.msg = msg
        super().__init__(f"{field}: {msg}" if field else msg)
