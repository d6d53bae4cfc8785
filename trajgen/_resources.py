"""Files shipped with trajgen (machines, toolpaths): found in the installed package or the tree."""

from __future__ import annotations

from pathlib import Path


def data_path(*parts: str) -> Path:
    """Path of a shipped data file: ``data_path("machines", "sato_xyc.toml")``."""
    try:
        from importlib.resources import files

        base = Path(str(files("trajgen.data")))
        candidate = base.joinpath(*parts)
        if candidate.exists():
            return candidate
    except (ModuleNotFoundError, TypeError):
        pass
    return Path(__file__).resolve().parent.parent.joinpath("data", *parts)
