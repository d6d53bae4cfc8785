"""The ``trajgen`` command line: a thin front end over the :mod:`trajgen` API.

Exit codes: 0 ok, 2 user error (one line ``file:line:col: message`` on stderr, no traceback),
1 internal error (set ``TRAJGEN_DEBUG=1`` for the traceback). Heavy modules are imported inside
the commands so that ``trajgen --help`` stays fast.
"""

from __future__ import annotations

import json
import os
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import List, Optional

import typer

app = typer.Typer(
    add_completion=False,
    pretty_exceptions_enable=False,
    no_args_is_help=True,
    help="Retime, map and pre-warp G-code toolpaths into servo command files.",
)

RETIME_CHOICES = ["feed", "sato", "toppra", "jerk-optimal"]  # = trajgen.retime.METHODS
COMPENSATE_CHOICES = ["none", "static", "corrected", "inverse", "optimal"]  # = prewarp
FORMAT_CHOICES = ["csv", "npz", "gcode"]

# options that convert and batch share
OUTDIR_OPTION = typer.Option("out", "-o", "--outdir",
                             help="Output folder or fsspec URL (s3://bucket/out/).")
PERIOD_OPTION = typer.Option(1e-3, "--period", help="Servo period, s.")
FORMAT_OPTION = typer.Option("csv", "--format", help="csv, npz or gcode.")
RETIME_OPTION = typer.Option("feed", "--retime", help="Time law: " + ", ".join(RETIME_CHOICES))
COMPENSATE_OPTION = typer.Option("none", "--compensate",
                                 help="Pre-warp: " + ", ".join(COMPENSATE_CHOICES))


def _err(line: str) -> None:
    typer.echo(line, err=True)


def _user_errors():
    from compensation.identify import LogError
    from trajgen.errors import USER_ERRORS

    return USER_ERRORS + (LogError,)


def _fail_internal(exc: BaseException) -> None:
    if os.environ.get("TRAJGEN_DEBUG"):
        import traceback

        traceback.print_exception(exc)
    _err(f"trajgen: internal error: {type(exc).__name__}: {exc} "
         "(set TRAJGEN_DEBUG=1 for the traceback)")


@contextmanager
def _guarded():
    """User errors: their one line on stderr, exit 2; anything else: internal error, exit 1."""
    try:
        yield
    except (typer.Exit, typer.BadParameter):
        raise
    except _user_errors() as exc:
        _err(str(exc))
        raise typer.Exit(2)
    except Exception as exc:  # noqa: BLE001
        _fail_internal(exc)
        raise typer.Exit(1)


def _parse_limits(items: list[str]) -> dict:
    return _parse_pairs(items, "--limit", "AXIS.QUANTITY=NUMBER (e.g. C.j_max=3600)")


def _progress(quiet: bool, total: int):
    """A rich progress bar on stderr (None when quiet or not a terminal)."""
    if quiet or not sys.stderr.isatty():
        return None
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                    console=Console(stderr=True), transient=True)


