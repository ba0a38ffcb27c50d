"""IK along a trajectory: fk(solve_ik(p)) = p for every arm, limits, orientation, unreachable."""

import numpy as np
import pinocchio as pin
import pytest
from examples import examples
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from gpdmp_cli.errors import IKError
from gpdmp_cli.robot.ik import solve_point, solve_trajectory, unreachable_report
from gpdmp_cli.robot.models import ROBOT_NAMES, load_robot, tool_pose, tool_position, tool_positions

BASE = (0.4, -0.3, 0.2, 0.0, 0.0, 0.6)  # [m], [rad]: translated and yawed
TOOL = (0.02, 0.0, 0.08)  # [m] in the flange frame
DT = 1e-3  # [s]: the 1 kHz control rate


@pytest.fixture(scope="module", params=ROBOT_NAMES)
def robot(request):
    return load_robot(request.param, base=BASE, tool=TOOL)


def curve(p0: np.ndarray, duration: float = 2.0) -> np.ndarray:
    """(T, 3) [m]: a 15 cm bent line from p0 with a minimum-jerk time law, sampled at DT."""
    s = np.linspace(0.0, 1.0, round(duration / DT) + 1)
    s = 10 * s**3 - 15 * s**4 + 6 * s**5
    bend = 0.03 * np.sin(np.pi * s)
    return p0 + np.stack([0.10 * s, 0.10 * s + bend, -0.05 * s], axis=1)


@pytest.mark.parametrize("hold", [True, False])
def test_fk_of_ik_reproduces_the_trajectory(robot, hold):
    M0 = tool_pose(robot, robot.q_neutral)
    P = curve(M0.translation)
    r = solve_trajectory(robot, P, robot.q_neutral, dt=DT, hold_orientation=hold)
    assert r.q.shape == (P.shape[0], robot.nq)
    # tol = 1e-5 m by default; the spec asks <= 0.1 mm, checked by independent FK.
    err = np.linalg.norm(tool_positions(robot, r.q) - P, axis=1)
    assert err.max() <= 1e-4
    assert_allclose(r.residual, err, atol=1e-12)  # the reported residual is the FK error
    assert r.converged.all() and not r.at_limit.any() and not r.velocity_exceeded.any()
    assert np.all(r.q >= robot.lower) and np.all(r.q <= robot.upper)
    if hold:  # angle_tol = 1e-4 rad by default
        angles = [
            np.linalg.norm(pin.log3(M0.rotation.T @ tool_pose(robot, q).rotation)) for q in r.q
        ]
        assert max(angles) <= 1e-4
        assert_allclose(r.orientation_error, angles, atol=1e-9)
    else:
        assert np.isnan(r.orientation_error).all()


@pytest.mark.parametrize("avoiding", [False, True])
def test_the_tool_pose_of_the_ik_is_the_fk_of_its_joints(robot, avoiding):
    """``IKResult.tool``, from the iteration's last FK, against Pinocchio's FK of the joints
    and against the compiled sweep (``tool_positions``, which the replay used before)."""
    M0 = tool_pose(robot, robot.q_neutral)
    P = curve(M0.translation, duration=0.5)
    avoid = None
    if avoiding:  # the avoiding loop (robot.avoid), here from a floor 5 m down: never near
        from gpdmp_cli.robot.avoid import FLOOR, Avoidance
        from gpdmp_cli.robot.collision import arm_capsules, environment

        caps = arm_capsules(robot, "a")
        n = robot.nq
        avoid = Avoidance(
            pairs=np.array([[n - 1, FLOOR, 0]], dtype=np.int64), other=np.zeros((1, 0, 3)),
            other_caps=np.zeros((0, 2), dtype=np.int64), other_radius=np.zeros(0),
            link_radius=np.asarray(caps.radii[:n]), flange=caps.flange,
            env=environment(-5.0, []), margin=0.05,
        )  # fmt: skip
    r = solve_trajectory(robot, P, robot.q_neutral, dt=DT, avoid=avoid)
    assert r.tool is not None and r.tool.shape == (P.shape[0], 3, 4)
    for k in range(0, P.shape[0], 50):
        H = tool_pose(robot, r.q[k]).homogeneous
        assert_allclose(r.tool[k], H[:3], atol=1e-12)
    assert np.array_equal(r.tool[:, :, 3], tool_positions(robot, r.q))  # the same arithmetic
    # the collision check's capsule points, from the same FK: those of its own sweep
    from gpdmp_cli.robot.collision import arm_capsules, arm_points

    assert r.points is not None and r.points.shape == (P.shape[0], robot.nq + 2, 3)
    assert np.array_equal(r.points, arm_points(arm_capsules(robot, "a"), r.q))
    assert np.array_equal(r.points[:, -1], r.tool[:, :, 3])


