"""The pose link (``core.team.cooperation``, formation "pose"): its numpy reference against
independent facts (SO(3) identities, finite differences, a rigid body's velocity), the compiled
loop against that reference, and the orientation DMP's convergence (Proposition 1 for e)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from examples import examples
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from reference_rollout import reference_rollout
from scipy.spatial.transform import Rotation
from test_formation import _table

from gpdmp_cli.core.dmp.dmp import DmpParams
from gpdmp_cli.core.team.cooperation import (
    Cooperation,
    coupling,
    handover,
    left_jacobian,
    left_jacobian_inv,
    so3_exp,
    so3_log,
)
from gpdmp_cli.core.team.rollout import AgentDynamics, rollout
from gpdmp_cli.errors import ReplayError

vectors = st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3).map(np.array)


@settings(max_examples=examples(60), deadline=None)
@given(e=vectors)
def test_so3_exp_and_log_agree_with_scipy(e: np.ndarray) -> None:
    assert_allclose(so3_exp(e), Rotation.from_rotvec(e).as_matrix(), atol=1e-12)
    if np.linalg.norm(e) < math.pi - 1e-3:
        assert_allclose(so3_log(so3_exp(e)), e, atol=1e-9)


def test_so3_log_near_a_half_turn() -> None:
    for axis in (np.array([1.0, 0, 0]), np.array([0.3, -0.4, 0.866])):
        u = axis / np.linalg.norm(axis)
        for th in (math.pi - 1e-9, math.pi - 1e-5, math.pi):
            got = so3_log(so3_exp(th * u))
            assert_allclose(np.linalg.norm(got), th, atol=1e-8)
            assert_allclose(abs(float(got @ u)) / np.linalg.norm(got), 1.0, atol=1e-6)


@settings(max_examples=examples(40), deadline=None)
@given(e=vectors, de=vectors)
def test_left_jacobian_maps_e_rate_to_world_angular_velocity(e, de) -> None:
    """d/dt exp(e + t de) at t = 0, times its transpose, is [J_l(e) de]x (central differences)."""
    if np.linalg.norm(e) > math.pi - 0.1:
        e = e * (math.pi - 0.1) / np.linalg.norm(e)
    h = 1e-6
    dR = (so3_exp(e + h * de) - so3_exp(e - h * de)) / (2 * h)
    W = dR @ so3_exp(e).T
    w = np.array([W[2, 1], W[0, 2], W[1, 0]])
    assert_allclose(w, left_jacobian(e) @ de, atol=1e-7 * (1 + np.linalg.norm(de)))
    assert_allclose(left_jacobian_inv(e) @ left_jacobian(e), np.eye(3), atol=1e-9)


def _pose_coop(R_ab: np.ndarray, r_ab: np.ndarray, **kw) -> Cooperation:
    return Cooperation(
        n_agents=2, links=np.array([[0, 1]]), distance=np.array([0.4]), weight=np.ones(1),
        formation=("pose",), relative_position=r_ab[None], relative_rotation=R_ab[None], **kw,
    )  # fmt: skip


def _grasp(rng: np.random.Generator):
    """Two goal rotations, a grasp (R_ab, r_ab) and a state in which the grasp is held."""
    G = Rotation.random(2, random_state=rng.integers(1 << 31)).as_matrix()
    R_ab = Rotation.random(random_state=rng.integers(1 << 31)).as_matrix()
    r_ab = rng.normal(size=3)
    ea = rng.normal(scale=0.5, size=3)
    Ra = so3_exp(ea) @ G[0]
    Rb = Ra @ R_ab
    eb = so3_log(Rb @ G[1].T)
    xa = rng.normal(size=3)
    xb = xa + Ra @ r_ab
    return G, R_ab, r_ab, np.array([[*xa, *ea], [*xb, *eb]])


def test_a_held_grasp_has_no_coupling_and_a_rigid_motion_no_handover() -> None:
    rng = np.random.default_rng(3)
    G, R_ab, r_ab, x = _grasp(rng)
    coop = _pose_coop(R_ab, r_ab, handover_rate=2.0)
    assert_allclose(coupling(x, coop, G, 3), 0.0, atol=1e-12)
    # both frames move as one rigid body: world angular velocity w, point a's velocity v
    w, v = rng.normal(size=3), rng.normal(size=3)
    z = np.zeros((2, 6))
    z[0, :3] = v
    z[1, :3] = v + np.cross(w, x[1, :3] - x[0, :3])
    z[0, 3:] = left_jacobian_inv(x[0, 3:]) @ w
    z[1, 3:] = left_jacobian_inv(x[1, 3:]) @ w
    assert_allclose(handover(x, z, np.ones(2), coop, G, 3), 0.0, atol=1e-12)
    # control: the same linear velocities without the rigid-body transport are handed over
    z2 = z.copy()
    z2[1, :3] = v
    assert np.abs(handover(x, z2, np.ones(2), coop, G, 3)).max() > 0.1 * np.linalg.norm(w)


def test_the_rotation_coupling_turns_towards_the_grasp() -> None:
    """Turning agent b by its rotation coupling (as a world angular velocity) for a short
    time reduces the grasp's rotation error; the position part pulls b to x_a + R_a r_ab."""
    rng = np.random.default_rng(4)
    G, R_ab, r_ab, x = _grasp(rng)
    x[1, 3:] += np.array([0.2, -0.1, 0.15])  # b turned off its grasp
    x[1, :3] += np.array([0.05, 0.0, -0.03])
    coop = _pose_coop(R_ab, r_ab)
    c = coupling(x, coop, G, 3)
    Ra, Rb = so3_exp(x[0, 3:]) @ G[0], so3_exp(x[1, 3:]) @ G[1]

    def angle(R):
        return np.linalg.norm(so3_log(Ra @ R_ab @ R.T))

    h = 1e-3
    assert angle(so3_exp(h * c[1, 3:]) @ Rb) < angle(Rb) - 0.5 * h * np.linalg.norm(c[1, 3:])
    assert_allclose(c[0, 3:], -c[1, 3:])
    want = 0.5 * (Ra @ r_ab + Rb @ R_ab.T @ r_ab)
    assert_allclose(c[1, :3], x[0, :3] + want - x[1, :3], atol=1e-12)


