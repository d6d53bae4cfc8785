"""Command files: CSV with a metadata header, NPZ, and G-code (G93 inverse-time blocks).

Every writer writes through :func:`atomic_write`: the file appears at its name complete or
not at all, so an error or a kill midway never leaves a partial file and never replaces a good
file with a bad one. Targets may be local paths or fsspec URLs (``s3://``, ``memory://``). Files are deterministic: the same trajectory gives the same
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

import importlib
import io
import json
import os
import tempfile
import zipfile
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path as FsPath

import numpy as np

from .errors import InputFileError, TrajgenError
from .trajectory import Trajectory

__all__ = ["write", "write_csv", "write_npz", "write_gcode", "read", "read_csv", "read_npz",
           "atomic_write", "remove_stale_parts", "is_url", "url_join", "FORMATS", "FormatSpec",
           "format_spec", "format_for", "extension", "WriteError", "encode_header",
           "decode_header", "decode_units", "header_lines", "write_log", "read_log", "LOG_FORMAT",
           "LOG_KINDS"]

FORMAT_LINE = "trajgen-commands 1"
_DEG = 180.0 / np.pi


class WriteError(TrajgenError, ValueError):
    """A trajectory that cannot be written (NaN values, names the format cannot carry)."""

    def __init__(self, path, msg: str):
        self.path = str(path)
        super().__init__(f"{path}: {msg}")


#: fsspec protocols whose ``open(..., "wb")`` publishes the object only when it is closed
#: (S3 multipart upload: complete-multipart-upload; GCS: the resumable upload's last chunk;
#: Azure: the block-list commit): written once under the final key, aborted on error
WRITE_ONCE = ("s3", "s3a", "gs", "gcs", "az", "abfs", "abfss")
#: a hidden ``.NAME.*.part`` file older than this and not locked by a live writer is stale
STALE_PART_S = 10.0
_CHUNK = 8 << 20


def is_url(path) -> bool:
    """True for an fsspec URL (``memory://``, ``s3://``, ``file://``, ...)."""
    return isinstance(path, str) and "://" in path


def url_join(base, *parts):
    """``base / parts`` for a local path (a Path) or a URL (a str with ``/``)."""
    if not is_url(base):
        return FsPath(base).joinpath(*parts)
    return "/".join([str(base).rstrip("/"), *(str(p).strip("/") for p in parts)])


def filesystem(url):
    """``(fsspec filesystem, path within it)`` of a URL; a local folder for a plain path."""
    try:
        from fsspec.core import url_to_fs
    except ImportError:
        raise InputFileError(str(url), "needs fsspec: pip install fsspec") from None
    try:
        return url_to_fs(str(url))
    except (ImportError, ValueError) as exc:
        raise InputFileError(str(url), f"cannot open: {exc}") from None


def local_path(path):
    """The local path of ``path`` (a plain path or a ``file://`` URL), else None."""
    if not is_url(path):
        return FsPath(path)
    if str(path).startswith(("file://", "local://")):
        return FsPath(filesystem(path)[1])
    return None


@contextmanager
def atomic_write(path, binary: bool = False):
    """Open a file that appears at ``path`` complete, or not at all.

    Local files (a path or ``file://``) on Linux are written to an unnamed temporary file
    (``O_TMPFILE`` in the target folder) that is linked into place once complete: a kill
    (even SIGKILL) during the write leaves nothing in the folder. Where ``O_TMPFILE`` is not
    available a hidden ``.NAME.XXXX.part`` file is used instead and renamed; one left behind by
    a killed writer (not locked by a live writer, older than ``STALE_PART_S``) is removed by
    the next write in that folder. The rename (``os.replace``) is atomic on POSIX and NTFS.

    Other fsspec URLs are spooled to an unnamed local temporary file, then streamed to the
    store in 8 MB chunks (the command file is never held in memory): under the final key for
    ``WRITE_ONCE`` stores (S3, GCS, Azure: the object appears when the upload completes, an
    error aborts it), elsewhere under a hidden temporary key that is then moved onto the
    final one (``memory://``: a copy into the store in one step, then the key removed;
    sftp, hdfs: a rename).
    """
    local = local_path(path)
    if local is None:
        fs, key = filesystem(path)
        with _spooled(binary) as (spool, handle):
            yield handle
            handle.flush()
            _upload(fs, key, spool)
        return
    with _local_atomic(local, binary) as handle:
        yield handle


def _text(spool, binary: bool):
    return spool if binary else io.TextIOWrapper(spool, encoding="utf-8", newline="\n")


@contextmanager
def _spooled(binary: bool):
    with tempfile.TemporaryFile() as spool:
        handle = _text(spool, binary)
        yield spool, handle
        if not binary:
            handle.detach()


def _upload(fs, key: str, spool) -> None:
    """Stream ``spool`` to ``key`` on ``fs`` atomically (see :func:`atomic_write`)."""
    import shutil
    import uuid

    spool.flush()
    spool.seek(0)
    protocol = fs.protocol if isinstance(fs.protocol, str) else fs.protocol[0]
    parent = fs._parent(key)
    try:
        fs.makedirs(parent, exist_ok=True)
        if protocol in WRITE_ONCE:
            out = fs.open(key, "wb")
            try:
                shutil.copyfileobj(spool, out, _CHUNK)
            except BaseException:
                out.discard()         # abort the multipart upload: nothing appears
                out.closed = True
                raise
            out.close()
            return
        tmp = f"{parent}/.{key.rsplit('/', 1)[-1]}.{uuid.uuid4().hex[:12]}.part"
        try:
            with fs.open(tmp, "wb") as out:
                shutil.copyfileobj(spool, out, _CHUNK)
            fs.mv(tmp, key)
        except BaseException:
            try:
                fs.rm(tmp)
            except (OSError, FileNotFoundError):
                pass
            raise
    except OSError as exc:
        raise InputFileError(f"{protocol}://{key}", f"cannot write: {exc}") from None


def _lock(fd: int) -> None:
    """Mark the temporary file as written by a live process (released when it dies)."""
    try:
        import fcntl

        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except (ImportError, OSError):
        pass


def remove_stale_parts(folder) -> list:
    """Remove the hidden ``.NAME.*.part`` files of killed writers from ``folder``; returns
    their names. A file is stale when no live process holds its lock (where ``fcntl``
    exists; elsewhere when it is an hour old) and it is older than ``STALE_PART_S``."""
    import time

    removed = []
    try:
        names = [n for n in os.listdir(folder) if n.startswith(".") and n.endswith(".part")]
    except OSError:
        return removed
    now = time.time()
    for name in names:
        path = os.path.join(folder, name)
        try:
            fd = os.open(path, os.O_RDONLY)
        except OSError:
            continue
        try:
            age = now - os.fstat(fd).st_mtime
            if age < STALE_PART_S:
                continue
            try:
                import fcntl

                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)   # fails while a writer lives
            except ImportError:
                if age < 3600:
                    continue
            except OSError:
                continue
            os.unlink(path)
            removed.append(name)
        except OSError:
            pass
        finally:
            os.close(fd)
    return removed


