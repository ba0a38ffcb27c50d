"""The replay workflow (``gpdmp replay``): model.h5 -> cooperative reproduction -> IK of the
arms -> replay.h5, metrics.json, joint CSVs and the Rerun scene, and the text it prints.

``ReplayOptions`` holds what the command line can set (None: the model's value) and checks
it before anything runs; ``replay_settings`` applies replay-time settings (``--config``
tables, cooperation flags) to a trained team, flag > file > model; ``replay_files`` runs the
whole command: the files are written after the simulation and the IK, replay.h5 first.
"""

from __future__ import annotations

import copy
import dataclasses
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp_cli.config import (
    FORMATIONS,
    RERUN_MODES,
    LinkConfig,
    ReplaySettingsFile,
    load_replay_settings,
)
from gpdmp_cli.core.cooperation import SCHEMES, Cooperation, default_kappa_max
from gpdmp_cli.core.model import TeamModel
from gpdmp_cli.core.replay import ReplayResult, tracking_rmse
from gpdmp_cli.core.replay import replay as run_replay
from gpdmp_cli.core.rollout import Push, warm_up
from gpdmp_cli.core.team_metrics import goal_mismatch, team_metrics
from gpdmp_cli.errors import ConfigError, ReplayError
from gpdmp_cli.io.model import read_model
from gpdmp_cli.io.replay_file import metrics_json, write_replay, write_text_atomic

#: Inconsistent goals of a robot team (in metres) are reported above this mismatch (or 1 % of
#: the link's offset, if larger): 1 mm.
GOAL_TOLERANCE_M = 1e-3


@dataclass(frozen=True)
class CooperationFlags:
    """Replay-time command-line settings (None: not given). formation applies to every link;
    kappa_max, eta, handover_rate, certainty_floor as in [cooperation]."""

    formation: str | None = None
    kappa_max: float | None = None
    eta: float | None = None
    handover_rate: float | None = None
    certainty_floor: float | None = None


def _file_links(team: TeamModel, coop: Cooperation, settings: ReplaySettingsFile) -> Cooperation:
    """The [[link]] tables of a replay settings file applied to the model's links (matched by
    their two agents, in either order; an unknown link is an error)."""
    names = list(team.names)
    pairs = [(names[int(i)], names[int(j)]) for i, j in coop.links]
    kinds = list(coop.kinds)
    dist = coop.distance.astype(float).copy()
    weight = coop.weight.astype(float).copy()
    offset = None if coop.offset is None else coop.offset.copy()
    team_kind = settings.cooperation.get("formation")
    for entry in settings.links:
        a, b = entry["between"]
        if (a, b) in pairs:
            e, sign = pairs.index((a, b)), 1.0
        elif (b, a) in pairs:
            e, sign = pairs.index((b, a)), -1.0
        else:
            raise ConfigError(
                f"--config: [[link]] between {[a, b]} is not a link of the model; its links "
                f"are {[list(p) for p in pairs]}"
            )
        link = LinkConfig(**entry)
        kind = link.kind(link.formation or team_kind or kinds[e])
        if link.offset is not None:
            off = sign * np.asarray(link.offset, dtype=float)
            if offset is None or off.shape != offset[e].shape:
                raise ConfigError(
                    f"--config: [[link]] {[a, b]}: offset has {off.size} values, the agents "
                    f"have {team.agents[0].n_dims} position dimension(s)"
                )
            offset[e] = off
            dist[e] = float(np.linalg.norm(off))
        if link.distance is not None:
            if offset is not None and dist[e] > 0:
                offset[e] *= link.distance / dist[e]
            dist[e] = link.distance
        if "weight" in entry:
            weight[e] = link.weight
        kinds[e] = kind
    return dataclasses.replace(
        coop, distance=dist, weight=weight, formation=tuple(kinds), offset=offset
    )


