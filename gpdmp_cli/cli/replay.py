"""``gpdmp replay``: simulate the cooperative reproduction of a trained team."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import typer

from gpdmp_cli.cli.app import app, guarded
from gpdmp_cli.config import FORMATIONS, RERUN_MODES, load_replay_settings
from gpdmp_cli.core.cooperation import SCHEME_CODES
from gpdmp_cli.core.model import TeamModel
from gpdmp_cli.core.replay import ReplayResult
from gpdmp_cli.core.replay import replay as run_replay
from gpdmp_cli.core.rollout import Push, warm_up
from gpdmp_cli.errors import ConfigError, ReplayError
from gpdmp_cli.io.model import read_model
from gpdmp_cli.io.replay_file import metrics_json, write_replay, write_text_atomic
from gpdmp_cli.pipeline import CooperationFlags, replay_settings


def parse_assignments(option: str, items: list[str] | None) -> dict[str, np.ndarray]:
    """["left=0.1,0.2", ...] -> {"left": array([0.1, 0.2])}; ConfigError on a bad item."""
    out: dict[str, np.ndarray] = {}
    for item in items or []:
        name, sep, rest = item.partition("=")
        if not sep or not name.strip() or not rest.strip():
            raise ConfigError(
                f"--{option} {item!r}: expected NAME=v1[,v2[,v3]], e.g. left=0.1,0.2,0.3"
            )
        try:
            values = np.array([float(v) for v in rest.split(",")])
        except ValueError:
            raise ConfigError(
                f"--{option} {item!r}: the values must be numbers separated by commas"
            ) from None
        if name.strip() in out:
            raise ConfigError(f"--{option} names agent {name.strip()!r} twice")
        out[name.strip()] = values
    return out


#: Inconsistent goals of a robot team (in metres) are reported above this mismatch (or 1 % of
#: the link's offset, if larger): 1 mm.
GOAL_TOLERANCE_M = 1e-3


def parse_pushes(items: list[str] | None) -> list[tuple[str, float, np.ndarray]]:
    """["left@30=0,0.02,0", ...] -> [("left", 30.0, array([0, 0.02, 0]))]; ConfigError on a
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
            dx = np.array([float(v) for v in rest.split(",")])
        except ValueError:
            raise ConfigError(
                f"--push {item!r}: T [s] and the displacement must be numbers"
            ) from None
        if not (np.isfinite(t) and t >= 0 and np.all(np.isfinite(dx))):
            raise ConfigError(f"--push {item!r}: T must be >= 0 s and DX finite numbers")
        out.append((name.strip(), t, dx))
    return out


def _unknown(name: str, team: TeamModel) -> Push:
    raise ConfigError(f"--push names unknown agent {name!r}; agents are {list(team.names)}")


def check_flags(flags: CooperationFlags) -> None:
    """ConfigError for a replay-time cooperation flag out of its range."""
    if flags.formation is not None and flags.formation not in FORMATIONS:
        raise ConfigError(f"--formation must be one of {list(FORMATIONS)}, got {flags.formation!r}")
    for opt, v in (
        ("kappa-max", flags.kappa_max),
        ("eta", flags.eta),
        ("handover-rate", flags.handover_rate),
        ("certainty-floor", flags.certainty_floor),
    ):
        if v is not None and not (np.isfinite(v) and v >= 0):
            raise ConfigError(f"--{opt} must be a number >= 0, got {v}")
    if flags.certainty_floor is not None and flags.certainty_floor > 1:
        raise ConfigError(f"--certainty-floor must be in [0, 1], got {flags.certainty_floor}")


def _num(v: Any, fmt: str = "{:.4g}") -> str:
    return "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else fmt.format(v)


