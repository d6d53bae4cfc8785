"""The error a run log's content can cause in :mod:`compensation` (which imports nothing of
trajgen's): :class:`trajgen.errors.LogError`, what trajgen's reader raises, is a subclass, and
``trajgen.errors.USER_ERRORS`` names this base so that the CLI prints it as one line."""

from __future__ import annotations

__all__ = ["LogError"]


class LogError(ValueError):
    """A log that does not hold what a test needs (``file: message``)."""
