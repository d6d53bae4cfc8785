"""Stages 1-3 together: the path and the time law a run is made of, before any pre-warp.

``convert`` starts from it, and ``simulate`` rebuilds it from a command file's header (the
options :meth:`ConvertOptions.from_metadata` reads) to have the reference of every sample.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from ..errors import ProgramTooLongError
from ..gcode import Program
from ..machine import Machine
from ..options import ConvertOptions
from ..path import Path
from ..retime import METHODS, MethodSpec, TimeLaw
from .blend import blend
from .plan import plan
from .timing import servo_widths, smooth, stretch, time_law

__all__ = ["Reference", "reference", "retimed", "check_samples"]


@dataclass(eq=False)
class Reference:
    """The program, its (blended) path and its time law, and what made them."""

    program: Program
    path: Path
    raw: TimeLaw                 # the retimer's law
    method: MethodSpec
    timing: Machine              # the machine with the limits the law was timed on
    solve_s: float
    widths: tuple | bool         # the smoothing widths used (s), False for none
    path_warnings: list = field(default_factory=list)     # the blend's
    law_warnings: list = field(default_factory=list)      # the retimer's

    @property
    def warnings(self) -> list:
        return self.path_warnings + self.law_warnings

    def law_at(self, factor: float) -> TimeLaw:
        """The retimer's law ``factor`` times slower, then averaged over the widths (when
        smoothing)."""
        law = stretch(self.raw, factor)
        if self.widths is False:
            return law
        return smooth(law, self.timing, law.period, self.widths)


def reference(program, machine: Machine, options: ConvertOptions,
              compensating: bool) -> Reference:
    """Plan, blend, retime on the timing limits and (when ``options.smooth`` says so, or by
    default when ``compensating``) smooth; ``machine`` carries the limit overrides already."""
    prog, geometry = plan(program, machine, period=options.period, chord_tol=options.chord_tol,
                          max_samples=options.max_samples)
    method = METHODS[options.retime]
    geometry, warnings = blend(geometry, method, options.blend_tol, options.blend_tol_rot,
                               machine)
    widths = compensating if options.smooth is None else options.smooth
    if widths is True:
        widths = servo_widths(machine, options.period)
    if widths is not False:
        widths = tuple(float(w) for w in widths)
    ref = retimed(Reference(prog, geometry, None, method, machine, 0.0, widths, warnings),
                  machine, options)
    check_samples(prog, ref.law_at(options.time_scale), options.max_samples)
    return ref


def retimed(ref: Reference, machine: Machine, options: ConvertOptions) -> Reference:
    """``ref``'s path (planned and blended once) retimed on ``machine``'s limits with
    ``options.timing_limits`` in place of some (file units); the solve time adds up."""
    timing = machine.with_limits(options.timing_limits) if options.timing_limits else machine
    law, solve_s = time_law(ref.path, timing, options.period, options.retime,
                            options.retime_options, options.max_samples)
    return replace(ref, raw=law, timing=timing, solve_s=ref.solve_s + solve_s,
                   law_warnings=list(law.info.get("warnings", [])))


def check_samples(prog: Program, law: TimeLaw, max_samples: int) -> None:
    if law.n_samples > max_samples:
        raise ProgramTooLongError(prog.source or "<program>", law.n_samples, law.duration,
                                  law.period, max_samples)