@app.command()
def convert(
    inputs: List[Path] = typer.Argument(..., help="G-code programs to convert."),
    machine: Optional[Path] = typer.Option(None, "-m", "--machine",
                                           help="Machine file (default: the Sato XYC apparatus)."),
    outdir: str = OUTDIR_OPTION,
    period: float = PERIOD_OPTION,
    fmt: str = FORMAT_OPTION,
    retime: str = RETIME_OPTION,
    compensate: str = COMPENSATE_OPTION,
    limit: List[str] = typer.Option([], "--limit", help="Override a limit: C.j_max=3600."),
    blend_tol: Optional[float] = typer.Option(
        None, "--blend-tol", help="Blend corners within this many mm (default: G64 P)."),
    blend_tol_rot: Optional[float] = typer.Option(
        None, "--blend-tol-rot", help="Rotary blending tolerance, deg (default 0.0057)."),
    gcode_tol: float = typer.Option(0.0, "--gcode-tol",
                                    help="gcode format: merge samples within this mm/deg."),
    max_samples: int = typer.Option(100_000_000, "--max-samples",
                                    help="Refuse command files longer than this."),
    allow_limit_scale: bool = typer.Option(
        False, "--allow-limit-scale",
        help="When a compensated command exceeds a limit, retime slower and try again."),
    run_log: Optional[Path] = typer.Option(
        None, "--run-log", help="A measured run's log (corrected: its actual tracking error)."),
    learn_from: Optional[Path] = typer.Option(
        None, "--learn-from", help="A run log of these commands: write the next iteration "
                                   "of learning control instead."),
    simulate_: bool = typer.Option(False, "--simulate",
                                   help="Also run each command file through the machine's "
                                        "digital twin: report in OUTDIR/<name>_report/."),
    quiet: bool = typer.Option(False, "-q", "--quiet", help="No progress, no summary lines."),
):
    """Convert programs into command files (one per input, written atomically)."""
    _check_choice("--format", fmt, FORMAT_CHOICES)
    _check_choice("--retime", retime, RETIME_CHOICES)
    _check_choice("--compensate", compensate, COMPENSATE_CHOICES)
    if not period > 0:
        raise typer.BadParameter("--period must be > 0")
    limits = _parse_limits(limit)
    failures = 0
    with _guarded():
        import trajgen

        mach = trajgen.pipeline.resolve_machine(machine)
        if limits:
            mach = mach.with_limits(limits)
    bar = _progress(quiet, len(inputs))
    task = bar.add_task("converting", total=len(inputs)) if bar else None
    if bar:
        bar.start()
    try:
        for path in inputs:
            if bar:
                bar.update(task, description=f"converting {path.name}")
            try:
                result = trajgen.convert(path, mach, period=period, retime=retime,
                                         compensate=compensate, max_samples=max_samples,
                                         allow_limit_scale=allow_limit_scale,
                                         run_log=run_log, learn_from=learn_from,
                                         **_blend(blend_tol, blend_tol_rot))
                options = {"tolerance": gcode_tol} if fmt == "gcode" else {}
                written = result.write(trajgen.io.url_join(outdir, path.stem
                                                           + trajgen.io.extension(fmt)), fmt,
                                       **options)
                if not quiet:
                    s = result.summary
                    typer.echo(f"{written}: {s['samples']} samples, {s['duration_s']:.3f} s, "
                               f"{s['moves']} moves ({retime}, {compensate})")
                if simulate_:
                    report = Path(outdir) / f"{path.stem}_report"
                    sim = trajgen.simulate(result, mach, path, out_dir=report,
                                           **_blend(blend_tol, blend_tol_rot))
                    if not quiet:
                        _print_metrics(report, sim.metrics)
            except _user_errors() as exc:
                failures += 1
                _err(str(exc))
            except Exception as exc:  # noqa: BLE001
                _fail_internal(exc)
                raise typer.Exit(1)
            if bar:
                bar.advance(task)
    finally:
        if bar:
            bar.stop()
    if failures:
        raise typer.Exit(2)


@app.command()
def check(
    inputs: List[Path] = typer.Argument(..., help="G-code programs to check."),
    machine: Optional[Path] = typer.Option(None, "-m", "--machine", help="Machine file."),
    retime: str = typer.Option("feed", "--retime", help="Time law for the cycle time and peaks."),
    period: float = typer.Option(1e-3, "--period", help="Servo period, s."),
    limit: List[str] = typer.Option([], "--limit", help="Override a limit: C.j_max=3600."),
    blend_tol: Optional[float] = typer.Option(
        None, "--blend-tol", help="Blend corners within this many mm (default: G64 P)."),
    blend_tol_rot: Optional[float] = typer.Option(
        None, "--blend-tol-rot", help="Rotary blending tolerance, deg (default 0.0057)."),
    max_samples: int = typer.Option(100_000_000, "--max-samples",
                                    help="Refuse programs longer than this many samples."),
    as_json: bool = typer.Option(False, "--json", help="One JSON object per input."),
    quiet: bool = typer.Option(False, "-q", "--quiet", help="Only errors."),
):
    """Parse and validate programs against a machine and print their summary."""
    _check_choice("--retime", retime, RETIME_CHOICES)
    limits = _parse_limits(limit)
    failures = 0
    with _guarded():
        import trajgen

        mach = trajgen.pipeline.resolve_machine(machine)
        if limits:
            mach = mach.with_limits(limits)
    for path in inputs:
        try:
            result = trajgen.convert(path, mach, period=period, retime=retime,
                                     max_samples=max_samples, **_blend(blend_tol, blend_tol_rot))
        except _user_errors() as exc:
            failures += 1
            if as_json:
                typer.echo(json.dumps({"input": str(path), "status": "error", "error": str(exc)}))
            else:
                _err(str(exc))
            continue
        except Exception as exc:  # noqa: BLE001
            _fail_internal(exc)
            raise typer.Exit(1)
        if as_json:
            typer.echo(json.dumps({"input": str(path), "status": "ok", **result.summary,
                                   "warnings": result.warnings}, sort_keys=True))
        elif not quiet:
            _print_summary(path, result)
    if failures:
        raise typer.Exit(2)


