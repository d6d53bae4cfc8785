"""The ``trajgen`` command line: a thin front end over the :mod:`trajgen` API.

Exit codes: 0 ok, 2 user error (one line ``file:line:col: message`` on stderr, no traceback),
1 internal error (set ``TRAJGEN_DEBUG=1`` for the traceback). Heavy modules are imported inside
the commands so that ``trajgen --help`` stays fast.
"""

from __future__ import annotations

import json
import math
import os
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import List, Optional

import typer

try:                       # typer >= 0.29 carries its own click
    from typer._click import exceptions as click
except ImportError:        # pragma: no cover
    from click import exceptions as click
from typer.core import TyperGroup


class _OneLineErrors(TyperGroup):
    """Usage errors as one line on stderr (``trajgen convert: --period must be > 0``), exit 2,
    instead of click's usage block or rich's box."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True,
             **extra):
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        try:
            code = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except click.NoArgsIsHelpError as exc:
            click.echo(exc.ctx.get_help() if exc.ctx else str(exc), err=True)
            sys.exit(2)
        except click.ClickException as exc:
            _err(_usage_line(exc))
            sys.exit(exc.exit_code)
        except click.Abort:
            _err("trajgen: aborted")
            sys.exit(1)
        sys.exit(code if isinstance(code, int) else 0)


def _usage_line(exc: click.ClickException) -> str:
    """``trajgen convert: message (trajgen convert --help)``: one line."""
    ctx = getattr(exc, "ctx", None)
    where = ctx.command_path if ctx is not None else "trajgen"
    msg = exc.format_message()
    if isinstance(exc, click.BadParameter) and exc.param is None:
        msg = exc.message         # ours name their option already ("--period must be > 0")
    msg = " ".join(str(msg).split())
    hint = f" (see {where} --help)" if isinstance(exc, click.UsageError) else ""
    return f"{where}: {msg}{hint}"


def _version(value: bool) -> None:
    if value:
        from trajgen import __version__

        typer.echo(f"trajgen {__version__}")
        raise typer.Exit(0)


app = typer.Typer(
    cls=_OneLineErrors,
    add_completion=False,
    pretty_exceptions_enable=False,
    no_args_is_help=True,
    rich_markup_mode=None,
    help="Retime, map and pre-warp G-code toolpaths into servo command files.",
)


@app.callback()
def _main(version: bool = typer.Option(False, "--version", is_eager=True, callback=_version,
                                       help="Print the version and exit.")):
    """Retime, map and pre-warp G-code toolpaths into servo command files."""



from compensation.strategies import DEFAULT_STRATEGY, STRATEGIES  # noqa: E402
from trajgen.io import FORMATS  # noqa: E402
from trajgen.retime import DEFAULT_METHOD, METHODS  # noqa: E402


def _or(words) -> str:
    words = list(words)
    return ", ".join(words[:-1]) + " or " + words[-1] if len(words) > 1 else "".join(words)


# the choices are the registries' names
RETIME_CHOICES = list(METHODS)
COMPENSATE_CHOICES = ["auto", *STRATEGIES]
FORMAT_CHOICES = list(FORMATS)

# options that convert and batch share
OUTDIR_OPTION = typer.Option("out", "-o", "--outdir",
                             help="Output folder or fsspec URL (s3://bucket/out/).")
PERIOD_OPTION = typer.Option(1e-3, "--period", help="Servo period, s.")
FORMAT_HELP = _or(FORMAT_CHOICES)
FORMAT_OPTION = typer.Option("csv", "--format", help=FORMAT_HELP + ".")
LIMIT_HELP = "Override a machine limit for this run, e.g. C.j_max=3600 (repeatable)."
BLEND_TOL_OPTION = typer.Option(None, "--blend-tol",
                                help="Blend corners within this many mm (default: the program's "
                                     "G64 P, else the machine's [path] blend_tol; 0: exact "
                                     "stops).")
BLEND_TOL_ROT_OPTION = typer.Option(None, "--blend-tol-rot",
                                    help="Rotary blending tolerance, deg (default: the machine's "
                                         "[path] blend_tol_rot).")
RETIME_OPTION = typer.Option(DEFAULT_METHOD, "--retime",
                             help="Time law: " + ", ".join(RETIME_CHOICES) + ".")
COMPENSATE_OPTION = typer.Option(
    "auto", "--compensate", help="Pre-warp: " + ", ".join(COMPENSATE_CHOICES)
    + f" (auto: {DEFAULT_STRATEGY} with the machine's servo models, none without).")
LIMIT_OPTION = typer.Option([], "--limit", help=LIMIT_HELP)
TIMING_LIMIT_OPTION = typer.Option(
    [], "--timing-limit", help="A limit for the retimer only, e.g. C.j_max=1800 (the commands "
                               "are still checked against the machine's).")
ALLOW_EXCEED_OPTION = typer.Option(
    False, "--allow-limit-exceed",
    help="Write a file that exceeds a limit the time law does not keep, with a warning and "
         "the exceeded limits in its header.")
MAX_SAMPLES_OPTION = typer.Option(100_000_000, "--max-samples",
                                  help="Refuse command files longer than this.")
VAR_FILE_OPTION = typer.Option(
    None, "--var-file", help="LinuxCNC parameter file (.var, mm): work offsets, G28/G30.")
TOOL_TABLE_OPTION = typer.Option(
    None, "--tool-table", help="LinuxCNC tool table (.tbl, mm): tool lengths for G43.")
INTERPRETER_OPTION = typer.Option(
    "trajgen", "--interpreter",
    help="G-code interpreter: trajgen, or linuxcnc (LinuxCNC's rs274, when installed).")


def _err(line: str) -> None:
    typer.echo(line, err=True)


def _user_errors():
    from trajgen.errors import USER_ERRORS

    return USER_ERRORS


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


def _program(path: Path, var_file: Optional[Path], tool_table: Optional[Path],
             interpreter: str = "trajgen"):
    """The program to convert: its path, or parsed with LinuxCNC's parameter file / tool table
    or through LinuxCNC's interpreter."""
    if var_file is None and tool_table is None and interpreter == "trajgen":
        return path
    import trajgen

    return trajgen.parse(path, var_file=var_file, tool_table=tool_table, interpreter=interpreter)


