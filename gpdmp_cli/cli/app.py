"""The ``gpdmp`` command: a thin typer layer over the pure functions of the package.

Each subcommand lives in its own module (options -> one ``gpdmp_cli.pipeline`` call -> text)
and is registered here; no subcommand module imports another. Only this layer turns a
``GpdmpError`` into a one-line message on stderr and a non-zero exit code (``cli.common``).
"""

from __future__ import annotations

import atexit
import contextlib
import os
import signal
import sys
from typing import NoReturn


def _signal_exit(signum: int, frame: object) -> None:
    """SIGINT / SIGTERM outside a command's own handling (``cli.common.guarded``): while
    Python imports the CLI (~0.1 s: each command imports its pipeline itself, inside
    ``cli.common.guarded``) and after the command has ended. Nothing is written
    then, so the process ends at once: "interrupted", exit 130 / 143 — or, if the command
    has published its outputs, "outputs complete; interrupted after publishing", exit 0.
    Self-contained: it may run before any other module is imported."""
    # the module may be half-imported (the signal landed inside its import): then nothing is done
    complete = getattr(sys.modules.get("gpdmp_cli.io.atomic"), "outputs_complete", None)
    done = complete is not None and complete() is not None
    name = "SIGTERM" if signum == signal.SIGTERM else "SIGINT"
    if done:  # the text of cli.common.AFTER_PUBLISHING (not imported yet, perhaps)
        line = f"outputs complete; interrupted after publishing ({name})"
    else:
        line = "interrupted" if signum == signal.SIGINT else "interrupted (SIGTERM)"
    with contextlib.suppress(OSError, ValueError):  # a closed or broken stdout
        sys.stdout.flush()
    os.write(2, (line + "\n").encode())
    os._exit(0 if done else 128 + signum)


# The gpdmp command itself (not a test or a program that imports this module): the exit
# codes of docs/reliability.md hold from here, before the heavy imports below.
if os.path.basename(sys.argv[0]) == "gpdmp":
    if signal.getsignal(signal.SIGINT) != signal.SIG_IGN:  # SIG_IGN: the caller's choice
        signal.signal(signal.SIGINT, _signal_exit)
    signal.signal(signal.SIGTERM, _signal_exit)

# One BLAS thread unless the user says otherwise: on a 2-core machine two BLAS threads that
# compete with any other process made a Cholesky inverse 26x slower (see docs/model.md,
# 'The replay loop').
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import typer

from gpdmp_cli._version import __version__
from gpdmp_cli.cli import inspect, plot, record, replay, train, view, warm_up
from gpdmp_cli.cli.common import AFTER_PUBLISHING
from gpdmp_cli.io.atomic import outputs_complete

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
app.command("view", short_help="Open a .rrd in Rerun's viewer (needs a display).")(view.view)
app.command("warm-up", short_help="Compile the kernels once, so the first replay starts warm.")(
    warm_up.warm_up
)
app.add_typer(plot.plot_app, name="plot", short_help="Figures and the report (PNG, PDF, SVG).")


def main() -> None:
    """The ``gpdmp`` console script. Once the command has ended, SIGINT and SIGTERM are
    ignored (Python's shutdown restores the default handlers, and the process would die of a
    signal after its work was done): the exit code is the command's, and a signal that came
    as it ended is reported as after publishing."""
    code: int | str | None = 0
    held = {signal.SIGINT, signal.SIGTERM}
    try:
        app()
    except SystemExit as exc:
        code = exc.code
    finally:
        signal.pthread_sigmask(signal.SIG_BLOCK, held)
    came = signal.sigpending() & held
    for sig in held:  # process-wide: a signal sent to another thread is ignored too
        signal.signal(sig, signal.SIG_IGN)
    if came and code in (0, None) and outputs_complete() is not None:
        name = "SIGTERM" if signal.SIGTERM in came else "SIGINT"
        typer.echo(f"{AFTER_PUBLISHING} ({name})", err=True)
    _exit(code)


def _exit(code: int | str | None) -> NoReturn:
    """End the process with ``code`` as ``sys.exit`` would, without the interpreter's
    teardown: the exit handlers run (atexit: Rerun's flush, the thread pools' joins) and the
    standard streams are flushed, but nothing is freed object by object. With every file
    closed and published by then, that teardown changes nothing on disk and took 0.4-0.6 s
    after a 2.5-3 s warm ``gpdmp replay`` of Exp 2 (numba's compiled code, Pinocchio's
    models, the modules). Only the console script does this: ``app`` run in a test process
    returns as before."""
    if code is None:
        status = 0
    elif isinstance(code, int):
        status = code & 0xFF
    else:  # sys.exit("message"): the message on stderr, status 1
        print(code, file=sys.stderr)
        status = 1
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe: the status still counts
            pass
    os._exit(status)
