"""``gpdmp plot``: the paper's figures from model and replay files, and a one-document report.

Subcommands (figures of [Fanger2016]): ``forcing`` (Fig. 1), ``reproduction`` (Figs. 2, 4, 7),
``cooperation`` (Fig. 4, lower), ``paths`` (Figs. 5, 9), ``formation`` (Fig. 8), ``kappa``
(Fig. 3); for a model with orientation (issue 20) ``orientation`` (the rotation coordinates and
the angle to the goal over time) and ``pose`` (each pose link's relative position and rotation
errors); and ``report`` (record, train, replay with none/constant/dynamic cooperation and every
figure in one PDF or HTML file). The output format is the suffix of ``-o``; a file is written
only once the figure is complete (atomically), so an error leaves nothing behind.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import typer

from gpdmp_cli.cli.common import FORCE_HELP, guarded
from gpdmp_cli.errors import ConfigError

plot_app = typer.Typer(
    name="plot",
    help="Figures of the paper from model and replay files (PNG, PDF or SVG), and a report.",
    no_args_is_help=True,
    add_completion=False,
    rich_markup_mode=None,
)

# The arguments and options several figures share, declared once; the commands that draw
# replays with their demonstrations (reproduction, paths) list the same ones by design.
_REPLAYS = typer.Argument(
    ..., metavar="REPLAY.h5", help="Replay files of one team (one line each)."
)
_MODEL = typer.Option(
    None,
    "--model",
    metavar="MODEL.h5",
    help="Model file with the demonstrations. Default: the model the replay names (root "
    "attribute model_file).",
)
_NO_DEMOS = typer.Option(False, "--no-demos", help="Do not draw the demonstrations.")
_LABELS = typer.Option(
    None,
    "--label",
    metavar="LABEL",
    help="Legend label of a replay, once per replay in order. Default: its cooperation.",
)
_DPI = typer.Option(150.0, "--dpi", metavar="DPI", help="Resolution of PNG output [dots per inch].")
_FORCE = typer.Option(False, "--force", help=FORCE_HELP)
_YSCALE = typer.Option(
    "auto",
    "--yscale",
    metavar="SCALE",
    help="linear | log | auto (log when the replays' peaks differ by more than 100x).",
)


def _output(default: str) -> Any:
    """The ``-o`` option of a figure: the file to write, ``default`` when not given."""
    return typer.Option(
        Path(default),
        "--output",
        "-o",
        metavar="FILE",
        help="File to write; the format comes from the suffix: .png, .pdf or .svg.",
    )


def _figure_format(
    output: Path, dpi: float, force: bool, inputs: Sequence[Path | None] = ()
) -> str:
    """The format of the figure file ``output`` (its suffix), after checking it (against the
    ``inputs`` too: a figure never replaces its data) and ``dpi``."""
    from gpdmp_cli.pipeline.plots import FIGURE_SUFFIXES, check_dpi, output_format

    named = {f"input {p}": p for p in inputs if p is not None}
    fmt = output_format(output, FIGURE_SUFFIXES, force, named)
    check_dpi(dpi)
    return fmt


# ----------------------------------------------------------------------------------- commands
# typer reads each command's options from its signature: the shared ones (replays, model,
# labels, output, dpi, force, yscale) repeat in the parameter lists by design, defined once
# above.
# Each command imports the pipeline it calls: `gpdmp --help` and the other commands need
# none of it (scipy, numba, h5py, matplotlib).


@plot_app.command("forcing", short_help="Forcing targets and the GP mean +- 2 sigma (Fig. 1).")
@guarded
def forcing(
    model: Path = typer.Argument(..., metavar="MODEL.h5", help="Model file from `gpdmp train`."),
    lwr: bool = typer.Option(
        False, "--lwr", help="Also draw an LWR baseline fitted on the model's targets."
    ),
    agent: list[str] | None = typer.Option(
        None, "--agent", metavar="NAME", help="Only this agent (repeat for several)."
    ),
    output: Path = _output("forcing.png"),
    dpi: float = _DPI,
    force: bool = _FORCE,
) -> None:
    """Forcing targets and the trained mean +- 2 sigma over the log-phase and the phase, per
    agent and dimension (Fig. 1 of the paper)."""
    from gpdmp_cli.pipeline.plots import position_unit, save_figure
    from gpdmp_cli.pipeline.replay import read_checked_model
    from gpdmp_cli.viz.figures import forcing_figure
    from gpdmp_cli.viz.plotdata import forcing_curves

    fmt = _figure_format(output, dpi, force, [model])
    team = read_checked_model(model)
    agents = list(team.agents)
    if agent:
        unknown = [n for n in agent if n not in team.names]
        if unknown:
            raise ConfigError(f"--agent {unknown[0]!r}: the model's agents are {list(team.names)}")
        agents = [a for a in agents if a.name in agent]
    fig = forcing_figure([forcing_curves(a, lwr=lwr) for a in agents],
                         unit=position_unit(team, []))  # fmt: skip
    save_figure(fig, output, fmt, dpi, typer.echo, force)


@plot_app.command(
    "reproduction", short_help="Positions over time with the demonstrations (Figs. 2, 4, 7)."
)
@guarded
def reproduction(
    replays: list[Path] = _REPLAYS,
    model: Path | None = _MODEL,
    no_demos: bool = _NO_DEMOS,
    label: list[str] | None = _LABELS,
    output: Path = _output("reproduction.png"),
    dpi: float = _DPI,
    force: bool = _FORCE,
) -> None:
    """Position over time per dimension with the demonstrations, one line per replay (Figs. 2,
    4, 7); tool positions for robot replays."""
    from gpdmp_cli.pipeline.plots import (
        demos_for,
        position_unit,
        read_runs,
        run_labels_for,
        save_figure,
    )
    from gpdmp_cli.viz.figures import reproduction_figure

    fmt = _figure_format(output, dpi, force, [*replays, model])
    runs = read_runs(replays)
    labels = run_labels_for(runs, label)
    team, demos, scale = demos_for(runs, model, no_demos)
    fig = reproduction_figure(runs, labels, demos, position_unit(team, runs), scale)
    save_figure(fig, output, fmt, dpi, typer.echo, force)


@plot_app.command("orientation", short_help="Tool orientation over time with the demonstrations.")
@guarded
def orientation(
    replays: list[Path] = _REPLAYS,
    model: Path | None = _MODEL,
    no_demos: bool = _NO_DEMOS,
    label: list[str] | None = _LABELS,
    output: Path = _output("orientation.png"),
    dpi: float = _DPI,
    force: bool = _FORCE,
) -> None:
    """Per agent with orientation: the rotation coordinates e = log(R G^T) [deg] and the angle
    to the goal orientation over time, with the demonstrations', one line per replay; the
    orientation of the tool reached by the arm (forward kinematics) for robot replays."""
    from gpdmp_cli.pipeline.plots import demos_for, read_runs, run_labels_for, save_figure
    from gpdmp_cli.viz.figures import orientation_figure
    from gpdmp_cli.viz.orientation import oriented_agents

    fmt = _figure_format(output, dpi, force, [*replays, model])
    runs = read_runs(replays)
    oriented_agents(runs[0])  # a position-only replay: one line that says so, before the model
    labels = run_labels_for(runs, label)
    _team, demos, scale = demos_for(runs, model, no_demos)
    fig = orientation_figure(runs, labels, demos, scale)
    save_figure(fig, output, fmt, dpi, typer.echo, force)


@plot_app.command(
    "cooperation", short_help="kappa, sigma_hat, eta and the leader over time (Fig. 4)."
)
@guarded
def cooperation(
    replay: Path = typer.Argument(..., metavar="REPLAY.h5", help="Replay file."),
    label: str | None = typer.Option(
        None, "--label", metavar="LABEL", help="Name of the replay in the title."
    ),
    output: Path = _output("cooperation.png"),
    dpi: float = _DPI,
    force: bool = _FORCE,
) -> None:
    """Coupling gain kappa_i(t), uncertainty sigma_hat_i(t), eta_i(t) and who leads when (Fig.
    4, lower part)."""
    from gpdmp_cli.io.replay_file import read_replay
    from gpdmp_cli.pipeline.plots import save_figure
    from gpdmp_cli.viz.figures import cooperation_figure

    fmt = _figure_format(output, dpi, force, [replay])
    run = read_replay(replay)
    fig = cooperation_figure(run, label or run.cooperation)
    save_figure(fig, output, fmt, dpi, typer.echo, force)


@plot_app.command("paths", short_help="Paths of the team in space with the formation (Figs. 5, 9).")
@guarded
def paths(
    replays: list[Path] = _REPLAYS,
    plane: str | None = typer.Option(
        None,
        "--plane",
        metavar="PLANE",
        help="xy | yx | xz | zx | yz | zy (horizontal axis first) | 3d. Default: the two "
        "dimensions the agents move the most in.",
    ),
    instants: int = typer.Option(
        5, "--instants", metavar="N", help="Draw the formation at N instants (0 to 50)."
    ),
    model: Path | None = _MODEL,
    no_demos: bool = _NO_DEMOS,
    label: list[str] | None = _LABELS,
    output: Path = _output("paths.png"),
    dpi: float = _DPI,
    force: bool = _FORCE,
) -> None:
    """Spatial paths of the team with the demonstrations and the formation at a few instants
    (Figs. 5, 9); 2-D and 3-D positions."""
    from gpdmp_cli.pipeline.plots import (
        demos_for,
        position_unit,
        read_runs,
        run_labels_for,
        save_figure,
    )
    from gpdmp_cli.viz.figures import paths_figure
    from gpdmp_cli.viz.plotdata import plane_axes

    fmt = _figure_format(output, dpi, force, [*replays, model])
    if not 0 <= instants <= 50:
        raise ConfigError(f"--instants must be between 0 and 50, got {instants}")
    runs = read_runs(replays)
    motion = np.max([np.ptp(a.position, axis=0) for r in runs for a in r.agents], axis=0)
    dims = plane_axes(plane.lower() if plane else None, motion)
    labels = run_labels_for(runs, label)
    team, demos, scale = demos_for(runs, model, no_demos)
    t_end = max(a.duration for a in team.agents) * scale if team is not None else None
    fig = paths_figure(
        runs, labels, demos, position_unit(team, runs), dims, n_instants=instants, t_end=t_end
    )
    save_figure(fig, output, fmt, dpi, typer.echo, force)


@plot_app.command("formation", short_help="Formation error per link over time (Fig. 8).")
@guarded
def formation(
    replays: list[Path] = _REPLAYS,
    yscale: str = _YSCALE,
    label: list[str] | None = _LABELS,
    output: Path = _output("formation.png"),
    dpi: float = _DPI,
    force: bool = _FORCE,
) -> None:
    """Formation error |‖x_i - x_j‖ - d_ij| over time per link, one line per replay (Fig. 8)."""
    from gpdmp_cli.pipeline.plots import position_unit, read_runs, run_labels_for, save_figure
    from gpdmp_cli.viz.figures import formation_figure

    fmt = _figure_format(output, dpi, force, replays)
    runs = read_runs(replays)
    labels = run_labels_for(runs, label)
    fig = formation_figure(runs, labels, position_unit(None, runs), yscale)
    save_figure(fig, output, fmt, dpi, typer.echo, force)


@plot_app.command("pose", short_help="Relative position and rotation errors of each pose link.")
@guarded
def pose(
    replays: list[Path] = _REPLAYS,
    model: Path | None = _MODEL,
    yscale: str = _YSCALE,
    label: list[str] | None = _LABELS,
    output: Path = _output("pose.png"),
    dpi: float = _DPI,
    force: bool = _FORCE,
) -> None:
    """Per pose link: the relative position error (mm for arms) and the relative rotation
    error [deg] of the reached tool poses over time, one line per replay; the relative pose
    comes from the model (--model, default the one the replay names)."""
    from gpdmp_cli.pipeline.plots import (
        pose_errors_for,
        read_runs,
        run_labels_for,
        save_figure,
        team_for,
    )
    from gpdmp_cli.viz.figures import pose_figure

    fmt = _figure_format(output, dpi, force, [*replays, model])
    runs = read_runs(replays)
    labels = run_labels_for(runs, label)
    team = team_for(runs[0], model)
    fig = pose_figure(runs, labels, pose_errors_for(runs, team), yscale)
    save_figure(fig, output, fmt, dpi, typer.echo, force)


@plot_app.command("kappa", short_help="Heat map of kappa over two agents' sigma (Fig. 3).")
@guarded
def kappa(
    kappa_max: float = typer.Option(
        1.0, "--kappa-max", metavar="KAPPA", help="kappa_max of eq. (16) (> 0)."
    ),
    output: Path = _output("kappa.png"),
    dpi: float = _DPI,
    force: bool = _FORCE,
) -> None:
    """Heat map of kappa_i (eq. 16) over sigma_i and sigma_j for two agents (Fig. 3)."""
    from gpdmp_cli.pipeline.plots import save_figure
    from gpdmp_cli.viz.figures import kappa_figure
    from gpdmp_cli.viz.plotdata import kappa_grid

    fmt = _figure_format(output, dpi, force, ())
    sigma, K = kappa_grid(kappa_max)
    save_figure(kappa_figure(sigma, K, kappa_max), output, fmt, dpi, typer.echo, force)


@plot_app.command(
    "report", short_help="Record, train, replay a scenario; every figure in one file."
)
@guarded
def report(
    config: Path = typer.Argument(..., metavar="CONFIG.toml", help="The scenario's config file."),
    output: Path = typer.Option(
        Path("report.pdf"),
        "--output",
        "-o",
        help="Report to write: .pdf (one page per figure) or .html (figures embedded).",
    ),
    dt: float | None = typer.Option(
        None, "--dt", metavar="SECONDS", help="Replay step [s]. Default: the config's [replay] dt."
    ),
    cache: Path | None = typer.Option(
        None,
        "--cache",
        metavar="DIR",
        help="Where demos, model and replays are kept between runs. Default: <output>_cache "
        "beside the output.",
    ),
    fresh: bool = typer.Option(False, "--fresh", help="Recompute even what is in the cache."),
    force: bool = _FORCE,
) -> None:
    """Record, train and replay a scenario with none, constant and dynamic cooperation, and
    write every figure and the metrics table into one PDF or HTML document."""
    from gpdmp_cli.pipeline.report import report_files

    report_files(config, output, dt=dt, cache=cache, fresh=fresh, echo=typer.echo, force=force)
