"""Stage 2: corner blending, a path operation before the retimer (it changes the geometry).

G64 is the default path mode: a corner the program does not stop at (G61 / G61.1 / G9) is
blended within the program's ``G64 P`` or, without one, the machine file's ``[path] blend_tol``
(mm) and ``blend_tol_rot`` (deg in the file); ``tol`` (``--blend-tol``) overrides both.
"""

from __future__ import annotations

from ..machine import Machine
from ..path import Path
from ..retime import MethodSpec

__all__ = ["blend"]


def blend(path: Path, method: MethodSpec, tol: float | None, tol_rot: float | None,
          machine: Machine | None = None) -> tuple[Path, list[str]]:
    """``(path, warnings)``: the path blended within ``tol`` mm / ``tol_rot`` rad (None: the
    program's G64 P, else ``machine``'s ``[path]`` defaults) for a method that takes a blended
    path; unchanged for one that does not (``feed`` runs every corner as programmed)."""
    if not method.blends:
        return path, []
    from ..retime.blend import blend_path

    return blend_path(path, tol, tol_rot,
                      default_tol=None if machine is None else machine.blend_tol,
                      default_tol_rot=None if machine is None else machine.blend_tol_rot)
