"""``gpdmp view``: open a Rerun recording (.rrd) in the viewer that comes with rerun-sdk."""

from __future__ import annotations

import subprocess
from pathlib import Path

import typer

from gpdmp_cli.cli.common import guarded
from gpdmp_cli.errors import ReplayError


@guarded
def view(
    file: Path = typer.Argument(
        Path("replay.rrd"), help="The .rrd to open (default: replay.rrd in the current folder)."
    ),
) -> None:
    """Open a .rrd in Rerun's viewer (the `rerun` executable beside this Python, else on PATH);
    it needs a display."""
    from gpdmp_cli.viz.rerun.sinks import viewer_executable

    if not file.is_file():
        raise ReplayError(f"{file}: no such file; write it with gpdmp replay (--rrd FILE)")
    viewer = viewer_executable()
    if viewer is None:
        raise ReplayError(
            "no `rerun` viewer executable found beside Python or on PATH; install rerun-sdk"
        )
    try:
        code = subprocess.call([viewer, str(file)])
    except OSError as exc:
        raise ReplayError(f"cannot start the viewer {viewer}: {exc.strerror}") from None
    if code != 0:
        raise ReplayError(f"the viewer {viewer} ended with exit code {code} (no display?)")
