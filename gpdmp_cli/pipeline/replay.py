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
import functools
import importlib
import os
import sys
import threading
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp_cli.config import RERUN_MODES, load_replay_settings
from gpdmp_cli.core.demos.preprocess import MAX_POSITION
from gpdmp_cli.core.demos.quaternion import rotation_angle
from gpdmp_cli.core.team.cooperation import SCHEMES
from gpdmp_cli.core.team.model import TeamModel
from gpdmp_cli.core.team.replay import (
    ReplayResult,
    goal_misses,
    orientation_tracking_rmse,
    tracking_rmse,
)
from gpdmp_cli.core.team.replay import replay as run_replay
from gpdmp_cli.core.team.rollout import Push, warm_up
from gpdmp_cli.core.team.team_metrics import goal_mismatch, team_metrics
from gpdmp_cli.errors import ConfigError, GpdmpWarning, ReplayError
from gpdmp_cli.io.atomic import Output, OutputRun, check_folder, write_error
from gpdmp_cli.io.hdf5.deflated import SeriesPacker
from gpdmp_cli.io.replay_file import (
    metrics_json,
    prepack,
    warn_mixed,
    write_replay,
    write_text_atomic,
)
from gpdmp_cli.io.run_ids import file_sha256, run_id_of
from gpdmp_cli.pipeline.checked_model import read_checked_model
from gpdmp_cli.pipeline.native_build import start_background
from gpdmp_cli.pipeline.precompile import Background, cold, compile_own
from gpdmp_cli.pipeline.replay_settings import CooperationFlags, check_flags, replay_settings
from gpdmp_cli.pipeline.replay_text import metrics_table

__all__ = [
    "GOAL_TOLERANCE_M",
    "CooperationFlags",
    "ReplayOptions",
    "ReplayRun",
    "joint_metrics",
    "metrics_table",
    "read_checked_model",
    "replay_files",
    "replay_settings",
]

#: Inconsistent goals of a robot team (in metres) are reported above this mismatch (or 1 % of
#: the link's offset, if larger): 1 mm.
GOAL_TOLERANCE_M = 1e-3


