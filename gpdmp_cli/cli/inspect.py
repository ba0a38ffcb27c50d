"""``gpdmp inspect``: a file -> :func:`gpdmp_cli.io.inspect.describe` -> text."""

from __future__ import annotations

from pathlib import Path

import typer

from gpdmp_cli.cli.common import guarded


@guarded
def inspect(
    file: Path = typer.Argument(
        ..., help="A demos.h5, model.h5, replay.h5 or replay.rrd written by gpdmp."
    ),
) -> None:
    """Show what a gpdmp file holds: its kind, attributes, groups and dataset shapes (a .rrd:
    its entities, time span and how to open it)."""
    if file.suffix == ".rrd":
        from gpdmp_cli.io.run_ids import run_id_of
        from gpdmp_cli.viz.rerun.rrd_info import describe_rrd

        lines = describe_rrd(file)
        run = run_id_of(file, ".rrd")
        lines.insert(1, f"  run id: {run}" if run else "  run id: none (not written by gpdmp?)")
    else:
        from gpdmp_cli.io.inspect import describe  # h5py: not for `gpdmp --help`

        lines = describe(file)
    for line in lines:
        typer.echo(line)
