"""``gpdmp replay``: options -> :func:`gpdmp_cli.pipeline.replay.replay_files` -> text.

The command's parameter list declares each option by its flag and metavar; the help texts are
one table, ``_HELP``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import typer

from gpdmp_cli.cli.common import FORCE_HELP, guarded
from gpdmp_cli.errors import ConfigError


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

#: The help text of every option, by flag (``gpdmp replay --help`` prints them as written).
_HELP = {
    "--cooperation": (
        "none | constant | dynamic | leader. Default: the model's [cooperation] scheme."
    ),
    "--goal": (
        "New goal of one agent, NAME=v1[,v2[,v3]] in the position unit, and for an agent with "
        "orientation optionally its goal orientation after them, NAME=x,y,z,qw,qx,qy,qz (a "
        "quaternion of any sign and norm); repeat per agent."
    ),
    "--start": (
        "New start of one agent, NAME=v1[,v2[,v3]] in the position unit (and optionally "
        ",qw,qx,qy,qz as --goal); repeat per agent."
    ),
    "--tau": "Time scale tau (>0; 2 = twice as slow). Default: the trained tau.",
    "--duration": "Simulated time [s]. Default: 1.5 x the demonstration, scaled by the tau change.",
    "--dt": "Control step [s]. Default: the config's [replay] dt (0.001 s = 1 kHz).",
    "--output": "Replay file to write (HDF5).",
    "--metrics": "Also write the metrics as JSON to this file.",
    "--no-robots": "Cartesian replay only: skip the IK of a model whose agents have robots.",
    "--rerun": (
        "none | save | spawn | connect | serve. Default: the config's [replay] rerun; 'auto' saves "
        "an .rrd when the agents have robots."
    ),
    "--rrd": "Where --rerun save writes. Default: the replay file with .rrd.",
    "--url": "Viewer address for --rerun connect (default rerun+http://127.0.0.1:9876/proxy).",
    "--display-rate": (
        "Rate of the 3-D scene in Rerun [Hz]. Default: [replay] display_rate (50 Hz)."
    ),
    "--signal-rate": (
        "Rate of the signal plots in Rerun [Hz]: each signal is logged as the min and max of "
        "every 1/rate bin (spikes kept at their time and height; leader changes, IK flags and "
        "pushes at their exact step). Default: [replay] signal_rate (100 Hz)."
    ),
    "--export": (
        "Write each arm's joint trajectory at the control rate, after checking joint position, "
        "velocity and acceleration limits. A name ending in .csv: one CSV per arm, "
        "<name>_<agent>.csv (time [s], q1..qn [rad]), and for a team with orientation one "
        "<name>_<agent>_pose.csv per agent (t [s], x, y, z, qw, qx, qy, qz: the tool pose "
        "reached, a Cartesian recording `gpdmp record` reads); any other name: a ROS 2 bag "
        "folder (MCAP) with /<agent>/joint_states (sensor_msgs/JointState, the URDF's joint "
        "names, stamps from 0) for `ros2 bag play`."
    ),
    "--export-trajectory": (
        "With a bag --export: also /<agent>/joint_trajectory, one trajectory_msgs/"
        "JointTrajectory of the whole replay (positions, velocities, time_from_start)."
    ),
    "--plant": (
        "Closed loop: run the online team (gpdmp_cli.Team) against simulated arms that follow "
        "the commanded tool positions through a first-order lag (lag:T, T [s]) or a transport "
        "delay (delay:T [s]), optionally with measurement noise (lag:0.05,noise:1e-4, std in "
        "the position unit). The measurements slow the team when an arm falls behind (phase "
        "stopping); metrics.json gains closed_loop (commanded vs measured error, phase delay)."
    ),
    "--hold": (
        "Closed loop: hold an arm where it is from T0 to T1 [s], NAME@T0-T1 (as a person "
        "holding it back); the team waits in formation. Repeat per hold."
    ),
    "--goal-at": (
        "Closed loop: move an agent's goal while the team runs, NAME@T=x,y,z (T [s], the "
        "position unit; +qw,qx,qy,qz for an agent with orientation). Repeat per change."
    ),
    "--force": FORCE_HELP,
    "--strict": (
        "Exit 1 (and write nothing) when an agent ends farther from its goal than 1 mm (an "
        "arm) or 1 % of its demonstrations' range (a Cartesian agent); without it that is a "
        "warning naming the cause and the duration the gains need."
    ),
    "--allow-collisions": (
        "Export (--export) even if the arms' collision capsules overlap (arm-arm, arm-object, "
        "arm-floor/obstacle, self); without it a colliding replay exits 1, one line per "
        "colliding pair, and writes nothing."
    ),
    "--on-unreachable": (
        "When an arm cannot reach its target: stop (report, exit 1, write nothing) or continue "
        "(report, write the replay with the steps flagged). Default: the config's [ik] "
        "on_unreachable."
    ),
    "--config": (
        "Replay-time settings from a config file: only its [cooperation], [replay], [ik], "
        "[scene] and [[link]] tables are read (links matched by between), key by key over the "
        "model's ([scene] whole); flags override it. It never trains."
    ),
    "--formation": (
        "distance (the paper's eq. (7): keep each link's length) | displacement (keep the whole "
        "relative position: the carried object stays level) | pose (keep the two tools' "
        "relative pose: the object may turn; agents with orientation only), for every link. "
        "Default: the model's."
    ),
    "--kappa-max": "Team coupling gain kappa_max [1] (>= 0; the paper: 5 N). Default: the model's.",
    "--handover-rate": (
        "Velocity hand-over rate rho [1/s at tau = 1 s] (>= 0; 0 = the paper's model). "
        "Default: the model's."
    ),
    "--certainty-floor": (
        "Certainty floor eps added to every sigma_hat in eq. (16) [1] (0..1; 0 = the paper's "
        "model). Default: the model's."
    ),
    "--eta": "Phase-slowing gain eta of eq. (6) [1] (>= 0). Default: the model's.",
    "--push": (
        "Push agent NAME at replay time T [s] by (DX, DY, DZ) [position unit]: its x jumps at the "
        "first control step at or after T, its velocity state is unchanged. Repeatable."
    ),
}


def _option(flag: str, metavar: str | None = None, default: Any = None) -> Any:
    """The typer option ``flag`` with its help text from ``_HELP``, shown in the help as
    ``metavar`` (None: typer's own), and ``default`` when it is not given."""
    return typer.Option(default, flag, metavar=metavar, help=_HELP[flag])


@guarded
def replay(
    model: Path | None = _MODEL,
    cooperation: str | None = _option("--cooperation", "SCHEME"),
    goal: list[str] | None = _option("--goal", "NAME=V[,V[,V]]"),
    start: list[str] | None = _option("--start", "NAME=V[,V[,V]]"),
    tau: float | None = _option("--tau", "TAU"),
    duration: float | None = _option("--duration", "SECONDS"),
    dt: float | None = _option("--dt", "SECONDS"),
    output: Path = typer.Option(Path("replay.h5"), "--output", "-o", help=_HELP["--output"]),
    metrics: Path | None = _option("--metrics", "FILE.json"),
    no_robots: bool = _option("--no-robots", default=False),
    rerun: str | None = _option("--rerun", "MODE"),
    rrd: Path | None = _option("--rrd", "FILE.rrd"),
    url: str | None = _option("--url"),
    display_rate: float | None = _option("--display-rate", "HZ"),
    signal_rate: float | None = _option("--signal-rate", "HZ"),
    export: Path | None = _option("--export", "joints.csv|BAG"),
    export_trajectory: bool = _option("--export-trajectory", default=False),
    on_unreachable: str | None = _option("--on-unreachable", "stop|continue"),
    config: Path | None = _option("--config", "FILE.toml"),
    formation: str | None = _option("--formation", "KIND"),
    kappa_max: float | None = _option("--kappa-max", "K"),
    handover_rate: float | None = _option("--handover-rate", "RHO"),
    certainty_floor: float | None = _option("--certainty-floor", "EPS"),
    eta: float | None = _option("--eta", "ETA"),
    push: list[str] | None = _option("--push", "NAME@T=DX[,DY[,DZ]]"),
    plant: str | None = _option("--plant", "lag:T|delay:T"),
    hold: list[str] | None = _option("--hold", "NAME@T0-T1"),
    goal_at: list[str] | None = _option("--goal-at", "NAME@T=X[,Y[,Z]]"),
    force: bool = _option("--force", default=False),
    strict: bool = _option("--strict", default=False),
    allow_collisions: bool = _option("--allow-collisions", default=False),
) -> None:
    """Simulate the cooperative reproduction (eqs. (4)-(6)), solve the arms' IK, stream to
    Rerun and print the metrics."""
    # imported here, not at the top: `gpdmp --help` and the other commands need none of it
    from gpdmp_cli.pipeline.replay import CooperationFlags, ReplayOptions, replay_files

    opts = ReplayOptions(
        cooperation=cooperation, goals=parse_assignments("goal", goal),
        starts=parse_assignments("start", start), tau=tau, duration=duration, dt=dt,
        output=output, metrics=metrics, no_robots=no_robots, rerun=rerun, rrd=rrd, url=url,
        display_rate=display_rate, signal_rate=signal_rate, export=export,
        export_trajectory=export_trajectory, on_unreachable=on_unreachable, config=config,
        pushes=parse_pushes(push), force=force, strict=strict, plant=plant,
        allow_collisions=allow_collisions,
        holds=tuple(hold or ()), goal_changes=tuple(goal_at or ()),
        flags=CooperationFlags(formation, kappa_max, eta, handover_rate, certainty_floor),
    )  # fmt: skip
    replay_files(model, opts, typer.echo)