@app.command()
def simulate(
    commands: Path = typer.Argument(..., help="Command file (CSV or NPZ written by trajgen)."),
    machine: Optional[Path] = typer.Option(None, "-m", "--machine", help="Machine file."),
    reference: Path = typer.Option(..., "--reference",
                                   help="The program the command file was made from."),
    outdir: Optional[Path] = typer.Option(None, "-o", "--outdir",
                                          help="Report folder: metrics.json, plots, index.html "
                                               "(default: <commands>_report)."),
    log: Optional[Path] = typer.Option(None, "--log", help="Write the controller's log CSV."),
    no_plots: bool = typer.Option(False, "--no-plots", help="metrics.json only."),
    quiet: bool = typer.Option(False, "-q", "--quiet", help="Only errors."),
):
    """Run a command file through the machine's digital twin; report contour and tracking
    errors against the reference program."""
    report = outdir if outdir is not None else commands.with_name(commands.stem + "_report")
    with _guarded():
        import trajgen

        sim = trajgen.simulate(commands, machine, reference, out_dir=report, log=log,
                               plots=not no_plots)
    if not quiet:
        _print_metrics(report, sim.metrics)
        if log is not None:
            typer.echo(f"  log: {log}")


@app.command()
def tune(
    machine: Path = typer.Argument(..., help="Machine file."),
    wn: float = typer.Option(..., "--wn", help="Common velocity-loop response, rad/s."),
    axis: List[str] = typer.Option([], "--axis", help="Only these axes (repeatable)."),
    write: bool = typer.Option(False, "--write", help="Write the gains into the machine file."),
):
    """Sato's matched gains: one velocity-loop response for every axis, Kpp for critical
    damping; prints the gains and each axis's closed-loop poles."""
    if not wn > 0:
        raise typer.BadParameter("--wn must be > 0 (rad/s)")
    with _guarded():
        import trajgen

        mach = trajgen.load_machine(machine)
        gains = trajgen.tune(mach, wn, axis or None)
        for name, g in gains.items():
            extra = "".join(f", {k} {g[k]:.6g}" for k in ("J", "Kvp", "Kvi") if k in g)
            poles = ", ".join(f"{p.real:.4g}{p.imag:+.4g}j" if abs(p.imag) > 1e-9 else
                              f"{p.real:.4g}" for p in g["poles"])
            typer.echo(f"{name}: Kpp {g['Kpp']:.6g} (R {g['R']:.6g}, Kpp R "
                       f"{g['Kpp'] * g['R']:.6g} 1/s), wn {g['wn']:.6g} rad/s{extra}; "
                       f"poles {poles} rad/s")
        if write:
            trajgen.tuning.write_gains(machine, {k: {x: y for x, y in g.items() if x != "poles"}
                                                 for k, g in gains.items()})
            trajgen.load_machine(machine)   # what was written must load
            typer.echo(f"wrote {machine}")


