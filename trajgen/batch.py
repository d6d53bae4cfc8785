"""batch(): convert a library of programs, in parallel, resumably, one failure at a time.

Inputs are files, folders (searched recursively for ``EXTENSIONS``) or text files listing paths
(one per line, ``#`` comments, relative to the list). Each input becomes one task: convert it
with the same machine and options, write its command file under ``outdir`` (the input's path
below its folder or list, mirrored; a file given alone lands at the top), atomically. Tasks run
in a local process pool (``executor="process"``, ``workers``) or on a ``dask.distributed``
cluster (``executor="dask"``); each writes its own output, so the files are byte for byte the
same whatever runs them.

``outdir/manifest.jsonl`` gets one line per finished task as it finishes (flushed), so an
interrupted batch keeps what it did; at the end it is rewritten in input order, one line per
input. A line holds the input path and sha256, the machine sha256, the options and their hash,
``status`` ok or error, the one-line ``error``, the cycle time, the peak axis velocity,
acceleration and jerk, the output path and sha256 and the seconds taken. ``resume`` skips an
input whose last line is ok with the same input, machine and options hashes and whose output
still has the recorded sha256.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path as FsPath

__all__ = ["batch", "BatchSummary", "collect_inputs", "EXTENSIONS", "MANIFEST"]

EXTENSIONS = (".nc", ".ngc", ".gcode", ".tap", ".cnc", ".g", ".mpf", ".iso")
LIST_SUFFIXES = (".txt", ".lst", ".list")
MANIFEST = "manifest.jsonl"
DEFAULT_OPTIONS = {"retime": "feed", "compensate": "none", "period": 1e-3, "format": "csv"}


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


def _sha256_file(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def collect_inputs(inputs, extensions=EXTENSIONS) -> list[tuple[FsPath, FsPath]]:
    """``(input, relative output stem)`` pairs, sorted within each folder; raises
    :class:`InputFileError` for a path that does not exist or two inputs with one output."""
    from .errors import InputFileError

    ext = tuple(e.lower() for e in extensions)
    out: list[tuple[FsPath, FsPath]] = []
    for item in inputs:
        path = FsPath(item)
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


_MACHINES: dict = {}


def _machine(machine, sha256: str):
    """The machine (a path, None for the default, or a Machine), loaded once per worker."""
    from .pipeline import resolve_machine

    if sha256 not in _MACHINES:
        _MACHINES[sha256] = resolve_machine(machine)
    return _MACHINES[sha256]


def _error_record(task: dict, error: str = "") -> dict:
    """A task's manifest line before (or without) a result."""
    record = {k: task[k] for k in ("input", "input_sha256", "machine_sha256", "options",
                                   "options_hash")}
    record.update(status="error", error=error, duration_s=None, peaks=None, output=None,
                  output_sha256=None, seconds=None)
    return record


def run_task(task: dict) -> dict:
    """Convert one input and write its output; never raises for the input's own errors
    (the record says ``status: error`` and the one-line message)."""
    from . import io as tio
    from .errors import USER_ERRORS
    from .pipeline import convert

    t0 = time.perf_counter()
    record = _error_record(task)
    try:
        mach = _machine(task["machine"], task["machine_sha256"])
        options = dict(task["options"])
        fmt = options.pop("format", "csv")
        result = convert(task["input"], mach, **options)
        target = FsPath(task["output"]).with_suffix(tio.extension(fmt))
        target.parent.mkdir(parents=True, exist_ok=True)
        written = result.write(target, fmt)
        record.update(status="ok", duration_s=result.summary["duration_s"],
                      peaks={name: {k: a[k] for k in ("v_peak", "a_peak", "j_peak")}
                             for name, a in result.summary["axes"].items()},
                      output=str(written), output_sha256=_sha256_file(written))
    except USER_ERRORS as exc:
        record["error"] = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    except Exception as exc:  # noqa: BLE001 - one bad input must not stop the batch
        record["error"] = f"internal error: {type(exc).__name__}: {exc}".splitlines()[0]
    record["seconds"] = round(time.perf_counter() - t0, 3)
    return record


def _read_manifest(path: FsPath) -> dict:
    """The last line per input of a manifest (a torn last line is ignored)."""
    out = {}
    if not path.exists():
        return out
    for line in path.read_text(encoding="utf-8").splitlines():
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
    return bool(out) and os.path.isfile(out) and _sha256_file(out) == rec.get("output_sha256")