def metrics_table(metrics: dict[str, Any]) -> str:
    """The metrics as a fixed-width text table (joint-space columns when arms were solved)."""
    robots = any("ik_residual_max" in m for m in metrics["agents"].values())
    head = ["agent", "tracking RMSE", "RMSE all", "goal error"]
    if robots:
        head += ["IK residual max", "limit hits", "velocity hits"]
    rows = [tuple(head)]
    for name, m in metrics["agents"].items():
        row = [name, _num(m["tracking_rmse"]), _num(m["tracking_rmse_all"]), _num(m["goal_error"])]
        if robots:
            row += [
                _num(m.get("ik_residual_max")),
                _num(m.get("joint_limit_violations"), "{}"),
                _num(m.get("joint_velocity_violations"), "{}"),
            ]
        rows.append(tuple(row))
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    lines = [
        f"cooperation: {metrics['cooperation']}, duration {metrics['duration']:.4g} s, "
        f"dt {metrics['dt']:.4g} s"
    ]
    for k, r in enumerate(rows):
        lines.append(
            "  ".join(
                c.ljust(w) if i == 0 else c.rjust(w)
                for i, (c, w) in enumerate(zip(r, widths, strict=True))
            )
        )
        if k == 0:
            lines.append("  ".join("-" * w for w in widths))
    if metrics["formation_error_max"] is not None:
        lines.append(
            f"formation error (each link in its own kind): max "
            f"{_num(metrics['formation_error_max'])}, RMS {_num(metrics['formation_error_rms'])}"
        )
    for link in metrics.get("links", []):
        tilt = link["tilt_max_deg"]
        lines.append(
            f"link {link['between'][0]}-{link['between'][1]} ({link['formation']}): distance "
            f"error max {_num(link['distance_error_max'])} RMS {_num(link['distance_error_rms'])}"
            f"; displacement error max {_num(link['displacement_error_max'])} RMS "
            f"{_num(link['displacement_error_rms'])}"
            + (f"; tilt max {tilt:.3g} deg" if tilt is not None else "")
        )
    if "leader_switches" in metrics:
        lines.append(f"leader switches: {metrics['leader_switches']}")
    for push in metrics.get("pushes", []):
        rec = push["recovery_time"]
        lines.append(
            f"push {push['agent']} at {push['t']:.4g} s by {push['dx']}: formation error peak "
            f"{_num(push['error_peak'])}, "
            + ("not recovered" if rec is None else f"recovered after {rec:.3g} s")
        )
    return "\n".join(lines)


def prepare_bundled(echo=typer.echo) -> Path:
    """Record and train the default bundled scenario into the cache (if needed); model path."""
    from gpdmp_cli.bundled import DEFAULT_SCENARIO, bundled_config, cache_dir, scenario_key
    from gpdmp_cli.cli.record import record_files
    from gpdmp_cli.cli.train import train_files
    from gpdmp_cli.config import load_config

    cfg_path = bundled_config(DEFAULT_SCENARIO)
    folder = cache_dir() / f"{DEFAULT_SCENARIO}-{scenario_key(cfg_path)}"
    model = folder / "model.h5"
    if model.is_file():
        echo(f"bundled scenario {DEFAULT_SCENARIO}: using the cached model {model}")
        return model
    folder.mkdir(parents=True, exist_ok=True)
    echo(f"bundled scenario {DEFAULT_SCENARIO} ({cfg_path}): recording and training into {folder}")
    cfg = load_config(cfg_path)
    record_files(cfg, folder / "demos.h5")
    train_files(folder / "demos.h5", cfg, model)
    return model