@app.command()
def batch(
    inputs: List[str] = typer.Argument(..., help="Programs, folders (recursive) or text "
                                                 "files listing programs; or fsspec URLs "
                                                 "(s3://bucket/cam/)."),
    machine: Optional[Path] = typer.Option(None, "-m", "--machine", help="Machine file."),
    outdir: str = OUTDIR_OPTION,
    period: float = PERIOD_OPTION,
    fmt: str = FORMAT_OPTION,
    retime: str = RETIME_OPTION,
    compensate: str = COMPENSATE_OPTION,
    workers: Optional[int] = typer.Option(None, "--workers",
                                          help="Processes (default: the number of cores)."),
    executor: str = typer.Option("process", "--executor", help="process or dask."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler",
                                            help="dask scheduler address (default: a "
                                                 "LocalCluster here)."),
    resume: bool = typer.Option(False, "--resume", help="Skip inputs the manifest has done."),
    fail_fast: bool = typer.Option(False, "--fail-fast", help="Stop at the first failure."),
    json_lines: bool = typer.Option(False, "--json", help="One JSON line per input on stdout."),
    quiet: bool = typer.Option(False, "-q", "--quiet", help="Only the summary and errors."),
):
    """Convert a library of programs: one output per input under OUTDIR (the input tree
    mirrored), OUTDIR/manifest.jsonl, a summary; exit 2 if any input failed."""
    _check_choice("--format", fmt, FORMAT_CHOICES)
    _check_choice("--retime", retime, RETIME_CHOICES)
    _check_choice("--compensate", compensate, COMPENSATE_CHOICES)
    _check_choice("--executor", executor, ["process", "dask"])
    if workers is not None and workers < 1:
        raise typer.BadParameter("--workers must be >= 1")
    if not period > 0:
        raise typer.BadParameter("--period must be > 0")
    import time

    bar = None if json_lines else _progress(quiet, 0)
    task = bar.add_task("converting", total=None) if bar else None
    started = time.perf_counter()

    def on_record(rec, done, total):
        if json_lines:
            typer.echo(json.dumps({"event": "file", "done": done, "total": total, **rec},
                                  sort_keys=True))
        elif bar:
            rate = done / max(time.perf_counter() - started, 1e-9)
            bar.update(task, completed=done, total=total,
                       description=f"{Path(rec['input']).name} ({rate:.2g} files/s)")
        if rec["status"] != "ok" and not json_lines:
            _err(f"{rec['error']}")

    # the workers need nothing from the script that started this command: spawn must not
    # run it again (a wrapper without an ``if __name__ == "__main__"`` guard would)
    vars(sys.modules["__main__"]).pop("__file__", None)
    with _guarded():
        import trajgen
        from trajgen.io import url_join

        manifest = url_join(outdir, "manifest.jsonl")
        if bar:
            bar.start()
        try:
            summary = trajgen.batch(inputs, machine, outdir, workers=workers, executor=executor,
                                    scheduler=scheduler, resume=resume, fail_fast=fail_fast,
                                    on_record=on_record, retime=retime, compensate=compensate,
                                    period=period, format=fmt)
        except KeyboardInterrupt:
            _err(f"trajgen: interrupted; {manifest} keeps what was done: run again with "
                 "--resume to go on")
            raise typer.Exit(2)
        finally:
            if bar:
                bar.stop()
    failed = summary.failed
    line = (f"{len(summary.records)} inputs: {summary.ok} ok ({summary.skipped} skipped as "
            f"done), {len(failed)} failed, {summary.seconds:.1f} s"
            + ("; stopped at the first failure" if summary.stopped else "")
            + f"; manifest {manifest}")
    if json_lines:
        typer.echo(json.dumps({"event": "summary", "inputs": len(summary.records),
                               "ok": summary.ok, "skipped": summary.skipped,
                               "failed": [r["input"] for r in failed],
                               "stopped": summary.stopped, "seconds": summary.seconds}))
    else:
        typer.echo(line)
        for rec in failed:
            typer.echo(f"  failed: {rec['input']}: {rec['error']}")
    if failed:
        raise typer.Exit(2)


IDENTIFY_TESTS = ["ramp", "accel", "delay", "fit"]


@app.command()
def identify(
    log: Path = typer.Argument(..., help="Run log CSV (t, <axis>_command, <axis>_feedback, "
                                         "optionally _fe_controller, _fe_drive)."),
    axis: str = typer.Option(..., "--axis", help="The axis to identify."),
    test: str = typer.Option(..., "--test", help="ramp, accel, delay or fit."),
    machine: Optional[Path] = typer.Option(
        None, "-m", "--machine", help="Machine file: the start values (fit) and Kpp (accel); "
                                      "--write updates its [servo.<axis>]."),
    kpp: Optional[float] = typer.Option(None, "--kpp", help="accel: the loop's Kpp, 1/s."),
    set_value: Optional[float] = typer.Option(
        None, "--set", help="The set value of the parameter: prints actual/set."),
    counts: List[str] = typer.Option([], "--counts", help="AXIS=COUNTS_PER_UNIT for axes "
                                                         "logged in encoder counts."),
    write: bool = typer.Option(False, "--write", help="Write the estimates into --machine."),
):
    """Servo parameters from a run log (Wen's ramp, acceleration and delay tests, or a fit
    of the whole model)."""
    _check_choice("--test", test, IDENTIFY_TESTS)
    if write and machine is None:
        raise typer.BadParameter("--write needs --machine")
    per_unit = _parse_pairs(counts, "--counts")
    with _guarded():
        import trajgen

        estimates = trajgen.identify(log, axis, test, machine=machine, kpp=kpp,
                                     set_value=set_value, counts_per_unit=per_unit)
        for name, est in estimates.items():
            if name == "rms":
                typer.echo(f"{axis}: fit residual rms {est:.4g} (log units)")
                continue
            coef = "" if est.coefficient is None else f", actual/set {est.coefficient:.4g}"
            typer.echo(f"{axis}: {name} {est.value:.6g} (std. error {est.stderr:.2g}, "
                       f"{est.samples} samples{coef})")
        if write:
            trajgen.tuning.write_gains(machine, {axis: {k: e.value for k, e in estimates.items()
                                                        if k != "rms"}})
            trajgen.load_machine(machine)
            typer.echo(f"wrote {machine}")


