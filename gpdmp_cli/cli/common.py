"""What every ``gpdmp`` subcommand shares: ``guarded`` turns a ``GpdmpError`` (and a few OS
errors) into a one-line message on stderr and exit code 1, and prints every ``GpdmpWarning`` as
one "warning: ..." line as it is raised. Only the CLI does this; the library raises and warns.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Callable
from typing import Any

import typer

from gpdmp_cli.errors import GpdmpError, GpdmpWarning

EXIT_ERROR = 1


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
