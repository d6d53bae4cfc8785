"""trajgen: G-code toolpaths into retimed, compensated servo command files.

The public API::

    program = trajgen.parse("part.nc")               # G-code -> Program (numpy arrays)
    machine = trajgen.load_machine("machine.toml")   # kinematics + limits + servo models
    result = trajgen.convert(program, machine)       # jerk-limited, pre-warped, checked
    result.write("out/")                             # CSV with a metadata header

Compensation: ``convert(..., retime="jerk-optimal", compensate="inverse")`` (or ``static``,
``corrected``, ``optimal``); ``simulate`` runs commands through the machine's twin;
``identify`` gets servo parameters from a run log; ``learn`` runs learning control.
"""

from .errors import (GCodeError, InputFileError, KinematicsError, LimitError,
                     MachineConfigError, RetimeError, TrajgenError, USER_ERRORS)
from .gcode import Program, parse
from .io import read, write
from .machine import AxisLimits, Machine, default_machine, load_machine, machine_from_dict
from .path import Path, build_path
from .options import ConvertOptions
from .pipeline import ConvertResult, convert
from .retime import TimeLaw
from .simulate import SimulationResult, simulate
from .tuning import identify, tune
from .learning import learn
from .batch import batch, BatchSummary
from .trajectory import Trajectory

__version__ = "0.1.0"

__all__ = [
    "parse", "Program", "build_path", "Path", "load_machine", "default_machine",
    "machine_from_dict", "Machine", "AxisLimits", "convert", "ConvertResult", "ConvertOptions",
    "TimeLaw", "Trajectory", "read", "write", "simulate", "SimulationResult", "tune",
    "identify", "learn", "batch", "BatchSummary",
    "GCodeError", "MachineConfigError", "KinematicsError", "LimitError", "InputFileError",
    "RetimeError", "TrajgenError", "USER_ERRORS", "__version__",
]