@app.command()
def learn(
    program: Path = typer.Argument(..., help="G-code program."),
    machine: Optional[Path] = typer.Option(None, "-m", "--machine",
                                           help="The compensator's machine file."),
    twin: Optional[Path] = typer.Option(
        None, "--twin", help="The machine the twin runs (default: --machine): a file with "
                             "other servo parameters or friction stands in for the real one."),
    iterations: int = typer.Option(5, "--iterations", help="Twin runs."),
    retime: str = typer.Option("jerk-optimal", "--retime",
                               help="Time law: " + ", ".join(RETIME_CHOICES)),
    start: str = typer.Option("inverse", "--start", help="First command: "
                                                         + ", ".join(COMPENSATE_CHOICES)),
    outdir: Path = typer.Option(Path("out"), "-o", "--outdir",
                                help="Where the last command file and the logs go."),
):
    """Learning control against the twin: run, measure, ``u + Q[G^-1 e]``, again; prints the
    contour error of each run."""
    _check_choice("--retime", retime, RETIME_CHOICES)
    _check_choice("--start", start, COMPENSATE_CHOICES)
    if iterations < 1:
        raise typer.BadParameter("--iterations must be >= 1")
    with _guarded():
        import trajgen

        def report(k, metrics):
            typer.echo(f"run {k}: contour error max {metrics['contour_error_max_um']:.4g} um, "
                       f"rms {metrics['contour_error_rms_um']:.4g} um")

        result = trajgen.learn(program, machine, twin=twin, iterations=iterations,
                               retime=retime, start=start, log_dir=outdir, callback=report)
        written = result.write(outdir / (program.stem + ".csv"))
        typer.echo(f"{written}: the commands after {iterations} runs")


def _parse_pairs(items: list[str], option: str, form: str = "NAME=NUMBER") -> dict:
    """``["A=1", ...]`` -> ``{"A": 1.0}``, or a usage error naming the option."""
    out = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        try:
            if not sep:
                raise ValueError
            out[key.strip()] = float(value)
        except ValueError:
            raise typer.BadParameter(f"{option} {item!r}: expected {form}") from None
    return out


def _print_metrics(report, m: dict) -> None:
    typer.echo(f"{report}: contour error max {m['contour_error_max_um']:.4g} um, rms "
               f"{m['contour_error_rms_um']:.4g} um (Wen's estimate max "
               f"{m['contour_error_wen_max_um']:.4g} um); tool tracking error max "
               f"{m['tcp_tracking_error_max_um']:.4g} um")
    for name, a in m["axes"].items():
        typer.echo(f"  {name}: tracking error max {a['tracking_error_max']:.4g} {a['unit']}")


def _print_summary(path: Path, result) -> None:
    s = result.summary
    typer.echo(f"{path}: ok: {s['moves']} moves, path {s['path_length_mm']:.3f} mm, "
               f"cycle time {s['duration_s']:.3f} s ({s['retime']}, solved in "
               f"{s['solve_time_s']:.2f} s)")
    for name, a in s["axes"].items():
        u = a["units"]
        typer.echo(f"  {name}: {a['min']:.4f} .. {a['max']:.4f} {u}; peak v {a['v_peak']:.4g} "
                   f"at {a['v_peak_t']:.3f} s (max {a['v_max']:g}), a {a['a_peak']:.4g} at "
                   f"{a['a_peak_t']:.3f} s (max {a['a_max']:g}), j {a['j_peak']:.4g} at "
                   f"{a['j_peak_t']:.3f} s (max {a['j_max']:g}) {u}/s^k")
    for w in result.warnings:
        typer.echo(f"  note: {w}")


def _blend(tol, tol_rot) -> dict:
    import math

    return {"blend_tol": tol,
            "blend_tol_rot": None if tol_rot is None else math.radians(tol_rot)}


def _check_choice(option: str, value: str, choices: list[str]) -> None:
    if value not in choices:
        raise typer.BadParameter(f"{option} {value!r}: choose one of {', '.join(choices)}")


def main() -> None:
    """Console-script entry point."""
    try:
        app()
    except KeyboardInterrupt:
        _err("trajgen: interrupted")
        sys.exit(130)


if __name__ == "__main__":
    main()
