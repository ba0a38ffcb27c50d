"""Collision avoidance in the IK (robot.avoid, robot.arms.avoid_collisions): the distance
gradient against finite differences of the capsule distance, the null-space step against
numpy's pseudo-inverse projector, a stretched wrist that has no swivel, and the scenario of
issue 22 item 5 — two LWR 4+ whose elbows meet: found, export refused, cleared by the
avoidance with both tools on their targets (independent forward kinematics) and every joint
within its limits."""

from __future__ import annotations

import dataclasses

import coal
import numpy as np
import pytest

from gpdmp_cli.core.demos.quaternion import matrix_from_quat
from gpdmp_cli.core.team.model import Obstacle
from gpdmp_cli.errors import ReplayError
from gpdmp_cli.io.joints_csv import check_export_collisions
from gpdmp_cli.robot import load_robot
from gpdmp_cli.robot.arms import avoid_collisions
from gpdmp_cli.robot.avoid import (
    BOX,
    FLOOR,
    NULL_DAMPING,
    OTHER,
    OWN,
    avoid_gradient,
    null_step,
)
from gpdmp_cli.robot.chain import chain_fk_jacobian, chain_fk_points, chain_of
from gpdmp_cli.robot.clearance import check_collisions
from gpdmp_cli.robot.collision import arm_capsules, arm_points, environment, segment_distance
from gpdmp_cli.robot.limits import check_joint_trajectory
from gpdmp_cli.robot.models import tool_positions, tool_rotations
from gpdmp_cli.testing.elbow_scene import elbow_scene

D = np.pi / 180.0
DT = 1e-3  # [s]


def _arm() -> tuple[object, object, object]:
    robot = load_robot("kuka_lwr4", (-0.38, 0, 0, 0, 0, 0))
    return robot, chain_of(robot.model, robot.tool_frame), arm_capsules(robot, "left")


#: A box near link 3 of the test's configuration (``_BOX_AT`` below: its centre's offset).
_BOX = Obstacle("box", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, (0.05, 0.08, 0.12), (0.3, -0.2, 0.7))


def _coal_box(p: np.ndarray, q: np.ndarray, r: float, box: Obstacle) -> float:
    """coal's distance of the capsule of radius r around p-q to ``box``."""
    z = (q - p) / np.linalg.norm(q - p)
    x = np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    cap = coal.Capsule(r, float(np.linalg.norm(q - p)))
    T1 = coal.Transform3s(np.column_stack([x, np.cross(z, x), z]), (p + q) / 2)
    T2 = coal.Transform3s(box.rotation(), np.asarray(box.a))
    shape = coal.Box(*(2 * np.asarray(box.half)))
    return float(coal.distance(cap, T1, shape, T2, coal.DistanceRequest(), coal.DistanceResult()))


def _distance(caps, q: np.ndarray, j: int, kind: int, o: int, seg: np.ndarray, r2: float,  # type: ignore[no-untyped-def]
              box: Obstacle) -> float:  # fmt: skip
    """The distance of link j at q: capsules by robot.collision (tested against coal), a box
    by coal."""
    X = arm_points(caps, q[None])[0]
    r = caps.radii
    if kind == BOX:
        return _coal_box(X[j], X[j + 1], float(r[j]), box)
    if kind == FLOOR:
        return float(min(X[j, 2], X[j + 1, 2]) - 0.0 - r[j])
    if kind == OWN:
        return segment_distance(X[j], X[j + 1], X[o], X[o + 1]) - r[j] - r[o]
    return segment_distance(X[j], X[j + 1], seg[0], seg[1]) - r[j] - r2


@pytest.mark.parametrize(
    ("j", "kind", "o"), [(3, OTHER, 0), (2, OTHER, 0), (5, OWN, 1), (4, FLOOR, 0), (3, BOX, 0)]
)
def test_the_distance_gradient_is_that_of_the_capsule_distance(j: int, kind: int, o: int) -> None:
    _, chain, caps = _arm()
    rng = np.random.default_rng(7 + j + kind)
    q = np.array([0.3, -0.7, 1.1, 1.2, -0.4, 0.9, 0.2]) + 0.1 * rng.standard_normal(7)
    X = arm_points(caps, q[None])[0]
    mid = 0.5 * (X[j] + X[j + 1])
    # a capsule nearby
    seg = np.stack([mid + np.array([0.15, 0.1, -0.05]), mid + np.array([0.1, -0.2, 0.1])])
    r2 = 0.05
    box = dataclasses.replace(_BOX, a=tuple(mid + np.array([0.0, 0.32, 0.05])))
    env = environment(0.0, [(np.asarray(box.a), box.rotation(), np.asarray(box.half))])
    d = _distance(caps, q, j, kind, o, seg, r2, box)
    assert kind != BOX or d > 0  # apart: coal's distance is the reference
    d_s, d_in = d - 0.1, d + 0.2  # the pair inside the influence band: weight 2 / 3
    O, J, H, g = np.empty((8, 3)), np.empty((6, 7)), np.empty((4, 4)), np.empty(7)
    T, M = np.empty((4, 4)), np.empty((4, 4))  # the FK's scratch
    chain_fk_points(chain.placements, chain.axes, chain.tool, caps.flange, q, H, J, O, T, M)
    np.testing.assert_allclose(O, X[:8], atol=1e-12)  # the joint origins and the flange
    np.testing.assert_allclose(H[:3, 3], X[8], atol=1e-12)  # the tool
    pairs = np.array([[j, kind, o]], dtype=np.int64)
    w = avoid_gradient(O, J, 0, pairs, seg[None], np.array([[0, 1]], dtype=np.int64),
                       np.array([r2]), caps.radii, env, d_in, d_s, g, np.empty((7, 4)),
                       np.empty((1, 4)))  # fmt: skip
    assert w == pytest.approx((d_in - d) / (d_in - d_s))
    h = 1e-6
    fd = np.array([(_distance(caps, q + h * e, j, kind, o, seg, r2, box)
                    - _distance(caps, q - h * e, j, kind, o, seg, r2, box)) / (2 * h)
                   for e in np.eye(7)])  # fmt: skip
    assert np.abs(fd).max() > 0.05  # the pair moves with the joints
    np.testing.assert_allclose(g / w, fd, atol=1e-7)


