"""Command files for LinuxCNC's ``streamer`` / ``halstreamer`` pair: play a trajgen command
on a real controller, one servo period per line.

``streamer(9)`` is a realtime HAL component loaded as ``loadrt streamer depth=D cfg=STRING``:
it exports one output pin ``streamer.N.pin.M`` per character of STRING (``f`` a float pin,
``b`` bit, ``s`` s32, ``u`` u32) and a FIFO of D rows in shared memory, and its function
``streamer.N`` (added to a thread) writes one row to the pins each time the thread runs.
``halstreamer(1)`` copies lines from stdin (or a file) into the FIFO; each line must hold one
whitespace-separated value per pin, in cfg order. (LinuxCNC manual pages streamer(9) and
halstreamer(1), linuxcnc-uspace 2.9, https://manpages.ubuntu.com/manpages/questing/man9/
streamer.9.html and .../man1/halstreamer.1.html; shared memory limit ``MAX_SHMEM 128000``
bytes and at most ``MAX_PINS 20`` pins per FIFO in ``src/hal/components/streamer.h``.)

So the format is, for ``NAME.stream``:

- ``NAME.stream``: one line per servo sample, the machine-axis (joint) commands in file units
  (mm, deg) with 9 decimals, separated by one space, no header, no time column: the thread's
  period is the time step;
- ``NAME.hal``: the HAL snippet: ``loadrt streamer`` with ``cfg`` one ``f`` per joint and a
  ``depth`` that fits the shared memory, ``addf streamer.0`` to the servo thread, one ``net``
  per joint from ``streamer.0.pin.N``, and the thread period the file needs;
- ``NAME.json``: what the CSV header holds (source, machine, period, limits, ...), the column
  order and units.

The three files are written atomically (the stream first; the snippet and the sidecar only when
it is complete); a non-finite value writes nothing. :func:`read_halstreamer` (``trajgen.read``
of a ``.stream``) reads a stream and its sidecar back, so ``trajgen simulate`` takes it.
"""

from __future__ import annotations

import json
from pathlib import Path as FsPath

import numpy as np

from .io import _check_finite, _file_units, _fixed, _meta_text, atomic_write

__all__ = ["write_halstreamer", "read_halstreamer", "hal_snippet", "sidecar", "fifo_depth",
           "EXTENSION", "MAX_PINS"]

EXTENSION = ".stream"
#: pins one streamer FIFO can carry (streamer.h)
MAX_PINS = 20
#: bytes of shared memory for all streamer FIFOs (streamer.h MAX_SHMEM = 128000), with room
#: for the FIFO's own bookkeeping
SHMEM_BUDGET = 120_000
#: rows: a FIFO this deep rides out about 1 s of halstreamer's non-realtime latency at 1 kHz
MAX_DEPTH = 1000


