"""Replay of a trained team and the metrics a user judges it by.

Metrics (all in the position unit of the recordings):
- tracking_rmse: RMS Euclidean distance between the reproduced position, linearly interpolated
  to the demonstration's sample times (scaled by tau_replay / tau_train), and the processed
  demonstration over that agent's training samples; tracking_rmse_all: over all its samples.
- goal_error: ||x(end) - g||.
- per link (``core.team.team_metrics``): distance error |‖x_j - x_i‖ - d_ij|, displacement error
  ‖(x_j - x_i) - offset‖ and tilt, the angle between x_j - x_i and the offset; the formation
  error is each link's error in its own kind; leader switches; the recovery from pushes.

Shapes: T samples, N agents, n dims, L links.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from gpdmp_cli.core.demos.quaternion import matrix_from_quat, rotation_angle
from gpdmp_cli.core.dmp.model import AgentModel
from gpdmp_cli.core.dmp.orientation import CUT_WARNING, quaternions, start_coordinates
from gpdmp_cli.core.team.cooperation import Cooperation
from gpdmp_cli.core.team.model import TeamModel
from gpdmp_cli.core.team.rollout import AgentDynamics, Push, Rollout, rollout
from gpdmp_cli.core.team.team_metrics import goal_mismatch, leader_switches, team_metrics
from gpdmp_cli.errors import GpdmpWarning, ReplayError


@dataclass(frozen=True, eq=False)
class ReplaySettings:
    """What a replay ran with. tau [s/s]; duration, dt [s]; goal, start: (N, n); pushes as
    applied (agent index, time of the step [s], dx); goal_quat, start_quat (N, 4): the
    orientations (w, x, y, z) of a team with orientation, else None."""

    cooperation: Cooperation
    tau: float
    tau_train: float
    duration: float
    dt: float
    goal: np.ndarray
    start: np.ndarray
    pushes: tuple[Push, ...] = ()
    goal_quat: np.ndarray | None = None
    start_quat: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class ReplayResult:
    """settings, rollout, formation_error (T, L) (each link in its own kind), metrics;
    measured (T, N, n): what a closed-loop replay's simulated arms measured, and own_time
    (T,) [s] the team's own time (the clock minus what phase stopping held back; tracking is
    measured on it); both None for an open-loop replay. tilt (T, L) [deg]: each link's angle
    from its offset (``team_metrics.link_errors``), of the same positions as formation_error
    (the reached ones once ``pipeline.replay.joint_metrics`` ran; NaN without offsets or in
    1-D); None: not computed."""

    settings: ReplaySettings
    rollout: Rollout
    formation_error: np.ndarray
    metrics: dict[str, Any]
    measured: np.ndarray | None = None
    own_time: np.ndarray | None = None
    tilt: np.ndarray | None = None


def _override(
    name: str, what: str, values: Mapping[str, np.ndarray], agents: tuple[AgentModel, ...]
) -> tuple[np.ndarray, np.ndarray | None]:
    """The agents' ``what`` ("start" | "goal") positions (N, n) and, for a team with
    orientation, orientations (N, 4), with the --start/--goal overrides {agent: n values, or
    n + 4 with a quaternion qw, qx, qy, qz of any sign and norm}."""
    out = np.stack([getattr(a, what) for a in agents]).astype(float)
    oriented = all(a.orientation is not None for a in agents)
    quats = (
        np.stack([getattr(a.orientation, what) for a in agents if a.orientation is not None])
        if oriented
        else None
    )
    names = [a.name for a in agents]
    for key, v in values.items():
        if key not in names:
            raise ReplayError(f"--{name} names unknown agent {key!r}; agents are {names}")
        i = names.index(key)
        v = np.asarray(v, dtype=float).ravel()
        n = agents[i].n_dims
        sizes = (n, n + 4) if quats is not None else (n,)
        if v.size not in sizes:
            also = f" (or {n + 4} with a quaternion qw,qx,qy,qz)" if quats is not None else ""
            raise ReplayError(
                f"--{name} {key}={','.join(f'{c:g}' for c in v)} has {v.size} components, "
                f"agent {key!r} has {n} dimensions{also}"
            )
        if not np.all(np.isfinite(v)):
            raise ReplayError(f"--{name} {key}= must be finite numbers")
        out[i] = v[:n]
        if v.size == n + 4 and quats is not None:
            norm = float(np.linalg.norm(v[n:]))
            if not norm > 1e-6:
                raise ReplayError(f"--{name} {key}=: the quaternion qw,qx,qy,qz is zero")
            quats[i] = v[n:] / norm
    return out, quats


def formation_error(x: np.ndarray, coop: Cooperation) -> np.ndarray:
    """Each link's formation error in its own kind (T, L) for positions x (T, N, n):
    |‖x_i - x_j‖ - d_ij| (distance) or ‖(x_j - x_i) - offset‖ (displacement)."""
    from gpdmp_cli.core.team.team_metrics import link_errors

    return link_errors(x, coop).own


def orientation_tracking_rmse(
    t: np.ndarray, quat: np.ndarray, agent: AgentModel, time_scale: float
) -> tuple[float, float]:
    """(over training samples, over all samples) RMS angle [deg] between the reproduced
    orientation quat (T, 4), taken at the sample nearest each demonstration sample's time
    (scaled as ``tracking_rmse``), and the demonstration's orientation that trained."""
    sq_train, sq_all = [], []
    for d in agent.demos:
        if d.quat is None:
            continue
        td = (d.t - d.t[0]) * time_scale
        k = np.clip(np.searchsorted(t, td - 0.5 * (t[1] - t[0])), 0, t.shape[0] - 1)
        a2 = np.degrees(rotation_angle(quat[k], d.quat)) ** 2
        sq_all.append(a2)
        sq_train.append(a2[d.mask])
    if not sq_all:
        return float("nan"), float("nan")
    tr, al = np.concatenate(sq_train), np.concatenate(sq_all)
    return float(np.sqrt(tr.mean())) if tr.size else float("nan"), float(np.sqrt(al.mean()))