@pytest.mark.parametrize("scheme,rho", [("dynamic", 7.0), ("leader", 0.0), ("constant", 3.0)])
def test_compiled_pose_rollout_matches_the_numpy_twin(scheme: str, rho: float) -> None:
    rng = np.random.default_rng(11)
    G, R_ab, r_ab, x0 = _grasp(rng)
    x0 = x0 + rng.normal(scale=0.1, size=x0.shape)  # off the grasp: the coupling works
    coop = _pose_coop(R_ab, r_ab, scheme=scheme, kappa_max=6.0, eta=0.05, handover_rate=rho,
                      certainty_floor=0.05)  # fmt: skip
    agents = [AgentDynamics(DmpParams(alpha=1.0, beta=0.25, gamma=1.0 + 0.1 * i), _table(i, 6))
              for i in range(2)]  # fmt: skip
    z0 = rng.normal(size=(2, 6))
    goal = np.concatenate([rng.normal(size=(2, 3)), np.zeros((2, 3))], axis=1)
    ro = rollout(agents, coop, x0, z0, goal, 2.5, 0.025, goal_rot=G)
    ref = reference_rollout(agents, coop, x0, z0, goal, 2.5, 0.025, goal_rot=G)
    assert_allclose(ro.x, ref["x"], rtol=0, atol=1e-10)
    assert_allclose(ro.xd, ref["xd"], rtol=0, atol=1e-10)
    assert_allclose(ro.c, ref["c"], rtol=0, atol=1e-10)
    assert_allclose(ro.kappa, ref["kappa"], rtol=0, atol=1e-9)
    assert np.abs(ro.c[:, :, 3:]).max() > 1e-3  # the rotation coupling was exercised


def test_orientation_state_converges_to_the_goal_from_anywhere() -> None:
    """Proposition 1 for e: with the forcing term vanishing as s -> 0, e -> 0 (R -> G) from
    starts up to 170 deg away, with any initial rate; no coupling."""
    coop = Cooperation(n_agents=1, links=np.zeros((0, 2), dtype=np.int64), distance=np.zeros(0),
                       weight=np.zeros(0), scheme="none")  # fmt: skip
    rng = np.random.default_rng(5)
    agents = [AgentDynamics(DmpParams(alpha=4.0, beta=1.0, gamma=1.0), _table(0, 6))]
    for _ in range(5):
        u = rng.normal(size=3)
        e0 = u / np.linalg.norm(u) * math.radians(rng.uniform(10, 170))
        x0 = np.concatenate([rng.normal(size=3), e0])[None]
        ro = rollout(agents, coop, x0, rng.normal(size=(1, 6)), np.zeros((1, 6)), 40.0, 0.01,
                     goal_rot=np.eye(3)[None])  # fmt: skip
        assert np.linalg.norm(ro.x[-1, 0, 3:]) < 1e-6


