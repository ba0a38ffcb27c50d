"""A test and benchmark scenario of collision avoidance (issue 22, item 5): two KUKA LWR 4+
whose elbows meet while their tools follow a taught path (``elbow_scene``).

What it returns are the few attributes of a team, a replay result and the arms that
``robot.clearance.check_collisions`` and ``robot.arms.avoid_collisions`` read, not a trained
model: the targets are the forward kinematics of a joint motion, so the scenario is exact.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from gpdmp_cli.core.demos.quaternion import quat_from_matrix
from gpdmp_cli.core.dmp.model import RobotSpec
from gpdmp_cli.core.team.model import IkSettings, Scene
from gpdmp_cli.robot import load_robot
from gpdmp_cli.robot.arms import ArmReplay
from gpdmp_cli.robot.models import tool_positions, tool_rotations

D = np.pi / 180.0
DT = 1e-3  # [s]: the control rate


def elbow_scene() -> tuple[SimpleNamespace, SimpleNamespace, list[ArmReplay], np.ndarray]:
    """Two LWR 4+ 0.76 m apart, facing each other: each upper arm leans 60 deg towards the
    other and its elbow bends from 60 to 110 deg (joint 3 at 90 deg, the wrist bent 60 deg),
    2 s at 1 kHz: the elbows meet in the middle while the tools stay apart. The tools'
    targets (positions and rotations) are the forward kinematics of that motion; the arms
    start on them."""
    T = 2001
    s = np.linspace(0.0, 1.0, T)[:, None]
    s = s * s * (3 - 2 * s)
    q_start = np.array([0, 0, 90, 60, 0, 60, 0]) * D
    q = q_start + (np.array([0, -60, 90, 110, 0, 60, 0]) * D - q_start) * s
    t = np.arange(T) * DT
    agents, arms, x, quat = [], [], [], []
    for name, base in (("left", (-0.38, 0, 0, 0, 0, 0)), ("right", (0.38, 0, 0, 0, 0, np.pi))):
        robot = load_robot("kuka_lwr4", base)
        p = tool_positions(robot, q)
        R = tool_rotations(robot, q)
        x.append(p)
        quat.append(quat_from_matrix(R))
        agents.append(SimpleNamespace(name=name, robot=RobotSpec("kuka_lwr4", base, tuple(q[0]))))
        ok = np.ones(T, dtype=bool)
        arms.append(ArmReplay(name, robot, q, np.zeros(T), ok, ~ok, ~ok, p, None))
    team = SimpleNamespace(
        agents=agents, names=("left", "right"), ik=IkSettings(orientation="taught"),
        cooperation=SimpleNamespace(links=np.zeros((0, 2), dtype=np.int64), distance=np.zeros(0)),
        scene=Scene(),
    )  # fmt: skip
    result = SimpleNamespace(
        rollout=SimpleNamespace(x=np.stack(x, axis=1), quat=np.stack(quat, axis=1), t=t),
        settings=SimpleNamespace(dt=DT),
    )
    return team, result, arms, t