def batch(inputs, machine=None, outdir="out", *, workers: int | None = None,
          executor: str = "process", scheduler: str | None = None, resume: bool = False,
          fail_fast: bool = False, extensions=EXTENSIONS, on_record=None, **options
          ) -> BatchSummary:
    """Convert every input; see the module docstring.

    Parameters
    ----------
    inputs : paths of files, folders or list files.
    machine : path, optional
        The machine file (default: the embedded Sato XYC machine).
    outdir : path
    workers : int, optional
        Processes (default: the number of cores); 1 runs in this process.
    executor : "process" or "dask".
    scheduler : str, optional
        A ``dask.distributed`` scheduler address (dask; default: a LocalCluster of
        ``workers`` processes; ``"inprocess"``: a LocalCluster of threads in this process).
    resume, fail_fast : bool
    on_record : callable(record, done, total), optional
        Called in this process as each task finishes (progress).
    **options
        ``convert`` options (``retime``, ``compensate``, ``period``, ...) and ``format``.

    Returns
    -------
    BatchSummary

    Notes
    -----
    Worker processes are started with ``spawn`` (no fork of a process that may hold solver
    threads), which imports the calling script again: call ``batch`` from under
    ``if __name__ == "__main__":`` in a script.
    """
    from .pipeline import resolve_machine

    if executor not in ("process", "dask"):
        raise ValueError(f"unknown executor {executor!r} (known: process, dask)")
    t0 = time.perf_counter()
    out = FsPath(outdir)
    out.mkdir(parents=True, exist_ok=True)
    mach = resolve_machine(machine)
    machine_ref = str(machine) if isinstance(machine, (str, os.PathLike)) else machine
    pairs = collect_inputs(inputs, extensions)
    # the defaults written out, so that the API and the CLI hash the same job alike
    options = {**DEFAULT_OPTIONS, **options}
    ohash = _options_hash(options)
    tasks = []
    for src, rel in pairs:
        tasks.append({"input": str(src), "input_sha256": _sha256_file(src),
                      "machine": machine_ref, "machine_sha256": mach.sha256,
                      "options": dict(options), "options_hash": ohash,
                      "output": str(out / rel)})
    manifest = out / MANIFEST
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
    mode = "a" if resume else "w"
    done = summary.skipped
    with open(manifest, mode, encoding="utf-8") as log:
        def finished(rec):
            nonlocal done
            done += 1
            records[rec["input"]] = rec
            log.write(json.dumps(rec, sort_keys=True) + "\n")
            log.flush()
            if on_record is not None:
                on_record(rec, done, len(tasks))
            return fail_fast and rec["status"] != "ok"

        try:
            if executor == "dask":
                summary.stopped = _run_dask(todo, workers, scheduler, finished)
            elif (workers or os.cpu_count() or 1) <= 1 or len(todo) <= 1:
                for task in todo:
                    if finished(run_task(task)):
                        summary.stopped = True
                        break
            else:
                summary.stopped = _run_pool(todo, workers or os.cpu_count() or 1, finished)
        except KeyboardInterrupt:
            summary.stopped = True
            raise
        finally:
            summary.records = [records[t["input"]] for t in tasks if t["input"] in records]
            summary.seconds = time.perf_counter() - t0
    if not summary.stopped:
        _rewrite(manifest, summary.records)
    return summary


def _rewrite(manifest: FsPath, records: list) -> None:
    from .io import atomic_write

    with atomic_write(manifest) as fh:
        for rec in records:
            fh.write(json.dumps(rec, sort_keys=True) + "\n")


def _run_pool(tasks, workers: int, finished) -> bool:
    """A process pool; True when ``finished`` asked to stop. A worker that dies fails only
    the tasks it had (recorded as errors), then the pool is rebuilt for the rest."""
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    pending = list(tasks)
    while pending:
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"))
        futures = {pool.submit(run_task, t): t for t in pending}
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
                        pool.shutdown(wait=False, cancel_futures=True)
                        return True
        except KeyboardInterrupt:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown(wait=True)
        if broken and pending:
            # the task that killed its worker is not known: run each left alone once more,
            # recording a second death as that task's error
            for task in pending:
                rec = _isolated(task)
                if finished(rec):
                    return True
            pending = []
    return False


def _isolated(task: dict) -> dict:
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool

    with ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn")) as pool:
        try:
            return pool.submit(run_task, task).result()
        except BrokenProcessPool:
            return _error_record(task, "internal error: the worker process died")


def _run_dask(tasks, workers, scheduler, finished) -> bool:
    try:
        from dask.distributed import Client, LocalCluster, as_completed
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
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                               processes=True, dashboard_address=None)
        client = Client(cluster)
    try:
        futures = client.map(run_task, tasks, pure=False)
        for fut in as_completed(futures):
            if finished(fut.result()):
                client.cancel(futures)
                return True
        return False
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