def test_the_points_go_where_the_caller_asks(robot):
    """points_into: the IK writes its points into the caller's scene array at the place given
    (IKResult.points is that view), nothing beside it, the same numbers as its own array;
    an array that cannot hold them is an IKError that says what it needs."""
    P = curve(tool_pose(robot, robot.q_neutral).translation, duration=0.2)
    own = solve_trajectory(robot, P, robot.q_neutral, dt=DT)
    n = robot.nq + 2
    X = np.zeros((P.shape[0], n + 5, 3))
    r = solve_trajectory(robot, P, robot.q_neutral, dt=DT, points_into=(X, 3))
    assert r.points is not None and r.points.base is X
    assert np.array_equal(X[:, 3 : 3 + n], own.points) and np.array_equal(r.q, own.q)
    assert not X[:, :3].any() and not X[:, 3 + n :].any()
    for bad in ((np.zeros((P.shape[0], n - 1, 3)), 0), (X, 6), (X[:-1], 0), (X[:, ::2], 0)):
        with pytest.raises(IKError, match=rf"C-contiguous \({P.shape[0]}, P, 3\) float array"):
            solve_trajectory(robot, P, robot.q_neutral, dt=DT, points_into=bad)


@settings(max_examples=examples(20), deadline=None)
@given(seed=st.integers(0, 2**32 - 1), name=st.sampled_from(ROBOT_NAMES))
def test_solve_point_reaches_nearby_reachable_points(seed, name):
    r = load_robot(name, base=BASE, tool=TOOL)
    rng = np.random.default_rng(seed)
    q_goal = np.clip(r.q_neutral + rng.uniform(-0.3, 0.3, r.nq), r.lower, r.upper)
    p = tool_position(r, q_goal)  # reachable by construction
    q, residual, ok = solve_point(r, p, r.q_neutral, hold_orientation=False)
    assert ok and residual <= 1e-5
    assert np.linalg.norm(tool_position(r, q) - p) <= 1e-5


def test_unreachable_target_is_flagged_and_reported():
    r = load_robot("kuka_lwr4")  # base at the origin: shoulder (A2) at z = 0.3105 m
    shoulder = np.array([0.0, 0.0, 0.3105])
    reach = 1.1785 - 0.3105  # [m] shoulder to flange, arm straight
    p0 = tool_position(r, r.q_neutral)
    u = np.array([1.0, 0.0, 1.0]) / np.sqrt(2)
    P = np.vstack([curve(p0, 0.1), np.repeat((shoulder + 5.0 * u)[None], 300, axis=0)])
    t = np.arange(P.shape[0]) * DT
    res = solve_trajectory(r, P, r.q_neutral, dt=DT, hold_orientation=False)
    assert res.converged[:101].all() and not res.converged[101:].any()
    # Stretched towards the target the arm misses it by distance - reach: within ~1 mm after the
    # first 50 steps, exactly straight (1e-15 m) 10 samples later; 1e-6 m allows rounding.
    assert_allclose(res.residual[-1], 5.0 - reach, atol=1e-6)
    assert res.velocity_exceeded[101]  # the jump itself
    msg = unreachable_report(res, t, "left", 1e-5)
    assert msg is not None
    assert msg.startswith("agent 'left' cannot reach its target from t = 0.101 s: worst miss 4.")
    assert f"at t = {t[np.argmax(res.residual)]:.3f} s" in msg
    with pytest.raises(IKError, match=r"agent 'right' cannot reach its target from t = 0\.101 s"):
        solve_trajectory(r, P, r.q_neutral, dt=DT, on_unreachable="raise", agent="right")


