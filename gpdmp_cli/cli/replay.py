"""``gpdmp replay``: options -> :func:`gpdmp_cli.pipeline.replay.replay_files` -> text.

The option declarations are module constants, so the command reads as its parameter list.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer

from gpdmp_cli.cli.common import guarded
from gpdmp_cli.errors import ConfigError
from gpdmp_cli.pipeline.replay import CooperationFlags, ReplayOptions, replay_files


def parse_assignments(option: str, items: list[str] | None) -> dict[str, tuple[float, ...]]:
    """["left=0.1,0.2", ...] -> {"left": (0.1, 0.2)}; ConfigError on a bad item."""
    out: dict[str, tuple[float, ...]] = {}
    for item in items or []:
        name, sep, rest = item.partition("=")
        if not sep or not name.strip() or not rest.strip():
            raise ConfigError(
                f"--{option} {item!r}: expected NAME=v1[,v2[,v3]], e.g. left=0.1,0.2,0.3"
            )
        try:
            values = tuple(float(v) for v in rest.split(","))
        except ValueError:
            raise ConfigError(
                f"--{option} {item!r}: the values must be numbers separated by commas"
            ) from None
        if name.strip() in out:
            raise ConfigError(f"--{option} names agent {name.strip()!r} twice")
        out[name.strip()] = values
    return out


def parse_pushes(items: list[str] | None) -> tuple[tuple[str, float, tuple[float, ...]], ...]:
    """["left@30=0,0.02,0", ...] -> (("left", 30.0, (0.0, 0.02, 0.0)), ...); ConfigError on a
    bad item."""
    out = []
    for item in items or []:
        head, sep, rest = item.partition("=")
        name, at, when = head.partition("@")
        if not sep or not at or not name.strip() or not rest.strip():
            raise ConfigError(
                f"--push {item!r}: expected NAME@T=DX[,DY[,DZ]], e.g. right@30=0,0.02,0"
            )
        try:
            t = float(when)
            dx = tuple(float(v) for v in rest.split(","))
        except ValueError:
            raise ConfigError(
                f"--push {item!r}: T [s] and the displacement must be numbers"
            ) from None
        if not (np.isfinite(t) and t >= 0 and np.all(np.isfinite(dx))):
            raise ConfigError(f"--push {item!r}: T must be >= 0 s and DX finite numbers")
        out.append((name.strip(), t, dx))
    return tuple(out)


_MODEL = typer.Argument(
    None,
    help="Model file written by `gpdmp train`. Omitted: the bundled Exp 2 scenario "
    "(recorded and trained into ~/.cache/gpdmp on first use).",
)
_COOPERATION = typer.Option(
    None,
    "--cooperation",
    metavar="SCHEME",
    help="none | constant | dynamic | leader. Default: the model's [cooperation] scheme.",
)
_GOAL = typer.Option(
    None,
    "--goal",
    metavar="NAME=V[,V[,V]]",
    help="New goal of one agent, NAME=v1[,v2[,v3]] in the position unit; repeat per agent.",
)
_START = typer.Option(
    None,
    "--start",
    metavar="NAME=V[,V[,V]]",
    help="New start of one agent, NAME=v1[,v2[,v3]] in the position unit; repeat per agent.",
)
_TAU = typer.Option(
    None,
    "--tau",
    metavar="TAU",
    help="Time scale tau (>0; 2 = twice as slow). Default: the trained tau.",
)
_DURATION = typer.Option(
    None,
    "--duration",
    metavar="SECONDS",
    help="Simulated time [s]. Default: 1.5 x the demonstration, scaled by the tau change.",
)
_DT = typer.Option(
    None,
    "--dt",
    metavar="SECONDS",
    help="Control step [s]. Default: the config's [replay] dt (0.001 s = 1 kHz).",
)
_OUTPUT = typer.Option(Path("replay.h5"), "--output", "-o", help="Replay file to write (HDF5).")
_METRICS = typer.Option(
    None, "--metrics", metavar="FILE.json", help="Also write the metrics as JSON to this file."
)
_NO_ROBOTS = typer.Option(
    False,
    "--no-robots",
    help="Cartesian replay only: skip the IK of a model whose agents have robots.",
)
_RERUN = typer.Option(
    None,
    "--rerun",
    metavar="MODE",
    help="none | save | spawn | connect | serve. Default: the config's [replay] rerun; 'auto' "
    "saves an .rrd when the agents have robots.",
)
_RRD = typer.Option(
    None,
    "--rrd",
    metavar="FILE.rrd",
    help="Where --rerun save writes. Default: the replay file with .rrd.",
)
_URL = typer.Option(
    None,
    "--url",
    help="Viewer address for --rerun connect (default rerun+http://127.0.0.1:9876/proxy).",
)
_DISPLAY_RATE = typer.Option(
    None,
    "--display-rate",
    metavar="HZ",
    help="Rate of the 3-D scene in Rerun [Hz]; signals are logged at the control rate. "
    "Default: [replay] display_rate (50 Hz).",
)
_EXPORT = typer.Option(
    None,
    "--export",
    metavar="joints.csv",
    help="Write each arm's joint trajectory (time [s], q1..qn [rad]) at the control rate to "
    "joints_<agent>.csv, after checking joint position, velocity and acceleration limits.",
)
_ON_UNREACHABLE = typer.Option(
    None,
    "--on-unreachable",
    metavar="stop|continue",
    help="When an arm cannot reach its target: stop (report, exit 1, write nothing) or "
    "continue (report, write the replay with the steps flagged). Default: the config's [ik] "
    "on_unreachable.",
)
_CONFIG = typer.Option(
    None,
    "--config",
    metavar="FILE.toml",
    help="Replay-time settings from a config file: only its [cooperation], [replay], [ik] "
    "and [[link]] tables are read (links matched by between), key by key over the model's; "
    "flags override it. It never trains.",
)
_FORMATION = typer.Option(
    None,
    "--formation",
    metavar="KIND",
    help="distance (the paper's eq. (7): keep each link's length) | displacement (keep the "
    "whole relative position: the carried object stays level), for every link. Default: "
    "the model's.",
)
_KAPPA_MAX = typer.Option(
    None,
    "--kappa-max",
    metavar="K",
    help="Team coupling gain kappa_max [1] (>= 0; the paper: 5 N). Default: the model's.",
)
_HANDOVER_RATE = typer.Option(
    None,
    "--handover-rate",
    metavar="RHO",
    help="Velocity hand-over rate rho [1/s at tau = 1 s] (>= 0; 0 = the paper's model). "
    "Default: the model's.",
)
_CERTAINTY_FLOOR = typer.Option(
    None,
    "--certainty-floor",
    metavar="EPS",
    help="Certainty floor eps added to every sigma_hat in eq. (16) [1] (0..1; 0 = the "
    "paper's model). Default: the model's.",
)
_ETA = typer.Option(
    None,
    "--eta",
    metavar="ETA",
    help="Phase-slowing gain eta of eq. (6) [1] (>= 0). Default: the model's.",
)
_PUSH = typer.Option(
    None,
    "--push",
    metavar="NAME@T=DX[,DY[,DZ]]",
    help="Push agent NAME at replay time T [s] by (DX, DY, DZ) [position unit]: its x jumps "
    "at the first control step at or after T, its velocity state is unchanged. Repeatable.",
)


@guarded
def replay(
    model: Path | None = _MODEL,
    cooperation: str | None = _COOPERATION,
    goal: list[str] | None = _GOAL,
    start: list[str] | None = _START,
    tau: float | None = _TAU,
    duration: float | None = _DURATION,
    dt: float | None = _DT,
    output: Path = _OUTPUT,
    metrics: Path | None = _METRICS,
    no_robots: bool = _NO_ROBOTS,
    rerun: str | None = _RERUN,
    rrd: Path | None = _RRD,
    url: str | None = _URL,
    display_rate: float | None = _DISPLAY_RATE,
    export: Path | None = _EXPORT,
    on_unreachable: str | None = _ON_UNREACHABLE,
    config: Path | None = _CONFIG,
    formation: str | None = _FORMATION,
    kappa_max: float | None = _KAPPA_MAX,
    handover_rate: float | None = _HANDOVER_RATE,
    certainty_floor: float | None = _CERTAINTY_FLOOR,
    eta: float | None = _ETA,
    push: list[str] | None = _PUSH,
) -> None:
    """Simulate the cooperative reproduction (eqs. (4)-(6)), solve the arms' IK, stream to
    Rerun and print the metrics."""
    opts = ReplayOptions(
        cooperation=cooperation, goals=parse_assignments("goal", goal),
        starts=parse_assignments("start", start), tau=tau, duration=duration, dt=dt,
        output=output, metrics=metrics, no_robots=no_robots, rerun=rerun, rrd=rrd, url=url,
        display_rate=display_rate, export=export, on_unreachable=on_unreachable, config=config,
        pushes=parse_pushes(push),
        flags=CooperationFlags(formation, kappa_max, eta, handover_rate, certainty_floor),
    )  # fmt: skip
    replay_files(model, opts, typer.echo)