def test_the_null_step_keeps_the_tool_and_moves_the_arm_away() -> None:
    _, chain, _ = _arm()
    q = np.array([0.3, -0.7, 1.1, 1.2, -0.4, 0.9, 0.2])
    H, J = np.empty((4, 4)), np.empty((6, 7))
    chain_fk_jacobian(chain.placements, chain.axes, chain.tool, q, H, J)
    g = np.array([0.2, -0.5, 0.3, 0.1, 0.0, 0.0, 0.0])
    dq = np.empty(7)
    wr = 0.1
    assert null_step(J, g, 6, wr, 1e-12, 0.01, dq)
    assert np.abs(dq).max() == pytest.approx(0.01)
    Jl = J.copy()
    Jl[3:] *= wr
    ref = g - np.linalg.pinv(Jl) @ (Jl @ g)  # the exact null-space projection
    np.testing.assert_allclose(dq, 0.01 * ref / np.abs(ref).max(), rtol=1e-6, atol=1e-9)
    assert np.abs(J @ dq).max() < 1e-8  # the tool does not move, to first order
    assert g @ dq > 0  # the distances grow
    # position only (3 rows): more freedom, still the tool kept
    assert null_step(J, g, 3, wr, 1e-12, 0.01, dq)
    assert np.abs(J[:3] @ dq).max() < 1e-8


def test_a_stretched_wrist_has_no_swivel() -> None:
    """Joints 5 and 7 in line (q6 = 0): the 6-D task's null space is the wrist's own twist,
    which moves no link: an elbow cannot be moved without moving the tool."""
    _, chain, _ = _arm()
    q = np.array([0.0, -0.9, 2.9, 1.8, 0.0, 0.0, 0.0])
    H, J = np.empty((4, 4)), np.empty((6, 7))
    chain_fk_jacobian(chain.placements, chain.axes, chain.tool, q, H, J)
    dq = np.ones(7)
    g = np.array([0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # an elbow pushed by joint 2
    assert not null_step(J, g, 6, 0.1, NULL_DAMPING, 0.01, dq)
    assert not dq.any()


def test_the_elbows_that_meet_are_cleared_by_the_avoidance() -> None:
    team, result, arms, t = elbow_scene()
    check = check_collisions(team, arms, t)  # type: ignore[arg-type]
    assert check.closest["arm-arm"].distance < -0.05  # the elbows overlap
    first = min(check.contacts, key=lambda c: c.first)
    assert first.pair.startswith("left.link3–right.link") and 1.0 < first.first < 1.8
    with pytest.raises(ReplayError, match="not exporting"):
        check_export_collisions(check.contacts, lambda _line: None)
    lines: list[str] = []
    new, after, rounds = avoid_collisions(team, result, list(arms), check, lines.append)  # type: ignore[arg-type]
    assert rounds >= 1 and lines[0] == "left, avoiding collisions (round 1)"
    assert not after.contacts
    assert after.closest["arm-arm"].distance >= team.ik.min_distance
    for arm, target_x, target_q in zip(
        new, result.rollout.x.transpose(1, 0, 2), result.rollout.quat.transpose(1, 0, 2),
        strict=True,
    ):  # fmt: skip
        assert arm is not None and arm.avoided is not None and arm.avoided.any()
        # independent FK (Pinocchio) of the new joints: the tools on their targets
        p = tool_positions(arm.robot, arm.q)
        assert np.linalg.norm(p - target_x, axis=1).max() <= team.ik.tolerance
        R = tool_rotations(arm.robot, arm.q)
        Rt = matrix_from_quat(target_q)
        cos = (np.einsum("kij,kij->k", R, Rt) - 1.0) / 2.0
        assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 0.01
        assert check_joint_trajectory(arm.robot, arm.q, DT) == []  # within every limit
        assert np.abs(arm.q - arms[0].q).max() > 0.1  # the arm did move its elbow


def test_no_avoidance_where_nothing_comes_close() -> None:
    """A check already clear: the arms are returned as they are, no round run."""
    team, result, arms, t = elbow_scene()
    short = [dataclasses.replace(a, q=a.q[:200], p_tool=a.p_tool[:200]) for a in arms]
    check = check_collisions(team, short, t[:200])  # type: ignore[arg-type]
    assert check.closest["arm-arm"].distance > team.ik.min_distance
    new, same, rounds = avoid_collisions(team, result, list(short), check)  # type: ignore[arg-type]
    assert rounds == 0 and same is check and all(a is b for a, b in zip(new, short, strict=True))