@app.command(short_help="Convert programs into command files.")
def convert(
    inputs: List[Path] = typer.Argument(..., metavar="PROGRAM",
                                        help="G-code programs to convert."),
    machine: Optional[Path] = typer.Option(None, "-m", "--machine",
                                           help="Machine file (default: the Sato XYC apparatus)."),
    outdir: str = typer.Option("out", "-o", "--outdir",
                               help="Output folder or fsspec URL (s3://bucket/out/), or with "
                                    "one program a file name ending in "
                                    + _or(s.extension for s in FORMATS.values())
                                    + " (the format follows it)."),
    period: float = PERIOD_OPTION,
    fmt: Optional[str] = typer.Option(None, "--format", help=FORMAT_HELP + " (default: from "
                                      "the -o file name, else csv)."),
    retime: str = RETIME_OPTION,
    compensate: str = COMPENSATE_OPTION,
    limit: List[str] = LIMIT_OPTION,
    timing_limit: List[str] = TIMING_LIMIT_OPTION,
    allow_limit_exceed: bool = ALLOW_EXCEED_OPTION,
    blend_tol: Optional[float] = BLEND_TOL_OPTION,
    blend_tol_rot: Optional[float] = BLEND_TOL_ROT_OPTION,
    gcode_tol: float = typer.Option(0.0, "--gcode-tol",
                                    help="gcode format: merge samples within this mm/deg."),
    max_samples: int = MAX_SAMPLES_OPTION,
    allow_limit_scale: bool = typer.Option(
        False, "--allow-limit-scale", hidden=True,
        help="Deprecated, no effect: the headroom a compensation needs is always reserved."),
    run_log: Optional[Path] = typer.Option(
        None, "--run-log", help="A measured run's log (corrected: its actual tracking error)."),
    learn_from: Optional[Path] = typer.Option(
        None, "--learn-from", help="A run log of these commands: write the next iteration "
                                   "of learning control instead."),
    simulate_: bool = typer.Option(False, "--simulate",
                                   help="Also run each command file through the machine's "
                                        "digital twin: report in <name>_report/ beside it."),
    var_file: Optional[Path] = VAR_FILE_OPTION,
    tool_table: Optional[Path] = TOOL_TABLE_OPTION,
    interpreter: str = INTERPRETER_OPTION,
    quiet: bool = typer.Option(False, "-q", "--quiet", help="No progress, no summary lines."),
):
    """Convert programs into command files, one per program, each written atomically."""
    from trajgen.io import is_url

    remote = is_url(outdir)
    if remote:
        if simulate_:
            raise typer.BadParameter(f"--simulate writes a local report: -o {outdir} is a URL")
        target_file, fmt = None, fmt or "csv"
        if fmt is not None:
            _check_choice("--format", fmt, FORMAT_CHOICES)
    else:
        outdir = Path(outdir)
        target_file, fmt = _output_target(outdir, fmt, len(inputs))
    _check_choice("--interpreter", interpreter, ("trajgen", "linuxcnc"))
    _check_numbers(period=period, blend_tol=blend_tol, blend_tol_rot=blend_tol_rot,
                   gcode_tol=gcode_tol, max_samples=max_samples)
    limits = _parse_limits(limit)
    options = _convert_options(period=period, retime=retime, compensate=compensate,
                               limit=limit, timing_limit=timing_limit,
                               allow_limit_exceed=allow_limit_exceed, blend_tol=blend_tol,
                               blend_tol_rot=blend_tol_rot, max_samples=max_samples)
    with _guarded():
        import trajgen

        mach = _machine_with_limits(trajgen.pipeline.resolve_machine(machine), limits, limit)
    created = _check_outdir(outdir) if target_file is None and not remote else False
    with _removed_if_empty(outdir if created else None):
        failures = _convert_each(inputs, mach, outdir, target_file, fmt, quiet, simulate_,
                                 options, dict(run_log=run_log, learn_from=learn_from),
                                 lambda path: _program(path, var_file, tool_table, interpreter),
                                 {"tolerance": gcode_tol}
                                 if "tolerance" in FORMATS[fmt].options else {})
    if failures:
        raise typer.Exit(2)