@dataclass(frozen=True)
class ReplayOptions:
    """What ``gpdmp replay`` can be told; None: the model's (or the config's) value.

    cooperation: scheme; goals, starts: {agent: (n,)} [position unit]; tau [1]; duration, dt
    [s]; output, metrics, rrd: files; export: joint CSVs (a ``.csv`` name) or a ROS 2 bag
    folder (any other name), export_trajectory: the bag also holds one JointTrajectory per
    arm; no_robots: skip the IK; rerun: mode; url: viewer address; display_rate,
    signal_rate [Hz]; on_unreachable: "stop" | "continue"; config: a file whose
    [cooperation], [replay], [ik], [[link]] tables apply; pushes: (agent, t [s], dx) each;
    flags: cooperation settings of the command line; force: replace read-only outputs;
    strict: a goal missed (``core.team.replay.goal_misses``) is an error, nothing written;
    allow_collisions: --export writes a trajectory whose collision capsules overlap
    (``robot.clearance``; without it: exit 1, nothing written);
    plant, holds, goal_changes: a closed-loop replay (``pipeline.closed_loop``: "lag:T" |
    "delay:T"; "NAME@T0-T1"; "NAME@T=x,y,z").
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
    export_trajectory: bool = False
    signal_rate: float | None = None
    on_unreachable: str | None = None
    config: Path | None = None
    pushes: tuple[tuple[str, float, tuple[float, ...]], ...] = ()
    flags: CooperationFlags = field(default_factory=lambda: CooperationFlags())
    force: bool = False
    strict: bool = False
    plant: str | None = None
    holds: tuple[str, ...] = ()
    goal_changes: tuple[str, ...] = ()
    allow_collisions: bool = False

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
            ("signal-rate", self.signal_rate),
        ):
            if v is not None and not (np.isfinite(v) and v > 0):
                raise ConfigError(f"--{opt} must be a number > 0, got {v}")
        if self.rerun is not None and self.rerun not in RERUN_MODES:
            raise ConfigError(f"--rerun must be one of {list(RERUN_MODES)}, got {self.rerun!r}")
        if self.on_unreachable is not None and self.on_unreachable not in ("stop", "continue"):
            raise ConfigError(
                f"--on-unreachable must be stop or continue, got {self.on_unreachable!r}"
            )
        if self.export_trajectory and not self.bag_export:
            raise ConfigError(
                "--export-trajectory adds a topic to a ROS 2 bag: give --export a folder name "
                "such as replay_bag (a .csv name writes CSV files)"
            )
        for target in (self.output, self.metrics, self.export, self.rrd):
            if target is not None:
                check_folder(target)  # the whole check (io.atomic) comes once the model is read
        for opt, table in (("goal", self.goals), ("start", self.starts)):
            for name, values in table.items():
                pos = np.asarray(values, dtype=float)
                if not (np.all(np.isfinite(pos)) and np.all(np.abs(pos) <= MAX_POSITION)):
                    raise ConfigError(
                        f"--{opt} {name}={','.join(f'{x:g}' for x in pos)}: every value must be a "
                        f"finite number within +-{MAX_POSITION:.0e} (the position limit of a "
                        "recording, in its unit); give a position the agent can reach"
                    )
        for name, t, dx in self.pushes:
            if not (np.isfinite(t) and t >= 0 and np.all(np.isfinite(dx))):
                raise ConfigError(f"--push {name}@{t}: T must be >= 0 s and DX finite numbers")
        check_flags(self.flags)

    @property
    def closed_loop(self) -> bool:
        """The replay runs the online team against simulated arms (--plant, --hold,
        --goal-at)."""
        return self.plant is not None or bool(self.holds) or bool(self.goal_changes)

    @property
    def bag_export(self) -> bool:
        """--export names a ROS 2 bag folder (any name that does not end in .csv)."""
        return self.export is not None and self.export.suffix.lower() != ".csv"


def joint_metrics(team: TeamModel, result: ReplayResult, arms: Sequence[Any]) -> ReplayResult:
    """The result with its metrics recomputed on the reached tool positions (``p_tool`` of
    each ArmReplay, None for a Cartesian agent) and the joint-space metrics added, and its
    formation error taken from the reached positions."""
    ro = result.rollout
    reached = ro.x.copy()
    reached_q = None if ro.quat is None else ro.quat.copy()
    for i, arm in enumerate(arms):
        if arm is not None:
            reached[:, i] = arm.p_tool
            if reached_q is not None and arm.quat_tool is not None:
                reached_q[:, i] = arm.quat_tool
    scale = result.settings.tau / result.settings.tau_train
    m = copy.deepcopy(result.metrics)
    for i, (agent, arm) in enumerate(zip(team.agents, arms, strict=True)):
        if arm is None:
            continue
        clock = ro.t if result.own_time is None else result.own_time  # closed loop: own
        tr, tr_all = tracking_rmse(clock, arm.p_tool, agent, scale)
        m["agents"][agent.name].update(
            tracking_rmse=tr,
            tracking_rmse_all=tr_all,
            goal_error=float(np.linalg.norm(arm.p_tool[-1] - result.settings.goal[i])),
            ik_residual_max=float(arm.residual.max()),
            ik_unconverged_steps=int(np.count_nonzero(~arm.converged)),
            joint_limit_violations=int(np.count_nonzero(arm.at_limit)),
            joint_velocity_violations=int(np.count_nonzero(arm.velocity_exceeded)),
        )
        if reached_q is not None and result.settings.goal_quat is not None:
            otr, otr_all = orientation_tracking_rmse(clock, reached_q[:, i], agent, scale)
            m["agents"][agent.name].update(
                orientation_tracking_rmse_deg=otr,
                orientation_tracking_rmse_all_deg=otr_all,
                orientation_goal_error_deg=float(np.degrees(rotation_angle(
                    reached_q[-1, i], result.settings.goal_quat[i]))),
                ik_orientation_error_max_deg=float(np.degrees(np.nanmax(arm.orientation_error)))
                if arm.orientation_error is not None and np.isfinite(arm.orientation_error).any()
                else None,
            )  # fmt: skip
    st = result.settings
    mismatch = goal_mismatch(st.goal, st.cooperation)
    team_m, le = team_metrics(ro.t, reached, st.cooperation, st.pushes, team.names, mismatch,
                              reached_q)  # fmt: skip
    m.update(team_m)
    return dataclasses.replace(result, formation_error=le.own, metrics=m, tilt=le.tilt_deg)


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


def _check_goals(
    team: TeamModel, result: ReplayResult, arms: Sequence[Any], strict: bool
) -> ReplayResult:
    """Each agent that ends beyond 1 mm (an arm: GOAL_TOLERANCE_M) or 1 % of its range of its
    goal (``core.team.replay.goal_misses``): a GpdmpWarning naming the cause, the miss in the
    metrics (agents/<name>/goal_missed: limit, cause, needed_duration), or with ``strict``
    a ReplayError before anything is written."""
    reached = result.rollout.x[-1].copy()
    for i, arm in enumerate(arms):
        if arm is not None:
            reached[i] = arm.p_tool[-1]
    misses = goal_misses(team, result, reached, GOAL_TOLERANCE_M)
    if strict and misses:
        more = f" (and {len(misses) - 1} more)" if len(misses) > 1 else ""
        raise ReplayError(f"--strict: {misses[0].describe()}{more} — nothing written")
    m = copy.deepcopy(result.metrics)
    for miss in misses:
        warnings.warn(miss.describe(), GpdmpWarning, stacklevel=2)
        m["agents"][miss.agent]["goal_missed"] = {
            "limit": miss.limit, "cause": miss.cause, "needed_duration": miss.needed,
        }  # fmt: skip
    return dataclasses.replace(result, metrics=m)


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


def _check_collisions(
    team: TeamModel,
    result: ReplayResult,
    arms: list[Any],
    opts: ReplayOptions,
    timings: dict[str, float],
    echo: Callable[[str], None],
) -> tuple[ReplayResult, list[Any], Any]:
    """The collision check of the arms (``robot.clearance``) and, where a pair comes closer
    than [ik] min_distance and [ik] avoid is on, the arms solved again keeping clear
    (``robot.arms.avoid_collisions``): one-line summaries, a GpdmpWarning for each pair kind
    still closer than min_distance, metrics["collision"], and with --export (not
    --allow-collisions) a ReplayError if any pair collides. Returns the result with the
    metrics, the arms and the check (for the Rerun plot)."""
    from gpdmp_cli.io.joints_csv import check_export_collisions
    from gpdmp_cli.robot.clearance import check_collisions

    check = check_collisions(team, arms, result.rollout.t)
    timings["collision"] = check.seconds
    margin = team.ik.min_distance
    before = min((c.distance for c in check.closest.values()), default=float("inf"))
    avoidance: dict[str, Any] | None = None
    if team.ik.avoid and before < margin:
        result, arms, check, avoidance = _avoid(team, result, arms, check, timings, echo)
    echo(check.summary() + f" [{check.pairs} pairs x {check.samples} steps in "
         f"{check.seconds:.2f} s]")  # fmt: skip
    if opts.export is not None and not opts.allow_collisions:
        check_export_collisions(check.contacts, lambda line: print(line, file=sys.stderr))
    for c in check.closest.values():
        if c.distance < margin:
            why = " (the IK's avoidance could not clear it)" if avoidance is not None else ""
            warnings.warn(
                f"{c.kind} clearance {1e3 * c.distance:.1f} mm < [ik] min_distance "
                f"{1e3 * margin:.0f} mm: {c.pair} at t = {c.time:.3f} s{why}",
                GpdmpWarning, stacklevel=2,
            )  # fmt: skip
    m = copy.deepcopy(result.metrics)
    m["collision"] = {"min_distance": margin, **check.metrics()}
    if avoidance is not None:
        m["collision"]["avoidance"] = avoidance
    return dataclasses.replace(result, metrics=m), arms, check


def _avoid(
    team: TeamModel,
    result: ReplayResult,
    arms: list[Any],
    check: Any,
    timings: dict[str, float],
    echo: Callable[[str], None],
) -> tuple[ReplayResult, list[Any], Any, dict[str, Any]]:
    """``robot.arms.avoid_collisions`` with a progress line per arm and round, and a summary:
    the result with its metrics on the new arms, the arms, their check and
    metrics["collision"]["avoidance"] (rounds, closest distance before and after [m], per
    arm the time [s] the null space moved it)."""
    from gpdmp_cli.robot.arms import avoid_collisions

    echo(check.summary())
    before = min(c.distance for c in check.closest.values())
    t0 = time.perf_counter()
    arms, check, rounds = avoid_collisions(
        team, result, arms, check,
        lambda name: print(f"inverse kinematics: {name} ...", file=sys.stderr, flush=True),
    )  # fmt: skip
    timings["avoidance"] = time.perf_counter() - t0
    after = min(c.distance for c in check.closest.values())
    dt = result.settings.dt
    active = {a.name: float(dt * np.count_nonzero(a.avoided))
              for a in arms if a is not None and a.avoided is not None}  # fmt: skip
    moved = ", ".join(f"{n} for {s:.2f} s" for n, s in active.items()) or "no arm"
    echo(f"collision avoidance: {rounds} round(s) in {timings['avoidance']:.2f} s, closest "
         f"{1e3 * before:.0f} -> {1e3 * after:.0f} mm; the null space moved {moved}")  # fmt: skip
    if rounds:
        result = joint_metrics(team, result, arms)
    summary = {"rounds": rounds, "closest_before": before, "closest_after": after,
               "active_s": active}  # fmt: skip
    return result, arms, check, summary


def _import_ahead(name: str) -> None:
    """Import the module ``name`` in a daemon thread, while this one runs compiled code that
    releases the GIL (the native library's rollout loop, ``gpdmp_cli.native``: started any
    earlier, the import's hold of the GIL delayed the Python before the loop, 0.08-0.12 s of
    it); this thread's own import of it later waits for that one (Python's module lock) and
    raises its error."""

    def run() -> None:
        try:
            importlib.import_module(name)
        except Exception:  # the caller's own import raises it, in its place
            pass

    threading.Thread(target=run, name="gpdmp-import", daemon=True).start()


def _simulate(
    team: TeamModel, opts: ReplayOptions, pushes: list[Push], beside: Callable[[], None] | None
) -> ReplayResult:
    """The team's replay with ``opts``: open loop (with ``pushes``), or closed loop through
    a plant (--plant, --hold, --goal-at). beside: called as the open loop's compiled loop
    starts (``core.team.rollout.rollout_packed``), else at once."""
    goals = {k: np.asarray(v) for k, v in opts.goals.items()}
    starts = {k: np.asarray(v) for k, v in opts.starts.items()}
    tolerance = GOAL_TOLERANCE_M if team.has_robots else 0.0
    if not opts.closed_loop:
        return run_replay(
            team, scheme=opts.cooperation, goals=goals, starts=starts, tau=opts.tau,
            duration=opts.duration, dt=opts.dt, pushes=pushes, goal_tolerance=tolerance,
            beside=beside,
        )  # fmt: skip
    if beside is not None:
        beside()
    from gpdmp_cli.pipeline.closed_loop import (
        closed_loop,
        parse_goal_changes,
        parse_holds,
        parse_plant,
    )

    if pushes:
        raise ConfigError("--push is for the open-loop replay; with --plant or --hold use "
                          "--hold to hold an arm")  # fmt: skip
    return closed_loop(
        team, plant=parse_plant(opts.plant), holds=parse_holds(opts.holds),
        goal_changes=parse_goal_changes(opts.goal_changes), scheme=opts.cooperation,
        goals=goals, starts=starts, tau=opts.tau, duration=opts.duration, dt=opts.dt,
        goal_tolerance=tolerance,
    )  # fmt: skip


def _load(
    model: Path | None, opts: ReplayOptions, echo: Callable[[str], None]
) -> tuple[TeamModel, Path]:
    """The team with the replay-time settings applied, and the model file it came from."""
    from gpdmp_cli.pipeline.bundled import prepare_bundled

    settings = load_replay_settings(opts.config) if opts.config is not None else None
    model_path = model if model is not None else prepare_bundled(echo)
    return replay_settings(read_checked_model(model_path), settings, opts.flags), model_path


def _outputs(
    team: TeamModel, opts: ReplayOptions, mode: str, robots: bool
) -> tuple[list[Output], Path | None, list[Path]]:
    """The files this replay writes (declared before it computes): the outputs, the .rrd (if
    saved) and the joint CSVs (if exported)."""
    outs = [Output("--output", opts.output)]
    if opts.metrics is not None:
        outs.append(Output("--metrics", opts.metrics))
    rrd = None
    if mode == "save":
        rrd = opts.rrd if opts.rrd is not None else opts.output.with_suffix(".rrd")
        outs.append(Output("--rrd" if opts.rrd is not None else "the .rrd (--rerun save)", rrd))
    csvs: list[Path] = []
    if opts.bag_export and robots:
        assert opts.export is not None
        outs.append(Output("--export", opts.export, folder=True))
    elif opts.export is not None and (robots or _oriented(team)):
        from gpdmp_cli.io.joints_csv import export_paths, pose_paths

        arms = [a for a in team.agents if a.robot] if robots else []
        csvs = [p for _, p in export_paths(opts.export, arms)]
        if _oriented(team):
            csvs += pose_paths(opts.export, list(team.names))
        outs += [Output("--export", p) for p in csvs]
    return outs, rrd, csvs


def _oriented(team: TeamModel) -> bool:
    """Every agent of ``team`` learnt an orientation (its replay has quaternions)."""
    return all(a.orientation is not None for a in team.agents)


def _poses(
    team: TeamModel, result: ReplayResult, arms: Sequence[Any]
) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(agent, positions (T, 3), orientations (T, 4)) of every agent of a team with
    orientation: what its arm's tool reached (FK of q), or its reproduced pose (Cartesian)."""
    ro = result.rollout
    if ro.quat is None:
        return []
    out = []
    for i, name in enumerate(team.names):
        arm = arms[i] if i < len(arms) else None
        if arm is not None and arm.quat_tool is not None:
            out.append((name, arm.p_tool, arm.quat_tool))
        else:
            out.append((name, ro.x[:, i], ro.quat[:, i]))
    return out


