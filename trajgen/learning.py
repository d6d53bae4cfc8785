"""learn(): iterative learning control against the digital twin.

Each run sends the commands through the twin (standing in for the machine: give it another
machine file, with servo parameters off and friction the compensator does not know, to see
what learning buys on a real one), writes the controller's log, and converts the program
again with ``learn_from`` that log: ``u_next = u + Q[G^-1 e]``
(:mod:`compensation.learning`, with the compensator's model ``G``). The first command is a
strategy's (``start``); every command is checked against the axis limits as a convert is.
"""

from __future__ import annotations

import tempfile
from pathlib import Path as FsPath

from .retime import DEFAULT_METHOD

__all__ = ["learn"]


def learn(program, machine=None, *, twin=None, iterations: int = 5,
          retime: str = DEFAULT_METHOD, start: str = "inverse", log_dir=None, callback=None,
          **convert_options):
    """Run learning control ``iterations`` times against the twin.

    Parameters
    ----------
    program : path, str or Program
    machine : Machine or path, optional
        The compensator's machine (its servo models); default: the default machine.
    twin : Machine or path, optional
        The machine the twin simulates (default: ``machine``).
    iterations : int
        Twin runs; the commands returned are learned from the last one.
    retime : str
        The time law (default: :data:`trajgen.retime.DEFAULT_METHOD`, as ``convert`` and
        ``trajgen learn``).
    start : str
        The first run's compensation strategy.
    **convert_options
        Any option of :func:`trajgen.convert` (``timing_limits``, ``blend_tol``, ...).
    log_dir : path, optional
        Where the run logs go (``run<k>.csv``; default: a temporary folder).
    callback : callable (k, metrics), optional
        Called after each run with its metrics (contour error, ...).

    Returns
    -------
    ConvertResult
        The commands for the next run; ``result.summary["learning"]`` lists each run's
        contour error max and RMS (um).
    """
    from .pipeline import convert
    from .resolve import resolve_machine, resolve_program
    from .simulate import simulate

    mach = resolve_machine(machine)
    plant = mach if twin is None else resolve_machine(twin)
    prog = resolve_program(program)
    history = []
    with tempfile.TemporaryDirectory() as scratch:
        folder = FsPath(log_dir) if log_dir is not None else FsPath(scratch)
        folder.mkdir(parents=True, exist_ok=True)
        result = convert(prog, mach, retime=retime, compensate=start,
                         **{"smooth": True, **convert_options})
        for k in range(1, iterations + 1):
            log = folder / f"run{k}.csv"
            sim = simulate(result, plant, prog, log=log, plots=False)
            history.append({"run": k, "contour_error_max_um": sim.metrics["contour_error_max_um"],
                            "contour_error_rms_um": sim.metrics["contour_error_rms_um"]})
            if callback is not None:
                callback(k, sim.metrics)
            # the same time law every run: the options the first run resolved (its smoothing
            # widths and headroom factor)
            result = convert(prog, mach, result.options, learn_from=log)
    result.summary["learning"] = history
    return result
