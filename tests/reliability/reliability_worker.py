"""The child side of the fault-injection tests: ``gpdmp`` commands run in processes forked
from a forkserver that has imported gpdmp and compiled its kernels once, so that a trial costs
the command's own work (not the ~1.5 s start-up of a fresh interpreter).

``run_cli(args, log, kill_after_renames, cwd)`` runs one command in ``cwd`` with stdout and
stderr in ``log``
and exits with the command's exit code; ``kill_after_renames`` = k > 0 SIGKILLs the process
itself right after the k-th output has been renamed onto its target (the one window in which
only SIGKILL can leave a mixed set of outputs).
"""

from __future__ import annotations

import faulthandler
import os
import signal
import sys


def _warm() -> None:
    from gpdmp_cli.cli import app as _app  # noqa: F401  (imports every command)
    from gpdmp_cli.core.team.rollout import warm_up

    warm_up()


_warm()


def run_cli(args: list[str], log: str, kill_after_renames: int = 0, cwd: str = ".") -> None:
    """Run ``gpdmp *args`` in folder ``cwd`` in this (child) process; never returns."""
    os.chdir(cwd)
    fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    faulthandler.enable(all_threads=True)  # a crash prints every thread's stack to the log
    # the handlers the gpdmp console script installs before typer runs (cli.app): a signal
    # before the command's own handling (cli.common.guarded) ends the process at once. With
    # Python's default handler instead, a KeyboardInterrupt raised inside typer's parameter
    # set-up (pydantic's validators, imported there) was swallowed as "Exception ignored" and
    # the command ran on: the harness would test a CLI that users do not run.
    from gpdmp_cli.cli.app import _signal_exit

    signal.signal(signal.SIGINT, _signal_exit)
    signal.signal(signal.SIGTERM, _signal_exit)
    if kill_after_renames:
        from gpdmp_cli.io import atomic

        done = [0]
        publish_one = atomic._publish_one

        def publish_then_maybe_die(tmp: str, target: object) -> None:
            publish_one(tmp, target)  # type: ignore[arg-type]
            done[0] += 1
            if done[0] == kill_after_renames:
                os.kill(os.getpid(), signal.SIGKILL)

        atomic._publish_one = publish_then_maybe_die  # type: ignore[assignment]
    from gpdmp_cli.cli.app import app

    code = 0
    try:
        try:
            app(args, prog_name="gpdmp")
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        finally:  # a signal after the command's end is the harness's, not gpdmp's, to report
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    except KeyboardInterrupt:
        code = 128 + signal.SIGINT  # arrived between the command's end and the block above
        print("interrupted after the command (harness)", file=sys.stderr)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