def _check_finite(team: TeamModel, result: ReplayResult) -> None:
    """ReplayError naming the agent and the time where the replay's state became non-finite."""
    ro = result.rollout
    bad = ~np.isfinite(ro.x).all(axis=2) | ~np.isfinite(ro.xd).all(axis=2)
    if bad.any():
        k, i = np.argwhere(bad)[0]
        raise ReplayError(
            f"the replay's state became non-finite: agent {team.names[i]!r} at t = "
            f"{ro.t[k]:.4g} s (step {k}); check the model (gpdmp inspect) and the replay "
            "options — nothing written"
        )


def replay_files(
    model: Path | None, opts: ReplayOptions, echo: Callable[[str], None] = lambda _l: None
) -> ReplayRun:
    """The whole ``gpdmp replay``: read ``model`` (None: the bundled scenario, trained into the
    cache on first use), apply ``opts``, check every output and the Rerun sink, simulate, solve
    the arms, then publish every file together (``io.atomic.OutputRun``: replay.h5, metrics,
    .rrd, joint CSVs, one run id), stream to a live Rerun viewer, and ``echo`` the metrics.
    On a cold numba cache the IK compiles in a second process meanwhile
    (``pipeline.precompile``)."""
    compiling = Background()
    try:
        with SeriesPacker() as packer:
            return _replay(model, opts, echo, compiling, packer)
    finally:
        compiling.stop()