def replay_settings(
    team: TeamModel, settings: ReplaySettingsFile | None, flags: CooperationFlags
) -> TeamModel:
    """The team with its replay-time settings replaced: flag > ``settings`` (a config file's
    [cooperation], [replay], [ik], [[link]], key by key) > the model's."""
    coop = team.cooperation
    if settings is not None:
        c = dict(settings.cooperation)
        if "kappa_max" in c and c["kappa_max"] is None:
            c["kappa_max"] = default_kappa_max(len(team.agents))
        if "eta" in c and c.get("eta_max") is None:
            c["eta_max"] = c["eta"]  # [cooperation] eta_max defaults to eta
        if "formation" in c:
            coop = dataclasses.replace(coop, formation=(c["formation"],) * coop.links.shape[0])
        coop = dataclasses.replace(coop, **{k: v for k, v in c.items() if k != "formation"})
        coop = _file_links(team, coop, settings)
        team = dataclasses.replace(
            team,
            ik=dataclasses.replace(team.ik, **settings.ik),
            **{k: v for k, v in settings.replay.items()},
        )
    given = {k: v for k, v in dataclasses.asdict(flags).items() if v is not None}
    if "formation" in given:
        given["formation"] = (given["formation"],) * coop.links.shape[0]
    if "eta" in given:
        given.setdefault("eta_max", given["eta"])
    coop = dataclasses.replace(coop, **given)
    if "displacement" in coop.kinds and coop.offset is None:
        raise ConfigError("a displacement formation needs the links' offsets; give offset = ...")
    return dataclasses.replace(team, cooperation=coop)


@dataclass(frozen=True)
class ReplayOptions:
    """What ``gpdmp replay`` can be told; None: the model's (or the config's) value.

    cooperation: scheme; goals, starts: {agent: (n,)} [position unit]; tau [1]; duration, dt
    [s]; output, metrics, rrd, export: files; no_robots: skip the IK; rerun: mode; url: viewer
    address; display_rate [Hz]; on_unreachable: "stop" | "continue"; config: a file whose
    [cooperation], [replay], [ik], [[link]] tables apply; pushes: (agent, t [s], dx) each;
    flags: cooperation settings of the command line.
    """

    cooperation: str | None = None
    goals: Mapping[str, Sequence[float]] = field(default_factory=dict)
    starts: Mapping[str, Sequence[float]] = field(default_factory=dict)
    tau: float | None = None
    duration: float | None = None
    dt: float | None = None
    output: Path = Path("replay.h5")
    metrics: Path | None = None
    no_robots: bool = False
    rerun: str | None = None
    rrd: Path | None = None
    url: str | None = None
    display_rate: float | None = None
    export: Path | None = None
    on_unreachable: str | None = None
    config: Path | None = None
    pushes: tuple[tuple[str, float, tuple[float, ...]], ...] = ()
    flags: CooperationFlags = field(default_factory=lambda: CooperationFlags())

    def __post_init__(self) -> None:
        if self.cooperation is not None and self.cooperation not in SCHEMES:
            raise ConfigError(
                f"--cooperation must be one of {list(SCHEMES)}, got {self.cooperation!r}"
            )
        for opt, v in (
            ("tau", self.tau),
            ("duration", self.duration),
            ("dt", self.dt),
            ("display-rate", self.display_rate),
        ):
            if v is not None and not (np.isfinite(v) and v > 0):
                raise ConfigError(f"--{opt} must be a number > 0, got {v}")
        if self.rerun is not None and self.rerun not in RERUN_MODES:
            raise ConfigError(f"--rerun must be one of {list(RERUN_MODES)}, got {self.rerun!r}")
        if self.on_unreachable is not None and self.on_unreachable not in ("stop", "continue"):
            raise ConfigError(
                f"--on-unreachable must be stop or continue, got {self.on_unreachable!r}"
            )
        for target in (self.output, self.metrics, self.export, self.rrd):
            if target is not None and not target.resolve().parent.is_dir():
                raise ConfigError(f"cannot write {target}: folder {target.parent} does not exist")
        for name, t, dx in self.pushes:
            if not (np.isfinite(t) and t >= 0 and np.all(np.isfinite(dx))):
                raise ConfigError(f"--push {name}@{t}: T must be >= 0 s and DX finite numbers")
        check_flags(self.flags)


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


