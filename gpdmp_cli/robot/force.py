"""The external force at the tool point, estimated from external joint torques.

A human guiding the arm by its tool applies a force F (3,) [N] there; in statics the arm's
joints feel tau_ext = J_p^T F [N m], J_p (3, nq) [m/rad] the position rows of the tool-frame
Jacobian in LOCAL_WORLD_ALIGNED (d p_tool_world / dq). Torque sensors (KUKA LWR 4+ and iiwa:
FRI's external torques) measure tau_ext; the force follows from the damped least-squares
solution of J_p^T F = tau_ext,

    F = (J_p J_p^T + lambda I)^-1 J_p tau_ext,

the damped pseudo-inverse of J_p^T [Nakamura1986] (Y. Nakamura, H. Hanafusa, "Inverse
kinematic solutions with singularity robustness for robot manipulator control", J. Dyn. Sys.,
Meas., Control 108(3), 1986): exact for lambda = 0 and full-rank J_p, bounded near
singularities. lambda [m^2] is small against J_p J_p^T, whose eigenvalues are the squared
tool-point lever arms (~0.01-0.6 m^2 for a 7-DoF arm of ~1 m reach): the default 1e-4 m^2
biases the estimate by lambda / sigma^2 <= 1 % away from singular poses. Moments the human
applies are not modelled (they appear as force noise).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from gpdmp_cli.robot.chain import chain_of, chain_tool_sweep
from gpdmp_cli.robot.models import RobotModel

DAMPING = 1e-4
"""Default lambda [m^2] of the damped pseudo-inverse."""


def tool_jacobians(robot: RobotModel, Q: np.ndarray) -> np.ndarray:
    """Position rows of the tool-frame Jacobian along Q (T, nq) [rad] -> (T, 3, nq) [m/rad],
    LOCAL_WORLD_ALIGNED (rows 0-2 of :func:`~gpdmp_cli.robot.models.tool_jacobian`)."""
    Q = np.ascontiguousarray(Q, dtype=float)
    out = np.empty((Q.shape[0], 3, robot.nq))
    m, d, fid, lwa = robot.model, robot.data, robot.tool_frame, pin.LOCAL_WORLD_ALIGNED
    chain = chain_of(m, fid)
    if chain is not None:  # compiled (``robot.chain``): ~0.2 us per sample
        chain_tool_sweep(*chain, Q, np.empty((0, 3)), out, np.empty((0, 3, 3)))
        return out
    for k in range(Q.shape[0]):  # ~2 us per sample in Pinocchio, 5 with the loop
        out[k] = pin.computeFrameJacobian(m, d, Q[k], fid, lwa)[:3]
    return out


def forces_from_joint_torques(
    robot: RobotModel, q: np.ndarray, tau_ext: np.ndarray, damping: float = DAMPING
) -> np.ndarray:
    """External tool-point force along a joint trajectory (module docstring).

    q: (T, nq) joint angles [rad]. tau_ext: (T, nq) external joint torques [N m] (the torque
    the external force causes, tau_ext = J_p^T F). damping: lambda [m^2] >= 0.

    Returns F (T, 3) [N] in the world frame. Raises ValueError for mismatched shapes or a
    negative damping (the callers check user input first).
    """
    q = np.asarray(q, dtype=float)
    tau = np.asarray(tau_ext, dtype=float)
    if q.ndim != 2 or q.shape[1] != robot.nq or tau.shape != q.shape:
        raise ValueError(
            f"q and tau_ext must both be (T, {robot.nq}), got {q.shape} and {tau.shape}"
        )
    if not (np.isfinite(damping) and damping >= 0):
        raise ValueError(f"damping must be a finite number >= 0, got {damping}")
    J = tool_jacobians(robot, q)
    A = np.einsum("tik,tjk->tij", J, J)  # J_p J_p^T, (T, 3, 3)
    A += damping * np.eye(3)
    b = np.einsum("tik,tk->ti", J, tau)  # J_p tau_ext, (T, 3)
    F: np.ndarray = np.linalg.solve(A, b[..., None])[..., 0]
    return F
