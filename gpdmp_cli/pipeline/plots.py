"""The plot workflow's plumbing, shared by the ``gpdmp plot`` commands and the report: the
output format from a file name, replay files of one team, the model with their
demonstrations, legend labels, the position unit, the pose links' errors, and writing a figure
atomically."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.core.team.model import TeamModel
from gpdmp_cli.errors import ConfigError, GpdmpError, ModelFileError
from gpdmp_cli.io.atomic import Output, OutputRun, check_outputs, write_bytes_atomic
from gpdmp_cli.io.model import read_model
from gpdmp_cli.io.replay_file import ReplayData, read_replay

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from gpdmp_cli.viz.plotdata import PoseErrors

FIGURE_SUFFIXES = ("png", "pdf", "svg")
REPORT_SUFFIXES = ("pdf", "html")


def output_format(
    output: Path,
    allowed: Sequence[str],
    force: bool = False,
    inputs: Mapping[str, Path] | None = None,
) -> str:
    """The format named by the suffix of ``output``; ConfigError when unknown, OutputError
    when it cannot be written there (``io.atomic.check_outputs``: checked before plotting)."""
    fmt = output.suffix.lower().lstrip(".")
    if fmt not in allowed:
        names = ", ".join(f".{a}" for a in allowed[:-1]) + f" or .{allowed[-1]}"
        got = f"unknown format {output.suffix!r}" if output.suffix else "no suffix"
        raise ConfigError(f"-o {output}: {got}; give a file name ending in {names}")
    if output.is_dir():
        raise ConfigError(f"-o {output} is a folder; give a file name such as {output / 'a.png'}")
    if not output.resolve().parent.is_dir():
        raise ConfigError(f"cannot write {output}: folder {output.parent} does not exist")
    check_outputs([Output("-o", output)], inputs or {}, force)
    return fmt


def check_dpi(dpi: float) -> None:
    if not (np.isfinite(dpi) and 10 <= dpi <= 1200):
        raise ConfigError(f"--dpi must be between 10 and 1200, got {dpi}")


def save_figure(
    fig: Figure,
    output: Path,
    fmt: str,
    dpi: float,
    echo: Callable[[str], None],
    force: bool = False,
) -> None:
    """Render ``fig`` in ``fmt`` at ``dpi`` and write it to ``output`` atomically (force:
    replace a read-only file, keeping its mode)."""
    from gpdmp_cli.viz.figures import figure_bytes

    data = figure_bytes(fig, fmt, dpi)
    with OutputRun([Output("-o", output)], force=force):
        write_bytes_atomic(output, data)
    echo(f"wrote {output}")


def read_runs(paths: Sequence[Path]) -> list[ReplayData]:
    """Read replay files of one team (same agents, same dimensions)."""
    runs = [read_replay(p) for p in paths]
    for r in runs[1:]:
        if r.names != runs[0].names or r.n_dims != runs[0].n_dims:
            raise ConfigError(
                f"{r.path} and {runs[0].path} are replays of different teams (agents "
                f"{list(r.names)}, {r.n_dims}-D vs {list(runs[0].names)}, {runs[0].n_dims}-D); "
                "plot them separately"
            )
    return runs


def team_for(run: ReplayData, model: Path | None) -> TeamModel:
    """The model with the demonstrations of ``run``: ``model``, or the file the replay names."""
    if model is None:
        if not run.model_file:
            raise ModelFileError(f"{run.path} names no model file; pass --model MODEL.h5")
        model = Path(run.model_file)
        if not model.is_file():
            raise ModelFileError(
                f"{run.path} was replayed from {model}, which does not exist (moved?); pass "
                "--model MODEL.h5"
            )
    team = read_model(model)
    if set(team.names) != set(run.names):
        raise ModelFileError(
            f"{model} has agents {list(team.names)} but {run.path} has {list(run.names)}; pass "
            "the model the replay was made from"
        )
    for a in team.agents:
        if a.n_dims != run.n_dims:
            raise ModelFileError(
                f"{model}: agent {a.name!r} is {a.n_dims}-D but {run.path} has {run.n_dims}-D "
                "positions; pass the model the replay was made from"
            )
    return team


def run_labels_for(runs: Sequence[ReplayData], given: list[str] | None) -> list[str]:
    """--label values, or labels derived from the schemes (and regressors) of the replays."""
    from gpdmp_cli.viz.plotdata import run_labels

    if given:
        if len(given) != len(runs):
            raise ConfigError(
                f"--label given {len(given)} time(s) for {len(runs)} replay file(s); give one "
                "per replay, in order"
            )
        return list(given)
    schemes = [r.cooperation for r in runs]
    regs: list[str | None] | None = None
    if len(set(schemes)) < len(schemes):
        regs = []
        for r in runs:
            mf = Path(r.model_file) if r.model_file else None
            regs.append(read_model(mf).agents[0].regressor if mf and mf.is_file() else None)
    return run_labels(schemes, [r.path.stem for r in runs], regs)


def position_unit(team: TeamModel | None, runs: Sequence[ReplayData]) -> str:
    """The position unit: "m" for robot agents (tool positions), else the recordings' "units".
    Without ``team``, the model the first replay names is consulted if it still exists."""
    if team is None and not any(r.has_robots for r in runs) and runs[0].model_file:
        try:
            team = read_model(runs[0].model_file)
        except GpdmpError:
            team = None  # the unit is a label: a moved model file is no reason to fail
    robots = (team is not None and team.has_robots) or any(r.has_robots for r in runs)
    return "m" if robots else "units"


def demos_for(
    runs: Sequence[ReplayData], model: Path | None, no_demos: bool
) -> tuple[TeamModel | None, dict[str, tuple[Demonstration, ...]] | None, float]:
    """The model (``model`` or the one the first replay names), its demonstrations per agent
    and the replay's time scale (tau_replay / tau_train); (None, None, 1) with ``no_demos``."""
    if no_demos:
        return None, None, 1.0
    team = team_for(runs[0], model)
    scale = runs[0].tau / team.agents[0].params.tau
    return team, {a.name: a.demos for a in team.agents}, scale


def pose_errors_for(runs: Sequence[ReplayData], team: TeamModel) -> list[PoseErrors]:
    """Each replay's pose link errors over time (``viz.plotdata.pose_link_errors``) with the
    relative poses of ``team``, the model the replays were made from."""
    from gpdmp_cli.viz.plotdata import pose_link_errors

    unit = position_unit(team, runs)
    return [pose_link_errors(r, team.cooperation, unit) for r in runs]