def tracking_rmse(
    t: np.ndarray, x: np.ndarray, agent: AgentModel, time_scale: float
) -> tuple[float, float]:
    """(over training samples, over all samples) for one agent; t (T,), x (T, n)."""
    sq_train, sq_all = [], []
    for d in agent.demos:
        td = (d.t - d.t[0]) * time_scale
        xr = np.stack([np.interp(td, t, x[:, k]) for k in range(x.shape[1])], axis=1)
        e2 = np.sum((xr - d.x) ** 2, axis=1)
        sq_all.append(e2)
        sq_train.append(e2[d.mask])
    tr = np.concatenate(sq_train)
    al = np.concatenate(sq_all)
    return float(np.sqrt(tr.mean())) if tr.size else float("nan"), float(np.sqrt(al.mean()))


def _warn_inconsistent_goals(
    mismatch: np.ndarray, coop: Cooperation, names: Sequence[str], tolerance: float
) -> None:
    """A GpdmpWarning for every displacement link whose goals differ from its offset by more
    than max(tolerance, 1 % of ‖offset‖)."""
    for e, miss in enumerate(mismatch):
        if coop.kinds[e] != "displacement" or coop.offset is None:
            continue
        limit = max(tolerance, 0.01 * float(np.linalg.norm(coop.offset[e])))
        if miss > limit:
            first, second = (names[int(k)] for k in coop.links[e])
            warnings.warn(
                f"link [{first}, {second}]: the goals differ from the link's offset by "
                f"{miss:.3g} (more than {limit:.3g}); a displacement formation keeps the "
                "offset, so each agent stops about half of that short of its goal. Move a "
                "goal (--goal), set the link's offset, or use formation distance",
                GpdmpWarning,
                stacklevel=3,
            )


def replay(
    team: TeamModel,
    *,
    scheme: str | None = None,
    cooperation: Cooperation | None = None,
    goals: Mapping[str, np.ndarray] | None = None,
    starts: Mapping[str, np.ndarray] | None = None,
    tau: float | None = None,
    duration: float | None = None,
    dt: float | None = None,
    pushes: Sequence[Push] = (),
    goal_tolerance: float = 0.0,
    beside: Callable[[], None] | None = None,
) -> ReplayResult:
    """Simulate the cooperative reproduction of ``team`` and compute its metrics.

    cooperation: settings replacing the model's (default: the model's); scheme: replaces the
    scheme of those; goals/starts: {agent: (n,)} overrides; tau: replay time scale (default:
    the trained tau); duration [s] (default: the model's, else 1.5 x the longest demonstration
    x tau / tau_train); dt [s] control step (default: the model's); pushes: moves of an
    agent's x during the replay. goal_tolerance [position unit]: a displacement link whose
    goals disagree with its offset by more than max(goal_tolerance, 1 % of ‖offset‖) gets a
    GpdmpWarning (the rigid formation then cannot reach both goals; the metrics' per-link
    ``goal_mismatch`` holds the number either way). beside: called just before the compiled
    loop starts (``rollout.rollout_packed``).
    """
    coop = team.cooperation if cooperation is None else cooperation
    if scheme is not None:
        coop = replace(coop, scheme=scheme)
    ts = team_start(team, goals, starts, tau)
    if duration is None:
        duration = default_duration(team, ts.scale)
    dt = team.dt if dt is None else float(dt)
    ro = rollout(ts.dyn, coop, ts.x0, ts.z0, ts.goal_state, float(duration), dt, pushes,
                 goal_rot=ts.goal_rot, beside=beside)  # fmt: skip
    ro = split_rollout(ro, ts)
    return replay_result(team, coop, ts, ro, dt, pushes, goal_tolerance)