_SWEPT: dict = {}


def _sweep(folder: FsPath) -> None:
    """remove_stale_parts once a minute per folder (a batch writes thousands of files into
    one folder: not one listing per file)."""
    import time

    key = os.path.abspath(folder)
    if time.monotonic() - _SWEPT.get(key, -1e9) >= 60.0:
        remove_stale_parts(folder)
        _SWEPT[key] = time.monotonic()


def _unnamed(folder: FsPath):
    """A file descriptor of an unnamed file in ``folder`` (``O_TMPFILE``), or None."""
    flag = getattr(os, "O_TMPFILE", None)
    if flag is None or not os.path.isdir("/proc/self/fd"):
        return None
    try:
        return os.open(folder, flag | os.O_WRONLY | getattr(os, "O_CLOEXEC", 0), 0o666)
    except OSError:        # EOPNOTSUPP, EISDIR, EINVAL: a file system without O_TMPFILE
        return None


def _hidden_name(path: FsPath) -> FsPath:
    import uuid

    return path.with_name(f".{path.name}.{uuid.uuid4().hex[:12]}.part")


def _link(fd: int, name) -> None:
    """linkat(/proc/self/fd, "fd", AT_FDCWD, name, AT_SYMLINK_FOLLOW): a name for an unnamed
    file (``os.link`` calls plain ``link()`` unless it is given a directory fd)."""
    procfd = os.open("/proc/self/fd", os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        os.link(str(fd), name, src_dir_fd=procfd, follow_symlinks=True)
    finally:
        os.close(procfd)


def _link_into_place(fd: int, path: FsPath) -> None:
    """Give the unnamed file ``fd`` the name ``path`` (replacing a file there)."""
    try:
        _link(fd, path)               # appears complete, in one step, where nothing was
        return
    except FileExistsError:
        pass
    # a file is there: link under a hidden name (locked, as the fd is) and rename over it
    tmp = _hidden_name(path)
    _link(fd, tmp)
    try:
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


@contextmanager
def _local_atomic(path: FsPath, binary: bool):
    folder = path.parent if str(path.parent) else FsPath(".")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        _sweep(folder)
        fd = _unnamed(folder)
        tmp = None
        if fd is None:
            fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=folder)
    except OSError as exc:
        raise InputFileError(str(path), f"cannot write: {exc.strerror or exc}") from None
    _lock(fd)
    try:
        mode = "wb" if binary else "w"
        kwargs = {} if binary else {"encoding": "utf-8", "newline": "\n"}
        with os.fdopen(fd, mode, closefd=False, **kwargs) as handle:
            yield handle
            handle.flush()
            os.fsync(fd)
        if tmp is None:
            _link_into_place(fd, path)       # created with mode 0o666 & ~umask
        else:
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)
            os.replace(tmp, path)
    except BaseException:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass
        raise
    finally:
        os.close(fd)