def test_an_unreachable_orientation_is_reported_in_degrees():
    """A turn the wrist cannot make (120 deg about the world y axis, the tool low in front of
    the base) pulls the tool point off too; the report names the orientation's miss in
    degrees, the worst angle between the taught rotation and Pinocchio's FK of the solution
    over the missed samples (issue 20, item 4)."""
    r = load_robot("kuka_lwr4")
    M0 = tool_pose(r, r.q_neutral)
    T = 200
    s = np.linspace(0.0, 1.0, T)
    R = np.stack([pin.exp3(np.radians(120) * (3 * v**2 - 2 * v**3) * np.array([0.0, 1.0, 0.0]))
                  @ M0.rotation for v in s])  # fmt: skip
    P = np.repeat((M0.translation * [1.0, 1.0, 0.4])[None], T, axis=0)
    t = np.arange(T) * DT
    res = solve_trajectory(r, P, r.q_neutral, dt=DT, R_world=R)
    miss = res.residual > 1e-5
    assert miss.any()
    angles = np.array([np.linalg.norm(pin.log3(Rk.T @ tool_pose(r, q).rotation))
                       for Rk, q in zip(R, res.q, strict=True)])  # fmt: skip
    worst = int(np.argmax(np.where(miss, angles, 0.0)))
    assert np.degrees(angles[worst]) > 10  # the wrist really cannot follow
    msg = unreachable_report(res, t, "left", 1e-5)
    assert msg is not None and msg.startswith("agent 'left' cannot reach its target from t = ")
    assert msg.endswith(
        f"; its tool orientation misses by up to {np.degrees(angles[worst]):.3g} deg "
        f"at t = {t[worst]:.3f} s"
    )


def test_reachable_trajectory_gives_no_report():
    r = load_robot("panda")
    P = curve(tool_position(r, r.q_neutral), 0.2)
    res = solve_trajectory(r, P, r.q_neutral, dt=DT)
    assert unreachable_report(res, np.arange(P.shape[0]) * DT, "left", 1e-5) is None


def test_joint_limits_are_never_exceeded():
    # A point 10 cm in front of the shoulder needs the elbow folded beyond its 120° limit.
    r = load_robot("kuka_lwr4")
    target = np.array([0.10, 0.0, 0.3105])
    q, residual, ok = solve_point(r, target, r.q_neutral, hold_orientation=False)
    res = solve_trajectory(r, target[None], r.q_neutral, dt=DT, hold_orientation=False)
    assert not ok and residual > 1e-3 and res.at_limit[0]
    assert np.all(q >= r.lower) and np.all(q <= r.upper)


def test_predictor_saves_steps_and_keeps_accuracy():
    r = load_robot("iiwa14", base=BASE, tool=TOOL)
    P = curve(tool_position(r, r.q_neutral))
    # min_iter=0: a step only when the warm start misses tol, so the steps saved show
    a = solve_trajectory(r, P, r.q_neutral, dt=DT, predictor=True, min_iter=0)
    b = solve_trajectory(r, P, r.q_neutral, dt=DT, predictor=False, min_iter=0)
    for res in (a, b):  # both meet tol = 1e-5 m everywhere (they differ in the null space)
        assert np.linalg.norm(tool_positions(r, res.q) - P, axis=1).max() <= 1e-5
    assert a.iterations.sum() < b.iterations.sum()


