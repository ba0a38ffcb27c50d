"""The ``gpdmp`` command: a thin typer layer over the pure functions of the package.

Each subcommand lives in its own module (options -> one ``gpdmp_cli.pipeline`` call -> text)
and is registered here; no subcommand module imports another. Only this layer turns a
``GpdmpError`` into a one-line message on stderr and a non-zero exit code (``cli.common``).
"""

from __future__ import annotations

import os

# One BLAS thread unless the user says otherwise: on a 2-core machine two BLAS threads that
# compete with any other process made a Cholesky inverse 26x slower (see the README).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import sys

import typer

from gpdmp_cli import __version__
from gpdmp_cli.cli import inspect, plot, record, replay, train

app = typer.Typer(
    name="gpdmp",
    help=(
        "Teach and replay cooperative robot-arm movements with Gaussian-Process Dynamic "
        "Movement Primitives and knowledge-based cooperation (Fanger et al., IROS 2016)."
    ),
    no_args_is_help=True,
    add_completion=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # help texts use [s], [Hz] for units: print them as written
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"gpdmp {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
) -> None:
    """gpdmp: record -> train -> replay."""


# The one-line summaries of `gpdmp --help` (click would cut each docstring at its first ".",
# e.g. at "(eq.").
app.command("record", short_help="Recordings -> demonstration file (demos.h5).")(record.record)
app.command("train", short_help="Demonstrations -> one GP-DMP per agent (model.h5).")(train.train)
app.command("replay", short_help="Cooperative replay, arms' IK, Rerun scene, metrics.")(
    replay.replay
)
app.command("inspect", short_help="What a gpdmp file holds.")(inspect.inspect)
app.add_typer(plot.plot_app, name="plot", short_help="Figures and the report (PNG, PDF, SVG).")


def main() -> None:
    try:
        app()
    except SystemExit:
        raise
    sys.exit(0)