def _convert_each(inputs, mach, outdir, target_file, fmt, quiet, simulate_, options, runs,
                  read_program, write_options) -> int:
    """Convert (and simulate) each input; returns the number that failed."""
    import trajgen
    from trajgen.progress import conversion_progress

    failures = 0
    for path in inputs:
        try:
            with conversion_progress(path.name, enabled=not quiet) as progress:
                program = read_program(path)
                result = trajgen.convert(program, mach, options, progress=progress, **runs)
                name = path.stem + trajgen.io.extension(fmt)
                out = target_file or (trajgen.io.url_join(outdir, name)
                                      if isinstance(outdir, str) else outdir / name)
                progress("write", 0, 1)
                written = result.write(out, fmt, **write_options)
            for w in result.warnings:
                if w.startswith("limit exceeded") or not quiet:
                    _err(f"{path}: warning: {w}")
            if not quiet:
                s = result.summary
                typer.echo(f"{written}: {s['samples']} samples, {s['duration_s']:.3f} s, "
                           f"{s['moves']} moves ({s['retime']}, {_compensated(s)})")
            if simulate_:
                from trajgen.report import simulate_compared

                report = written.with_name(written.stem + "_report")
                with conversion_progress(path.name, enabled=not quiet) as progress:
                    sim = simulate_compared(result, mach, program, report, progress=progress)
                if not quiet:
                    _print_metrics(report, sim)
        except _user_errors() as exc:
            failures += 1
            _err(_naming(path, exc))
        except Exception as exc:  # noqa: BLE001
            _fail_internal(exc)
            raise typer.Exit(1)
    return failures