def _written(path):
    return path if is_url(path) else FsPath(path)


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


def encode_header(entries: dict) -> list[str]:
    """The ``key: value`` lines (without comment markers) of a file header, in order: floats
    as ``repr``, dicts and lists as compact JSON, anything else as its text on one line.
    :func:`decode_header` reads them back (as text)."""
    return [f"{key}: {_meta_text(value)}" for key, value in entries.items()]


def decode_header(lines, start: int = 0) -> tuple[dict, int]:
    """The ``# key: value`` lines of a header from ``lines[start]`` on: ``(entries as text,
    index of the first line that is not a comment)``. The one reader of command-file and
    run-log headers."""
    meta: dict[str, str] = {}
    k = start
    while k < len(lines) and lines[k].startswith("#"):
        key, _, value = lines[k][1:].partition(":")
        meta[key.strip()] = value.strip()
        k += 1
    return meta, k


def decode_units(text: str) -> dict:
    """``{"t": "s", "X": "mm", "C": "deg"}`` of a ``units: t=s X=mm C=deg`` header value."""
    return dict(item.split("=", 1) for item in text.split() if "=" in item)


def header_lines(traj) -> list[str]:
    """The ``key: value`` lines of a command file's header (without comment markers)."""
    _, units = _file_units(traj)
    entries = {"format": FORMAT_LINE}
    entries.update((k, v) for k, v in traj.metadata.items() if k not in ("format", "units"))
    entries["units"] = "t=s " + " ".join(f"{n}={u}" for n, u in zip(traj.names, units))
    return encode_header(entries)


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
    return _written(path)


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
    return _written(path)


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
    return _written(path)


@dataclass(frozen=True)
class FormatSpec:
    """An output format: what the writer, the suffix inference and the CLI need to know.

    Attributes
    ----------
    name : str
        The ``--format`` / ``format=`` name.
    extension : str
        The extension of the file written into a folder (``".csv"``).
    writer : str
        ``"module:function"``, called ``function(traj, path, **options)`` -> the path written;
        imported when first used (a format's module may import this one).
    reader : str or None
        ``"module:function"``, called ``function(path)`` -> a :class:`Trajectory` in mm and rad
        (None: the format is not read back; :func:`read` takes such a file as CSV).
    suffixes : tuple of str
        Further extensions that name the format (``.nc`` for gcode).
    siblings : tuple of str
        Extensions of the files the writer puts beside the file, same stem (halstreamer's
        ``.hal`` and ``.json``).
    time_column : bool
        False: the file has no time, one row per servo period (the header's ``period_s``).
    options : tuple of str
        The writer's keyword options (``tolerance`` for gcode).
    summary : str
        One line for help texts.
    """

    name: str
    extension: str
    writer: str
    reader: str | None = None
    suffixes: tuple[str, ...] = ()
    siblings: tuple[str, ...] = ()
    time_column: bool = True
    options: tuple[str, ...] = ()
    summary: str = ""

    @property
    def all_suffixes(self) -> tuple[str, ...]:
        """Every extension that names this format, the written one first."""
        return (self.extension, *self.suffixes)

    def write(self, traj, path, **options) -> FsPath:
        """Write ``traj`` to ``path``; returns the path written."""
        return _load(self.writer)(traj, path, **options)

    def read(self, path) -> Trajectory:
        """Read a file of this format back (mm, rad)."""
        if self.reader is None:
            raise InputFileError(str(path), f"the {self.name} format is not read back")
        return _load(self.reader)(path)


