"""Progress reports of a long conversion: a callback protocol and a rich bar for terminals.

A stage of the pipeline reports with ``progress(stage, done, total)``: ``stage`` a short name
(``"retime"``, ``"compensate"``, ``"twin"``, ``"write"``), ``done`` out of ``total`` units of
that stage (windows, samples, or 0 of 1 at the start and 1 of 1 at the end of a stage that
cannot count). The callback must be cheap; a stage calls it at most once per unit of work, never
per servo sample.

:func:`conversion_progress` gives the command line's callback: a rich bar on stderr that
appears only on a terminal and only when the conversion has run for more than
``DELAY_S`` seconds (short conversions print nothing extra), and disappears when it ends.
"""

from __future__ import annotations

import os
import sys
import threading
from contextlib import contextmanager
from typing import Protocol

__all__ = ["ProgressCallback", "null_progress", "conversion_progress", "DELAY_S"]

#: s: a conversion shorter than this shows no bar
DELAY_S = float(os.environ.get("TRAJGEN_PROGRESS_DELAY", "2.0"))


class ProgressCallback(Protocol):
    """``progress(stage, done, total)``: ``done`` of ``total`` units of ``stage`` finished."""

    def __call__(self, stage: str, done: int, total: int) -> None: ...


def null_progress(stage: str, done: int, total: int) -> None:
    """The callback that reports nothing (the default of every stage)."""


class _Bar:
    """A rich bar started by a timer after ``delay`` s; updates before that are remembered."""

    def __init__(self, label: str, delay: float, stream):
        from rich.console import Console
        from rich.progress import (BarColumn, Progress, SpinnerColumn, TaskProgressColumn,
                                   TextColumn, TimeElapsedColumn)

        self.label = label
        self._progress = Progress(SpinnerColumn(), TextColumn("{task.description}"),
                                  BarColumn(), TaskProgressColumn(), TimeElapsedColumn(),
                                  console=Console(file=stream), transient=True,
                                  redirect_stdout=False, redirect_stderr=False)
        self._task = self._progress.add_task(label, total=None)
        self._lock = threading.Lock()
        self.calls = 0
        self.shown = False
        self._closed = False
        self._timer = threading.Timer(delay, self._start)
        self._timer.daemon = True
        self._timer.start()

    def _start(self) -> None:
        with self._lock:
            if not self._closed:
                self._progress.start()
                self.shown = True

    def __call__(self, stage: str, done: int, total: int) -> None:
        self.calls += 1
        description = f"{self.label}: {stage}"
        if int(total) <= 1:         # a stage that cannot count: a pulsing bar while it runs
            self._progress.update(self._task, description=description,
                                  total=None if done < 1 else 1, completed=min(done, 1))
            return
        total = int(total)
        self._progress.update(self._task, description=description,
                              completed=min(int(done), total), total=total)

    def close(self) -> None:
        self._timer.cancel()
        with self._lock:
            self._closed = True
            if self.shown:
                self._progress.stop()


@contextmanager
def conversion_progress(label: str, *, enabled: bool = True, stream=None,
                        delay: float | None = None):
    """A progress callback for one conversion: a rich bar on ``stream`` (default stderr) when
    it is a terminal and ``enabled``, shown from ``delay`` s on; otherwise :func:`null_progress`.

    Parameters
    ----------
    label : str
        What is converted (the program's name), shown before the stage.
    enabled : bool
        False (``-q``) reports nothing.
    stream : file, optional
        Where the bar goes (default ``sys.stderr``); only a tty gets one.
    delay : float, optional
        s before the bar appears (default ``DELAY_S``, or the environment's
        ``TRAJGEN_PROGRESS_DELAY``).
    """
    stream = sys.stderr if stream is None else stream
    isatty = getattr(stream, "isatty", None)
    if not enabled or not (isatty and isatty()):
        yield null_progress
        return
    bar = _Bar(label, DELAY_S if delay is None else delay, stream)
    try:
        yield bar
    finally:
        bar.close()