@app.command(short_help="Check programs against a machine and print their summary.")
def check(
    inputs: List[Path] = typer.Argument(..., metavar="PROGRAM",
                                        help="G-code programs to check."),
    machine: Optional[Path] = typer.Option(None, "-m", "--machine", help="Machine file."),
    retime: str = RETIME_OPTION,
    compensate: str = COMPENSATE_OPTION,
    period: float = PERIOD_OPTION,
    limit: List[str] = LIMIT_OPTION,
    timing_limit: List[str] = TIMING_LIMIT_OPTION,
    blend_tol: Optional[float] = BLEND_TOL_OPTION,
    blend_tol_rot: Optional[float] = BLEND_TOL_ROT_OPTION,
    max_samples: int = MAX_SAMPLES_OPTION,
    var_file: Optional[Path] = VAR_FILE_OPTION,
    tool_table: Optional[Path] = TOOL_TABLE_OPTION,
    interpreter: str = INTERPRETER_OPTION,
    as_json: bool = typer.Option(False, "--json", help="One JSON object per input."),
    quiet: bool = typer.Option(False, "-q", "--quiet", help="Only errors."),
):
    """Convert programs as convert would (without writing) and check every axis's limits:
    every exceeded limit is listed; exit 2 when there is one or an input fails."""
    _check_choice("--interpreter", interpreter, ("trajgen", "linuxcnc"))
    _check_numbers(period=period, blend_tol=blend_tol, blend_tol_rot=blend_tol_rot,
                   max_samples=max_samples)
    limits = _parse_limits(limit)
    options = _convert_options(period=period, retime=retime, compensate=compensate,
                               limit=limit, timing_limit=timing_limit, allow_limit_exceed=True,
                               blend_tol=blend_tol, blend_tol_rot=blend_tol_rot,
                               max_samples=max_samples)
    failures = 0
    with _guarded():
        import trajgen

        mach = _machine_with_limits(trajgen.pipeline.resolve_machine(machine), limits, limit)
    from trajgen.progress import conversion_progress

    for path in inputs:
        try:
            with conversion_progress(path.name, enabled=not (quiet or as_json)) as progress:
                program = _program(path, var_file, tool_table, interpreter)
                result = trajgen.convert(program, mach, options, progress=progress)
        except _user_errors() as exc:
            failures += 1
            if as_json:
                typer.echo(json.dumps({"input": str(path), "status": "error",
                                       "error": _naming(path, exc)}))
            else:
                _err(_naming(path, exc))
            continue
        except Exception as exc:  # noqa: BLE001
            _fail_internal(exc)
            raise typer.Exit(1)
        status = "limits exceeded" if result.exceeded else "ok"
        failures += bool(result.exceeded)
        if as_json:
            typer.echo(json.dumps({"input": str(path), "status": status, **result.summary,
                                   "warnings": result.warnings}, sort_keys=True))
        else:
            if not quiet:
                _print_summary(path, result)
            for e in result.exceeded:
                _err(f"{path}: limit exceeded: {e.text()}")
    if failures:
        raise typer.Exit(2)