def fifo_depth(n_pins: int) -> int:
    """FIFO rows for ``n_pins`` float pins: at most ``MAX_DEPTH``, within the shared memory
    (8 bytes a value, one more word a row for the sample number)."""
    return int(min(MAX_DEPTH, SHMEM_BUDGET // (8 * (n_pins + 1))))


def _names(path: FsPath) -> tuple[FsPath, FsPath]:
    return path.with_suffix(".hal"), path.with_suffix(".json")


def hal_snippet(traj, stream_name: str) -> str:
    """The ``.hal`` text that plays ``traj`` (its names, units, period) from ``stream_name``."""
    n = len(traj.names)
    _, units = _file_units(traj)
    period = float(traj.metadata.get("period_s", 1e-3))
    ns = int(round(period * 1e9))
    lines = [
        f"# trajgen: play {stream_name} on LinuxCNC (streamer(9) + halstreamer(1))",
        f"# source {traj.metadata.get('source', '?')}, machine "
        f"{traj.metadata.get('machine', '?')}, {len(traj)} samples",
        "#",
        f"# The thread that runs streamer.0 must run at the servo period the file was made for:",
        f"# {period * 1e3:g} ms = {ns} ns (the INI's [EMCMOT] SERVO_PERIOD = {ns}). Any other",
        "# period plays the motion faster or slower and breaks every velocity, acceleration and",
        "# jerk limit the file was checked against.",
        "#",
        f"# One float pin per joint (cfg: one 'f' each), a FIFO of {fifo_depth(n)} rows:",
        f"loadrt streamer depth={fifo_depth(n)} cfg={'f' * n}",
        "addf streamer.0 servo-thread",
        "#",
        "# Joint position commands, in the file's units. Connect each signal to the position",
        "# command input of its joint's loop (e.g. pid.N.command, or a stepgen's position-cmd)",
        "# in place of joint.N.motor-pos-cmd, which must then not drive it at the same time:",
    ]
    for i, (name, unit) in enumerate(zip(traj.names, units)):
        lines.append(f"net trajgen-{name}-pos-cmd streamer.0.pin.{i}   # {name} [{unit}]")
    lines += [
        "#",
        "# streamer.0.empty is TRUE when the FIFO ran dry (the file ended, or halstreamer",
        "# fell behind: see streamer.0.underruns); streamer.0.enable (default TRUE) pauses it.",
        "net trajgen-stream-empty streamer.0.empty",
        "#",
        f"# Then, with the machine at the file's first position: halstreamer {stream_name}",
        "",
    ]
    return "\n".join(lines)


def sidecar(traj, stream_name: str) -> dict:
    """The header's information as a dict (the ``.json`` beside the stream)."""
    _, units = _file_units(traj)
    meta = {k: v if isinstance(v, (int, float, str, bool)) or v is None else _meta_text(v)
            for k, v in traj.metadata.items()}
    return {
        "format": "trajgen-halstreamer 1",
        "stream": stream_name,
        "columns": list(traj.names),
        "units": dict(zip(traj.names, units)),
        "samples": len(traj),
        "hal_cfg": "f" * len(traj.names),
        "fifo_depth": fifo_depth(len(traj.names)),
        "metadata": meta,
    }


def write_halstreamer(traj, path, *, chunk_rows: int = 20000) -> FsPath:
    """Write ``traj`` (a Trajectory or a TrajectoryStream) for halstreamer.

    Parameters
    ----------
    traj : Trajectory or TrajectoryStream
        Machine-axis commands (mm and rad inside; written in mm and deg).
    path : path
        The stream file (``NAME.stream``); ``NAME.hal`` and ``NAME.json`` go beside it.

    Returns
    -------
    Path
        The stream file written.

    Raises
    ------
    WriteError
        A value that is not finite (nothing is written), or more joints than a streamer FIFO
        carries.
    """
    from .io import WriteError

    path = FsPath(path)
    n = len(traj.names)
    if n > MAX_PINS:
        raise WriteError(path, f"{n} joints: a streamer FIFO carries at most {MAX_PINS} pins")
    scale, _ = _file_units(traj)
    fmt = " ".join(["%.9f"] * n)
    with atomic_write(path) as handle:
        done = 0
        for t, values in traj.chunks(chunk_rows):
            _check_finite(t, values, traj.names, path, done)
            block = _fixed(np.asarray(values) * scale, 9)
            handle.write("\n".join([fmt % tuple(row) for row in block.tolist()]))
            handle.write("\n")
            done += len(t)
    hal, side = _names(path)
    try:
        with atomic_write(hal) as fh:
            fh.write(hal_snippet(traj, path.name))
        with atomic_write(side) as fh:
            fh.write(json.dumps(sidecar(traj, path.name), indent=2, sort_keys=True) + "\n")
    except BaseException:
        for f in (path, hal, side):
            f.unlink(missing_ok=True)
        raise
    return path


def read_halstreamer(path):
    """Read a stream written by :func:`write_halstreamer` back into a Trajectory (mm and rad),
    with the names, units, period and metadata of its sidecar JSON.

    Raises
    ------
    InputFileError
        The stream or its sidecar is missing or does not match.
    """
    from .errors import InputFileError
    from .trajectory import Trajectory

    path = FsPath(path)
    _, side_path = _names(path)
    try:
        side = json.loads(side_path.read_text(encoding="utf-8"))
        data = np.loadtxt(path, ndmin=2) if path.stat().st_size else np.zeros((0, 0))
    except FileNotFoundError as exc:
        raise InputFileError(str(exc.filename or path), "no such file (a halstreamer stream "
                             "needs its sidecar .json beside it)") from None
    except (OSError, ValueError) as exc:
        raise InputFileError(str(path), f"not a trajgen halstreamer stream: {exc}") from None
    names = tuple(side.get("columns", ()))
    if data.shape != (int(side.get("samples", -1)), len(names)):
        raise InputFileError(str(path), f"{data.shape[0]} rows of {data.shape[1]} values, the "
                             f"sidecar says {side.get('samples')} rows of {len(names)}")
    units = [side["units"][n] for n in names]
    scale = np.array([np.pi / 180.0 if u == "deg" else 1.0 for u in units])
    meta = {k: str(v) for k, v in side.get("metadata", {}).items()}
    meta.pop("units", None)
    meta.pop("format", None)
    period = float(meta.get("period_s", 1e-3))
    return Trajectory(t=np.arange(data.shape[0]) * period, values=data * scale, names=names,
                      units=tuple("rad" if u == "deg" else u for u in units), metadata=meta)
