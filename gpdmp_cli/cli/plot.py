"""``gpdmp plot``: the paper's figures from model and replay files, and a one-document report.

Subcommands (figures of [Fanger2016]): ``forcing`` (Fig. 1), ``reproduction`` (Figs. 2, 4, 7),
``cooperation`` (Fig. 4, lower), ``paths`` (Figs. 5, 9), ``formation`` (Fig. 8), ``kappa``
(Fig. 3), and ``report`` (record, train, replay with none/constant/dynamic cooperation and every
figure in one PDF or HTML file). The output format is the suffix of ``-o``; a file is written
only once the figure is complete (atomically), so an error leaves nothing behind.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import typer

from gpdmp_cli.cli.app import app, guarded
from gpdmp_cli.core.demo import Demonstration
from gpdmp_cli.core.model import TeamModel
from gpdmp_cli.errors import ConfigError, GpdmpError, ModelFileError
from gpdmp_cli.io.h5util import write_bytes_atomic
from gpdmp_cli.io.model import read_model
from gpdmp_cli.io.replay_read import ReplayData, read_replay
from gpdmp_cli.pipeline import CooperationFlags

if TYPE_CHECKING:
    from matplotlib.figure import Figure

plot_app = typer.Typer(
    name="plot",
    help="Figures of the paper from model and replay files (PNG, PDF or SVG), and a report.",
    no_args_is_help=True,
    add_completion=False,
    rich_markup_mode=None,
)
app.add_typer(plot_app, name="plot")

FIGURE_SUFFIXES = ("png", "pdf", "svg")
REPORT_SUFFIXES = ("pdf", "html")
REPORT_SCHEMES = ("none", "constant", "dynamic")

_OUT_HELP = "File to write; the format comes from the suffix: .png, .pdf or .svg."
_DPI_HELP = "Resolution of PNG output [dots per inch]."
_LABEL_HELP = "Legend label of a replay, once per replay in order. Default: its cooperation."
_MODEL_HELP = (
    "Model file with the demonstrations. Default: the model the replay names (root attribute "
    "model_file)."
)


def _quiet(_line: str) -> None:
    """An echo that drops the summaries of record/train/replay inside the report."""


def output_format(output: Path, allowed: Sequence[str]) -> str:
    """The format named by the suffix of ``output``; ConfigError when unknown or unwritable."""
    fmt = output.suffix.lower().lstrip(".")
    if fmt not in allowed:
        names = ", ".join(f".{a}" for a in allowed[:-1]) + f" or .{allowed[-1]}"
        got = f"unknown format {output.suffix!r}" if output.suffix else "no suffix"
        raise ConfigError(f"-o {output}: {got}; give a file name ending in {names}")
    if output.is_dir():
        raise ConfigError(f"-o {output} is a folder; give a file name such as {output / 'a.png'}")
    if not output.resolve().parent.is_dir():
        raise ConfigError(f"cannot write {output}: folder {output.parent} does not exist")
    return fmt


def _check_dpi(dpi: float) -> None:
    if not (np.isfinite(dpi) and 10 <= dpi <= 1200):
        raise ConfigError(f"--dpi must be between 10 and 1200, got {dpi}")


def _save(fig: Figure, output: Path, fmt: str, dpi: float) -> None:
    from gpdmp_cli.viz.figures import figure_bytes

    write_bytes_atomic(output, figure_bytes(fig, fmt, dpi))
    typer.echo(f"wrote {output}")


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


def _demos(
    runs: Sequence[ReplayData], model: Path | None, no_demos: bool
) -> tuple[TeamModel | None, dict[str, tuple[Demonstration, ...]] | None, float]:
    if no_demos:
        return None, None, 1.0
    team = team_for(runs[0], model)
    scale = runs[0].tau / team.agents[0].params.tau
    return team, {a.name: a.demos for a in team.agents}, scale


# ----------------------------------------------------------------------------------- commands


@plot_app.command("forcing")
@guarded
def forcing(
    model: Path = typer.Argument(..., metavar="MODEL.h5", help="Model file from `gpdmp train`."),
    lwr: bool = typer.Option(
        False, "--lwr", help="Also draw an LWR baseline fitted on the model's targets."
    ),
    agent: list[str] | None = typer.Option(
        None, "--agent", metavar="NAME", help="Only this agent (repeat for several)."
    ),
    output: Path = typer.Option(
        Path("forcing.png"), "--output", "-o", metavar="FILE", help=_OUT_HELP
    ),
    dpi: float = typer.Option(150.0, "--dpi", metavar="DPI", help=_DPI_HELP),
) -> None:
    """Forcing targets and the trained mean +- 2 sigma over the log-phase and the phase, per
    agent and dimension (Fig. 1 of the paper)."""
    from gpdmp_cli.viz.figures import forcing_figure
    from gpdmp_cli.viz.plotdata import forcing_curves

    fmt = output_format(output, FIGURE_SUFFIXES)
    _check_dpi(dpi)
    team = read_model(model)
    agents = list(team.agents)
    if agent:
        unknown = [n for n in agent if n not in team.names]
        if unknown:
            raise ConfigError(f"--agent {unknown[0]!r}: the model's agents are {list(team.names)}")
        agents = [a for a in agents if a.name in agent]
    _save(forcing_figure([forcing_curves(a, lwr=lwr) for a in agents]), output, fmt, dpi)


@plot_app.command("reproduction")
@guarded
def reproduction(
    replays: list[Path] = typer.Argument(
        ..., metavar="REPLAY.h5", help="Replay files of one team (one line each)."
    ),
    model: Path | None = typer.Option(None, "--model", metavar="MODEL.h5", help=_MODEL_HELP),
    no_demos: bool = typer.Option(False, "--no-demos", help="Do not draw the demonstrations."),
    label: list[str] | None = typer.Option(None, "--label", metavar="LABEL", help=_LABEL_HELP),
    output: Path = typer.Option(
        Path("reproduction.png"), "--output", "-o", metavar="FILE", help=_OUT_HELP
    ),
    dpi: float = typer.Option(150.0, "--dpi", metavar="DPI", help=_DPI_HELP),
) -> None:
    """Position over time per dimension with the demonstrations, one line per replay (Figs. 2,
    4, 7); tool positions for robot replays."""
    from gpdmp_cli.viz.figures import reproduction_figure

    fmt = output_format(output, FIGURE_SUFFIXES)
    _check_dpi(dpi)
    runs = read_runs(replays)
    labels = run_labels_for(runs, label)
    team, demos, scale = _demos(runs, model, no_demos)
    fig = reproduction_figure(runs, labels, demos, position_unit(team, runs), scale)
    _save(fig, output, fmt, dpi)


@plot_app.command("cooperation")
@guarded
def cooperation(
    replay: Path = typer.Argument(..., metavar="REPLAY.h5", help="Replay file."),
    label: str | None = typer.Option(
        None, "--label", metavar="LABEL", help="Name of the replay in the title."
    ),
    output: Path = typer.Option(
        Path("cooperation.png"), "--output", "-o", metavar="FILE", help=_OUT_HELP
    ),
    dpi: float = typer.Option(150.0, "--dpi", metavar="DPI", help=_DPI_HELP),
) -> None:
    """Coupling gain kappa_i(t), uncertainty sigma_hat_i(t), eta_i(t) and who leads when (Fig.
    4, lower part)."""
    from gpdmp_cli.viz.figures import cooperation_figure

    fmt = output_format(output, FIGURE_SUFFIXES)
    _check_dpi(dpi)
    run = read_replay(replay)
    _save(cooperation_figure(run, label or run.cooperation), output, fmt, dpi)


@plot_app.command("paths")
@guarded
def paths(
    replays: list[Path] = typer.Argument(
        ..., metavar="REPLAY.h5", help="Replay files of one team (one line each)."
    ),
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
    model: Path | None = typer.Option(None, "--model", metavar="MODEL.h5", help=_MODEL_HELP),
    no_demos: bool = typer.Option(False, "--no-demos", help="Do not draw the demonstrations."),
    label: list[str] | None = typer.Option(None, "--label", metavar="LABEL", help=_LABEL_HELP),
    output: Path = typer.Option(
        Path("paths.png"), "--output", "-o", metavar="FILE", help=_OUT_HELP
    ),
    dpi: float = typer.Option(150.0, "--dpi", metavar="DPI", help=_DPI_HELP),
) -> None:
    """Spatial paths of the team with the demonstrations and the formation at a few instants
    (Figs. 5, 9); 2-D and 3-D positions."""
    from gpdmp_cli.viz.figures import paths_figure
    from gpdmp_cli.viz.plotdata import plane_axes

    fmt = output_format(output, FIGURE_SUFFIXES)
    _check_dpi(dpi)
    if not 0 <= instants <= 50:
        raise ConfigError(f"--instants must be between 0 and 50, got {instants}")
    runs = read_runs(replays)
    motion = np.max([np.ptp(a.position, axis=0) for r in runs for a in r.agents], axis=0)
    dims = plane_axes(plane.lower() if plane else None, motion)
    labels = run_labels_for(runs, label)
    team, demos, scale = _demos(runs, model, no_demos)
    t_end = max(a.duration for a in team.agents) * scale if team is not None else None
    fig = paths_figure(
        runs, labels, demos, position_unit(team, runs), dims, n_instants=instants, t_end=t_end
    )
    _save(fig, output, fmt, dpi)


@plot_app.command("formation")
@guarded
def formation(
    replays: list[Path] = typer.Argument(
        ..., metavar="REPLAY.h5", help="Replay files of one team (one line each)."
    ),
    yscale: str = typer.Option(
        "auto",
        "--yscale",
        metavar="SCALE",
        help="linear | log | auto (log when the replays' peaks differ by more than 100x).",
    ),
    label: list[str] | None = typer.Option(None, "--label", metavar="LABEL", help=_LABEL_HELP),
    output: Path = typer.Option(
        Path("formation.png"), "--output", "-o", metavar="FILE", help=_OUT_HELP
    ),
    dpi: float = typer.Option(150.0, "--dpi", metavar="DPI", help=_DPI_HELP),
) -> None:
    """Formation error |‖x_i - x_j‖ - d_ij| over time per link, one line per replay (Fig. 8)."""
    from gpdmp_cli.viz.figures import formation_figure

    fmt = output_format(output, FIGURE_SUFFIXES)
    _check_dpi(dpi)
    runs = read_runs(replays)
    labels = run_labels_for(runs, label)
    _save(formation_figure(runs, labels, position_unit(None, runs), yscale), output, fmt, dpi)


@plot_app.command("kappa")
@guarded
def kappa(
    kappa_max: float = typer.Option(
        1.0, "--kappa-max", metavar="KAPPA", help="kappa_max of eq. (16) (> 0)."
    ),
    output: Path = typer.Option(
        Path("kappa.png"), "--output", "-o", metavar="FILE", help=_OUT_HELP
    ),
    dpi: float = typer.Option(150.0, "--dpi", metavar="DPI", help=_DPI_HELP),
) -> None:
    """Heat map of kappa_i (eq. 16) over sigma_i and sigma_j for two agents (Fig. 3)."""
    from gpdmp_cli.viz.figures import kappa_figure
    from gpdmp_cli.viz.plotdata import kappa_grid

    fmt = output_format(output, FIGURE_SUFFIXES)
    _check_dpi(dpi)
    sigma, K = kappa_grid(kappa_max)
    _save(kappa_figure(sigma, K, kappa_max), output, fmt, dpi)


# ------------------------------------------------------------------------------------- report


def report_files(
    config: Path,
    output: Path,
    *,
    dt: float | None = None,
    cache: Path | None = None,
    fresh: bool = False,
    echo: Callable[[str], None] = typer.echo,
) -> dict[str, float]:
    """The whole `gpdmp plot report`; returns the time spent [s] per stage: "record+train",
    "replays", "figures" (and "write")."""
    from gpdmp_cli.bundled import scenario_key
    from gpdmp_cli.cli.record import record_files
    from gpdmp_cli.cli.replay import replay_files
    from gpdmp_cli.cli.train import agent_summary, train_files
    from gpdmp_cli.config import load_config
    from gpdmp_cli.viz.report import build_report, html_text, pdf_bytes

    fmt = output_format(output, REPORT_SUFFIXES)
    if dt is not None and not (np.isfinite(dt) and dt > 0):
        raise ConfigError(f"--dt must be a number > 0, got {dt}")
    cfg = load_config(config)
    key = scenario_key(config)
    root = cache if cache is not None else output.resolve().parent / f"{output.stem}_cache"
    if root.exists() and not root.is_dir():
        raise ConfigError(f"--cache {root} is a file; give a folder")
    folder = root / f"{config.stem}-{key}"
    folder.mkdir(parents=True, exist_ok=True)
    echo(f"cache: {folder} (demos, model and replays; delete it or pass --fresh to recompute)")
    timings = {"record+train": 0.0, "replays": 0.0, "figures": 0.0, "write": 0.0}

    t0 = time.perf_counter()
    model = folder / "model.h5"
    if fresh or not model.is_file():
        echo(f"recording and training {config.name} ...")
        record_files(cfg, folder / "demos.h5", echo=_quiet)
        train_files(folder / "demos.h5", cfg, model, echo=_quiet)
    team = read_model(model)
    timings["record+train"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    step = dt if dt is not None else cfg.replay.dt
    schemes = [s for s in REPORT_SCHEMES if s != "dynamic" or team_has_variance(team)]
    paths = []
    for scheme in schemes:
        path = folder / f"replay-{scheme}-dt{step:g}.h5"
        if fresh or not path.is_file():
            echo(f"replaying with {scheme} cooperation (dt = {step:g} s) ...")
            replay_files(model, cooperation=scheme, dt=step, output=path, rerun="none", echo=_quiet)
        paths.append(path)
    labels = list(schemes)
    if "dynamic" in schemes and team.cooperation.links.shape[0] and not team.cooperation.paper_mode:
        # the paper's model on the same trained model, for the side-by-side comparison
        path = folder / f"replay-dynamic-paper-dt{step:g}.h5"
        if fresh or not path.is_file():
            echo(f"replaying with dynamic cooperation, the paper's model (dt = {step:g} s) ...")
            replay_files(
                model, cooperation="dynamic", dt=step, output=path, rerun="none", echo=_quiet,
                flags=CooperationFlags("distance", handover_rate=0.0, certainty_floor=0.0),
            )  # fmt: skip
        paths.append(path)
        labels.append("dynamic (paper's model)")
    runs = read_runs(paths)
    timings["replays"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    unit = position_unit(team, runs)
    comment = [ln.lstrip("# ").rstrip() for ln in _leading_comment(cfg.text)]
    intro = [*comment[:6], ""] if comment else []
    intro.append(f"config: {config.name} (scenario key {key}); position unit: {unit}")
    for a in team.agents:
        intro += agent_summary(a)[:2]
    c = team.cooperation
    intro.append(
        f"replays (cooperation): {', '.join(labels)}; dt = {step:g} s, "
        f"duration {runs[0].duration:g} s"
    )
    intro.append(
        "model: " + ("the paper's (distance formation, no hand-over, no floor)" if c.paper_mode
                     else f"formation {', '.join(sorted(set(c.kinds)))}, hand-over rate "
                     f"{c.handover_rate:g}, certainty floor {c.certainty_floor:g}")
    )  # fmt: skip
    if "dynamic" not in schemes:
        intro.append("dynamic cooperation: not replayed, an LWR model has no variance")
    title = f"gpdmp report: {config.stem}"
    report = build_report(title, intro, team, runs, labels, unit)
    data = pdf_bytes(report) if fmt == "pdf" else html_text(report).encode("utf-8")
    timings["figures"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    write_bytes_atomic(output, data)
    timings["write"] = time.perf_counter() - t0
    n = len(report.pages) + (1 if fmt == "pdf" else 0)
    echo(f"wrote {output} ({n} {'pages' if fmt == 'pdf' else 'figures'})")
    return timings


def team_has_variance(team: TeamModel) -> bool:
    """Dynamic cooperation needs every agent's predictive variance (a GP, not LWR)."""
    return all(a.table.has_variance for a in team.agents)


def _leading_comment(text: str) -> list[str]:
    lines = []
    for line in text.splitlines():
        if not line.startswith("#"):
            break
        lines.append(line)
    return lines


@plot_app.command("report")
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
) -> None:
    """Record, train and replay a scenario with none, constant and dynamic cooperation, and
    write every figure and the metrics table into one PDF or HTML document."""
    report_files(config, output, dt=dt, cache=cache, fresh=fresh)
