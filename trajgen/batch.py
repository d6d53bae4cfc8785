"""batch(): convert a library of programs, in parallel, resumably, one failure at a time.

Inputs are files, folders (searched recursively for ``EXTENSIONS``) or text files listing paths
(one per line, ``#`` comments, relative to the list), or fsspec URLs of files and folders
(``s3://bucket/cam/``, ``memory://cam/``). Each input becomes one task: convert it with the same
machine and options, write its command file under ``outdir`` (a folder or a URL; the input's
path below its folder or list, mirrored; a file given alone lands at the top), atomically.
Tasks run in this process (``workers=1``), a local process pool (``executor="process"``) or on
a ``dask.distributed`` cluster (``executor="dask"``); the files are byte for byte the same
whatever runs them.

A task carries what it needs, so that workers on other hosts need none of this host's files:
the program's bytes (or, for a URL the workers can open themselves, the URL: they check its
sha256), the machine file and the URDF it names by content with their sha256 (sent once to each
dask worker), the options. Workers that share this filesystem (the pool, a LocalCluster started
here) read and write paths directly. Otherwise a URL target is written by the workers
themselves (chunked, see :func:`trajgen.io.atomic_write`), and a local folder (or
``memory://``, which only this process sees) gets the file sent back: up to ``RETURN_LIMIT``
in the record, larger ones streamed from the worker's temporary file in ``CHUNK`` pieces, so
neither the scheduler nor this process ever holds a whole large command file. At most two
tasks per worker thread are in flight, so a library's programs are not all in memory either.

``outdir/manifest.jsonl`` gets one line per finished task as it finishes (appended and flushed
for a folder; rewritten atomically every 5 s on a store that cannot append), so an interrupted
batch keeps what it did; at the end it is rewritten in input order, one line per input. A line
holds the input path and sha256, the machine sha256, the options and their hash, ``status`` ok
or error, the one-line ``error`` (a limit the output would exceed is a ``LimitError`` line
unless ``allow_limit_exceed``), ``limits_exceeded`` (the warnings of an output written with
``allow_limit_exceed``, one per exceeded limit), the cycle time, the peak axis velocity, acceleration and
jerk, the output path and sha256 and the seconds taken. ``resume`` skips an input whose last
line is ok with the same input, machine and options hashes and whose output still has the
recorded sha256 (hashes, never modification times, so it works on any store).
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path as FsPath

from .retime import DEFAULT_METHOD

__all__ = ["batch", "BatchSummary", "collect_inputs", "EXTENSIONS", "MANIFEST"]

EXTENSIONS = (".nc", ".ngc", ".gcode", ".tap", ".cnc", ".g", ".mpf", ".iso")
LIST_SUFFIXES = (".txt", ".lst", ".list")
MANIFEST = "manifest.jsonl"
#: convert's defaults, written out (a manifest records them and the options hash covers them,
#: so that the API and the CLI hash the same job alike and a resume knows what was meant)
DEFAULT_OPTIONS = {"retime": DEFAULT_METHOD, "compensate": "auto", "allow_limit_exceed": False,
                   "period": 1e-3, "format": "csv"}


@dataclass
class BatchSummary:
    """What a batch did: ``records`` in input order (the manifest's lines)."""

    records: list = field(default_factory=list)
    skipped: int = 0
    stopped: bool = False          # fail_fast stopped it, or it was interrupted
    seconds: float = 0.0

    @property
    def ok(self) -> int:
        return sum(r["status"] == "ok" for r in self.records)

    @property
    def failed(self) -> list:
        return [r for r in self.records if r["status"] != "ok"]


def _where(path):
    """``(local Path, None, None)`` or ``(None, fsspec filesystem, key)`` of a path or URL."""
    from .io import filesystem, local_path

    local = local_path(path)
    return (local, None, None) if local is not None else (None, *filesystem(path))


def _sha256_file(path) -> str:
    """sha256 of a local file or of an fsspec URL, read in 1 MB blocks."""
    local, fs, key = _where(path)
    h = hashlib.sha256()
    with (open(local, "rb") if local else fs.open(key, "rb")) as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _read_bytes(path) -> bytes:
    local, fs, key = _where(path)
    return local.read_bytes() if local else fs.cat_file(key)


def _client_only(url) -> bool:
    """A store only this process sees (``memory://``): workers elsewhere get the bytes."""
    return str(url).startswith("memory://")


def _collect_url(item: str, ext) -> list:
    from .errors import InputFileError
    from .io import filesystem

    fs, root = filesystem(item)
    protocol = item.split("://", 1)[0]
    if fs.isdir(root):
        found = sorted(k for k in fs.find(root) if FsPath(k).suffix.lower() in ext)
        base = root.rstrip("/")
        return [(f"{protocol}://{k.lstrip('/')}" if protocol != "memory" else
                 f"memory://{k.lstrip('/')}", FsPath(k[len(base):].lstrip("/"))) for k in found]
    if fs.isfile(root):
        return [(item, FsPath(root.rsplit("/", 1)[-1]))]
    raise InputFileError(item, "no such file or folder")


def collect_inputs(inputs, extensions=EXTENSIONS) -> list[tuple[object, FsPath]]:
    """``(input, relative output stem)`` pairs, sorted within each folder; an input is a local
    Path or an fsspec URL (a str). Raises :class:`InputFileError` for a path that does not
    exist or two inputs with one output."""
    from .errors import InputFileError
    from .io import is_url, local_path

    ext = tuple(e.lower() for e in extensions)
    out: list[tuple[object, FsPath]] = []
    for item in inputs:
        if is_url(item) and local_path(item) is None:
            out += _collect_url(str(item), ext)
            continue
        path = local_path(item) if is_url(item) else FsPath(item)
        if path.is_dir():
            found = sorted(p for p in path.rglob("*") if p.is_file() and p.suffix.lower() in ext)
            out += [(p, p.relative_to(path)) for p in found]
        elif path.is_file() and path.suffix.lower() in LIST_SUFFIXES:
            base = path.parent
            listed = []
            for k, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
                line = line.split("#", 1)[0].strip()
                if not line:
                    continue
                p = FsPath(line) if FsPath(line).is_absolute() else base / line
                if not p.is_file():
                    raise InputFileError(f"{path}:{k}", f"no such file: {line}")
                listed.append(p)
            # mirrored below the list's folder, or below the listed files' common folder
            # when they are elsewhere
            resolved = [p.resolve() for p in listed]
            root = base.resolve()
            if not all(r.is_relative_to(root) for r in resolved) and resolved:
                root = FsPath(os.path.commonpath([r.parent for r in resolved]))
            out += [(p, r.relative_to(root)) for p, r in zip(listed, resolved)]
        elif path.is_file():
            out.append((path, FsPath(path.name)))
        else:
            raise InputFileError(str(path), "no such file or folder")
    seen: dict = {}
    for src, rel in out:
        key = rel.with_suffix("").as_posix().lower()
        if key in seen and seen[key] != src:
            raise InputFileError(str(src), f"would write the same output as {seen[key]}")
        seen[key] = src
    return out


def _options_hash(options: dict) -> str:
    return hashlib.sha256(json.dumps(options, sort_keys=True, default=str).encode()
                          ).hexdigest()[:16]


def machine_spec(machine):
    """What a worker needs to build the machine without the client's files: None (the
    default), a Machine as given, or ``{"name", "sha256", "files": {name: (sha256, bytes)}}``
    holding the machine file and the files it names beside it (a URDF)."""
    import tomllib

    from .machine import Machine

    if machine is None or isinstance(machine, Machine):
        return machine
    path = FsPath(machine)
    data = path.read_bytes()
    files = {path.name: data}
    try:
        kin = tomllib.loads(data.decode("utf-8")).get("kinematics", {})
    except (UnicodeDecodeError, tomllib.TOMLDecodeError):
        kin = {}           # load_machine (on the client, first) reports it
    name = kin.get("file") if isinstance(kin, dict) else None
    if isinstance(name, str) and not FsPath(name).is_absolute() and (path.parent / name).is_file():
        files[name] = (path.parent / name).read_bytes()
    return {"name": path.name, "sha256": hashlib.sha256(data).hexdigest(),
            "files": {k: (hashlib.sha256(v).hexdigest(), v) for k, v in files.items()}}


_MACHINES: dict = {}


def _machine(spec, sha256: str):
    """The machine of a :func:`machine_spec` (or a path), built once per worker process; a
    spec's files are written to a folder of the worker's own."""
    import tempfile

    from .errors import InputFileError
    from .pipeline import resolve_machine

    if sha256 not in _MACHINES:
        if isinstance(spec, dict):
            folder = FsPath(tempfile.mkdtemp(prefix="trajgen-machine-"))
            for name, (digest, data) in spec["files"].items():
                if hashlib.sha256(data).hexdigest() != digest:
                    raise InputFileError(name, "machine file damaged in transit (sha256)")
                (folder / name).parent.mkdir(parents=True, exist_ok=True)
                (folder / name).write_bytes(data)
            spec = folder / spec["name"]
        _MACHINES[sha256] = resolve_machine(spec)
    return _MACHINES[sha256]


def _error_record(task: dict, error: str = "") -> dict:
    """A task's manifest line before (or without) a result."""
    record = {k: task[k] for k in ("input", "input_sha256", "machine_sha256", "options",
                                   "options_hash")}
    record.update(status="error", error=error, limits_exceeded=[], duration_s=None, peaks=None,
                  output=None, output_sha256=None, seconds=None)
    return record


def _program(task: dict):
    """The program's bytes: carried by the task, or read from its URL (checked)."""
    from .errors import InputFileError

    data = task.get("program")
    if data is None:
        data = _read_bytes(task.get("program_url") or task["input"])
        if hashlib.sha256(data).hexdigest() != task["input_sha256"]:
            raise InputFileError(task["input"], "changed since the batch listed it (sha256)")
    return data


#: outputs up to this size travel back in the record; larger ones stay in a file of the
#: worker's own that the caller streams in ``CHUNK`` pieces, then removes
RETURN_LIMIT = 32 << 20
CHUNK = 8 << 20


def _keep(result, name: str, fmt: str, record: dict) -> str:
    """Write the output into a folder of this process's own; put it in ``record`` (``_data``
    bytes, or ``_spool`` path and ``_size`` when large); return its sha256."""
    import shutil
    import tempfile

    folder = tempfile.mkdtemp(prefix="trajgen-out-")
    try:
        written = result.write(FsPath(folder) / FsPath(name).name, fmt)
        digest = _sha256_file(written)
        size = os.path.getsize(written)
        if size <= RETURN_LIMIT:
            record["_data"] = written.read_bytes()
        else:
            record["_spool"], record["_size"] = str(written), size
            folder = None
        return digest
    finally:
        if folder is not None:
            shutil.rmtree(folder, ignore_errors=True)


def read_chunk(path: str, offset: int, size: int = CHUNK) -> bytes:
    """``size`` bytes of a worker's kept output from ``offset``."""
    with open(path, "rb") as fh:
        fh.seek(offset)
        return fh.read(size)


def drop(path: str) -> None:
    """Remove a worker's kept output (and its folder)."""
    import shutil

    shutil.rmtree(os.path.dirname(path), ignore_errors=True)


_FROM_TASK = object()


def run_task(task: dict, machine=_FROM_TASK) -> dict:
    """Convert one input and write its output; never raises for the input's own errors
    (the record says ``status: error`` and the one-line message).

    ``task`` carries the program (``program`` bytes, or ``program_url`` / ``input`` to read),
    the machine (``machine``, a :func:`machine_spec`, unless given as ``machine``), the
    options and where the output goes: ``outdir`` (a local folder or a URL this process
    writes to) or, when it is None, nowhere: the record then carries the file as
    ``_data`` (bytes) for the caller to write.
    """
    from . import io as tio
    from .errors import USER_ERRORS
    from .gcode import parse
    from .pipeline import convert

    t0 = time.perf_counter()
    record = _error_record(task)
    try:
        mach = _machine(task["machine"] if machine is _FROM_TASK else machine,
                        task["machine_sha256"])
        options = dict(task["options"])
        fmt = options.pop("format", "csv")
        program = parse(_program(task), name=task["input"])
        result = convert(program, mach, **options)
        name = FsPath(task["output"]).with_suffix(tio.extension(fmt)).as_posix()
        if task.get("outdir") is not None:
            written = result.write(tio.url_join(task["outdir"], name), fmt)
            output, digest = str(written), _sha256_file(written)
        else:
            output, digest = name, _keep(result, name, fmt, record)
        record.update(status="ok", duration_s=result.summary["duration_s"],
                      peaks={name: {k: a[k] for k in ("v_peak", "a_peak", "j_peak")}
                             for name, a in result.summary["axes"].items()},
                      output=output, output_sha256=digest,
                      limits_exceeded=[w.splitlines()[0] for w in result.warnings
                                       if w.startswith("limit exceeded")])
    except USER_ERRORS as exc:
        record["error"] = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    except Exception as exc:  # noqa: BLE001 - one bad input must not stop the batch
        record["error"] = f"internal error: {type(exc).__name__}: {exc}".splitlines()[0]
    record["seconds"] = round(time.perf_counter() - t0, 3)
    return record


def _read_text(path) -> str | None:
    return _read_bytes(path).decode("utf-8") if _exists(path) else None


def _exists(path) -> bool:
    local, fs, key = _where(path)
    return local.is_file() if local else fs.isfile(key)


def _read_manifest(path) -> dict:
    """The last line per input of a manifest (a torn last line is ignored)."""
    out = {}
    for line in (_read_text(path) or "").splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(rec, dict) and "input" in rec:
            out[rec["input"]] = rec
    return out


def _done(rec: dict | None, task: dict) -> bool:
    if not rec or rec.get("status") != "ok":
        return False
    if any(rec.get(k) != task[k] for k in ("input_sha256", "machine_sha256", "options_hash")):
        return False
    out = rec.get("output")
    return bool(out) and _exists(out) and _sha256_file(out) == rec.get("output_sha256")


class _Log:
    """The running manifest: one line per finished task, appended and flushed for a local
    folder; a store without append (S3, ...) gets the whole file rewritten atomically at
    most every ``every`` seconds and when the batch ends or is interrupted."""

    def __init__(self, path, resume: bool, every: float = 5.0):
        from .io import local_path

        self.path, self.every, self.last = path, every, time.monotonic()
        local = local_path(path)
        self.fh = open(local, "a" if resume else "w", encoding="utf-8") if local else None
        self.lines = (_read_text(path) or "").splitlines() if resume and not local else []

    def add(self, rec: dict) -> None:
        line = json.dumps(rec, sort_keys=True)
        if self.fh is not None:
            self.fh.write(line + "\n")
            self.fh.flush()
            return
        self.lines.append(line)
        if time.monotonic() - self.last >= self.every:
            self.flush()

    def flush(self) -> None:
        from .io import atomic_write

        if self.fh is None:
            with atomic_write(self.path) as fh:
                fh.write("".join(line + "\n" for line in self.lines))
            self.last = time.monotonic()

    def close(self) -> None:
        if self.fh is not None:
            self.fh.close()
        else:
            self.flush()


class _Placement:
    """Where the workers run and what they can see: ``shared`` when they see this process's
    files (a local pool, a LocalCluster started here), ``inprocess`` when they run in it."""

    def __init__(self, executor: str, scheduler, workers, out, spec, machine):
        from .io import is_url

        self.inprocess = (executor == "process" and (workers or os.cpu_count() or 1) <= 1) \
            or (executor == "dask" and scheduler == "inprocess")
        self.shared = executor == "process" or not scheduler or scheduler == "inprocess"
        self.machine = str(machine) if self.shared and isinstance(machine, (str, os.PathLike)) \
            else spec
        if is_url(out):     # workers write to the store themselves, if they can see it
            self.outdir = None if _client_only(out) and not self.inprocess else str(out)
        else:               # None: they send the file back
            self.outdir = str(out) if self.shared else None

    def payload(self, task: dict, with_machine: bool = True) -> dict:
        """The task as sent: the program as bytes where the workers cannot open it."""
        from .io import is_url, local_path

        src = task["input"]
        local = not is_url(src) or local_path(src) is not None
        sendable = self.inprocess or (self.shared if local else not _client_only(src))
        out = {**task, "outdir": self.outdir}
        if sendable:
            out["program_url"] = src
        else:
            out["program"] = _read_bytes(src)
        if with_machine:
            out["machine"] = self.machine
        return out


def _deliver(rec: dict, out, read=None, remove=None) -> dict:
    """Write the file a worker sent back (``_data``, or ``_spool`` streamed in chunks with
    ``read(path, offset)``) to ``out``; the record then names it."""
    from . import io as tio

    data, spool, size = rec.pop("_data", None), rec.pop("_spool", None), rec.pop("_size", 0)
    rec.pop("_worker", None)
    if data is None and spool is None:
        return rec
    target = tio.url_join(out, rec["output"])
    read = read or read_chunk
    try:
        with tio.atomic_write(target, binary=True) as fh:
            if data is not None:
                fh.write(data)
            else:
                for offset in range(0, size, CHUNK):
                    fh.write(read(spool, offset))
        rec["output"] = str(target)
    except Exception as exc:  # noqa: BLE001 - recorded as that input's error
        rec.update(status="error", output=None, output_sha256=None,
                   error=f"{target}: cannot write: {exc}".splitlines()[0])
    finally:
        if spool is not None:
            (remove or drop)(spool)
    return rec


def batch(inputs, machine=None, outdir="out", *, workers: int | None = None,
          executor: str = "process", scheduler: str | None = None, resume: bool = False,
          fail_fast: bool = False, extensions=EXTENSIONS, on_record=None, **options
          ) -> BatchSummary:
    """Convert every input; see the module docstring.

    Parameters
    ----------
    inputs : paths of files, folders or list files, or fsspec URLs of files or folders
        (``s3://bucket/cam/``, ``memory://cam/``).
    machine : path, optional
        The machine file (default: the embedded Sato XYC machine). Workers that do not share
        this filesystem get its bytes (and its URDF's), checked by sha256.
    outdir : path or fsspec URL
        Workers write a URL target themselves (``memory://``: only in this process; others
        send the file back); a local folder is written by this process when the workers do
        not share its filesystem (a ``scheduler`` address).
    workers : int, optional
        Processes (default: the number of cores); 1 runs in this process.
    executor : "process" or "dask".
    scheduler : str, optional
        A ``dask.distributed`` scheduler address (dask; default: a LocalCluster of
        ``workers`` processes; ``"inprocess"``: a LocalCluster of threads in this process).
        The workers of an address are assumed to share no files with this process.
    resume, fail_fast : bool
    on_record : callable(record, done, total), optional
        Called in this process as each task finishes (progress).
    **options
        ``convert`` options and ``format``; unset ones are convert's defaults
        (:data:`DEFAULT_OPTIONS`): ``retime=trajgen.retime.DEFAULT_METHOD`` (jerk-limited),
        ``compensate="auto"`` (the default strategy with the machine's servo models, none
        without), ``allow_limit_exceed=False``: an output that would exceed an axis's
        velocity, acceleration, jerk or stroke is that input's ``LimitError`` line in the
        manifest (the other inputs go on); with ``allow_limit_exceed=True`` it is written,
        the exceeded limits in its header and the record's ``limits_exceeded``.

    Returns
    -------
    BatchSummary

    Notes
    -----
    Worker processes are started with ``spawn`` (no fork of a process that may hold solver
    threads), which imports the calling script again: call ``batch`` from under
    ``if __name__ == "__main__":`` in a script.
    """
    from .io import is_url, local_path, url_join
    from .pipeline import resolve_machine

    if executor not in ("process", "dask"):
        raise ValueError(f"unknown executor {executor!r} (known: process, dask)")
    t0 = time.perf_counter()
    local = local_path(outdir)
    if local is not None:
        local.mkdir(parents=True, exist_ok=True)
    # a URL (file:// too) is written by the workers themselves; a plain path by whoever sees it
    out = str(outdir).rstrip("/") if is_url(outdir) else local
    mach = resolve_machine(machine)
    spec = machine_spec(machine)
    place = _Placement(executor, scheduler, workers, out, spec, machine)
    pairs = collect_inputs(inputs, extensions)
    # the defaults written out, so that the API and the CLI hash the same job alike
    options = {**DEFAULT_OPTIONS, **options}
    ohash = _options_hash(options)
    tasks = [{"input": str(src), "input_sha256": _sha256_file(src),
              "machine_sha256": mach.sha256, "options": dict(options), "options_hash": ohash,
              "output": rel.as_posix()} for src, rel in pairs]
    manifest = url_join(out, MANIFEST)
    previous = _read_manifest(manifest) if resume else {}
    records: dict = {}
    todo = []
    for task in tasks:
        rec = previous.get(task["input"])
        if resume and _done(rec, task):
            records[task["input"]] = rec
        else:
            todo.append(task)
    summary = BatchSummary(skipped=len(tasks) - len(todo))
    done = summary.skipped
    log = _Log(manifest, resume)

    def finished(rec, read=None, remove=None):
        nonlocal done
        done += 1
        rec = _deliver(rec, out, read, remove)
        records[rec["input"]] = rec
        log.add(rec)
        if on_record is not None:
            on_record(rec, done, len(tasks))
        return fail_fast and rec["status"] != "ok"

    try:
        if executor == "dask":
            summary.stopped = _run_dask(todo, workers, scheduler, finished, place)
        elif place.inprocess or len(todo) <= 1:
            for task in todo:
                if finished(run_task(place.payload(task))):
                    summary.stopped = True
                    break
        else:
            summary.stopped = _run_pool(todo, workers or os.cpu_count() or 1, finished, place)
    except KeyboardInterrupt:
        summary.stopped = True
        raise
    finally:
        log.close()
        summary.records = [records[t["input"]] for t in tasks if t["input"] in records]
        summary.seconds = time.perf_counter() - t0
    if not summary.stopped:
        _rewrite(manifest, summary.records)
    return summary


def _rewrite(manifest, records: list) -> None:
    from .io import atomic_write

    with atomic_write(manifest) as fh:
        for rec in records:
            fh.write(json.dumps(rec, sort_keys=True) + "\n")


def _quiet_worker() -> None:
    """Pool workers leave Ctrl-C to the parent (which stops them): no tracebacks."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _stop(pool) -> None:
    """Stop a pool now: its running tasks die (their writes are atomic)."""
    for proc in list(getattr(pool, "_processes", {}).values()):
        proc.terminate()
    pool.shutdown(wait=False, cancel_futures=True)


def _run_pool(tasks, workers: int, finished, place) -> bool:
    """A process pool; True when ``finished`` asked to stop. A worker that dies fails only
    the tasks it had (recorded as errors), then the pool is rebuilt for the rest."""
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    pending = list(tasks)
    while pending:
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                   initializer=_quiet_worker)
        futures = {pool.submit(run_task, place.payload(t)): t for t in pending}
        pending = []
        broken = False
        try:
            waiting = set(futures)
            while waiting:
                ready, waiting = wait(waiting, return_when=FIRST_COMPLETED)
                for fut in ready:
                    task = futures[fut]
                    try:
                        rec = fut.result()
                    except BrokenProcessPool:
                        broken = True
                        pending.append(task)
                        continue
                    if finished(rec):
                        _stop(pool)
                        return True
        except BaseException:
            _stop(pool)
            raise
        if broken:
            # a worker killed while it held the call queue's lock leaves the others blocked
            # on it: joining them would wait forever (seen: a batch hung after a SIGKILL)
            _stop(pool)
        else:
            pool.shutdown(wait=True)
        if broken and pending:
            # the task that killed its worker is not known: run each left alone once more,
            # recording a second death as that task's error
            for task in pending:
                rec = _isolated(place.payload(task))
                if finished(rec):
                    return True
            pending = []
    return False


def _isolated(task: dict) -> dict:
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool

    with ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn"),
                             initializer=_quiet_worker) as pool:
        try:
            return pool.submit(run_task, task).result()
        except BrokenProcessPool:
            return _error_record(task, "internal error: the worker process died")


def _dask_task(task: dict, machine) -> dict:
    """run_task on a dask worker; a kept output names the worker that holds it."""
    rec = run_task(task, machine)
    if "_spool" in rec:
        from dask.distributed import get_worker

        rec["_worker"] = get_worker().address
    return rec


#: dask configuration of the LocalCluster batch starts; set the same on the workers of a
#: cluster of your own (``DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False`` and
#: ``MALLOC_TRIM_THRESHOLD_=1073741824`` in the workers' environment, which the nanny keeps).
#: Measured on the bench's programs (one worker, the same tasks): the nanny's default
#: ``MALLOC_TRIM_THRESHOLD_=65536`` makes glibc hand every freed numpy buffer over 64 KiB back
#: to the kernel and fault it in again, 0.55 s per conversion against 0.31 s in a pool worker;
#: without it, 0.22 s. The workers' statistical profiler (a thread sampling the task's stack
#: every 10 ms under the GIL) costs another 15-35 % of CPU per conversion.
WORKER_CONFIG = {"distributed.worker.profile.enabled": False,
                 "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}


def _run_dask(tasks, workers, scheduler, finished, place) -> bool:
    """Tasks on a dask cluster, at most two per worker thread in flight (the programs a
    task carries are read as it is submitted); a task whose worker died more often than
    the scheduler's ``allowed-failures`` is recorded as that input's error."""
    try:
        from dask.distributed import Client, LocalCluster, as_completed
        from distributed.scheduler import KilledWorker
    except ImportError:
        from .errors import InputFileError

        raise InputFileError("--executor dask", "needs dask.distributed: pip install "
                             "'trajgen[dask]'") from None
    cluster = None
    if scheduler == "inprocess":        # threads in this process (tests, small batches)
        cluster = LocalCluster(n_workers=1, threads_per_worker=workers or 1, processes=False,
                               dashboard_address=None)
        client = Client(cluster)
    elif scheduler:
        client = Client(scheduler)
    else:
        import dask

        with dask.config.set(WORKER_CONFIG):
            cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1,
                                   threads_per_worker=1, processes=True,
                                   dashboard_address=None)
        client = Client(cluster)
    futures = {}
    try:
        client.wait_for_workers(1, timeout=120)
        machine = place.machine
        if isinstance(machine, dict):       # sent once to every worker, not with each task
            machine = client.scatter(machine, broadcast=True, hash=False)
        slots = 2 * max(sum(client.nthreads().values()), 1) + 1
        queue = iter(tasks)
        ready = as_completed()

        def submit() -> None:
            task = next(queue, None)
            if task is not None:
                fut = client.submit(_dask_task, place.payload(task, with_machine=False),
                                    machine, pure=False)
                futures[fut] = task
                ready.add(fut)

        for _ in range(slots):
            submit()
        for fut in ready:
            task = futures.pop(fut)
            try:
                rec = fut.result()
            except KilledWorker:
                rec = _error_record(task, "internal error: the task's worker process died "
                                          "(more often than the scheduler allows)")
            except Exception as exc:  # noqa: BLE001 - that input's error
                rec = _error_record(task, f"internal error: {type(exc).__name__}: "
                                          f"{exc}".splitlines()[0])
            where = rec.get("_worker")

            def read(path, offset, where=where):
                return client.submit(read_chunk, path, offset, workers=[where],
                                     allow_other_workers=False, pure=False).result()

            def remove(path, where=where):
                client.submit(drop, path, workers=[where], allow_other_workers=False,
                              pure=False).result()

            if finished(rec, read if where else None, remove if where else None):
                client.cancel(list(futures))
                return True
            submit()
        return False
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
