"""The error collector of the vectorised passes: every check adds its first failing line, and the
earliest error in file order is raised, ties broken by a named priority (the order in which a
reader would notice the problems of one line)."""

from __future__ import annotations

from enum import IntEnum

__all__ = ["Priority", "ErrorCollector"]


class Priority(IntEnum):
    """Which of two errors on the same line is reported (lower first)."""

    VALUE = 0              # a word value that is not a finite number
    REPEATED_WORD = 1      # a letter twice on one line
    CODE = 2               # unknown, refused or malformed G / M code
    MODAL_GROUP = 3        # two codes of one modal group
    LETTER = 4             # unknown word letter
    PASSED_ON = 5          # a code the sequential interpreter handles, left on a line that it
                           # passed on for another word's error (that error is the one to show)
    WORDS = 10             # axis words without a motion mode, dwell words
    WORD_USE = 11          # a word no code on the line uses
    FEED = 12              # missing or zero feed rate
    ARC_FORMAT = 20        # arc words of the wrong plane or format
    ARC_CENTRE_WORDS = 21  # absolute-centre arcs missing an offset
    ARC_GEOMETRY = 22      # radius mismatch, zero radius, unreachable R


class ErrorCollector(list):
    """``(line0, priority, make_error)`` entries; ``first()`` is the one to raise."""

    def first(self):
        """The entry of the earliest line (then lowest priority), or None."""
        return min(self, key=lambda e: (e[0], e[1])) if self else None
