"""``gpdmp train``: options -> :func:`gpdmp_cli.pipeline.train.train_files` -> text."""

from __future__ import annotations

from pathlib import Path

import typer

from gpdmp_cli.cli.common import FORCE_HELP, guarded


@guarded
def train(
    demos: Path = typer.Argument(
        ..., help="Demonstration file written by `gpdmp record` (demos.h5)."
    ),
    config: Path | None = typer.Option(
        None,
        "--config",
        "-c",
        help="Config TOML ([dmp], [gp], [lwr], [cooperation], [[link]]). Default: the config "
        "stored in DEMOS.h5 by `gpdmp record`.",
    ),
    output: Path = typer.Option(
        Path("model.h5"), "--output", "-o", help="Model file to write (HDF5)."
    ),
    strict: bool = typer.Option(
        False,
        "--strict",
        help="Refuse a degenerate fit: any diagnosis (noise-dominated targets, a hyperparameter "
        "at a bound, a forcing term beyond its targets, a demonstration that ends moving, "
        "over-smoothing) is an error, and nothing is written.",
    ),
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
) -> None:
    """Fit one GP-DMP per agent (hyperparameters fixed or maximum likelihood) into a model file."""
    # imported here, not at the top: `gpdmp --help` and the other commands need none of it
    from gpdmp_cli.config import load_config
    from gpdmp_cli.pipeline.train import train_files

    cfg = load_config(config) if config is not None else None
    train_files(demos, cfg, output, typer.echo, strict=strict, force=force)