def joint_metrics(team: TeamModel, result: ReplayResult, arms: Sequence[Any]) -> ReplayResult:
    """The result with its metrics recomputed on the reached tool positions (``p_tool`` of
    each ArmReplay, None for a Cartesian agent) and the joint-space metrics added, and its
    formation error taken from the reached positions."""
    ro = result.rollout
    reached = ro.x.copy()
    for i, arm in enumerate(arms):
        if arm is not None:
            reached[:, i] = arm.p_tool
    scale = result.settings.tau / result.settings.tau_train
    m = copy.deepcopy(result.metrics)
    for i, (agent, arm) in enumerate(zip(team.agents, arms, strict=True)):
        if arm is None:
            continue
        tr, tr_all = tracking_rmse(ro.t, arm.p_tool, agent, scale)
        m["agents"][agent.name].update(
            tracking_rmse=tr,
            tracking_rmse_all=tr_all,
            goal_error=float(np.linalg.norm(arm.p_tool[-1] - result.settings.goal[i])),
            ik_residual_max=float(arm.residual.max()),
            ik_unconverged_steps=int(np.count_nonzero(~arm.converged)),
            joint_limit_violations=int(np.count_nonzero(arm.at_limit)),
            joint_velocity_violations=int(np.count_nonzero(arm.velocity_exceeded)),
        )
    st = result.settings
    mismatch = goal_mismatch(st.goal, st.cooperation)
    team_m, fe = team_metrics(ro.t, reached, st.cooperation, st.pushes, team.names, mismatch)
    m.update(team_m)
    return dataclasses.replace(result, formation_error=fe, metrics=m)


@dataclass(frozen=True, eq=False)
class ReplayRun:
    """What ``replay_files`` did: the team it replayed (settings applied), the result (metrics
    included), the arms (None per Cartesian agent), the files written and timings [s]."""

    team: TeamModel
    result: ReplayResult
    arms: list[Any]
    written: list[Path]
    timings: dict[str, float]


def _pushes(team: TeamModel, items: Sequence[tuple[str, float, tuple[float, ...]]]) -> list[Push]:
    out = []
    for name, t, dx in items:
        if name not in team.names:
            raise ConfigError(f"--push names unknown agent {name!r}; agents are {list(team.names)}")
        out.append(Push(team.index(name), float(t), tuple(float(v) for v in dx)))
    return out


def _solve_arms(team: TeamModel, result: ReplayResult, policy: str) -> tuple[ReplayResult, list]:
    """IK of every arm (progress on stderr); unreachable targets stop the replay (policy
    "stop") or are printed as warnings ("continue")."""
    from gpdmp_cli.robot.arms import solve_arms

    n_arms = sum(a.robot is not None for a in team.agents)
    done = 0

    def progress(name: str) -> None:
        nonlocal done
        done += 1
        print(f"inverse kinematics: {name} ({done} of {n_arms}) ...", file=sys.stderr, flush=True)

    arms = solve_arms(team, result, progress=progress)
    reports = [a.report for a in arms if a is not None and a.report]
    if reports and policy == "stop":
        raise ReplayError(
            "; ".join(reports) + " — nothing written (use --on-unreachable continue to write "
            "the replay with these steps flagged)"
        )
    for rep in reports:
        print(f"warning: {rep}", file=sys.stderr)
    return joint_metrics(team, result, arms), arms


def _load(
    model: Path | None, opts: ReplayOptions, echo: Callable[[str], None]
) -> tuple[TeamModel, Path]:
    """The team with the replay-time settings applied, and the model file it came from."""
    from gpdmp_cli.pipeline.bundled import prepare_bundled

    settings = load_replay_settings(opts.config) if opts.config is not None else None
    model_path = model if model is not None else prepare_bundled(echo)
    return replay_settings(read_model(model_path), settings, opts.flags), model_path