def test_a_pose_link_needs_orientation() -> None:
    coop = _pose_coop(np.eye(3), np.array([0.4, 0, 0]))
    agents = [AgentDynamics(DmpParams(), _table(i, 3)) for i in range(2)]
    with pytest.raises(ReplayError, match="orientation"):
        rollout(agents, coop, np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)), 0.01, 0.001)


@settings(max_examples=examples(20), deadline=None)
@given(
    st.sampled_from(["constant", "dynamic"]),
    st.floats(0.0, 20.0),
    st.floats(0.0, 0.2),
    st.floats(0.0, 90.0),
    st.floats(0.0, 45.0),
    st.integers(0, 2**32 - 1),
)
def test_proposition_1_with_a_pose_link(
    scheme: str, rho: float, eps: float, turn: float, off: float, seed: int
) -> None:
    """Proposition 1 extended to the pose link: with goals that hold the grasp (G_b = G_a
    R_ab, g_b = g_a + G_a r_ab), the hand-over and any certainty floor, both agents reach
    their goal positions and orientations from any positions and velocity states, the first
    tool up to 90 deg from its goal and the second off the grasp by up to 45 deg: beyond the
    data f = 0, and at the goals the coupling vanishes. The reached rotations are rebuilt by
    scipy from e, R = exp(e) G. (Not from anywhere: with e unwrapped in R^3 and the grasp on
    SO(3), starts near a half turn with the grasp broken by 90-170 deg can settle where both
    tools sit ~171 deg from their goals, coupling against springs; docs/model.md.)"""
    rng = np.random.default_rng(seed)
    G_a, R_ab = Rotation.random(2, random_state=rng.integers(1 << 31))
    r_ab = rng.normal(scale=0.5, size=3)
    G = np.stack([G_a.as_matrix(), (G_a * R_ab).as_matrix()])
    g_a = rng.uniform(-1.0, 1.0, size=3)
    goal = np.zeros((2, 6))
    goal[0, :3], goal[1, :3] = g_a, g_a + G_a.apply(r_ab)
    coop = _pose_coop(R_ab.as_matrix(), r_ab, scheme=scheme, kappa_max=10.0,
                      handover_rate=rho, certainty_floor=eps)  # fmt: skip
    agents = [AgentDynamics(DmpParams(alpha=2.0, beta=0.5, gamma=1.0), _table(i, 6))
              for i in range(2)]  # fmt: skip
    u, w = rng.normal(size=(2, 3))
    e_a = u / np.linalg.norm(u) * np.radians(turn)
    R_b = (
        Rotation.from_rotvec(w / np.linalg.norm(w) * np.radians(off))
        * Rotation.from_rotvec(e_a)
        * G_a
        * R_ab
    )  # the second tool off the grasp by ``off``
    x0 = np.zeros((2, 6))
    x0[:, :3] = rng.uniform(-1.0, 1.0, size=(2, 3))
    x0[0, 3:] = e_a
    x0[1, 3:] = (R_b * Rotation.from_matrix(G[1]).inv()).as_rotvec()
    z0 = rng.normal(size=(2, 6))
    ro = rollout(agents, coop, x0, z0, goal, 40.0, 0.002, goal_rot=G)
    move = float(np.max(np.linalg.norm(x0[:, :3] - goal[:, :3], axis=1))) + 1.0
    # as the displacement property (test_formation): critically damped at 1/s, ~1e-14 of
    # the move 35 s after the data; 1e-6 leaves room for the coupling
    assert np.max(np.linalg.norm(ro.x[-1, :, :3] - goal[:, :3], axis=1)) <= 1e-6 * move
    for i in range(2):
        reached = Rotation.from_rotvec(ro.x[-1, i, 3:]) * Rotation.from_matrix(G[i])
        assert (reached.inv() * Rotation.from_matrix(G[i])).magnitude() <= 1e-6
