"""The robot part of a replay: IK of every arm along its reproduced tool-point path, the metrics
in joint space, the joint-trajectory export and the Rerun scene.

The cooperative DMP runs in Cartesian space on the commanded positions; IK follows it open loop,
warm-started from the previous control step. The tool positions actually reached (``p_tool``,
forward kinematics of q) are what tracking and formation metrics are computed on.
Shapes: T samples, nq joints.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import os
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gpdmp_cli.core.model import TeamModel
from gpdmp_cli.core.replay import ReplayResult, tracking_rmse
from gpdmp_cli.core.team_metrics import goal_mismatch, link_errors, team_metrics
from gpdmp_cli.errors import ReplayError
from gpdmp_cli.io.h5util import publish
from gpdmp_cli.robot import (
    RobotModel,
    check_joint_trajectory,
    describe,
    load_robot,
    solve_point,
    solve_trajectory,
    tool_positions,
    unreachable_report,
)


@dataclass(frozen=True, eq=False)
class ArmReplay:
    """One arm's joint-space replay. q (T, nq) [rad]; residual (T,) [m]; converged, at_limit,
    velocity_exceeded (T,) bool; p_tool (T, 3) [m] = FK(q); report: the unreachable report."""

    name: str
    robot: RobotModel
    q: np.ndarray
    residual: np.ndarray
    converged: np.ndarray
    at_limit: np.ndarray
    velocity_exceeded: np.ndarray
    p_tool: np.ndarray
    report: str | None


def solve_arms(
    team: TeamModel, result: ReplayResult, progress: Callable[[str], None] | None = None
) -> list[ArmReplay | None]:
    """IK for every agent that has a robot (None for Cartesian agents), in agent order."""
    ik = team.ik
    hold = ik.orientation == "hold"
    t = result.rollout.t
    dt = result.settings.dt
    arms: list[ArmReplay | None] = []
    for i, agent in enumerate(team.agents):
        spec = agent.robot
        if spec is None:
            arms.append(None)
            continue
        if progress:
            progress(agent.name)
        robot = load_robot(spec.robot, spec.base, spec.tool)
        x = result.rollout.x[:, i]
        q_init = robot.q_neutral if spec.q_init is None else np.asarray(spec.q_init, dtype=float)
        # the start configuration: from q_init to the replay's first target (orientation of
        # q_init held), then the trajectory holds the orientation of that start
        q0, _, _ = solve_point(robot, x[0], q_init, hold_orientation=hold, tol=ik.tolerance)
        res = solve_trajectory(
            robot, x, q0, dt=dt, hold_orientation=hold, tol=ik.tolerance,
            max_iter=ik.max_iterations,
        )  # fmt: skip
        arms.append(
            ArmReplay(
                name=agent.name,
                robot=robot,
                q=res.q,
                residual=res.residual,
                converged=res.converged,
                at_limit=res.at_limit,
                velocity_exceeded=res.velocity_exceeded,
                p_tool=tool_positions(robot, res.q),
                report=unreachable_report(res, t, agent.name, ik.tolerance),
            )
        )
    return arms


def joint_metrics(
    team: TeamModel, result: ReplayResult, arms: Sequence[ArmReplay | None]
) -> ReplayResult:
    """The result with its metrics recomputed on the reached tool positions (p_tool) and the
    joint-space metrics added, and its formation error taken from the reached positions."""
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


def export_paths(path: Path, arms: Sequence[ArmReplay | None]) -> list[tuple[ArmReplay, Path]]:
    """joints.csv -> joints_<agent>.csv for every arm."""
    return [(a, path.with_name(f"{path.stem}_{a.name}{path.suffix or '.csv'}")) for a in arms if a]


def check_export(arms: Sequence[ArmReplay | None], dt: float) -> None:
    """ReplayError naming agent, joint, time and excess if an arm's joint trajectory violates
    its position, velocity or acceleration limits (checked at the control rate dt [s])."""
    if not any(arm is not None for arm in arms):
        raise ReplayError("--export needs agents with robots; this replay has none")
    for arm in arms:
        if arm is None:
            continue
        violations = check_joint_trajectory(arm.robot, arm.q, dt)
        if violations:
            order = {"position": 0, "velocity": 1, "acceleration": 2}
            kind = min((v.kind for v in violations), key=order.__getitem__)
            worst = max(
                (v for v in violations if v.kind == kind),
                key=lambda v: v.excess / max(v.limit, 1e-12),
            )  # the most basic kind first: position, then velocity, then acceleration
            more = f" (and {len(violations) - 1} more)" if len(violations) > 1 else ""
            raise ReplayError(
                f"not exporting: agent {arm.name!r}: {describe(worst)}{more}; slow the replay "
                "down with --tau > 1 or move the goal"
            )


def export_joints(
    path: Path, arms: Sequence[ArmReplay | None], t: np.ndarray, dt: float
) -> list[Path]:
    """Check the limits (``check_export``), then write ``<stem>_<agent>.csv`` (columns time
    [s], q1..qn [rad]) for each arm. Nothing is written if any arm violates a limit."""
    check_export(arms, dt)
    targets = export_paths(path, arms)
    tmps: list[tuple[str, Path]] = []
    try:
        for arm, target in targets:
            if not target.parent.is_dir():
                raise ReplayError(f"cannot write {target}: folder {target.parent} does not exist")
            fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
            tmps.append((tmp, target))
            header = ",".join(["time", *(f"q{k + 1}" for k in range(arm.q.shape[1]))])
            with os.fdopen(fd, "w", encoding="ascii") as fh:
                np.savetxt(fh, np.column_stack([t, arm.q]), delimiter=",", header=header,
                           comments="", fmt="%.9f")  # fmt: skip
        for tmp, target in tmps:
            publish(tmp, target)
    finally:
        for tmp, _ in tmps:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
    return [target for _, target in targets]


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
) -> dict[str, float]:
    """Send the replay to Rerun (see ``gpdmp_cli.viz.rerun_stream``)."""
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
        on_serve=on_serve,
    )  # fmt: skip