def default_duration(team: TeamModel, scale: float) -> float:
    """The replay's duration [s] when none is given: the model's, else 1.5 x the longest
    demonstration, times the change of tau (scale)."""
    if team.duration:
        return team.duration * scale
    return 1.5 * max(a.duration for a in team.agents) * scale


def replay_result(
    team: TeamModel,
    coop: Cooperation,
    ts: TeamStart,
    ro: Rollout,
    dt: float,
    pushes: Sequence[Push] = (),
    goal_tolerance: float = 0.0,
) -> ReplayResult:
    """The ``ReplayResult`` (settings and metrics) of a rollout ``ro`` of the team started as
    ``ts`` (offline by ``replay``, or step by step by the online team)."""
    agents = team.agents
    scale, tau_new, tau_train = ts.scale, ts.tau, agents[0].params.tau
    goal, goal_q, start, start_q = ts.goal, ts.goal_quat, ts.start, ts.start_quat
    mismatch = goal_mismatch(goal, coop)
    _warn_inconsistent_goals(mismatch, coop, team.names, goal_tolerance)
    applied = tuple(
        sorted(
            (replace(p, t=float(ro.t[int(np.ceil(p.t / dt - 1e-9))])) for p in pushes),
            key=lambda p: p.t,
        )
    )
    per_agent = {}
    for i, a in enumerate(agents):
        tr, tr_all = tracking_rmse(ro.t, ro.x[:, i], a, scale)
        per_agent[a.name] = {
            "tracking_rmse": tr,
            "tracking_rmse_all": tr_all,
            "goal_error": float(np.linalg.norm(ro.x[-1, i] - goal[i])),
        }
        if ro.quat is not None and goal_q is not None:
            otr, otr_all = orientation_tracking_rmse(ro.t, ro.quat[:, i], a, scale)
            per_agent[a.name].update(
                orientation_tracking_rmse_deg=otr,
                orientation_tracking_rmse_all_deg=otr_all,
                orientation_goal_error_deg=float(
                    np.degrees(rotation_angle(ro.quat[-1, i], goal_q[i]))
                ),
            )
    team_m, le = team_metrics(ro.t, ro.x, coop, applied, team.names, mismatch, ro.quat)
    metrics: dict[str, Any] = {
        "cooperation": coop.scheme,
        "formation": sorted(set(coop.kinds)),
        "handover_rate": coop.handover_rate,
        "certainty_floor": coop.certainty_floor,
        "kappa_max": coop.kappa_max,
        "dt": dt,
        "duration": float(ro.t[-1]),
        **team_m,
        "leader_switches": leader_switches(ro.leader),
        "agents": per_agent,
    }
    settings = ReplaySettings(coop, tau_new, tau_train, float(ro.t[-1]), dt, goal, start, applied,
                              goal_q, start_q)  # fmt: skip
    return ReplayResult(settings=settings, rollout=ro, formation_error=le.own, metrics=metrics,
                        tilt=le.tilt_deg)  # fmt: skip


@dataclass(frozen=True, eq=False)
class TeamStart:
    """The team's DMPs and initial state for a replay (offline or online, ``gpdmp_cli.online``).

    dyn: per agent its gains (tau of the replay) and table. x0, z0, goal_state (N, n_state):
    the state's positions, then (a team with orientation) the rotation coordinates e =
    log(R F^T) about each agent's frame F (``core.dmp.orientation``: the trained goal and start
    coordinates, z0 = tau e'_0; a new goal orientation G is its own frame, goal 0);
    goal_rot (N, 3, 3) the frames' matrices, or None. goal, start (N, n): the positions;
    goal_quat, start_quat (N, 4): the goal and start orientations, frame_quat (N, 4) the
    frames, or None. tau [s/s] of the replay; scale = tau / tau_train."""

    dyn: tuple[AgentDynamics, ...]
    x0: np.ndarray
    z0: np.ndarray
    goal_state: np.ndarray
    goal_rot: np.ndarray | None
    goal: np.ndarray
    start: np.ndarray
    goal_quat: np.ndarray | None
    start_quat: np.ndarray | None
    tau: float
    scale: float
    frame_quat: np.ndarray | None = None

    @property
    def n_pos(self) -> int:
        return int(self.goal.shape[1])


