"""Two KUKA LWR 4+ facing each other whose tools follow the forward kinematics of a joint
motion (``facing_pair``): the few attributes of a team, a replay result and the arms that
``robot.arms.solve_arms``, ``robot.clearance.check_collisions`` and
``robot.arms.avoid_collisions`` read, not a trained model, so the scene is exact. The elbow
scenario of the collision avoidance (``testing.elbow_scene``) and the second compiling
process (``pipeline.precompile``) are built on it.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from gpdmp_cli.core.demos.quaternion import quat_from_matrix
from gpdmp_cli.core.dmp.model import RobotSpec
from gpdmp_cli.core.team.model import IkSettings, Scene
from gpdmp_cli.robot.arms import ArmReplay
from gpdmp_cli.robot.models import load_robot, tool_positions, tool_rotations


def facing_pair(
    q_start: np.ndarray,
    q_end: np.ndarray,
    samples: int,
    dt: float,
    apart: float = 0.76,
    fk: bool = True,
) -> tuple[SimpleNamespace, SimpleNamespace, list[ArmReplay], np.ndarray]:
    """Two LWR 4+ ``apart`` [m] on the x axis, facing each other, each moving from q_start
    to q_end [rad] (7,) along a smoothstep over ``samples`` samples ``dt`` [s] apart. Returns
    (team, result, arms, t): the tools' targets (positions and rotations) are the forward
    kinematics of that motion, the arms start on them ([ik] orientation "taught"). fk False:
    the targets are zeros and identity rotations, not computed (a scene for the collision
    check only, which reads the joints)."""
    s = np.linspace(0.0, 1.0, samples)[:, None]
    s = s * s * (3 - 2 * s)
    q = q_start + (q_end - q_start) * s
    t = np.arange(samples) * dt
    agents, arms, x, quat = [], [], [], []
    half = apart / 2
    for name, base in (("left", (-half, 0, 0, 0, 0, 0)), ("right", (half, 0, 0, 0, 0, np.pi))):
        robot = load_robot("kuka_lwr4", base)
        p = tool_positions(robot, q) if fk else np.zeros((samples, 3))
        x.append(p)
        R = tool_rotations(robot, q) if fk else np.repeat(np.eye(3)[None], samples, axis=0)
        quat.append(quat_from_matrix(R))
        agents.append(SimpleNamespace(name=name, robot=RobotSpec("kuka_lwr4", base, tuple(q[0]))))
        ok = np.ones(samples, dtype=bool)
        arms.append(ArmReplay(name, robot, q, np.zeros(samples), ok, ~ok, ~ok, p, None))
    team = SimpleNamespace(
        agents=agents, names=("left", "right"), ik=IkSettings(orientation="taught"),
        cooperation=SimpleNamespace(links=np.zeros((0, 2), dtype=np.int64), distance=np.zeros(0)),
        scene=Scene(),
    )  # fmt: skip
    result = SimpleNamespace(
        rollout=SimpleNamespace(x=np.stack(x, axis=1), quat=np.stack(quat, axis=1), t=t),
        settings=SimpleNamespace(dt=dt),
    )
    return team, result, arms, t
