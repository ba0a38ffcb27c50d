"""What every ``gpdmp`` subcommand shares: ``guarded`` turns a ``GpdmpError`` or an
``OSError`` (disk full, permission, not a folder) into a one-line message on stderr and exit
code 1, SIGINT and SIGTERM into "interrupted" and exit 130 / 143 (the outputs' temp files are
removed on the way out, ``io.atomic``) — or, once the outputs are published, into "outputs
complete; interrupted after publishing" and exit 0 —, and prints every ``GpdmpWarning`` as one
"warning: ..." line as it is raised. Only the CLI does this; the library raises and warns.
"""

from __future__ import annotations

import contextlib
import functools
import os
import signal
import sys
import threading
import warnings
from collections.abc import Callable
from typing import Any

import typer

from gpdmp_cli.errors import GpdmpError, GpdmpWarning, os_error_line
from gpdmp_cli.io.atomic import forget_runs, outputs_complete

#: The help of every command's --force.
FORCE_HELP = (
    "Replace an output file that is read-only (it keeps its mode); without it such a file is "
    "refused. Folders, devices and the command's own inputs are never replaced."
)
EXIT_ERROR = 1
EXIT_SIGINT = 128 + signal.SIGINT  # 130
EXIT_SIGTERM = 128 + signal.SIGTERM  # 143
EXIT_SIGPIPE = 128 + signal.SIGPIPE  # 141


class Terminated(BaseException):
    """Raised in the main thread when the process receives SIGTERM (like KeyboardInterrupt for
    SIGINT), so that every ``with`` block unwinds and removes its temp files."""


#: Modules whose Python code an interrupt must not be raised in (``_on_signal``).
_UNINTERRUPTIBLE = ("numba.", "llvmlite.")


def _in_compiler(frame: Any) -> bool:
    """True if ``frame`` or one of its callers runs numba's or llvmlite's Python code."""
    while frame is not None:
        name = str(frame.f_globals.get("__name__", ""))
        if name in ("numba", "llvmlite") or name.startswith(_UNINTERRUPTIBLE):
            return True
        frame = frame.f_back
    return False


def _on_signal(signum: int, frame: Any) -> None:
    """SIGINT -> KeyboardInterrupt, SIGTERM -> Terminated in the main thread, except while
    numba compiles or loads a cached kernel: there LLVM calls back into Python (the object
    cache's ctypes callbacks), and an exception raised inside such a callback is swallowed
    and hands LLVM an invalid buffer — the process dies of SIGSEGV (seen once in ~2 000 random
    SIGINTs of ``gpdmp train``). The signal is then sent again after RESEND_DELAY_S, until it
    lands outside."""
    if _in_compiler(frame):
        _resend(signal.Signals(signum))
        return
    if signum == signal.SIGTERM:
        raise Terminated
    raise KeyboardInterrupt


def _resend(sig: signal.Signals) -> None:
    """Send ``sig`` to this process again after RESEND_DELAY_S, from another thread."""
    resend = threading.Timer(RESEND_DELAY_S, os.kill, args=(os.getpid(), sig))
    resend.daemon = True  # the delay lets the caller return before the signal arrives
    _RESENDS.append(resend)
    resend.start()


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
_PYTHON_UNRAISABLEHOOK = sys.unraisablehook
#: An interrupt that could not be raised is sent again after this delay [s].
RESEND_DELAY_S = 0.05
_RESENDS: list[threading.Timer] = []  # cancelled once the command has ended


def _unraisable(info: Any) -> None:
    """sys.unraisablehook: an interrupt that landed where Python cannot raise it (a weakref
    callback or __del__ during garbage collection; Python would print "Exception ignored in
    ..." and go on) is sent again, from another thread once this hook has returned, so that
    it is raised in the main thread at its next ordinary step; anything else as Python
    reports it."""
    exc = info.exc_value
    if isinstance(exc, (KeyboardInterrupt, Terminated)):
        _resend(signal.SIGTERM if isinstance(exc, Terminated) else signal.SIGINT)
        return
    _PYTHON_UNRAISABLEHOOK(info)


def _interrupt_cause(exc: BaseException) -> type[BaseException] | None:
    """KeyboardInterrupt or Terminated if one of them is in the chain of causes of ``exc``."""
    seen: set[int] = set()
    e: BaseException | None = exc
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        if isinstance(e, (KeyboardInterrupt, Terminated)):
            return type(e)
        e = e.__cause__ or e.__context__
    return None


#: What a signal that arrives once the command's outputs are published prints (exit 0).
AFTER_PUBLISHING = "outputs complete; interrupted after publishing"


def _interrupted(kind: type[BaseException]) -> None:
    """Print "interrupted" and exit 130 (SIGINT) or 143 (SIGTERM); once the command's outputs
    are published (``io.atomic.outputs_complete``), say so and exit 0: its work is done."""
    if outputs_complete() is not None:
        name = "SIGTERM" if issubclass(kind, Terminated) else "SIGINT"
        typer.echo(f"{AFTER_PUBLISHING} ({name})", err=True)
        raise typer.Exit(0) from None
    if issubclass(kind, Terminated):
        typer.echo("interrupted (SIGTERM)", err=True)
        raise typer.Exit(EXIT_SIGTERM) from None
    typer.echo("interrupted", err=True)
    raise typer.Exit(EXIT_SIGINT) from None


def guarded(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn GpdmpError (and a few OS errors) into a one-line message and exit code 1; print
    every GpdmpWarning as it is raised."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        main = threading.current_thread() is threading.main_thread()
        previous = signal.signal(signal.SIGTERM, _on_signal) if main else None
        previous_int = signal.getsignal(signal.SIGINT) if main else None
        if main and previous_int != signal.SIG_IGN:  # SIG_IGN: the caller's (nohup, a job)
            signal.signal(signal.SIGINT, _on_signal)
        hook = sys.unraisablehook
        forget_runs()
        if main:
            sys.unraisablehook = _unraisable
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("always", GpdmpWarning)
                warnings.showwarning = _show_warning
                return fn(*args, **kwargs)
        except GpdmpError as exc:
            fail(" ".join(str(exc).split()))
        except KeyboardInterrupt:
            _interrupted(KeyboardInterrupt)
        except Terminated:
            _interrupted(Terminated)
        except SystemError as exc:
            # a signal that arrives while numba's dispatcher runs Python code (loading a cached
            # kernel) comes out wrapped: "returned a result with an exception set"
            cause = _interrupt_cause(exc)
            if cause is None:
                raise
            _interrupted(cause)
        except BrokenPipeError:  # `gpdmp inspect F | head`: the reader left; say nothing
            with contextlib.suppress(OSError):
                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            raise typer.Exit(EXIT_SIGPIPE) from None
        except OSError as exc:
            fail(" ".join(os_error_line(exc).split()))
        finally:
            if main:
                signal.signal(signal.SIGTERM, previous)
                if previous_int is not None:
                    signal.signal(signal.SIGINT, previous_int)
                sys.unraisablehook = hook
                for resend in _RESENDS:  # the command has ended: too late to stop it
                    resend.cancel()
                _RESENDS.clear()
        return None

    return wrapper
