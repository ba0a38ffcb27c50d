"""The replay's Rerun scene from a replay result: each agent's reached path (the arm's tool
positions where it has one), its demonstrations and arm, the cooperation signals and the
events (pushes, IK flags), handed to :func:`gpdmp_cli.viz.rerun_stream.stream_replay`."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from gpdmp_cli.core.team.model import TeamModel
from gpdmp_cli.core.team.replay import ReplayResult
from gpdmp_cli.core.team.team_metrics import link_errors
from gpdmp_cli.robot.arms import ArmReplay
from gpdmp_cli.viz.scene_events import Events, IKFlags, PushEvent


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
) -> dict[str, float]:
    """Send the replay to Rerun (see ``gpdmp_cli.viz.rerun_stream`` for the modes and the
    rates: display_rate [Hz] of the 3-D scene, signal_rate [Hz] of the signals' min/max bins,
    None: its default); timings [s]."""
    from gpdmp_cli.viz.rerun_stream import SceneAgent, SceneArm, Signals, stream_replay

    ro = result.rollout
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
        agents.append(SceneAgent(name=agent.name, x=x, demos=demos, arm=scene_arm))
    coop = result.settings.cooperation
    shown = np.stack([a.x for a in agents], axis=1)  # what the scene draws (p_tool for arms)
    signals = Signals(
        t=ro.t, sigma=ro.sigma_hat, kappa=ro.kappa, eta=ro.eta, phase=ro.phase, leader=ro.leader,
        formation_error=result.formation_error, links=coop.links, distance=coop.distance,
        tilt=link_errors(shown, coop).tilt_deg if coop.offset is not None else None,
    )  # fmt: skip
    return stream_replay(
        agents, signals, mode=mode, path=path, url=url, display_rate=display_rate,
        on_serve=on_serve, recording_id=recording_id, signal_rate=signal_rate,
        events=replay_events(result, arms),
    )  # fmt: skip


def replay_events(result: ReplayResult, arms: Sequence[ArmReplay | None]) -> Events:
    """The pushes as applied (at the control step nearest their time) and each arm's IK flags."""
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
    return Events(pushes=pushes, ik=ik)