@app.command("replay")
@guarded
def replay(
    model: Path | None = typer.Argument(
        None,
        help="Model file written by `gpdmp train`. Omitted: the bundled Exp 2 scenario "
        "(recorded and trained into ~/.cache/gpdmp on first use).",
    ),
    cooperation: str | None = typer.Option(
        None,
        "--cooperation",
        metavar="SCHEME",
        help="none | constant | dynamic | leader. Default: the model's [cooperation] scheme.",
    ),
    goal: list[str] | None = typer.Option(
        None,
        "--goal",
        metavar="NAME=V[,V[,V]]",
        help="New goal of one agent, NAME=v1[,v2[,v3]] in the position unit; repeat per agent.",
    ),
    start: list[str] | None = typer.Option(
        None,
        "--start",
        metavar="NAME=V[,V[,V]]",
        help="New start of one agent, NAME=v1[,v2[,v3]] in the position unit; repeat per agent.",
    ),
    tau: float | None = typer.Option(
        None,
        "--tau",
        metavar="TAU",
        help="Time scale tau (>0; 2 = twice as slow). Default: the trained tau.",
    ),
    duration: float | None = typer.Option(
        None,
        "--duration",
        metavar="SECONDS",
        help="Simulated time [s]. Default: 1.5 x the demonstration, scaled by the tau change.",
    ),
    dt: float | None = typer.Option(
        None,
        "--dt",
        metavar="SECONDS",
        help="Control step [s]. Default: the config's [replay] dt (0.001 s = 1 kHz).",
    ),
    output: Path = typer.Option(
        Path("replay.h5"), "--output", "-o", help="Replay file to write (HDF5)."
    ),
    metrics: Path | None = typer.Option(
        None, "--metrics", metavar="FILE.json", help="Also write the metrics as JSON to this file."
    ),
    no_robots: bool = typer.Option(
        False,
        "--no-robots",
        help="Cartesian replay only: skip the IK of a model whose agents have robots.",
    ),
    rerun: str | None = typer.Option(
        None,
        "--rerun",
        metavar="MODE",
        help="none | save | spawn | connect | serve. Default: the config's [replay] rerun; 'auto' "
        "saves an .rrd when the agents have robots.",
    ),
    rrd: Path | None = typer.Option(
        None,
        "--rrd",
        metavar="FILE.rrd",
        help="Where --rerun save writes. Default: the replay file with .rrd.",
    ),
    url: str | None = typer.Option(
        None,
        "--url",
        help="Viewer address for --rerun connect (default rerun+http://127.0.0.1:9876/proxy).",
    ),
    display_rate: float | None = typer.Option(
        None,
        "--display-rate",
        metavar="HZ",
        help="Rate of the 3-D scene in Rerun [Hz]; signals are logged at the control rate. "
        "Default: [replay] display_rate (50 Hz).",
    ),
    export: Path | None = typer.Option(
        None,
        "--export",
        metavar="joints.csv",
        help="Write each arm's joint trajectory (time [s], q1..qn [rad]) at the control rate to "
        "joints_<agent>.csv, after checking joint position, velocity and acceleration limits.",
    ),
    on_unreachable: str | None = typer.Option(
        None,
        "--on-unreachable",
        metavar="stop|continue",
        help="When an arm cannot reach its target: stop (report, exit 1, write nothing) or "
        "continue (report, write the replay with the steps flagged). Default: the config's [ik] "
        "on_unreachable.",
    ),
    config: Path | None = typer.Option(
        None,
        "--config",
        metavar="FILE.toml",
        help="Replay-time settings from a config file: only its [cooperation], [replay], [ik] "
        "and [[link]] tables are read (links matched by between), key by key over the model's; "
        "flags override it. It never trains.",
    ),
    formation: str | None = typer.Option(
        None,
        "--formation",
        metavar="KIND",
        help="distance (the paper's eq. (7): keep each link's length) | displacement (keep the "
        "whole relative position: the carried object stays level), for every link. Default: "
        "the model's.",
    ),
    kappa_max: float | None = typer.Option(
        None,
        "--kappa-max",
        metavar="K",
        help="Team coupling gain kappa_max [1] (>= 0; the paper: 5 N). Default: the model's.",
    ),
    handover_rate: float | None = typer.Option(
        None,
        "--handover-rate",
        metavar="RHO",
        help="Velocity hand-over rate rho [1/s at tau = 1 s] (>= 0; 0 = the paper's model). "
        "Default: the model's.",
    ),
    certainty_floor: float | None = typer.Option(
        None,
        "--certainty-floor",
        metavar="EPS",
        help="Certainty floor eps added to every sigma_hat in eq. (16) [1] (0..1; 0 = the "
        "paper's model). Default: the model's.",
    ),
    eta: float | None = typer.Option(
        None,
        "--eta",
        metavar="ETA",
        help="Phase-slowing gain eta of eq. (6) [1] (>= 0). Default: the model's.",
    ),
    push: list[str] | None = typer.Option(
        None,
        "--push",
        metavar="NAME@T=DX[,DY[,DZ]]",
        help="Push agent NAME at replay time T [s] by (DX, DY, DZ) [position unit]: its x jumps "
        "at the first control step at or after T, its velocity state is unchanged. Repeatable.",
    ),
) -> None:
    """Simulate the cooperative reproduction (eqs. (4)-(6)), solve the arms' IK, stream to
    Rerun and print the metrics."""
    replay_files(
        model, cooperation=cooperation, goal=goal, start=start, tau=tau, duration=duration,
        dt=dt, output=output, metrics=metrics, no_robots=no_robots, rerun=rerun, rrd=rrd,
        url=url, display_rate=display_rate, export=export, on_unreachable=on_unreachable,
        config=config, push=push,
        flags=CooperationFlags(formation, kappa_max, eta, handover_rate, certainty_floor),
    )  # fmt: skip


