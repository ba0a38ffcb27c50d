"""The robot layer: arm models, inverse kinematics of the replayed tool-point trajectory, limits.

The only package of gpdmp that imports Pinocchio.

=================  ===========================================================================
symbol             meaning [unit]
=================  ===========================================================================
q (nq,), Q (T,nq)  joint angles [rad], one per arm joint; time axis first
p_world (T, 3)     tool-point positions in the world frame [m]
T_world_base       pose of the arm's base in the world (pin.SE3); base = [x, y, z, r, p, y]
tool (3,)          tool point in the flange/end-effector frame [m]
J (6, nq)          tool-frame Jacobian, LOCAL_WORLD_ALIGNED: [d p_world/dq; omega_world/dq]
dt                 control period [s] (1 ms at 1 kHz)
=================  ===========================================================================

Modules: ``models`` (load_robot, forward kinematics), ``ik`` (damped-least-squares IK along a
trajectory), ``limits`` (position/velocity/acceleration checks), ``make_urdf`` (the generator of
the two KUKA URDFs in ``urdf/``).
"""

from gpdmp_cli.robot.ik import IKResult, solve_point, solve_trajectory, unreachable_report
from gpdmp_cli.robot.limits import Violation, check_joint_trajectory, describe
from gpdmp_cli.robot.models import (
    ROBOT_NAMES,
    RobotModel,
    load_robot,
    tool_jacobian,
    tool_pose,
    tool_position,
    tool_positions,
    tool_rotations,
)

__all__ = [
    "ROBOT_NAMES",
    "IKResult",
    "RobotModel",
    "Violation",
    "check_joint_trajectory",
    "describe",
    "load_robot",
    "solve_point",
    "solve_trajectory",
    "tool_jacobian",
    "tool_pose",
    "tool_position",
    "tool_positions",
    "tool_rotations",
    "unreachable_report",
]
