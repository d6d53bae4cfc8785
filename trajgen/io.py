"""Command files: CSV with a metadata header, NPZ, and G-code (G93 inverse-time blocks).

Every writer writes to a temporary file in the target folder and renames it over the target
when it is complete, so an error or a kill midway never leaves a partial file and never
replaces a good file with a bad one. Files are deterministic: the same trajectory gives the same
bytes (NPZ entries carry a fixed timestamp).

CSV layout::

    # format: trajgen-commands 1
    # trajgen_version: 0.1.0
    # source: sato_xc_circle.nc
    # ... one "# key: value" line per metadata entry
    # units: t=s X=mm Y=mm Z=mm C=deg
    t,X,Y,Z,C
    0.000000000,105.000000000,0.000000000,0.000000000,0.000000000

Rotary columns (internal rad) are written in degrees; every number has 9 decimals, enough for
third differences at a 1 ms period to show the jerk (1e-9 mm / 1e-9 s^3 = 1 mm/s^3).
"""

from __future__ import annotations

import io
import json
import os
import tempfile
import zipfile
from contextlib import contextmanager
from pathlib import Path as FsPath

import numpy as np

from .errors import InputFileError, TrajgenError
from .trajectory import Trajectory

__all__ = ["write", "write_csv", "write_npz", "write_gcode", "read", "read_csv", "read_npz",
           "atomic_write", "FORMATS", "WriteError"]

FORMAT_LINE = "trajgen-commands 1"
FORMATS = ("csv", "npz", "gcode", "halstreamer")
_EXT = {"csv": ".csv", "npz": ".npz", "gcode": ".ngc", "halstreamer": ".stream"}
_DEG = 180.0 / np.pi


class WriteError(TrajgenError, ValueError):
    """A trajectory that cannot be written (NaN values, names the format cannot carry)."""

    def __init__(self, path, msg: str):
        self.path = str(path)
        super().__init__(f"{path}: {msg}")


@contextmanager
def atomic_write(path, binary: bool = False):
    """Open a temporary file beside ``path``; rename it to ``path`` only on success."""
    path = FsPath(path)
    folder = path.parent if str(path.parent) else FsPath(".")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=folder)
    except OSError as exc:
        raise InputFileError(str(path), f"cannot write: {exc.strerror or exc}") from None
    try:
        mode = "wb" if binary else "w"
        kwargs = {} if binary else {"encoding": "utf-8", "newline": "\n"}
        with os.fdopen(fd, mode, **kwargs) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def _file_units(traj) -> tuple[np.ndarray, list[str]]:
    scale = np.array([_DEG if u == "rad" else 1.0 for u in traj.units])
    units = ["deg" if u == "rad" else u for u in traj.units]
    return scale, units


def _check_finite(t: np.ndarray, values: np.ndarray, names, path, offset: int = 0) -> None:
    bad = ~np.isfinite(values)
    if bad.any():
        k, c = np.argwhere(bad)[0]
        raise WriteError(path, f"column {names[c]}: sample {offset + k}: value is not finite; "
                               "nothing written")
    if not np.all(np.isfinite(t)):
        raise WriteError(path, "time column is not finite; nothing written")


def _time_chunks(traj, rows: int = 1 << 20):
    """The time column in pieces (a stream's samples are ``k * period``)."""
    if isinstance(traj, Trajectory):
        yield traj.t
        return
    for start in range(0, len(traj), rows):
        yield np.arange(start, min(start + rows, len(traj))) * traj.period


def _materialised(traj) -> Trajectory:
    return traj if isinstance(traj, Trajectory) else traj.materialise()


def _meta_text(value) -> str:
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (dict, list, tuple)):
        return json.dumps(value, sort_keys=True, separators=(",", ":"))
    return str(value).replace("\n", " ")


def header_lines(traj) -> list[str]:
    """The ``key: value`` lines of a file header (without comment markers)."""
    _, units = _file_units(traj)
    lines = [f"format: {FORMAT_LINE}"]
    for key, value in traj.metadata.items():
        if key in ("format", "units"):
            continue
        lines.append(f"{key}: {_meta_text(value)}")
    lines.append("units: t=s " + " ".join(f"{n}={u}" for n, u in zip(traj.names, units)))
    return lines


def _fixed(values: np.ndarray, decimals: int) -> np.ndarray:
    """Values ready for fixed-point text: no negative zero after rounding."""
    out = np.round(values, decimals)
    out[np.abs(out) < 0.5 * 10.0 ** -decimals] = 0.0
    return out + 0.0