def replay_files(
    model: Path | None,
    *,
    cooperation: str | None = None,
    goal: list[str] | None = None,
    start: list[str] | None = None,
    tau: float | None = None,
    duration: float | None = None,
    dt: float | None = None,
    output: Path = Path("replay.h5"),
    metrics: Path | None = None,
    no_robots: bool = False,
    rerun: str | None = None,
    rrd: Path | None = None,
    url: str | None = None,
    display_rate: float | None = None,
    export: Path | None = None,
    on_unreachable: str | None = None,
    config: Path | None = None,
    push: list[str] | None = None,
    flags: CooperationFlags = CooperationFlags(),
    echo: Callable[[str], None] = typer.echo,
) -> tuple[TeamModel, ReplayResult, list[Any]]:
    """The whole `gpdmp replay` (options as on the command line); returns the team, the
    result (metrics included) and the arms (None per Cartesian agent)."""
    if cooperation is not None and cooperation not in SCHEME_CODES:
        raise ConfigError(f"--cooperation must be one of {list(SCHEME_CODES)}, got {cooperation!r}")
    for opt, v in (
        ("tau", tau),
        ("duration", duration),
        ("dt", dt),
        ("display-rate", display_rate),
    ):
        if v is not None and not (np.isfinite(v) and v > 0):
            raise ConfigError(f"--{opt} must be a number > 0, got {v}")
    if rerun is not None and rerun not in RERUN_MODES:
        raise ConfigError(f"--rerun must be one of {list(RERUN_MODES)}, got {rerun!r}")
    if on_unreachable is not None and on_unreachable not in ("stop", "continue"):
        raise ConfigError(f"--on-unreachable must be stop or continue, got {on_unreachable!r}")
    check_flags(flags)
    goals = parse_assignments("goal", goal)
    starts = parse_assignments("start", start)
    push_items = parse_pushes(push)
    settings = load_replay_settings(config) if config is not None else None
    for target in (output, metrics, export, rrd):
        if target is not None and not target.resolve().parent.is_dir():
            raise ConfigError(f"cannot write {target}: folder {target.parent} does not exist")
    model_path = model if model is not None else prepare_bundled()
    team = replay_settings(read_model(model_path), settings, flags)
    pushes = [
        Push(team.index(name), t, tuple(dx)) if name in team.names else _unknown(name, team)
        for name, t, dx in push_items
    ]
    robots = team.has_robots and not no_robots
    mode = rerun or team.rerun
    if mode == "auto":
        mode = "save" if robots else "none"
    rrd_path = rrd if rrd is not None else output.with_suffix(".rrd")
    if export is not None and not robots:
        raise ConfigError("--export needs a model whose agents have robots (and no --no-robots)")
    policy = on_unreachable or team.ik.on_unreachable

    compile_s = warm_up()
    if compile_s > 1.0:
        print(
            f"compiled the replay kernel in {compile_s:.1f} s (cached for later runs)",
            file=sys.stderr,
        )
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    result = run_replay(
        team, scheme=cooperation, goals=goals, starts=starts, tau=tau, duration=duration,
        dt=dt, pushes=pushes, goal_tolerance=GOAL_TOLERANCE_M if team.has_robots else 0.0,
    )  # fmt: skip
    timings["simulation"] = time.perf_counter() - t0
    arms: list[Any] = [None] * len(team.agents)
    if robots:
        from gpdmp_cli.robot_replay import check_export, joint_metrics, solve_arms

        n_arms = sum(a.robot is not None for a in team.agents)
        t0 = time.perf_counter()
        with typer.progressbar(length=n_arms, label="inverse kinematics", file=sys.stderr) as bar:
            arms = solve_arms(team, result, progress=lambda _name: bar.update(1))
        timings["ik"] = time.perf_counter() - t0
        reports = [a.report for a in arms if a is not None and a.report]
        if reports and policy == "stop":
            raise ReplayError(
                "; ".join(reports) + " — nothing written (use --on-unreachable continue to write "
                "the replay with these steps flagged)"
            )
        for rep in reports:
            print(f"warning: {rep}", file=sys.stderr)
        result = joint_metrics(team, result, arms)
        if export is not None:
            check_export(arms, result.settings.dt)
    text = metrics_json(result.metrics)
    write_replay(output, team, result, model_file=str(Path(model_path).resolve()), arms=arms)
    written = [str(output)]
    if metrics is not None:
        write_text_atomic(metrics, text + "\n")
        written.append(str(metrics))
    if export is not None:
        from gpdmp_cli.robot_replay import export_joints

        written += [
            str(p) for p in export_joints(export, arms, result.rollout.t, result.settings.dt)
        ]
    echo(metrics_table(result.metrics))
    steps = result.rollout.t.shape[0] - 1
    sim_s = timings["simulation"]
    echo(
        f"simulated {steps} steps x {len(team.agents)} agents in {sim_s:.3f} s "
        f"({1e6 * sim_s / max(steps * len(team.agents), 1):.2f} us per agent-step)"
        + (f"; IK {timings['ik']:.2f} s" if "ik" in timings else "")
    )
    if mode != "none":
        from gpdmp_cli.robot_replay import stream_to_rerun

        def served(url_: str) -> None:
            echo(f"serving the replay to Rerun viewers at {url_} (Ctrl-C to stop)")

        t0 = time.perf_counter()
        stream_to_rerun(
            team, result, arms, mode=mode, path=rrd_path if mode == "save" else None, url=url,
            display_rate=display_rate or team.display_rate, on_serve=served,
        )  # fmt: skip
        timings["rerun"] = time.perf_counter() - t0
        if mode == "save":
            written.append(str(rrd_path))
        echo(f"Rerun ({mode}) in {timings['rerun']:.2f} s")
    echo("wrote " + ", ".join(written))
    return team, result, arms