@app.command(short_help="Run a command file through the machine's digital twin.")
def simulate(
    commands: Path = typer.Argument(..., metavar="COMMANDS",
                                    help="Command file written by trajgen (.csv, .npz or "
                                         ".stream)."),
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
    errors against the reference program (a compensated file: against the same time law
    uncompensated, too)."""
    report = outdir if outdir is not None else commands.with_name(commands.stem + "_report")
    with _guarded():
        import trajgen
        from trajgen.progress import conversion_progress
        from trajgen.report import simulate_compared

        with conversion_progress(commands.name, enabled=not quiet) as progress:
            sim = simulate_compared(commands, trajgen.pipeline.resolve_machine(machine),
                                    reference, report, progress=progress, log=log,
                                    plots=not no_plots)
    if not quiet:
        _print_metrics(report, sim)
        if log is not None:
            typer.echo(f"  log: {log}")


@app.command(short_help="Sato's matched servo gains for a machine.")
def tune(
    machine: Path = typer.Argument(..., metavar="MACHINE", help="Machine file."),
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


@app.command(short_help="Convert a library of programs in parallel, with a manifest.")
def batch(
    inputs: List[str] = typer.Argument(..., metavar="INPUT",
                                       help="Programs, folders (recursive) or text "
                                            "files listing programs; or fsspec URLs "
                                            "(s3://bucket/cam/)."),
    machine: Optional[Path] = typer.Option(None, "-m", "--machine", help="Machine file."),
    outdir: str = OUTDIR_OPTION,
    period: float = PERIOD_OPTION,
    fmt: str = FORMAT_OPTION,
    retime: str = RETIME_OPTION,
    compensate: str = COMPENSATE_OPTION,
    allow_limit_exceed: bool = ALLOW_EXCEED_OPTION,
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
    _check_numbers(period=period)
    from trajgen.io import is_url

    created = False if is_url(outdir) else _check_outdir(Path(outdir))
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
            _err(_naming(rec["input"], rec["error"]))
        for w in rec.get("limits_exceeded") or ():
            _err(f"{rec['input']}: warning: {w}")

    # the workers need nothing from the script that started this command: spawn must not
    # run it again (a wrapper without an ``if __name__ == "__main__"`` guard would)
    vars(sys.modules["__main__"]).pop("__file__", None)
    with _guarded(), _removed_if_empty(Path(outdir) if created else None):
        import trajgen
        from trajgen.io import url_join

        manifest = url_join(outdir, "manifest.jsonl")
        if bar:
            bar.start()
        try:
            summary = trajgen.batch(inputs, machine, outdir, workers=workers, executor=executor,
                                    scheduler=scheduler, resume=resume, fail_fast=fail_fast,
                                    on_record=on_record, retime=retime, compensate=compensate,
                                    allow_limit_exceed=allow_limit_exceed, period=period,
                                    format=fmt)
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
            typer.echo(f"  failed: {_naming(rec['input'], rec['error'])}")
    if failed:
        raise typer.Exit(2)


IDENTIFY_TESTS = ["ramp", "accel", "delay", "fit"]


@app.command(short_help="Servo parameters from a run log.")
def identify(
    log: Path = typer.Argument(..., metavar="LOG",
                               help="Run log CSV (t, <axis>_command, <axis>_feedback, "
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


@app.command(short_help="Learning control against the digital twin.")
def learn(
    program: Path = typer.Argument(..., metavar="PROGRAM", help="G-code program."),
    machine: Optional[Path] = typer.Option(None, "-m", "--machine",
                                           help="The compensator's machine file."),
    twin: Optional[Path] = typer.Option(
        None, "--twin", help="The machine the twin runs (default: --machine): a file with "
                             "other servo parameters or friction stands in for the real one."),
    iterations: int = typer.Option(5, "--iterations", help="Twin runs."),
    retime: str = RETIME_OPTION,
    start: str = typer.Option("inverse", "--start", "--compensate",
                              help="First command: " + ", ".join(COMPENSATE_CHOICES)),
    period: float = PERIOD_OPTION,
    limit: List[str] = LIMIT_OPTION,
    timing_limit: List[str] = TIMING_LIMIT_OPTION,
    allow_limit_exceed: bool = ALLOW_EXCEED_OPTION,
    blend_tol: Optional[float] = BLEND_TOL_OPTION,
    blend_tol_rot: Optional[float] = BLEND_TOL_ROT_OPTION,
    max_samples: int = MAX_SAMPLES_OPTION,
    outdir: Path = typer.Option(Path("out"), "-o", "--outdir",
                                help="Where the last command file and the logs go."),
):
    """Learning control against the twin: run, measure, correct the command by
    u + Q[G^-1 e], and again; prints the contour error of each run."""
    options = _convert_options(period=period, retime=retime, compensate=start,
                               limit=limit, timing_limit=timing_limit,
                               allow_limit_exceed=allow_limit_exceed, blend_tol=blend_tol,
                               blend_tol_rot=blend_tol_rot, max_samples=max_samples)
    if iterations < 1:
        raise typer.BadParameter("--iterations must be >= 1")
    with _guarded():
        import trajgen

        def report(k, metrics):
            typer.echo(f"run {k}: contour error max {metrics['contour_error_max_um']:.4g} um, "
                       f"rms {metrics['contour_error_rms_um']:.4g} um")

        # only what the command line set: the defaults (smooth=None) must not override
        # learn's own (smooth=True for the start command)
        opts = options.model_dump(exclude_unset=True)
        opts.pop("compensate", None)
        result = trajgen.learn(program, machine, twin=twin, iterations=iterations,
                               start=options.compensate, log_dir=outdir, callback=report,
                               **{**opts, "retime": retime})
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


def _check_numbers(**values) -> None:
    """Usage errors for numbers out of range: ``--period`` > 0, tolerances >= 0, counts >= 1."""
    for name, value in values.items():
        if value is None:
            continue
        option = "--" + name.replace("_", "-")
        if name == "period" and not (math.isfinite(value) and value > 0):
            raise typer.BadParameter(f"{option} {value:g}: must be a number of seconds > 0")
        if name.endswith("tol") or name.endswith("tol_rot"):
            if not (math.isfinite(value) and value >= 0):
                raise typer.BadParameter(f"{option} {value:g}: must be >= 0")
        if name == "max_samples" and value < 1:
            raise typer.BadParameter(f"{option} {value}: must be >= 1")


def _machine_with_limits(mach, limits: dict, items: list[str]):
    """The machine with the ``--limit`` overrides; a bad value is the option's usage error,
    not the machine file's."""
    if not limits:
        return mach
    from trajgen.errors import MachineConfigError

    try:
        return mach.with_limits(limits)
    except MachineConfigError as exc:
        field = exc.field[len("axes."):] if exc.field.startswith("axes.") else exc.field
        given = next((i for i in items if i.partition("=")[0].strip() == field), None)
        if given is None:
            given = next((i for i in items if i.startswith(field.split(".")[0] + ".")), field)
        msg = exc.msg.replace(" (in --limit)", "")
        if msg == "no such axis":
            msg = f"no such axis (the machine has {', '.join(mach.axis_names)})"
        raise typer.BadParameter(f"--limit {given}: {msg}") from None


def _output_target(output: Path, fmt: Optional[str], n_inputs: int):
    """``(file or None, format)`` from ``-o`` and ``--format``: a name with a known extension is
    the file to write (one program only), anything else a folder."""
    if fmt is not None:
        _check_choice("--format", fmt, FORMAT_CHOICES)
    from trajgen.io import format_for

    implied = format_for(output, None)
    if implied is None or output.is_dir():
        return None, fmt or "csv"
    if n_inputs > 1:
        raise typer.BadParameter(f"-o {output}: names one file, but there are {n_inputs} "
                                 "programs (give a folder)")
    if fmt is not None and fmt != implied:
        raise typer.BadParameter(f"-o {output}: the extension {output.suffix} is {implied}, "
                                 f"not --format {fmt}")
    return output, implied


def _check_outdir(outdir: Path) -> bool:
    """Create the output folder (True if it did not exist) or exit 2 with one line."""
    if outdir.exists() and not outdir.is_dir():
        _err(f"{outdir}: exists and is not a folder (choose another -o)")
        raise typer.Exit(2)
    existed = outdir.exists()
    try:
        outdir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        _err(f"{outdir}: cannot create the output folder: {exc.strerror or exc}")
        raise typer.Exit(2)
    if not os.access(outdir, os.W_OK | os.X_OK):
        _err(f"{outdir}: the output folder is not writable")
        raise typer.Exit(2)
    return not existed


@contextmanager
def _removed_if_empty(folder: Optional[Path]):
    """Remove ``folder`` (made by this run) when the run leaves it empty."""
    try:
        yield
    finally:
        if folder is not None:
            try:
                folder.rmdir()          # only succeeds when empty
            except OSError:
                pass


def _naming(path, exc) -> str:
    """The error's line, led by the input it is about when it does not name it already."""
    text = str(exc)
    name = str(path)
    if text.startswith(name) or text.startswith(Path(name).name):
        return text
    return f"{name}: {text}"


def _print_metrics(report, sim) -> None:
    """The twin run's figures; with a baseline, the uncompensated run's beside them."""
    from trajgen.report import metric_rows

    m = sim.metrics
    base = getattr(sim, "baseline", None)
    line = (f"{report}: contour error max {m['contour_error_max_um']:.4g} um, rms "
            f"{m['contour_error_rms_um']:.4g} um (Wen's estimate max "
            f"{m['contour_error_wen_max_um']:.4g} um); tool tracking error max "
            f"{m['tcp_tracking_error_max_um']:.4g} um")
    runs = [("commands", sim)]
    if base is not None:
        b = base.metrics
        cut = [100 * (1 - m[k] / b[k]) if b[k] else 0.0
               for k in ("contour_error_max_um", "contour_error_rms_um")]
        line += (f"; uncompensated max {b['contour_error_max_um']:.4g} um, rms "
                 f"{b['contour_error_rms_um']:.4g} um (cut {cut[0]:.1f} % / {cut[1]:.1f} %)")
        runs = [("uncompensated", base), ("compensated", sim)]
    typer.echo(line)
    for row in metric_rows(runs):
        if not row["key"].endswith("_tracking_error_max") or row["key"].startswith("tcp"):
            continue
        axis = row["key"].split("_", 1)[0]
        unit = "um" if row["unit"] == "µm" else row["unit"]
        text = f"  {axis}: tracking error max {row['values'][-1]:.4g} {unit}"
        if len(row["values"]) == 2:
            text += f" (uncompensated {row['values'][0]:.4g} {unit})"
        typer.echo(text)
    if (Path(report) / "index.html").exists():
        typer.echo(f"  report: {Path(report) / 'index.html'}")


def _print_summary(path: Path, result) -> None:
    s = result.summary
    status = "limits exceeded" if result.exceeded else "ok"
    typer.echo(f"{path}: {status}: {s['moves']} moves, path {s['path_length_mm']:.3f} mm, "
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


def _compensated(summary: dict) -> str:
    """``inverse`` or ``compensate none: the machine has no servo models``."""
    name, reason = summary["compensate"], summary.get("compensate_reason", "")
    return name if name != "none" or reason == "requested" else f"compensate none: {reason}"


def _convert_options(*, period, retime, compensate, limit, timing_limit, blend_tol,
                     blend_tol_rot, **rest):
    """The ConvertOptions of the command line (usage errors name the option)."""
    import math

    from trajgen.options import OptionsError, build

    _check_choice("--retime", retime, RETIME_CHOICES)
    _check_choice("--compensate", compensate, COMPENSATE_CHOICES)
    if not period > 0:
        raise typer.BadParameter("--period must be > 0")
    try:
        return build(period=period, retime=retime, compensate=compensate,
                     limits=_parse_limits(limit),
                     timing_limits=_parse_pairs(timing_limit, "--timing-limit",
                                                "AXIS.QUANTITY=NUMBER (e.g. C.j_max=1800)"),
                     blend_tol=blend_tol,
                     blend_tol_rot=None if blend_tol_rot is None else math.radians(blend_tol_rot),
                     **rest)
    except OptionsError as exc:
        raise typer.BadParameter(str(exc)) from None


def _check_choice(option: str, value: str, choices: list[str]) -> None:
    if value not in choices:
        raise typer.BadParameter(f"{option} {value!r}: choose one of {', '.join(choices)}")


from cli.machine_cmd import machine_app  # noqa: E402

app.add_typer(machine_app, name="machine")


def _spawn_safe_main() -> None:
    """Let batch's spawned workers start under any launcher: a worker re-runs the parent's
    ``__main__``, and a launcher script without an ``if __name__ == "__main__"`` guard would
    run the command again inside every worker. With a module name to go by, a worker imports
    this module instead (whose guard holds)."""
    launcher = sys.modules.get("__main__")
    if launcher is not None and getattr(launcher, "__spec__", None) is None \
            and getattr(launcher, "__file__", None):
        import importlib.util

        launcher.__spec__ = importlib.util.find_spec(__name__)


def main() -> None:
    """Console-script entry point."""
    _spawn_safe_main()
    try:
        app()
    except KeyboardInterrupt:
        _err("trajgen: interrupted")
        sys.exit(130)


if __name__ == "__main__":
    main()
