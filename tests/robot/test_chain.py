"""The compiled serial-chain kinematics (robot.chain) against Pinocchio: tool pose and
LOCAL_WORLD_ALIGNED Jacobian on every arm gpdmp loads (rotated, shifted base, tool offset),
tool positions along a trajectory, and a whole IK trajectory solved both ways."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import gpdmp_cli.robot.ik as ik
from gpdmp_cli.robot import ROBOT_NAMES, load_robot, solve_trajectory, tool_positions
from gpdmp_cli.robot.chain import chain_fk_jacobian, chain_fk_pose, chain_of, chain_tool_sweep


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


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_the_shortcuts_of_the_fk_are_its_general_products(name: str) -> None:
    """joint_transform's shortcuts (a placement without rotation, an axis along +-x, +-y,
    +-z) against its general path, forced by the least subnormal (5e-324) in the zero
    entries of the placements' rotations and of the axes: its products there vanish in any
    sum they join (at random joint angles no entry they meet is an exact zero), so the
    general path computes what the shortcuts leave out and both must give the same numbers.
    Every axis of the six robots is principal (each joint takes a shortcut: a wrong sign or
    index shows here); the base is turned about every axis, so joint 1's placement (the
    base baked in) takes the general product."""
    robot = load_robot(name, base=(0.1, -0.2, 0.3, 0.2, -0.1, 0.5), tool=(0.01, 0.02, 0.1))
    chain = chain_of(robot.model, robot.tool_frame)
    assert chain is not None
    tiny = np.nextafter(0.0, 1.0)
    placements = chain.placements.copy()
    rot = placements[:, :3, :3]
    rot[rot == 0.0] = tiny
    axes = np.where(chain.axes == 0.0, tiny, chain.axes)
    forced = chain._replace(placements=placements, axes=axes)
    assert (chain.axes == 0.0).sum() == 2 * robot.nq  # every axis principal: all shortcuts
    rng = np.random.default_rng(5)
    H, J = np.empty((4, 4)), np.empty((6, robot.nq))
    H_gen, J_gen = np.empty((4, 4)), np.empty((6, robot.nq))
    for q in rng.uniform(robot.lower, robot.upper, size=(50, robot.nq)):
        chain_fk_jacobian(*chain, q, H, J)
        chain_fk_jacobian(*forced, q, H_gen, J_gen)
        assert np.array_equal(H[:3], H_gen[:3]) and np.array_equal(J, J_gen)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_the_pose_only_fk_equals_pinocchio(name: str) -> None:
    """chain_fk_pose (the online team's FK of measured joints, on caller scratch) is
    Pinocchio's tool pose, and the tool orientation's quaternion is scipy's."""
    from scipy.spatial.transform import Rotation

    from gpdmp_cli.robot.online_ik import quat_of_rotation

    robot = load_robot(name, base=(0.1, -0.2, 0.3, 0.2, -0.1, 0.5), tool=(0.01, 0.02, 0.1))
    chain = chain_of(robot.model, robot.tool_frame)
    assert chain is not None
    rng = np.random.default_rng(4)
    H, T, M = np.full((4, 4), np.nan), np.full((4, 4), np.nan), np.empty((4, 4))
    quat = np.empty(4)
    for q in rng.uniform(robot.lower, robot.upper, size=(30, robot.nq)):
        chain_fk_pose(*chain, q, H, T, M)
        pin.forwardKinematics(robot.model, robot.data, q)
        H_ref = pin.updateFramePlacement(robot.model, robot.data, robot.tool_frame).homogeneous
        np.testing.assert_allclose(H, H_ref, rtol=0, atol=1e-14)
        quat_of_rotation(H, quat)
        ref = np.roll(Rotation.from_matrix(H_ref[:3, :3]).as_quat(), 1)  # (w, x, y, z)
        np.testing.assert_allclose(quat, ref * np.sign(ref[0]), rtol=0, atol=1e-14)


def test_the_compiled_quaternion_of_half_turns() -> None:
    """quat_of_rotation at 180° (w = 0, where the trace formula fails) and near it, about
    axes along and off the coordinate axes: scipy's quaternion up to its sign."""
    from scipy.spatial.transform import Rotation

    from gpdmp_cli.robot.online_ik import quat_of_rotation

    quat = np.empty(4)
    rng = np.random.default_rng(5)
    axes = np.vstack([np.eye(3), rng.normal(size=(20, 3))])
    for axis in axes / np.linalg.norm(axes, axis=1, keepdims=True):
        for angle in (np.pi, np.pi - 1e-7, 1e-9, 2.0):
            R = Rotation.from_rotvec(angle * axis)
            quat_of_rotation(R.as_matrix(), quat)
            ref = np.roll(R.as_quat(), 1)
            # a few ulps: the normalisation of (4w², 4wx, ...) rounds each component once or twice
            assert min(np.abs(quat - ref).max(), np.abs(quat + ref).max()) <= 1e-15
            assert quat[0] >= 0.0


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
