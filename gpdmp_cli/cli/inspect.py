"""``gpdmp inspect``: a file -> :func:`gpdmp_cli.io.inspect.describe` -> text."""

from __future__ import annotations

from pathlib import Path

import typer

from gpdmp_cli.cli.common import guarded
from gpdmp_cli.io.inspect import describe


@guarded
def inspect(
    file: Path = typer.Argument(..., help="A demos.h5, model.h5 or replay.h5 written by gpdmp."),
) -> None:
    """Show what a gpdmp file holds: its kind, attributes, groups and dataset shapes."""
    for line in describe(file):
        typer.echo(line)
