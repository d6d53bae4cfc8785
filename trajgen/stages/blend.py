"""Stage 2: corner blending, a path operation before the retimer (it changes the geometry)."""

from __future__ import annotations

from ..path import Path
from ..retime import MethodSpec

__all__ = ["blend"]


def blend(path: Path, method: MethodSpec, tol: float | None,
          tol_rot: float | None) -> tuple[Path, list[str]]:
    """``(path, warnings)``: the path blended within ``tol`` mm / ``tol_rot`` rad (None: the
    program's G64 P) for a method that takes a blended path; unchanged for one that does not
    (``feed`` runs every corner as programmed)."""
    if not method.blends:
        return path, []
    from ..retime.blend import blend_path

    return blend_path(path, tol, tol_rot)
