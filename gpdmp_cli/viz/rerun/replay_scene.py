"""The replay's Rerun scene from a replay result: each agent's reached path (the arm's tool
positions where it has one), its demonstrations and arm, the cooperation signals and the
events (pushes, IK flags), handed to :func:`gpdmp_cli.viz.rerun.stream.stream_replay`. With
orientation, each agent's reached orientation (an arm's from its forward kinematics, else the
reproduced one) and the orientation signals (``pose_signals``); the tilt of a pose link, whose
object is taught to turn, is not an error and is left out. Of a closed-loop replay
(``result.measured``), each agent's measured tool path beside the commanded one, its
commanded-vs-measured distance, its holds and its goal changes (``closed_loop_events``)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.core.demos.quaternion import (
    conjugate,
    exp_map,
    log_map,
    multiply,
    rotation_angle,
)
from gpdmp_cli.core.team.cooperation import Cooperation
from gpdmp_cli.core.team.model import TeamModel
from gpdmp_cli.core.team.replay import ReplayResult
from gpdmp_cli.core.team.team_metrics import link_errors, pose_errors
from gpdmp_cli.robot.arms import ArmReplay
from gpdmp_cli.robot.clearance import CollisionCheck
from gpdmp_cli.viz.rerun.scene import MM_PER_M, PoseSignals
from gpdmp_cli.viz.rerun.scene_events import (
    Contacts,
    Events,
    GoalChange,
    HoldFlags,
    IKFlags,
    PushEvent,
)


def stream_to_rerun(
    team: TeamModel,
    result: ReplayResult,
    arms: Sequence[ArmReplay | None],
    *,
    mode: str,
    path: Path | None,
    url: str | None,
    display_rate: float,
    on_serve: Callable[[str], None] | None = None,
    recording_id: str | None = None,
    signal_rate: float | None = None,
    clearance: CollisionCheck | None = None,
) -> dict[str, float]:
    """Send the replay to Rerun (see ``gpdmp_cli.viz.rerun.stream`` for the modes and the
    rates: display_rate [Hz] of the 3-D scene, signal_rate [Hz] of the signals' min/max bins,
    None: its default); clearance: the arms' ``robot.clearance.CollisionCheck`` (None: not
    plotted); timings [s]."""
    from gpdmp_cli.viz.rerun.scene import ClearanceSignals
    from gpdmp_cli.viz.rerun.stream import SceneAgent, SceneArm, Signals, stream_replay

    ro = result.rollout
    quats = reached_quats(result, arms)
    measured = result.measured
    unit = "mm" if team.has_robots else "units"
    agents = []
    for i, (agent, arm) in enumerate(zip(team.agents, arms, strict=True)):
        scene_arm = None
        x = ro.x[:, i]
        if arm is not None:
            x = arm.p_tool
            scene_arm = SceneArm(
                urdf_path=arm.robot.urdf_path,
                T_world_base=arm.robot.T_world_base.homogeneous,
                joint_names=tuple(arm.robot.joint_names),
                q=arm.q,
            )
        demos = tuple((d.x, d.mask) for d in agent.demos)
        quat = None if quats is None else quats[:, i]
        y = None if measured is None else measured[:, i]
        agents.append(
            SceneAgent(name=agent.name, x=x, demos=demos, arm=scene_arm, quat=quat, measured=y)
        )
    coop = result.settings.cooperation
    shown = np.stack([a.x for a in agents], axis=1)  # what the scene draws (p_tool for arms)
    pose = None
    if quats is not None:
        pose = pose_signals(team, result, arms, shown, quats, unit)
    measured_error = None
    if measured is not None:  # as metrics["closed_loop"]: the commands against the plant
        measured_error = np.linalg.norm(ro.x - measured, axis=2)
    signals = Signals(
        t=ro.t, sigma=ro.sigma_hat, kappa=ro.kappa, eta=ro.eta, phase=ro.phase, leader=ro.leader,
        formation_error=result.formation_error, links=coop.links, distance=coop.distance,
        tilt=_tilt(shown, coop, pose, result.tilt), pose=pose, measured_error=measured_error,
        length_unit=unit,
        clearance=None if clearance is None or not clearance.trace
        else ClearanceSignals(clearance.trace_t, clearance.trace),
    )  # fmt: skip
    return stream_replay(
        agents, signals, mode=mode, path=path, url=url, display_rate=display_rate,
        on_serve=on_serve, recording_id=recording_id, signal_rate=signal_rate,
        events=replay_events(result, arms, team.names, clearance),
        scene=team.scene if team.has_robots else None,
    )  # fmt: skip


def reached_quats(result: ReplayResult, arms: Sequence[ArmReplay | None]) -> np.ndarray | None:
    """(T, N, 4) the orientations the scene draws: an arm's from its forward kinematics, else
    the reproduced ones; None for a replay without orientation."""
    quat = result.rollout.quat
    if quat is None:
        return None
    out = quat.copy()
    for i, arm in enumerate(arms):
        if arm is not None and arm.quat_tool is not None:
            out[:, i] = arm.quat_tool
    return out


def _tilt(
    shown: np.ndarray, coop: Cooperation, pose: PoseSignals | None, known: np.ndarray | None
) -> np.ndarray | None:
    """(T, L) each link's tilt against its offset [deg], NaN for a pose link (its object turns
    as taught); None without offsets, or when every link is a pose link. known: the
    replay's own tilt of the positions shown (``ReplayResult.tilt``), or None (computed)."""
    if coop.offset is None:
        return None
    tilt = known.copy() if known is not None else link_errors(shown, coop).tilt_deg
    if pose is None:
        return tilt
    if pose.pose_link.all():
        return None
    tilt[:, pose.pose_link] = np.nan
    return tilt