def _load(target: str):
    module, func = target.split(":")
    return getattr(importlib.import_module(module), func)


#: the output formats, by name. Adding one: its module (a writer, a reader if it is read
#: back) and one entry here; the CLI's ``--format`` choices and the suffix inference read it.
FORMATS: dict[str, FormatSpec] = {
    "csv": FormatSpec("csv", ".csv", "trajgen.io:write_csv", "trajgen.io:read_csv",
                      summary="metadata header, t and one column per axis"),
    "npz": FormatSpec("npz", ".npz", "trajgen.io:write_npz", "trajgen.io:read_npz",
                      summary="numpy arrays t, values, names, units, metadata"),
    "gcode": FormatSpec("gcode", ".ngc", "trajgen.io:write_gcode", suffixes=(".nc", ".gcode"),
                        options=("tolerance",), summary="G93 inverse-time G1 blocks"),
    "halstreamer": FormatSpec("halstreamer", ".stream", "trajgen.halstreamer:write_halstreamer",
                              "trajgen.halstreamer:read_halstreamer",
                              siblings=(".hal", ".json"), time_column=False,
                              summary="LinuxCNC streamer rows, .hal snippet, .json sidecar"),
}
DEFAULT_FORMAT = "csv"


def format_spec(name: str, path=None) -> FormatSpec:
    """The spec of format ``name``; a :class:`WriteError` (naming ``path``) if unknown."""
    try:
        return FORMATS[name]
    except KeyError:
        raise WriteError(path if path is not None else "<output>",
                         f"unknown format {name!r} (known: {', '.join(FORMATS)})") from None


def format_for(path, default: str | None = DEFAULT_FORMAT) -> str | None:
    """The name of the format that ``path``'s extension names (``default`` if none does)."""
    suffix = FsPath(str(path)).suffix.lower()
    return next((s.name for s in FORMATS.values() if suffix in s.all_suffixes), default)


def write(traj, path, format: str | None = None, **options) -> FsPath:
    """Write ``traj`` to ``path`` in ``format`` (from the extension when None, else csv).

    Parameters
    ----------
    traj : Trajectory or TrajectoryStream
        The commands (mm, rad).
    path : path or str
        The file, or an fsspec URL.
    format : str, optional
        A name in :data:`FORMATS`.
    **options
        The format's writer options (:attr:`FormatSpec.options`).

    Returns
    -------
    Path or str
        The file written.
    """
    return format_spec(format or format_for(path), path).write(traj, path, **options)


def extension(fmt: str) -> str:
    """The extension of a file of format ``fmt`` written into a folder (``".csv"``)."""
    return format_spec(fmt).extension


