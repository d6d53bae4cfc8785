"""Errors raised by the kinematic models.

`kinematics` imports nothing from the rest of trajgen, so its one error type lives here and is
re-exported by `trajgen.errors`.
"""

from __future__ import annotations

__all__ = ["KinematicsError"]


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