def demo_angle_deg(
    t: np.ndarray, quat: np.ndarray, demos: Sequence[Demonstration], time_scale: float
) -> np.ndarray:
    """(T,) the angle [deg] between orientations quat (T, 4) at times t (T,) [s] and an
    agent's demonstrations (their trained orientation) at the same time, their time scaled
    by ``time_scale`` (tau_replay / tau_train) and held at their ends; RMS over the
    demonstrations with an orientation (NaN without any). A demonstration's orientation
    between two samples is interpolated along the shorter rotation between them (slerp): the
    nearest sample instead would add the turn of half a sample step (0.07 deg at 37 deg/s and
    250 Hz), more than a good replay's error."""
    sq = []
    for d in demos:
        if d.quat is None:
            continue
        at = _slerp(d.t - d.t[0], d.quat, (t - t[0]) / time_scale)
        sq.append(np.degrees(rotation_angle(quat, at)) ** 2)
    if not sq:
        return np.full(t.shape[0], np.nan)
    return np.sqrt(np.mean(sq, axis=0))


def _slerp(td: np.ndarray, qd: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(T, 4) the orientations qd (K, 4) at times td (K,) [s] interpolated at t (T,) [s]
    (clipped to [td[0], td[-1]]): q_k exp(u log(q_k* q_k+1)), u the fraction of the step."""
    if td.shape[0] == 1:
        return np.repeat(qd, t.shape[0], axis=0)
    tc = np.clip(t, td[0], td[-1])
    k = np.clip(np.searchsorted(td, tc, side="right") - 1, 0, td.shape[0] - 2)
    u = (tc - td[k]) / (td[k + 1] - td[k])
    step = log_map(multiply(conjugate(qd[k]), qd[k + 1]))  # the rotation from k to k + 1
    return multiply(qd[k], exp_map(u[:, None] * step))


def pose_signals(
    team: TeamModel,
    result: ReplayResult,
    arms: Sequence[ArmReplay | None],
    shown: np.ndarray,
    quats: np.ndarray,
    length_unit: str,
) -> PoseSignals:
    """The orientation signals of a replay with orientation: per agent the angle of its drawn
    orientation quats (T, N, 4) to its demonstrations and an arm's IK angle (reproduced vs
    reached), per pose link the errors of the drawn poses (positions shown (T, N, 3)); the
    relative position in ``length_unit`` ("mm": metres times MM_PER_M, else as is)."""
    ro = result.rollout
    st = result.settings
    coop = st.cooperation
    reproduced = quats if ro.quat is None else ro.quat
    scale = st.tau / st.tau_train
    angles = [demo_angle_deg(ro.t, quats[:, i], a.demos, scale) for i, a in enumerate(team.agents)]
    angle = np.stack(angles, axis=1)
    ik = None
    if any(arm is not None for arm in arms):
        ik = np.full(angle.shape, np.nan)
        for i, arm in enumerate(arms):
            if arm is not None:
                ik[:, i] = np.degrees(rotation_angle(reproduced[:, i], quats[:, i]))
    pose_link = np.array([k == "pose" for k in coop.kinds], dtype=bool)
    T, L = ro.t.shape[0], coop.links.shape[0]
    position, rotation = np.full((T, L), np.nan), np.full((T, L), np.nan)
    if pose_link.any():
        position, rotation = pose_errors(shown, quats, coop)
    if length_unit == "mm":
        position = MM_PER_M * position
    return PoseSignals(angle, pose_link, position, rotation, ik, length_unit)


def replay_events(
    result: ReplayResult,
    arms: Sequence[ArmReplay | None],
    names: Sequence[str] = (),
    clearance: CollisionCheck | None = None,
) -> Events:
    """The pushes as applied (at the control step nearest their time), each arm's IK flags,
    a closed-loop replay's holds and goal changes (of the agents ``names``, in order) and the
    colliding links of the arms' collision check ``clearance``."""
    t = result.rollout.t
    dt = result.settings.dt
    pushes = tuple(
        PushEvent(
            p.agent, int(np.clip(np.rint((p.t - t[0]) / dt), 0, t.shape[0] - 1)), np.asarray(p.dx)
        )
        for p in result.settings.pushes
    )
    ik = tuple(
        IKFlags(i, arm.converged, arm.at_limit, arm.velocity_exceeded)
        for i, arm in enumerate(arms)
        if arm is not None
    )
    holds, goals = closed_loop_events(result, names)
    contacts = None
    if clearance is not None and clearance.shapes is not None:
        contacts = Contacts(tuple(c.pair for c in clearance.contacts), clearance.shapes)
    return Events(pushes=pushes, ik=ik, holds=holds, goals=goals, contacts=contacts)


