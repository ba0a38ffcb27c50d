"""The tool force from external joint torques: F = (J_p J_p^T + lambda I)^-1 J_p tau_ext."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from gpdmp_cli.robot.force import DAMPING, forces_from_joint_torques, tool_jacobians
from gpdmp_cli.robot.models import load_robot, tool_jacobian
from gpdmp_cli.testing.sim_logs import simulate_guiding

BASE = (0.4, -0.3, 0.2, 0.1, -0.05, 0.6)  # [m], [rad]: moved, yawed and tilted
TOOL = (0.02, -0.01, 0.08)  # [m] in the flange frame


@pytest.fixture(scope="module")
def robot():
    return load_robot("kuka_lwr4", base=BASE, tool=TOOL)


def _poses(robot, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return robot.q_neutral + rng.uniform(-0.5, 0.5, size=(n, robot.nq))


def test_tool_jacobians_are_the_position_rows_of_tool_jacobian(robot) -> None:
    Q = _poses(robot, 5)
    J = tool_jacobians(robot, Q)
    for k in range(5):
        # the compiled chain (robot.chain) against Pinocchio: the same products, reordered
        assert_allclose(J[k], tool_jacobian(robot, Q[k])[:3], rtol=0, atol=1e-14)


def test_tool_jacobians_without_a_chain_use_pinocchio(robot, monkeypatch) -> None:
    """A model that is not a serial revolute chain gets Pinocchio's Jacobians, the same."""
    import gpdmp_cli.robot.force as force

    Q = _poses(robot, 7, seed=3)
    compiled = tool_jacobians(robot, Q)
    monkeypatch.setattr(force, "chain_of", lambda *_: None)
    assert_allclose(tool_jacobians(robot, Q), compiled, rtol=0, atol=1e-14)


def test_noise_free_torques_give_back_the_force(robot) -> None:
    rng = np.random.default_rng(1)
    Q = _poses(robot, 200)
    F = rng.normal(scale=10.0, size=(200, 3))  # [N]
    tau = np.einsum("tik,ti->tk", tool_jacobians(robot, Q), F)  # tau_ext = J_p^T F
    est = forces_from_joint_torques(robot, Q, tau)
    # the damping biases by ~lambda / sigma_min(J_p J_p^T); away from singular poses
    # sigma_min >= ~0.05 m^2, so 1e-4 / 0.05 = 0.2 % relative at most
    assert_allclose(est, F, rtol=0, atol=2e-3 * np.abs(F).max())
    exact = forces_from_joint_torques(robot, Q, tau, damping=0.0)
    assert_allclose(exact, F, rtol=0, atol=1e-9 * np.abs(F).max())  # lambda = 0: exact


def test_estimate_matches_the_simulated_force_within_the_simulated_noise(robot) -> None:
    """The done-when of issue 4: with sensor noise sigma on every joint torque, the estimate's
    error is Gaussian with covariance sigma^2 B B^T, B = (J_p J_p^T + lambda I)^-1 J_p; whitened
    by it, the errors of 2001 x 3 samples have mean ~0 and unit variance."""
    sigma = 0.05  # [N m]
    log = simulate_guiding(robot, np.random.default_rng(2), torque_noise=sigma)
    est = forces_from_joint_torques(robot, log.q, log.tau_ext)
    J = tool_jacobians(robot, log.q)
    A = np.einsum("tik,tjk->tij", J, J) + DAMPING * np.eye(3)
    B = np.linalg.solve(A, J)  # (T, 3, nq)
    cov = sigma**2 * np.einsum("tik,tjk->tij", B, B)
    L = np.linalg.cholesky(cov)
    # the bias of the damping, (B J_p^T - I) F, is part of the error; at |F| = 10 N it stays
    # below a fifth of the noise (measured: 0.11 of the smallest noise std)
    bias = np.einsum("tik,tjk,tj->ti", B, J, log.force) - log.force
    z = np.linalg.solve(L, (est - log.force)[..., None])[..., 0]
    n = z.size
    assert np.abs(bias).max() < 0.2 * np.sqrt(np.diagonal(cov, axis1=1, axis2=2)).min()
    assert abs(z.mean()) < 4.0 / np.sqrt(n)  # 4 standard errors of the mean
    assert abs(z.std() - 1.0) < 4.0 / np.sqrt(2 * n)  # 4 standard errors of the std
    assert np.abs(z).max() < 5.5  # no outliers among 6003 normals (P(|z| > 5.5) ~ 4e-8 each)


def test_a_singular_pose_gives_a_bounded_force(robot) -> None:
    q = np.zeros((1, robot.nq))  # stretched straight up: the position Jacobian loses rank
    tau = np.ones((1, robot.nq))
    f = forces_from_joint_torques(robot, q, tau)
    assert np.all(np.isfinite(f)) and np.linalg.norm(f) < 1e5  # lambda bounds 1 / sigma


def test_mismatched_shapes_and_bad_damping_are_programming_errors(robot) -> None:
    q = _poses(robot, 3)
    with pytest.raises(ValueError, match=r"must both be \(T, 7\)"):
        forces_from_joint_torques(robot, q, q[:, :6])
    with pytest.raises(ValueError, match="damping"):
        forces_from_joint_torques(robot, q, q, damping=-1.0)