def team_start(
    team: TeamModel,
    goals: Mapping[str, np.ndarray] | None = None,
    starts: Mapping[str, np.ndarray] | None = None,
    tau: float | None = None,
) -> TeamStart:
    """The ``TeamStart`` of ``team`` with the --goal / --start overrides {agent: values} and
    the replay's tau (None: the trained one)."""
    agents = team.agents
    tau_train = agents[0].params.tau
    tau_new = tau_train if tau is None else float(tau)
    if not (np.isfinite(tau_new) and tau_new > 0):
        raise ReplayError(f"--tau must be > 0, got {tau}")
    scale = tau_new / tau_train
    goal, goal_q = _override("goal", "goal", goals or {}, agents)
    start, start_q = _override("start", "start", starts or {}, agents)
    dyn = tuple(AgentDynamics(replace(a.params, tau=a.params.tau * scale), a.table)
                for a in agents)  # fmt: skip
    # z = tau x' is invariant under a change of tau; the trained z0 = tau_train v0.
    z0 = np.stack([a.params.tau * a.v0 for a in agents])
    if goal_q is None or start_q is None:
        return TeamStart(dyn, start, z0, goal, None, goal, start, None, None, tau_new, scale)
    frames, e_goal, e0 = [], [], []
    n = goal.shape[1]
    for i, a in enumerate(agents):
        o = a.orientation
        assert o is not None
        moved = np.size((goals or {}).get(a.name, ())) == n + 4
        # a new goal orientation: the coordinates about it (goal 0); else the trained ones
        frames.append(goal_q[i] if moved else o.about)
        e_goal.append(np.zeros(3) if moved else o.goal_e)
        started = np.size((starts or {}).get(a.name, ())) == n + 4
        if not moved and not started and o.start_coordinates is not None:
            e0.append(o.start_coordinates)
        else:
            e0.append(start_coordinates(start_q[i], frames[i], o.start_coordinates))
            _warn_near_half_turn(a.name, start_q[i], goal_q[i] if moved else o.goal)
    frame_q = np.stack(frames)
    goal_q = np.stack([quaternions(eg, fq) for eg, fq in zip(e_goal, frames, strict=True)])
    w0 = np.stack([a.params.tau * a.orientation.rate0 for a in agents if a.orientation])
    return TeamStart(
        dyn, np.concatenate([start, np.stack(e0)], axis=1), np.concatenate([z0, w0], axis=1),
        np.concatenate([goal, np.stack(e_goal)], axis=1), matrix_from_quat(frame_q), goal,
        start, goal_q, start_q, tau_new, scale, frame_q,
    )  # fmt: skip


def _warn_near_half_turn(name: str, start: np.ndarray, goal: np.ndarray) -> None:
    """GpdmpWarning when a --goal / --start orientation (4,) puts the start within
    ``CUT_WARNING`` of a half turn from the goal (4,): there the way round is a choice (the
    branch nearest the taught turn), and a slightly different quaternion turns the other way."""
    angle = float(rotation_angle(start[None], goal[None])[0])
    if angle > CUT_WARNING:
        warnings.warn(
            f"agent {name!r}: the start orientation is {np.degrees(angle):.0f}° from the goal "
            f"orientation (more than {np.degrees(CUT_WARNING):.0f}°, near the 180° where the "
            "way round is ambiguous); the tool turns the way nearest its taught turn, and a "
            "slightly different --goal or --start may turn it the other way round",
            GpdmpWarning,
            stacklevel=4,
        )


def split_rollout(ro: Rollout, ts: TeamStart) -> Rollout:
    """A rollout of the state of ``ts`` split back into positions and rotations (``Rollout``);
    as it is for a position-only team."""
    if ts.goal_quat is None:
        return ro
    n = ts.n_pos
    frame = ts.goal_quat if ts.frame_quat is None else ts.frame_quat
    quat = np.stack([quaternions(ro.x[:, i, n:], frame[i])
                     for i in range(ro.x.shape[1])], axis=1)  # fmt: skip
    return replace(
        ro, x=ro.x[:, :, :n], xd=ro.xd[:, :, :n], c=ro.c[:, :, :n], rot=ro.x[:, :, n:],
        rot_rate=ro.xd[:, :, n:], c_rot=ro.c[:, :, n:], quat=quat,
    )  # fmt: skip


