"""How far an arm reaches: an upper bound of the tool point's distance from the robot base.

Every joint of a gpdmp arm is revolute (``models.load_robot``), so a joint turns the links
after it but never lengthens them. The tool point is the base composed with the placements of
the joints on its path and of the tool frame, each placement a rotation R_j and a translation
t_j; by the triangle inequality, for every q,

    |p_tool(q) - p_base| <= sum_j |t_j| + |t_tool|                        (reach bound)

(the "sum of link lengths" of the chain; joint 1's translation taken from the base, whose
pose ``load_robot`` bakes into it). Measured against the largest distance over 20 000 random
configurations within the limits: kuka_lwr4 1.179 m (sampled 1.178), iiwa14 1.306 (1.306),
panda 1.423 (1.277), ur5 1.329 (1.037: its offsets are at right angles), kinova 1.261
(1.259), xarm7 1.087 (1.037), tool offset 0: tight for the KUKA and Kinova arms, at most 28 %
above for the UR5, never below.
"""

from __future__ import annotations

import numpy as np

from gpdmp_cli.robot.models import RobotModel


def tool_reach(robot: RobotModel) -> float:
    """The reach bound of the module docstring [m]: no configuration puts the tool point
    farther than this from the base position ``robot.T_world_base.translation``."""
    m = robot.model
    frame = m.frames[robot.tool_frame]
    total = float(np.linalg.norm(frame.placement.translation))
    j = int(frame.parentJoint)
    while j > 0:
        t = np.asarray(m.jointPlacements[j].translation, dtype=float)
        if m.parents[j] == 0:  # the base pose is baked into this placement
            t = t - robot.T_world_base.translation
        total += float(np.linalg.norm(t))
        j = int(m.parents[j])
    return total