def _replay(
    model: Path | None,
    opts: ReplayOptions,
    echo: Callable[[str], None],
    compiling: Background,
    packer: SeriesPacker,
) -> ReplayRun:
    """``replay_files``, with the second process ``compiling`` (``pipeline.precompile``) and
    replay.h5's series deflated ahead by ``packer`` (``io.hdf5.deflated``): the rollout's once
    simulated, the arms' once solved."""
    if model is None and not opts.no_robots:
        compiling.start()  # the bundled team has arms, and recording and training it takes a while
    team, model_path = _load(model, opts, echo)
    robots = team.has_robots and not opts.no_robots
    if robots:
        compiling.start()
    mode = opts.rerun or team.rerun
    if mode == "auto":
        mode = "save" if robots else "none"
    if opts.export is not None and not robots and (opts.bag_export or not _oriented(team)):
        raise ConfigError(
            "--export needs a model whose agents have robots (and no --no-robots), or a .csv "
            "name for the tool poses of a team with orientation"
        )
    if mode != "none":
        from gpdmp_cli.viz.rerun.sinks import check_sink  # rerun: not for --rerun none

        check_sink(mode, Path("replay.rrd") if mode == "save" else None, opts.url)
    outs, rrd, csvs = _outputs(team, opts, mode, robots)
    inputs: dict[str, Path] = {"input model": Path(model_path)}
    if opts.config is not None:
        inputs["--config file"] = opts.config
    run = OutputRun(outs, inputs, opts.force)
    with run.locked():  # not while another run publishes onto the same set (io.atomic)
        warn_mixed(opts.output)
    pushes = _pushes(team, opts.pushes)
    compile_s = warm_up(pose="pose" in team.cooperation.kinds)
    if compile_s > 1.0:
        print(f"compiled the replay kernel in {compile_s:.1f} s (cached for later runs)",
              file=sys.stderr)  # fmt: skip
    timings: dict[str, float] = {}
    # Pinocchio and the robot code load while the compiled loop simulates
    beside = functools.partial(_import_ahead, "gpdmp_cli.robot.arms") if robots else None
    t0 = time.perf_counter()
    result = _simulate(team, opts, pushes, beside)
    timings["simulation"] = time.perf_counter() - t0
    _check_finite(team, result)
    prepack(packer, team, result, None, team_series=not robots)
    arms: list[Any] = [None] * len(team.agents)
    if robots:
        say = functools.partial(print, file=sys.stderr, flush=True)
        if compiling.running and cold("own"):  # this process's part (precompile)
            t0 = time.perf_counter()
            say("compiling the collision check while a second process compiles the IK "
                "(once) ...")  # fmt: skip
            compile_own()
            say(f"... compiled in {time.perf_counter() - t0:.1f} s")
        compiling.wait(say)
        t0 = time.perf_counter()
        result, arms = _solve_arms(team, result, opts.on_unreachable or team.ik.on_unreachable)
        timings["ik"] = time.perf_counter() - t0
        prepack(packer, team, result, arms)
    clearance = None
    if robots:
        result, arms, clearance = _check_collisions(team, result, arms, opts, timings, echo)
    result = _check_goals(team, result, arms, opts.strict)
    echo(metrics_table(result.metrics, metres=team.has_robots))
    steps = result.rollout.t.shape[0] - 1
    sim_s = timings["simulation"]
    echo(
        f"simulated {steps} steps x {len(team.agents)} agents in {sim_s:.3f} s "
        f"({1e6 * sim_s / max(steps * len(team.agents), 1):.2f} us per agent-step)"
        + (f"; IK {timings['ik']:.2f} s" if "ik" in timings else "")
    )
    scene = _Scene(team, result, arms, opts, echo, clearance)
    with run:
        _write(scene, run, Path(model_path).resolve(), rrd, csvs, timings, packer)
    if rrd is not None:
        echo(f"Rerun (save) in {timings['rerun']:.2f} s")
    elif mode != "none":  # a live viewer, once every file is published
        t0 = time.perf_counter()
        scene.stream(mode, None, run.run_id)
        timings["rerun"] = time.perf_counter() - t0
        echo(f"Rerun ({mode}) in {timings['rerun']:.2f} s")
    echo("wrote " + ", ".join(str(p) for p in run.outputs))
    # the next replay starts without numba (gpdmp_cli.native): built once, in the background
    start_background(lambda line: print(line, file=sys.stderr))
    return ReplayRun(team, result, arms, run.outputs, timings)


