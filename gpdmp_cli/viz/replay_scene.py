"""The replay's Rerun scene from a replay result: each agent's reached path (the arm's tool
positions where it has one), its demonstrations and arm, and the cooperation signals, handed
to :func:`gpdmp_cli.viz.rerun_stream.stream_replay`."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from gpdmp_cli.core.model import TeamModel
from gpdmp_cli.core.replay import ReplayResult
from gpdmp_cli.core.team_metrics import link_errors
from gpdmp_cli.robot.arms import ArmReplay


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
) -> dict[str, float]:
    """Send the replay to Rerun (see ``gpdmp_cli.viz.rerun_stream`` for the modes); timings [s]."""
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
        on_serve=on_serve, recording_id=recording_id,
    )  # fmt: skip
