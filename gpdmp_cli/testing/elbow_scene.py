"""A test and benchmark scenario of collision avoidance (issue 22, item 5): two KUKA LWR 4+
whose elbows meet while their tools follow a taught path (``elbow_scene``).

What it returns are the few attributes of a team, a replay result and the arms that
``robot.clearance.check_collisions`` and ``robot.arms.avoid_collisions`` read, not a trained
model: the targets are the forward kinematics of a joint motion, so the scenario is exact.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from gpdmp_cli.robot.arms import ArmReplay
from gpdmp_cli.robot.joint_scene import facing_pair

D = np.pi / 180.0
DT = 1e-3  # [s]: the control rate


def elbow_scene() -> tuple[SimpleNamespace, SimpleNamespace, list[ArmReplay], np.ndarray]:
    """Two LWR 4+ 0.76 m apart, facing each other: each upper arm leans 60 deg towards the
    other and its elbow bends from 60 to 110 deg (joint 3 at 90 deg, the wrist bent 60 deg),
    2 s at 1 kHz: the elbows meet in the middle while the tools stay apart. The tools'
    targets (positions and rotations) are the forward kinematics of that motion; the arms
    start on them."""
    q_start = np.array([0, 0, 90, 60, 0, 60, 0]) * D
    q_end = np.array([0, -60, 90, 110, 0, 60, 0]) * D
    return facing_pair(q_start, q_end, 2001, DT)
