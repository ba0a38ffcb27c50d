"""The compiled serial-chain kinematics (robot.chain) against Pinocchio: tool pose and
LOCAL_WORLD_ALIGNED Jacobian on every arm gpdmp loads (rotated, shifted base, tool offset),
tool positions along a trajectory, and a whole IK trajectory solved both ways."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import gpdmp_cli.robot.ik as ik
from gpdmp_cli.robot import ROBOT_NAMES, load_robot, solve_trajectory, tool_positions
from gpdmp_cli.robot.chain import chain_fk_jacobian, chain_of, chain_tool_sweep


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_pose_and_jacobian_equal_pinocchio(name: str) -> None:
    robot = load_robot(name, base=(0.1, -0.2, 0.3, 0.2, -0.1, 0.5), tool=(0.01, 0.02, 0.1))
    chain = chain_of(robot.model, robot.tool_frame)
    assert chain is not None
    rng = np.random.default_rng(3)
    H, J = np.empty((4, 4)), np.empty((6, robot.nq))
    for q in rng.uniform(robot.lower, robot.upper, size=(30, robot.nq)):
        chain_fk_jacobian(*chain, q, H, J)
        pin.forwardKinematics(robot.model, robot.data, q)
        H_ref = pin.updateFramePlacement(robot.model, robot.data, robot.tool_frame).homogeneous
        J_ref = pin.computeFrameJacobian(
            robot.model, robot.data, q, robot.tool_frame, pin.LOCAL_WORLD_ALIGNED
        )
        np.testing.assert_allclose(H, H_ref, rtol=0, atol=1e-14)
        np.testing.assert_allclose(J, J_ref, rtol=0, atol=1e-14)
    Q = rng.uniform(robot.lower, robot.upper, size=(200, robot.nq))
    out = np.empty((200, 3))
    chain_tool_sweep(*chain, Q, out, np.empty((0, 3, robot.nq)), np.empty((0, 3, 3)))
    for k in (0, 77, 199):
        pin.forwardKinematics(robot.model, robot.data, Q[k])
        ref = pin.updateFramePlacement(robot.model, robot.data, robot.tool_frame).translation
        np.testing.assert_allclose(out[k], ref, rtol=0, atol=1e-14)


def test_other_models_are_not_chains() -> None:
    """A prismatic joint, or a tool frame that hangs from another joint: Pinocchio's path."""
    model = pin.Model()
    j = model.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), "slide")
    model.addFrame(pin.Frame("tool", j, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    assert chain_of(model, model.getFrameId("tool")) is None
    robot = load_robot("kuka_lwr4")
    elbow = robot.model.addFrame(
        pin.Frame("elbow", 4, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME)
    )
    assert chain_of(robot.model, elbow) is None


def test_ik_compiled_and_pinocchio_loops_agree(monkeypatch: pytest.MonkeyPatch) -> None:
    robot = load_robot("iiwa14")
    t = np.arange(0.0, 2.0, 1e-3)
    p0 = tool_positions(robot, robot.q_neutral[None, :])[0]
    P = p0 + 0.1 * np.stack([np.sin(t), 1.0 - np.cos(t), 0.5 * np.sin(2.0 * t)], axis=1)
    fast = solve_trajectory(robot, P, robot.q_neutral, dt=1e-3)
    monkeypatch.setattr(ik, "chain_of", lambda *_a: None)
    slow = solve_trajectory(robot, P, robot.q_neutral, dt=1e-3)
    assert fast.converged.all() and slow.converged.all()
    # The same DLS iterations: the two forward kinematics agree to ~1e-15, so every sample
    # takes the same number of steps unless its error sat within that of tol, where one loop
    # may stop a step earlier (possible on another processor's rounding); then q differs by
    # up to a tol-sized step from there on, and both still meet tol.
    same = fast.iterations == slow.iterations
    assert np.mean(same) >= 0.99
    if same.all():
        np.testing.assert_allclose(fast.q, slow.q, rtol=0, atol=1e-12)  # 2 000 warm starts
        np.testing.assert_allclose(fast.residual, slow.residual, rtol=0, atol=1e-12)
    else:
        np.testing.assert_allclose(fast.q, slow.q, rtol=0, atol=1e-3)  # 1e-5 m over a 1 m arm
