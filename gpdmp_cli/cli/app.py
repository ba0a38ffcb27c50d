"""The ``gpdmp`` command: a thin typer layer over the pure functions of the package.

Each subcommand lives in its own module and is registered here. Only this layer turns a
``GpdmpError`` into a one-line message on stderr and a non-zero exit code.
"""

from __future__ import annotations

import os

# One BLAS thread unless the user says otherwise: on a 2-core machine two BLAS threads that
# compete with any other process made a Cholesky inverse 26x slower (see the README).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import functools
import sys
import warnings
from collections.abc import Callable
from typing import Any

import typer

from gpdmp_cli import __version__
from gpdmp_cli.errors import GpdmpError, GpdmpWarning

EXIT_ERROR = 1

app = typer.Typer(
    name="gpdmp",
    help=(
        "Teach and replay cooperative robot-arm movements with Gaussian-Process Dynamic "
        "Movement Primitives and knowledge-based cooperation (Fanger et al., IROS 2016)."
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # help texts use [s], [Hz] for units: print them as written
)


def fail(message: str) -> None:
    """Print a one-line error and exit non-zero."""
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(EXIT_ERROR)


def _show_warning(
    message: Warning | str, category: type[Warning], *args: Any, **kwargs: Any
) -> None:
    """Print a GpdmpWarning as one line on stderr ("warning: ..."); others as Python does."""
    if issubclass(category, GpdmpWarning):
        typer.echo(f"warning: {' '.join(str(message).split())}", err=True)
    else:
        _PYTHON_SHOWWARNING(message, category, *args, **kwargs)


_PYTHON_SHOWWARNING = warnings.showwarning


def guarded(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn GpdmpError (and a few OS errors) into a one-line message and exit code 1; print
    every GpdmpWarning as it is raised."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("always", GpdmpWarning)
                warnings.showwarning = _show_warning
                return fn(*args, **kwargs)
        except GpdmpError as exc:
            fail(" ".join(str(exc).split()))
        except KeyboardInterrupt:
            typer.echo("interrupted", err=True)
            raise typer.Exit(130) from None
        except (PermissionError, IsADirectoryError, FileNotFoundError) as exc:
            fail(f"{exc.strerror}: {exc.filename}")
        return None

    return wrapper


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


def _register() -> None:
    # modules register their commands on import
    from gpdmp_cli.cli import inspect, plot, record, replay, train  # noqa: F401


def main() -> None:
    _register()
    try:
        app()
    except SystemExit:
        raise
    sys.exit(0)
