"""The error types a user of trajgen can meet, each printable as one line.

Every error that bad input can cause is one of these; the CLI prints ``str(error)`` and exits 2.
Anything else is an internal error (exit 1).
"""

from __future__ import annotations

from compensation.errors import LogError as CompensationLogError
from kinematics.errors import KinematicsError

__all__ = [
    "TrajgenError",
    "GCodeError",
    "MachineConfigError",
    "LimitError",
    "KinematicsError",
    "InputFileError",
    "ProgramTooLongError",
    "RetimeError",
    "SimulationError",
    "CompensationError",
    "LogError",
    "USER_ERRORS",
]


class TrajgenError(Exception):
    """Base class of trajgen's own user errors."""


class GCodeError(TrajgenError, ValueError):
    """A program that cannot be read, located by file, line and column (both 1-based).

    ``str(err)`` is ``file:line:col: message``.
    """

    def __init__(self, line: int, col: int, msg: str, file: str | None = None):
        self.line = int(line)
        self.col = int(col)
        self.msg = msg
        self.file = file
        super().__init__(self._text())

    def _text(self) -> str:
        return f"{self.file or '<program>'}:{self.line}:{self.col}: {self.msg}"

    def with_file(self, file: str) -> "GCodeError":
        """The same error, naming ``file``."""
        return GCodeError(self.line, self.col, self.msg, file)

    def __str__(self) -> str:
        return self._text()


class MachineConfigError(TrajgenError, ValueError):
    """A machine file that does not validate: ``file: field.path: message``."""

    def __init__(self, path: str, field: str, msg: str):
        self.path = str(path)
        self.field = field
        self.msg = msg
        super().__init__(f"{self.path}: {field}: {msg}" if field else f"{self.path}: {msg}")


class LimitError(TrajgenError, ValueError):
    """An axis limit that a command exceeds or that forbids the programmed path.

    Parameters
    ----------
    axis : str
        Machine axis name (``"C"``, ``"L3"``).
    sample : int or None
        Index of the servo sample (or path sample) where the limit is exceeded; None for a
        path refused before it is sampled (the hint names the line).
    quantity : str
        ``"position"``, ``"velocity"``, ``"acceleration"`` or ``"jerk"``.
    value, limit : float
        The value reached and the limit, in the axis units (mm or deg, per s^k).
    """

    def __init__(self, axis: str, sample: int, quantity: str, value: float, limit: float,
                 unit: str = "", hint: str = ""):
        self.axis = axis
        self.sample = None if sample is None else int(sample)
        self.quantity = quantity
        self.value = float(value)
        self.limit = float(limit)
        u = f" {unit}" if unit else ""
        where = "" if sample is None else f"sample {self.sample}: "
        msg = (f"axis {axis}: {where}{quantity} {self.value:.6g}{u} "
               f"exceeds the limit {self.limit:.6g}{u}")
        if hint:
            msg += f" ({hint})"
        super().__init__(msg)


class InputFileError(TrajgenError, OSError):
    """A file that cannot be read or written: ``file: message``."""

    def __init__(self, path: str, msg: str):
        self.path = str(path)
        self.msg = msg
        super().__init__(f"{self.path}: {msg}")

    def __str__(self) -> str:
        return f"{self.path}: {self.msg}"


class ProgramTooLongError(TrajgenError, ValueError):
    """A command file that would be longer than the ``max_samples`` the caller allows."""

    def __init__(self, source: str, samples: int, duration: float, period: float, limit: int,
                 at_least: bool = False):
        self.samples = samples
        super().__init__(
            f"{source}: the command would have {'at least ' if at_least else ''}{samples:,} "
            f"samples ({duration / 3600:.3g} h at "
            f"{period * 1e3:g} ms), more than max_samples {limit:,} (raise it with "
            "--max-samples, or use a longer --period)")


class RetimeError(TrajgenError, RuntimeError):
    """A span that a retiming solver could not time (``line N: solver: message``)."""


class SimulationError(TrajgenError, ValueError):
    """A command file and a reference program (or machine) that do not belong together."""


class CompensationError(TrajgenError, ValueError):
    """A pre-warp strategy that cannot run with these options or this machine."""


class LogError(TrajgenError, CompensationLogError):
    """A run log that cannot be read or does not hold what an identification needs:
    ``file: message`` (:func:`trajgen.io.read_log`, :func:`trajgen.identify`).

    A subclass of ``compensation.identify.LogError`` (the old name), which the estimators of
    :mod:`compensation.identify` raise.
    """


#: what bad input can raise: trajgen's errors and those of the packages below it
USER_ERRORS = (TrajgenError, KinematicsError, CompensationLogError)