def closed_loop_events(
    result: ReplayResult, names: Sequence[str]
) -> tuple[tuple[HoldFlags, ...], tuple[GoalChange, ...]]:
    """A closed-loop replay's holds (per held agent: held at the steps of t[k] in [start, end),
    as the simulation holds it) and goal changes (at the first step at or after their time,
    where the simulation sets them; the goal's n positions); none for an open-loop replay."""
    cl = result.metrics.get("closed_loop")
    if result.measured is None or cl is None:
        return (), ()
    t = result.rollout.t
    names = list(names)
    n = result.measured.shape[2]
    held: dict[int, np.ndarray] = {}
    for h in cl["holds"]:
        i = names.index(h["agent"])
        span = (t >= h["start"]) & (t < h["end"])
        held[i] = held.get(i, np.zeros(t.shape[0], dtype=bool)) | span
    holds = tuple(HoldFlags(i, flags) for i, flags in sorted(held.items()))
    goals = []
    for g in cl["goal_changes"]:
        step = int(np.searchsorted(t - t[0], g["t"] - 1e-9))
        if step < t.shape[0]:
            pose = np.asarray(g["pose"], dtype=np.float64)[:n]
            goals.append(GoalChange(names.index(g["agent"]), step, pose))
    return holds, tuple(goals)