def replay_files(
    model: Path | None, opts: ReplayOptions, echo: Callable[[str], None] = lambda _l: None
) -> ReplayRun:
    """The whole ``gpdmp replay``: read ``model`` (None: the bundled scenario, trained into the
    cache on first use), apply ``opts``, simulate, solve the arms, write the files, stream to
    Rerun, and ``echo`` the metrics table."""
    team, model_path = _load(model, opts, echo)
    robots = team.has_robots and not opts.no_robots
    mode = opts.rerun or team.rerun
    if mode == "auto":
        mode = "save" if robots else "none"
    if opts.export is not None and not robots:
        raise ConfigError("--export needs a model whose agents have robots (and no --no-robots)")
    pushes = _pushes(team, opts.pushes)
    compile_s = warm_up()
    if compile_s > 1.0:
        print(f"compiled the replay kernel in {compile_s:.1f} s (cached for later runs)",
              file=sys.stderr)  # fmt: skip
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    result = run_replay(
        team, scheme=opts.cooperation, goals={k: np.asarray(v) for k, v in opts.goals.items()},
        starts={k: np.asarray(v) for k, v in opts.starts.items()}, tau=opts.tau,
        duration=opts.duration, dt=opts.dt, pushes=pushes,
        goal_tolerance=GOAL_TOLERANCE_M if team.has_robots else 0.0,
    )  # fmt: skip
    timings["simulation"] = time.perf_counter() - t0
    arms: list[Any] = [None] * len(team.agents)
    if robots:
        t0 = time.perf_counter()
        result, arms = _solve_arms(team, result, opts.on_unreachable or team.ik.on_unreachable)
        timings["ik"] = time.perf_counter() - t0
        if opts.export is not None:
            from gpdmp_cli.io.joints_csv import check_export

            check_export(arms, result.settings.dt)
    written = _write(team, result, arms, opts, Path(model_path).resolve())
    echo(metrics_table(result.metrics))
    steps = result.rollout.t.shape[0] - 1
    sim_s = timings["simulation"]
    echo(
        f"simulated {steps} steps x {len(team.agents)} agents in {sim_s:.3f} s "
        f"({1e6 * sim_s / max(steps * len(team.agents), 1):.2f} us per agent-step)"
        + (f"; IK {timings['ik']:.2f} s" if "ik" in timings else "")
    )
    if mode != "none":
        t0 = time.perf_counter()
        written += _stream(team, result, arms, opts, mode, echo)
        timings["rerun"] = time.perf_counter() - t0
        echo(f"Rerun ({mode}) in {timings['rerun']:.2f} s")
    echo("wrote " + ", ".join(str(p) for p in written))
    return ReplayRun(team, result, arms, written, timings)


def _write(
    team: TeamModel, result: ReplayResult, arms: list[Any], opts: ReplayOptions, model: Path
) -> list[Path]:
    """replay.h5, metrics.json and the joint CSVs; the files written."""
    text = metrics_json(result.metrics)
    write_replay(opts.output, team, result, model_file=str(model), arms=arms)
    written = [opts.output]
    if opts.metrics is not None:
        write_text_atomic(opts.metrics, text + "\n")
        written.append(opts.metrics)
    if opts.export is not None:
        from gpdmp_cli.io.joints_csv import export_joints

        written += export_joints(opts.export, arms, result.rollout.t, result.settings.dt)
    return written


def _stream(
    team: TeamModel,
    result: ReplayResult,
    arms: list[Any],
    opts: ReplayOptions,
    mode: str,
    echo: Callable[[str], None],
) -> list[Path]:
    """The Rerun scene in ``mode``; the .rrd written (if any)."""
    from gpdmp_cli.viz.replay_scene import stream_to_rerun

    def served(url_: str) -> None:
        echo(f"serving the replay to Rerun viewers at {url_} (Ctrl-C to stop)")

    rrd = opts.rrd if opts.rrd is not None else opts.output.with_suffix(".rrd")
    stream_to_rerun(
        team, result, arms, mode=mode, path=rrd if mode == "save" else None, url=opts.url,
        display_rate=opts.display_rate or team.display_rate, on_serve=served,
    )  # fmt: skip
    return [rrd] if mode == "save" else []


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
