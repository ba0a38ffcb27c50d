"""``gpdmp record``: options -> :func:`gpdmp_cli.pipeline.record.record_files` -> text."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from gpdmp_cli.cli.common import FORCE_HELP, guarded
from gpdmp_cli.errors import ConfigError

_CONFIG = typer.Argument(
    metavar="CONFIG.toml",
    show_default=False,
    help=(
        "The gpdmp config file: its agent tables name each agent and its recording(s) "
        "(Cartesian CSV with columns t in s; x, y, z in m; optional qw, qx, qy, qz, the "
        "tool's orientation in the world frame as a quaternion of any sign and norm; optional "
        "fx, fy, fz or f in N; or joint CSV, FRI CSV, ROS bags, HDF5 with a robot model, whose "
        "forward kinematics gives the orientation; paths relative to the config file), and "
        "its record table sets the preprocessing."
    ),
)
_OUTPUT = typer.Option(
    "-o",
    "--output",
    metavar="DEMOS.h5",
    help=(
        "The demonstration file to write (HDF5). An existing file is replaced once the "
        "new one is complete."
    ),
)
_RATE = typer.Option(
    "--rate",
    metavar="HZ",
    show_default=False,
    help=(
        "Resample every recording to this rate, in Hz, before smoothing. Overrides "
        "rate in the record table; default: keep the recorded samples."
    ),
)
_FORCE_THRESHOLD = typer.Option(
    "--force-threshold",
    metavar="NEWTONS",
    show_default=False,
    help=(
        "Train only on samples whose external force norm exceeds this, in N. Overrides "
        "force_threshold in the record table (default 1 N); recordings without force "
        "columns keep every sample."
    ),
)
_SMOOTH_WINDOW = typer.Option(
    "--smooth-window",
    metavar="SECONDS",
    show_default=False,
    help=(
        "Width of the centred moving average on the positions, in s; 0 for none. "
        "Overrides smooth_window in the record table (default 0)."
    ),
)
_REPORT = typer.Option(
    "--report",
    help=(
        "Also print what the ingest did to each recording: format, samples and time "
        "span, rates per stream, stamp repairs, resampling, derivative, idle trim, "
        "force-filter segments."
    ),
)


@guarded
def record(
    config: Annotated[Path, _CONFIG],
    output: Annotated[Path, _OUTPUT] = Path("demos.h5"),
    rate: Annotated[float | None, _RATE] = None,
    force_threshold: Annotated[float | None, _FORCE_THRESHOLD] = None,
    smooth_window: Annotated[float | None, _SMOOTH_WINDOW] = None,
    report: Annotated[bool, _REPORT] = False,
    force: Annotated[bool, typer.Option("--force", help=FORCE_HELP)] = False,
) -> None:
    """Read, resample, smooth, differentiate and force-filter recordings into DEMOS.h5."""
    # imported here, not at the top: `gpdmp --help` and the other commands need none of it
    from gpdmp_cli.config import load_config
    from gpdmp_cli.pipeline.record import record_files, with_record_overrides

    cfg = with_record_overrides(load_config(config), rate, force_threshold, smooth_window)
    if output.is_dir():
        raise ConfigError(
            f"--output {output} is a folder; give a file name such as {output / 'demos.h5'}"
        )
    record_files(cfg, output, typer.echo, report=report, force=force)
