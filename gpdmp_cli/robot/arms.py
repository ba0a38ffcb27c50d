"""The arms of a replay: IK of every robot agent along its reproduced tool-point path.

The cooperative DMP runs in Cartesian space on the commanded positions; IK follows it open loop,
warm-started from the previous control step (``robot.ik``). The tool positions actually reached
(``p_tool``, forward kinematics of q) are what the replay's tracking and formation metrics are
computed on (``pipeline.replay``). Shapes: T samples, nq joints.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gpdmp_cli.core.team.model import TeamModel
from gpdmp_cli.core.team.replay import ReplayResult
from gpdmp_cli.robot.ik import solve_point, solve_trajectory, unreachable_report
from gpdmp_cli.robot.models import RobotModel, load_robot, tool_positions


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
