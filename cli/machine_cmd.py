"""``trajgen machine ...``: machine-file tools. ``import`` writes a machine file from a LinuxCNC
configuration (:mod:`trajgen.linuxcnc_config`)."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

machine_app = typer.Typer(add_completion=False, no_args_is_help=True,
                          help="Machine files: import one from a LinuxCNC configuration.")


@machine_app.command("import")
def import_(
    config: Path = typer.Argument(..., help="LinuxCNC INI file."),
    output: Optional[Path] = typer.Option(None, "-o", "--output",
                                          help="Machine TOML to write (default: stdout)."),
    hal: List[Path] = typer.Option([], "--hal", help="HAL file with the kinematics' setp "
                                   "geometry (besides the INI's own HALFILEs)."),
    name: Optional[str] = typer.Option(None, "--name", help="Machine name."),
) -> None:
    """Write a trajgen machine file from CONFIG.ini; say what was mapped and assumed."""
    from cli.main import _err, _guarded

    with _guarded():
        import tomllib

        from trajgen.io import atomic_write
        from trajgen.linuxcnc_config import import_config
        from trajgen.machine import machine_from_dict

        result = import_config(config, hal, name)
        target = output.name if output else "<stdout>"
        machine_from_dict(tomllib.loads(result.toml), target)   # never write an invalid file
        if output is None:
            typer.echo(result.toml, nl=False)
        else:
            with atomic_write(output) as handle:
                handle.write(result.toml)
        report = [f"{config.name}: LinuxCNC {result.module} -> trajgen {result.kinematics}"
                  + (f", written to {output}" if output else "")]
        if result.servo_period is not None:
            report.append(f"  servo period {result.servo_period:g} s: convert with --period "
                          f"{result.servo_period:g}")
        report += [f"  note: {n}" for n in result.notes]
        report += [f"  assumed: {a}" for a in result.assumptions]
        for line in report:
            _err(line)