#: The critically damped spring's error (1 + w t) e^(-w t) falls to 1e-3 of itself at w t = this.
SETTLE_WT = 9.233
#: A Cartesian agent's goal counts as missed beyond this fraction of its demonstrations' range.
GOAL_RANGE_FRACTION = 0.01


@dataclass(frozen=True)
class GoalMiss:
    """An agent that ended farther from its goal than ``limit``; metres: its positions are
    in metres (an arm: ``describe`` says mm).

    agent: its name; error, limit [position unit]; cause: "duration" (the replay ended before
    the DMP's spring could settle: ``needed`` [s] is the duration it needs), "reach" (its
    DMP reached the goal, its arm's tool did not: the goal is out of the arm's reach) or
    "held" (a displacement link whose goals disagree with its offset holds it off its goal,
    or it is at rest off its goal anyway: the coupling holds it there).
    """

    agent: str
    error: float
    limit: float
    cause: str
    needed: float | None = None
    metres: bool = False

    def describe(self) -> str:
        """One line for the user (lengths in mm for an arm, whose positions are in metres)."""
        if self.metres:
            dist = f"{1e3 * self.error:.3g} mm from its goal (more than {1e3 * self.limit:.3g} mm)"
        else:
            dist = f"{self.error:.3g} units from its goal (more than {self.limit:.3g} units)"
        head = f"agent {self.agent!r} ends {dist}"
        if self.cause == "duration":
            return (
                f"{head}: the replay is shorter than the DMP gains need to settle; it needs "
                f"about {self.needed:.4g} s (--duration), or stiffer [dmp] alpha"
            )
        if self.cause == "reach":
            return f"{head}: its DMP reaches the goal but the arm's tool does not: out of reach"
        return (
            f"{head}: the formation holds it off its goal (a displacement link's offset and "
            "the goals disagree, or the coupling): move a goal (--goal), set the link's "
            "offset, or use formation distance"
        )


def goal_limit(agent: AgentModel, arm_limit: float) -> float:
    """The goal error [position unit] beyond which ``agent`` missed its goal: ``arm_limit``
    [m] for an arm, else GOAL_RANGE_FRACTION of its demonstrations' largest range (at least
    1e-9 of the goal's size: an agent that does not move is not "off" by a rounding)."""
    if agent.robot is not None:
        return arm_limit
    x = np.concatenate([d.x for d in agent.demos], axis=0)
    rounding = 1e-9 * (1.0 + float(np.max(np.abs(agent.goal))))
    return max(GOAL_RANGE_FRACTION * float(np.max(np.ptp(x, axis=0))), rounding)


def goal_misses(
    team: TeamModel, result: ReplayResult, reached: np.ndarray | None, arm_limit: float
) -> list[GoalMiss]:
    """The agents of ``result`` that ended beyond :func:`goal_limit` of their goal, each with
    its cause (:class:`GoalMiss`). reached: (N, n) the positions the arms' tools reached at
    the end (the DMP's for a Cartesian agent), or None (the DMP's for all)."""
    ro, st = result.rollout, result.settings
    end = ro.x[-1] if reached is None else reached
    scale = st.tau / st.tau_train
    coop = st.cooperation
    mismatch = goal_mismatch(st.goal, coop)
    out = []
    for i, a in enumerate(team.agents):
        limit = goal_limit(a, arm_limit)
        err = float(np.linalg.norm(end[i] - st.goal[i]))
        if not err > limit:
            continue
        dmp_err = float(np.linalg.norm(ro.x[-1, i] - st.goal[i]))
        tau = a.params.tau * scale
        w = a.params.alpha / (2.0 * tau)  # the critically damped spring's rate (beta = a / 4)
        needed = a.duration * scale + SETTLE_WT / w
        moving = float(np.linalg.norm(ro.xd[-1, i])) * (1.0 / w) > limit
        held = (
            any(
                coop.kinds[e] == "displacement" and i in coop.links[e] and mismatch[e] > limit
                for e in range(coop.links.shape[0])
            )
            and coop.scheme != "none"
        )
        arm = a.robot is not None
        if dmp_err <= limit:
            out.append(GoalMiss(a.name, err, limit, "reach", metres=arm))
        elif held:
            out.append(GoalMiss(a.name, err, limit, "held", metres=arm))
        elif moving or st.duration < needed:
            out.append(GoalMiss(a.name, err, limit, "duration", needed, metres=arm))
        else:
            out.append(GoalMiss(a.name, err, limit, "held", metres=arm))
    return out