def test_one_step_per_sample_keeps_the_joint_trajectory_smooth():
    """Skipping samples whose warm start meets tol moves q in tol-sized jumps; finite
    differences at 1 kHz turn those into acceleration spikes that a controller would refuse.
    A DLS step at every sample (min_iter=1, the default) removes them."""
    r = load_robot("kuka_lwr4", base=BASE, tool=TOOL)
    P = curve(tool_position(r, r.q_neutral))
    jumpy = solve_trajectory(r, P, r.q_neutral, dt=DT, min_iter=0)
    smooth = solve_trajectory(r, P, r.q_neutral, dt=DT)
    acc = [np.abs(np.diff(res.q, 2, axis=0)).max() / DT**2 for res in (jumpy, smooth)]
    assert acc[1] < 0.1 * acc[0], acc
    assert smooth.residual.max() <= 1e-5


@pytest.mark.parametrize(
    ("p", "q", "match"),
    [
        (np.zeros((4, 2)), None, r"p_world must be a finite \(T, 3\)"),
        (np.full((2, 3), np.nan), None, r"p_world must be a finite"),
        (np.zeros((2, 3)), np.zeros(6), r"q_init must be 7 finite joint angles"),
        (np.zeros((2, 3)), np.full(7, 3.5), r"joint kuka_lwr4_a1 = 3\.5000 rad is outside"),
    ],
)
def test_bad_inputs(p, q, match):
    r = load_robot("kuka_lwr4")
    with pytest.raises(IKError, match=match):
        solve_trajectory(r, p, r.q_neutral if q is None else q, dt=DT)


def turning(M0: pin.SE3, T: int) -> np.ndarray:
    """(T, 3, 3): M0's rotation turned by up to 40 deg about a slanted axis (world frame)."""
    s = np.linspace(0.0, 1.0, T)
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    return np.stack([pin.exp3(np.radians(40) * (3 * v**2 - 2 * v**3) * axis) @ M0.rotation
                     for v in s])  # fmt: skip


def test_taught_orientation_is_tracked_sample_by_sample(robot):
    """With R_world, FK(q) meets both the position and each sample's rotation within their
    tolerances (checked by Pinocchio's FK, not by the solver's own error)."""
    M0 = tool_pose(robot, robot.q_neutral)
    P = curve(M0.translation)
    R = turning(M0, P.shape[0])
    r = solve_trajectory(robot, P, robot.q_neutral, dt=DT, R_world=R)
    assert r.converged.all()
    poses = [tool_pose(robot, q) for q in r.q]
    err = np.linalg.norm([m.translation for m in poses] - P, axis=1)
    angles = np.array(
        [np.linalg.norm(pin.log3(Rk.T @ m.rotation)) for Rk, m in zip(R, poses, strict=True)]
    )
    assert err.max() <= 1e-5 and angles.max() <= 1e-4
    assert_allclose(r.orientation_error, angles, atol=1e-9)
    # control: holding the start orientation misses the turn by about its 40 degrees
    held = solve_trajectory(robot, P, robot.q_neutral, dt=DT)
    end = np.linalg.norm(pin.log3(R[-1].T @ tool_pose(robot, held.q[-1]).rotation))
    assert np.degrees(end) > 35


def test_start_pose_with_a_rotation_is_solved_from_far():
    r = load_robot("kuka_lwr4")
    M = tool_pose(r, r.q_neutral + 0.4)
    q, residual, ok = solve_point(r, M.translation, r.q_neutral, R_world=M.rotation)
    got = tool_pose(r, q)
    assert ok and residual <= 1e-5
    assert np.linalg.norm(pin.log3(M.rotation.T @ got.rotation)) <= 1e-4


@pytest.mark.parametrize("bad", ["shape", "not_rotation", "weight"])
def test_bad_rotation_targets_are_refused(bad):
    r = load_robot("kuka_lwr4")
    P = curve(tool_position(r, r.q_neutral))[:5]
    R = np.repeat(np.eye(3)[None], 5, axis=0)
    kw = {"R_world": R}
    if bad == "shape":
        kw["R_world"] = R[:4]
    elif bad == "not_rotation":
        kw["R_world"] = 2 * R
    else:
        kw["rotation_weight"] = -1.0
    with pytest.raises(IKError):
        solve_trajectory(r, P, r.q_neutral, dt=DT, **kw)