def read_csv(path) -> Trajectory:
    """Read a command CSV written by :func:`write_csv` (units back to mm and rad)."""
    path = FsPath(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputFileError(str(path), f"cannot read: {exc.strerror or exc}") from None
    lines = text.split("\n")
    meta, k = decode_header(lines)
    if k >= len(lines) or not lines[k].startswith("t,"):
        raise InputFileError(str(path), "not a trajgen command CSV (no 't,...' header row)")
    names = tuple(lines[k].strip().split(",")[1:])
    units = decode_units(meta.get("units", ""))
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
    """Read a command file back (mm, rad): its format from the extension, CSV when the
    extension names no format that is read back."""
    spec = FORMATS.get(format_for(path, None) or "")
    return (spec if spec is not None and spec.reader else FORMATS[DEFAULT_FORMAT]).read(path)


# -- run logs ------------------------------------------------------------------------------
#: the first header line of a run log ``trajgen simulate --log`` writes
LOG_FORMAT = "trajgen-log 1"
#: the per-axis columns of a run log, ``<axis>_<kind>``
LOG_KINDS = ("command", "feedback", "fe_controller", "fe_drive", "velocity")


def write_log(path, run, units, *, machine: str = "", servo_delay_s: dict | None = None):
    """Write a controller's run log as CSV (mm and deg), atomically.

    Layout: ``# format: trajgen-log 1``, ``# machine``, ``# period_s``, ``# units: t=s X=mm
    C=deg (velocity: units/s)``, ``# servo_delay_s: X=0.001 ...``, then a header row ``t`` and
    ``<axis>_<kind>`` for each kind of :data:`LOG_KINDS`, then rows with 9 decimals.

    Parameters
    ----------
    path : path
    run : object
        ``t`` (n,) s, ``names`` and (n, m) arrays ``command``, ``feedback``, ``fe_controller``,
        ``fe_drive``, ``velocity`` in mm and rad (a :class:`compensation.twin` run).
    units : sequence of str
        Each axis's internal unit (``"mm"`` or ``"rad"``).
    machine : str
        The machine's name for the header.
    servo_delay_s : dict, optional
        ``{axis: s}``: each servo model's delay, for the header.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    SimulationError
        A non-finite value (nothing is written).
    """
    from .errors import SimulationError

    names = run.names
    scale = np.array([_DEG if u == "rad" else 1.0 for u in units])
    cols = ["t"] + [f"{name}_{kind}" for name in names for kind in LOG_KINDS]
    blocks = [run.t[:, None]]
    for i in range(len(names)):
        blocks.append(np.column_stack([getattr(run, kind)[:, i] for kind in LOG_KINDS])
                      * scale[i])
    data = np.hstack(blocks)
    if not np.all(np.isfinite(data)):
        raise SimulationError(f"{path}: the twin produced non-finite values")
    units_line = " ".join(["t=s"] + [f"{n}={'deg' if u == 'rad' else 'mm'}"
                                     for n, u in zip(names, units)])
    delays = " ".join(f"{n}={d:g}" for n, d in (servo_delay_s or {}).items())
    header = encode_header({"format": LOG_FORMAT, "machine": machine,
                            "period_s": f"{float(run.t[1] - run.t[0]):.9g}",
                            "units": f"{units_line} (velocity: units/s)",
                            "servo_delay_s": delays})
    path = FsPath(path)
    with atomic_write(path) as fh:
        fh.write("".join(f"# {line}\n" for line in header) + ",".join(cols) + "\n")
        np.savetxt(fh, data, delimiter=",", fmt="%.9f")
    return path


def read_log(path, counts_per_unit: dict | None = None):
    """Read a run log: the CSV :func:`write_log` writes, or any CSV with its columns.

    ``# key: value`` header lines (``units: t=s X=mm C=deg`` converts deg to rad; an axis in
    ``counts`` needs ``counts_per_unit[axis]``), a header row ``t,X_command,...`` (columns of
    other kinds than :data:`LOG_KINDS` are skipped), numbers.

    Parameters
    ----------
    path : path
    counts_per_unit : dict, optional
        ``{axis: counts per mm or per rad}`` for the axes logged in encoder counts.

    Returns
    -------
    compensation.identify.Log
        Internal units (mm, rad, s).

    Raises
    ------
    trajgen.errors.LogError
        ``file: message``: unreadable, no header row, bad or non-finite numbers, counts
        without their scale.
    """
    from compensation.identify import Log

    from .errors import LogError

    path = FsPath(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise LogError(f"{path}: cannot read: {exc.strerror or exc}") from None
    lines = text.splitlines()
    meta, k = decode_header(lines)
    if k >= len(lines) or not lines[k].startswith("t,"):
        raise LogError(f"{path}: no header row starting with 't,'")
    names = lines[k].strip().split(",")
    try:
        data = np.loadtxt(io.StringIO("\n".join(lines[k + 1:])), delimiter=",", ndmin=2)
    except ValueError as exc:
        raise LogError(f"{path}: bad number in the data rows: {exc}") from None
    if data.shape[1] != len(names):
        raise LogError(f"{path}: rows have {data.shape[1]} columns, the header {len(names)}")
    if not np.all(np.isfinite(data)):
        raise LogError(f"{path}: non-finite values in the data rows")
    units = decode_units(meta.get("units", ""))
    columns: dict = {}
    for i, name in enumerate(names[1:], start=1):
        axis, _, kind = name.partition("_")
        if kind not in LOG_KINDS:
            continue
        unit = units.get(axis, "mm")
        scale = 1.0
        if unit == "deg":
            scale = np.pi / 180.0
        elif unit == "counts":
            if not counts_per_unit or axis not in counts_per_unit:
                raise LogError(f"{path}: axis {axis} is in counts: give its counts per unit")
            scale = 1.0 / counts_per_unit[axis]
        columns.setdefault(axis, {})[kind] = data[:, i] * scale
    return Log(t=data[:, 0], columns=columns, units=units, source=str(path))