@dataclass(frozen=True, eq=False)
class _Scene:
    """What the writers of one replay need."""

    team: TeamModel
    result: ReplayResult
    arms: list[Any]
    opts: ReplayOptions
    echo: Callable[[str], None]
    clearance: Any = None  # robot.clearance.CollisionCheck of the arms, or None

    def stream(self, mode: str, path: Path | None, run_id: str) -> None:
        """The Rerun scene in ``mode`` (to ``path`` for "save"), with the run id as its
        recording id."""
        from gpdmp_cli.viz.rerun.replay_scene import stream_to_rerun

        def served(url_: str) -> None:
            self.echo(f"serving the replay to Rerun viewers at {url_} (Ctrl-C to stop)")

        stream_to_rerun(
            self.team, self.result, self.arms, mode=mode, path=path, url=self.opts.url,
            display_rate=self.opts.display_rate or self.team.display_rate, on_serve=served,
            recording_id=run_id, signal_rate=self.opts.signal_rate or self.team.signal_rate,
            clearance=self.clearance,
        )  # fmt: skip


def _write(
    scene: _Scene,
    run: OutputRun,
    model: Path,
    rrd: Path | None,
    csvs: Sequence[Path],
    timings: dict[str, float],
    packer: SeriesPacker,
) -> None:
    """Every file of the replay into ``run``'s temp files: the joint export first (its writer
    checks the joint limits, so a violation stops the run before anything else is written),
    metrics.json (with the run id), the .rrd (checked complete), then replay.h5 with the list
    of its co-outputs."""
    opts, result = scene.opts, scene.result
    base = opts.output.resolve().parent
    manifest: list[dict[str, str]] = []
    if opts.bag_export:
        from gpdmp_cli.io.ros2_export import export_bag

        assert opts.export is not None
        export_bag(opts.export, scene.arms, result.rollout.t, result.settings.dt,
                   trajectory=opts.export_trajectory)  # fmt: skip
        manifest.append({"path": _relative(opts.export, base), "run_id": run.run_id})
    elif opts.export is not None:
        from gpdmp_cli.io.joints_csv import export_joints

        export_joints(opts.export, scene.arms, result.rollout.t, result.settings.dt,
                      _poses(scene.team, result, scene.arms))  # fmt: skip
        for p in csvs:
            tmp = run.temp_of(p)
            assert tmp is not None
            manifest.append({"path": _relative(p, base), "sha256": file_sha256(tmp)})
    if opts.metrics is not None:
        text = metrics_json({**result.metrics, "run_id": run.run_id})
        write_text_atomic(opts.metrics, text + "\n")
        manifest.append({"path": _relative(opts.metrics, base), "run_id": run.run_id})
    if rrd is not None:
        t0 = time.perf_counter()
        tmp = run.temp_for(rrd)
        try:
            scene.stream("save", Path(tmp), run.run_id)
        except OSError as exc:  # the .rrd's bytes could not be written (viz.rerun.sinks)
            raise write_error(rrd, exc) from None
        if run_id_of(tmp, ".rrd") != run.run_id:
            raise ReplayError(f"the Rerun file {rrd} could not be written completely (disk "
                              "full?) — nothing written")  # fmt: skip
        timings["rerun"] = time.perf_counter() - t0
        # the digest beside the id: checking a later run's set then needs no Rerun import
        manifest.append({"path": _relative(rrd, base), "run_id": run.run_id,
                         "sha256": file_sha256(tmp)})  # fmt: skip
    write_replay(opts.output, scene.team, result, model_file=str(model), arms=scene.arms,
                 outputs=manifest, packer=packer)  # fmt: skip


def _relative(path: Path, base: Path) -> str:
    return os.path.relpath(path.resolve(), base)