def write_csv(traj, path, *, chunk_rows: int = 20000, _fail_after=None) -> FsPath:
    """Write ``traj`` (a Trajectory or a TrajectoryStream) as CSV; returns the path written."""
    scale, _ = _file_units(traj)
    fmt = ",".join(["%.9f"] * (1 + len(traj.names)))
    with atomic_write(path) as handle:
        for line in header_lines(traj):
            handle.write(f"# {line}\n")
        handle.write("t," + ",".join(traj.names) + "\n")
        done = 0
        for t, values in traj.chunks(chunk_rows):
            _check_finite(t, values, traj.names, path, done)
            block = np.empty((len(t), 1 + len(traj.names)))
            block[:, 0] = t
            block[:, 1:] = values * scale
            block = _fixed(block, 9)
            handle.write("\n".join([fmt % tuple(row) for row in block.tolist()]))
            handle.write("\n")
            done += len(t)
            if _fail_after is not None and done >= _fail_after:
                raise OSError("simulated failure while writing")
    return FsPath(path)


def write_npz(traj, path) -> FsPath:
    """Write ``traj`` as NPZ: ``t``, ``values`` (file units), ``names``, ``units``, ``metadata``.

    ``metadata`` is a JSON string. Arrays are streamed chunk by chunk into the archive, and zip
    entries carry a fixed timestamp so that the bytes depend only on the trajectory.
    """
    scale, units = _file_units(traj)
    n, m = len(traj), len(traj.names)
    small = {
        "names": np.array(traj.names, dtype="U16"),
        "units": np.array(units, dtype="U8"),
        "metadata": np.array(json.dumps({k: _meta_text(v) for k, v in traj.metadata.items()},
                                        sort_keys=False)),
    }

    def entry(zf, name):
        info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
        info.compress_type = zipfile.ZIP_DEFLATED
        info.external_attr = 0o644 << 16
        return zf.open(info, "w", force_zip64=True)

    with atomic_write(path, binary=True) as handle:
        with zipfile.ZipFile(handle, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            with entry(zf, "t") as out:
                np.lib.format.write_array_header_1_0(
                    out, {"descr": "<f8", "fortran_order": False, "shape": (n,)})
                for t in _time_chunks(traj):
                    out.write(np.ascontiguousarray(t, dtype="<f8").tobytes())
            with entry(zf, "values") as out:
                np.lib.format.write_array_header_1_0(
                    out, {"descr": "<f8", "fortran_order": False, "shape": (n, m)})
                done = 0
                for t, values in traj.chunks(100_000):
                    _check_finite(t, values, traj.names, path, done)
                    out.write(np.ascontiguousarray(values * scale, dtype="<f8").tobytes())
                    done += len(t)
            for name, arr in small.items():
                with entry(zf, name) as out:
                    np.lib.format.write_array(out, arr, allow_pickle=False)
    return FsPath(path)


def _merge_blocks(values: np.ndarray, tol: float) -> np.ndarray:
    """Indices of the samples that end G93 blocks, merging samples within ``tol``.

    A block from sample a to b replaces the samples between them by linear motion in time;
    every sample it skips lies within ``tol`` (file units, per axis) of that motion.
    """
    n = values.shape[0]
    if tol <= 0 or n <= 2:
        return np.arange(1, n)
    ends = []
    a = 0
    while a < n - 1:
        def fits(b: int) -> bool:
            if b - a < 2:
                return True
            frac = (np.arange(a + 1, b) - a) / (b - a)
            line = values[a] + frac[:, None] * (values[b] - values[a])
            return bool(np.max(np.abs(values[a + 1:b] - line)) <= tol)
        step = 1
        b = a + 1
        while b + step < n and fits(b + step):   # grow the block geometrically ...
            b += step
            step *= 2
        while step > 1:                          # ... then refine
            step //= 2
            if b + step < n and fits(b + step):
                b += step
        ends.append(b)
        a = b
    return np.asarray(ends)


def write_gcode(traj, path, *, tolerance: float = 0.0) -> FsPath:
    """Write ``traj`` as G-code: ``G93 G1`` blocks in machine-axis words.

    Parameters
    ----------
    tolerance : float
        0 writes one block per servo sample. Otherwise consecutive samples are merged into one
        block as long as every sample it replaces lies within ``tolerance`` (mm or deg, each
        axis) of the block's straight, constant-speed motion.
    """
    traj = _materialised(traj)
    _check_finite(traj.t, traj.values, traj.names, path)
    for name in traj.names:
        if len(name) != 1 or not name.isalpha():
            raise WriteError(path, f"the gcode format needs one-letter axis words; axis {name!r} "
                                   "cannot be written (use csv or npz)")
    scale, _ = _file_units(traj)
    vals = _fixed(traj.values * scale, 6)
    ends = _merge_blocks(vals, tolerance)
    with atomic_write(path) as handle:
        for line in header_lines(traj):
            handle.write(f"({line.replace('(', '[').replace(')', ']')})\n")
        handle.write(f"(blocks: {len(ends)}, merge tolerance {tolerance:g} mm or deg)\n")
        handle.write("G21 G90 G94\n")
        first = " ".join(f"{n}{v:.6f}" for n, v in zip(traj.names, vals[0]))
        handle.write(f"G1 {first} F1000\n" if len(traj) else "")
        handle.write("G93\n")
        starts = np.concatenate(([0], ends[:-1])) if ends.size else ends
        dt = traj.t[ends] - traj.t[starts]
        rows = []
        for e, d in zip(ends.tolist(), dt.tolist()):
            words = " ".join(f"{n}{v:.6f}" for n, v in zip(traj.names, vals[e]))
            rows.append(f"G1 {words} F{60.0 / d:.9g}")
        handle.write("\n".join(rows))
        handle.write("\nG94\nM2\n")
    return FsPath(path)


def write(traj, path, format: str | None = None, **options) -> FsPath:
    """Write ``traj`` to ``path`` in ``format`` (from the extension when None)."""
    fmt = format or {".csv": "csv", ".npz": "npz", ".ngc": "gcode", ".nc": "gcode",
                     ".gcode": "gcode", ".stream": "halstreamer"}.get(FsPath(path).suffix.lower(),
                                                                      "csv")
    if fmt not in FORMATS:
        raise WriteError(path, f"unknown format {fmt!r} (known: {', '.join(FORMATS)})")
    if fmt == "halstreamer":                    # LinuxCNC streamer: trajgen/halstreamer.py
        from .halstreamer import write_halstreamer as writer
    else:
        writer = {"csv": write_csv, "npz": write_npz, "gcode": write_gcode}[fmt]
    return writer(traj, path, **options)


def extension(fmt: str) -> str:
    return _EXT[fmt]


def read_csv(path) -> Trajectory:
    """Read a command CSV written by :func:`write_csv` (units back to mm and rad)."""
    path = FsPath(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputFileError(str(path), f"cannot read: {exc.strerror or exc}") from None
    meta: dict[str, str] = {}
    lines = text.split("\n")
    k = 0
    while k < len(lines) and lines[k].startswith("#"):
        key, _, value = lines[k][1:].strip().partition(":")
        meta[key.strip()] = value.strip()
        k += 1
    if k >= len(lines) or not lines[k].startswith("t,"):
        raise InputFileError(str(path), "not a trajgen command CSV (no 't,...' header row)")
    names = tuple(lines[k].strip().split(",")[1:])
    units = dict(item.split("=", 1) for item in meta.get("units", "").split() if "=" in item)
    body = "\n".join(lines[k + 1:])
    try:
        data = np.loadtxt(io.StringIO(body), delimiter=",", ndmin=2) if body.strip() else \
            np.zeros((0, len(names) + 1))
    except ValueError as exc:
        raise InputFileError(str(path), f"bad number in the data rows: {exc}") from None
    if data.shape[1] != len(names) + 1:
        raise InputFileError(str(path), "rows do not match the header row")
    scale = np.array([1 / _DEG if units.get(n) == "deg" else 1.0 for n in names])
    internal = tuple("rad" if units.get(n) == "deg" else units.get(n, "mm") for n in names)
    meta.pop("units", None)
    fmt = meta.pop("format", "")
    if fmt and fmt != FORMAT_LINE:
        raise InputFileError(str(path), f"unsupported format {fmt!r}")
    return Trajectory(t=data[:, 0].copy(), values=data[:, 1:] * scale, names=names,
                      units=internal, metadata=meta)


def read_npz(path) -> Trajectory:
    """Read an NPZ written by :func:`write_npz`."""
    try:
        with np.load(path, allow_pickle=False) as z:
            names = tuple(str(x) for x in z["names"])
            units = [str(x) for x in z["units"]]
            scale = np.array([1 / _DEG if u == "deg" else 1.0 for u in units])
            meta = json.loads(str(z["metadata"]))
            return Trajectory(t=z["t"].copy(), values=z["values"] * scale, names=names,
                              units=tuple("rad" if u == "deg" else u for u in units),
                              metadata=meta)
    except (OSError, KeyError, ValueError) as exc:
        raise InputFileError(str(path), f"not a trajgen NPZ: {exc}") from None


def read(path) -> Trajectory:
    """Read a CSV, NPZ or halstreamer command file (by extension)."""
    suffix = FsPath(path).suffix.lower()
    if suffix == ".stream":                     # with its sidecar JSON: trajgen/halstreamer.py
        from .halstreamer import read_halstreamer

        return read_halstreamer(path)
    return read_npz(path) if suffix == ".npz" else read_csv(path)
