"""Files shipped with trajgen (machines, toolpaths): found in the installed package or the tree."""

from __future__ import annotations

from pathlib import Path


def data_path(*parts: str) -> Path:
    """Path of a shipped data file: ``data_path("machines", "sato_xyc.toml")``."""
    try:
        from importlib.resources import files

        candidate = files("trajgen.data")  # a namespace package: may be a MultiplexedPath
        for part in parts:
            candidate = candidate.joinpath(part)
        if candidate.is_file():
            return Path(str(candidate))
    except (ModuleNotFoundError, TypeError, ValueError, OSError):
        pass
    return Path(__file__).resolve().parent.parent.joinpath("data", *parts)
