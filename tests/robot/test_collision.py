"""Collision capsules and the replay's collision check (robot.collision, robot.clearance):
the closed-form capsule distance against coal, the joint-origin FK against Pinocchio, the
bounded sweep against the sweep of every sample, the elbow scenario (two LWR 4+ facing each
other whose elbows meet) and the refusal of its export."""

from __future__ import annotations

from types import SimpleNamespace

import coal
import numpy as np
import pinocchio as pin
import pytest

from gpdmp_cli.core.team.model import Obstacle, Scene
from gpdmp_cli.errors import ReplayError
from gpdmp_cli.io.joints_csv import check_export_collisions
from gpdmp_cli.robot import ROBOT_NAMES, clearance, load_robot
from gpdmp_cli.robot.clearance import check_collisions
from gpdmp_cli.robot.collision import (
    LINK_RADIUS,
    arm_capsules,
    arm_points,
    bounded_sweep,
    box_distance,
    environment,
    pair_sweep,
    segment_distance,
)

D = np.pi / 180.0
DT = 1e-3  # [s]: the control rate


def _coal_distance(p, q, u, w, r1: float, r2: float) -> float:
    """coal's distance of the capsules of radius r1 around p-q and r2 around u-w (a coal
    Capsule is centred at its frame's origin, along its z axis, of full length lz)."""

    def shape(a, b, r):
        axis = b - a
        length = float(np.linalg.norm(axis))
        z = axis / length if length > 0 else np.array([0.0, 0.0, 1.0])
        x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
        x /= np.linalg.norm(x)
        R = np.column_stack([x, np.cross(z, x), z])
        return coal.Capsule(r, length), coal.Transform3s(R, (a + b) / 2)

    (s1, T1), (s2, T2) = shape(p, q, r1), shape(u, w, r2)
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    return float(coal.distance(s1, T1, s2, T2, req, res))


def _coal_box_distance(p, q, r: float, ob: Obstacle) -> float:
    """coal's signed distance of the capsule of radius r around p-q to the box ``ob``."""
    axis = q - p
    length = float(np.linalg.norm(axis))
    z = axis / length
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(z, x), z])
    cap = coal.Capsule(r, length), coal.Transform3s(R, (p + q) / 2)
    box = coal.Box(*(2 * np.asarray(ob.half))), coal.Transform3s(ob.rotation(), np.asarray(ob.a))
    return float(coal.distance(*cap, *box, coal.DistanceRequest(), coal.DistanceResult()))


def test_box_distance_equals_coal() -> None:
    """Segments (capsules) outside and through turned boxes: apart, box_distance minus the
    radius is coal's distance to 1e-9 m (the golden-section search); overlapping, both are
    negative and ours is the depth of the capsule's deepest point, which is at most coal's
    penetration depth (the least translation that separates them)."""
    rng = np.random.default_rng(11)
    seen = {"apart": 0, "overlap": 0}
    for _ in range(300):
        half = tuple(rng.uniform(0.02, 0.3, 3))
        ob = Obstacle("box", tuple(rng.normal(0, 0.2, 3)), (0, 0, 0), 0.0, half,
                      tuple(rng.uniform(-np.pi, np.pi, 3)))  # fmt: skip
        p, q = np.asarray(ob.a) + rng.normal(0, 0.4, (2, 3))
        r = float(rng.uniform(0.01, 0.1))
        env = environment(None, [(np.asarray(ob.a), ob.rotation(), np.asarray(half))])
        d, s = box_distance(env, 1, *p, *q)
        assert 0.0 <= s <= 1.0
        ref = _coal_box_distance(p, q, r, ob)
        if ref > 0:
            np.testing.assert_allclose(d - r, ref, atol=1e-9)
            seen["apart"] += 1
        else:
            assert ref - 1e-9 <= d - r < 1e-9
            seen["overlap"] += 1
    assert min(seen.values()) > 50


def test_capsule_distance_equals_coal() -> None:
    rng = np.random.default_rng(0)
    cases = [rng.uniform(-0.5, 0.5, size=(4, 3)) for _ in range(300)]
    base = np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0]])
    cases += [  # parallel, collinear, crossing, a point (a sphere: coal's capsule of lz = 0)
        np.vstack([base, base + np.array([0.0, 0.4, 0.0])]),
        np.vstack([base, base + np.array([0.5, 0.0, 0.0])]),
        np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [0.15, -0.2, 0.05], [0.15, 0.2, 0.05]]),
        np.array([[0.1, 0.3, 0.0], [0.1, 0.3, 0.0], [0.0, 0.0, 0.0], [0.3, 0.0, 0.0]]),
    ]
    for p, q, u, w in cases:
        r1, r2 = 0.05, 0.08
        ours = segment_distance(p, q, u, w) - r1 - r2
        ref = _coal_distance(p, q, u, w, r1, r2)
        if ref > 0:  # coal's distance of overlapping shapes is a penetration estimate
            # both are closed forms of the same distance: rounding only (1e-9 m)
            assert ours == pytest.approx(ref, abs=1e-9)
        else:
            assert ours <= 1e-9


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_joint_origins_equal_pinocchio(name: str) -> None:
    robot = load_robot(name, base=(0.1, -0.2, 0.3, 0.2, -0.1, 0.5), tool=(0.01, 0.02, 0.1))
    caps = arm_capsules(robot, "a")
    assert caps.radii[0] == LINK_RADIUS[name] and caps.names[-1] == f"a.link{robot.nq}"
    rng = np.random.default_rng(1)
    Q = rng.uniform(robot.lower, robot.upper, size=(20, robot.nq))
    X = arm_points(caps, Q)
    ee = robot.model.getFrameId(robot.ee_frame)
    for k in range(Q.shape[0]):
        pin.framesForwardKinematics(robot.model, robot.data, Q[k])
        ref = [robot.data.oMi[j].translation for j in range(1, robot.nq + 1)]
        ref += [robot.data.oMf[ee].translation, robot.data.oMf[robot.tool_frame].translation]
        np.testing.assert_allclose(X[k], np.array(ref), rtol=0, atol=1e-13)  # rounding


def test_bounded_sweep_finds_what_every_sample_finds() -> None:
    """The skipped samples of the bounded sweep hide nothing: on wiggling arms that touch and
    part (and pass a turned box), the closest pair per kind, the first contact and the depth
    of every colliding pair are those of the sweep of every sample."""
    arms = _elbow_arms(wiggle=0.3)
    T = arms[0].q.shape[0]
    seen = {}

    def spy(X, caps, radii, pairs, group, env, ks, delta, dmin, kmin, kfirst, least):
        bounded_sweep(X, caps, radii, pairs, group, env, ks, delta, dmin, kmin, kfirst, least)
        d, km, kf = np.empty_like(dmin), np.empty_like(kmin), np.empty_like(kfirst)
        pair_sweep(X, caps, radii, pairs, env, 1, d, km, kf)
        seen.update(d=d, km=km, kf=kf, group=group.copy())

    mp = pytest.MonkeyPatch()
    mp.setattr(clearance, "_BOUNDED_SWEEP", spy)  # what the check calls (native.prefer)
    try:
        box = Obstacle(
            "box", (-0.45, 0.2, 0.78), (-0.45, 0.2, 0.78), 0.0, (0.1, 0.08, 0.05), (0.2, 0, 0.4)
        )
        scene = Scene(floor=0.2, obstacles=(box,))
        check = check_collisions(_team(scene), arms, np.arange(T) * DT)
    finally:
        mp.undo()
    d, kf = seen["d"], seen["kf"]
    for g, kind in enumerate(clearance.PAIR_KINDS):
        sel = seen["group"] == g
        if sel.any():
            best = int(np.flatnonzero(sel)[np.argmin(d[sel])])
            assert check.closest[kind].distance == d[best]
            assert check.closest[kind].time == seen["km"][best] * DT
    assert len(check.contacts) == int(np.count_nonzero(kf >= 0)) > 0
    assert any(c.pair.endswith("obstacle1") for c in check.contacts)  # the box is hit
    assert len(seen["group"]) > 60  # every kind of pair took part
    assert sorted(c.first for c in check.contacts) == sorted(kf[kf >= 0] * DT)
    assert sorted(c.depth for c in check.contacts) == sorted(-d[kf >= 0])


def _elbow_arms(wiggle: float = 0.0) -> list[SimpleNamespace]:
    """Two LWR 4+ facing each other 0.76 m apart (Exp 1's bases moved in from 1.5 m): from
    upright, each upper arm leans 60 deg towards the other with its forearm folded back (joint
    3 at 165 deg), so that the elbows meet in the middle while the tools stay 0.77 m apart.
    2 s at 1 kHz; ``wiggle`` [rad] adds a fast sine on joints 1 and 2."""
    T = 2001
    s = np.linspace(0.0, 1.0, T)[:, None]
    s = s * s * (3 - 2 * s)  # smoothstep
    q_start = np.array([0, 0, 165, 60, 0, 0, 0]) * D
    q_end = np.array([0, -60, 165, 110, 0, 0, 0]) * D
    q = q_start + (q_end - q_start) * s
    q[:, :2] += wiggle * np.sin(2 * np.pi * 3 * s)
    out = []
    for name, base in (("left", (-0.38, 0, 0, 0, 0, 0)), ("right", (0.38, 0, 0, 0, 0, np.pi))):
        out.append(SimpleNamespace(name=name, robot=load_robot("kuka_lwr4", base), q=q))
    return out


def _team(scene: Scene = Scene(), links: tuple = ()) -> SimpleNamespace:
    """What check_collisions reads of a team: its links (and their distances) and scene."""
    return SimpleNamespace(
        cooperation=SimpleNamespace(
            links=np.array(links, dtype=np.int64).reshape(-1, 2),
            distance=np.full(len(links), 0.77),
        ),
        scene=scene,
        names=("left", "right"),
    )


def test_the_elbows_that_meet_are_found_and_their_export_refused() -> None:
    arms = _elbow_arms()
    check = check_collisions(_team(), arms, np.arange(arms[0].q.shape[0]) * DT)
    closest = check.closest["arm-arm"]
    assert closest.pair == "left.link3–right.link3" and closest.distance < -0.05
    # the elbows' capsules (links 3 and 4 of each arm) touch first, at 1.442 s
    first = min(check.contacts, key=lambda c: c.first)
    assert first.first == pytest.approx(1.442, abs=2 * DT)
    assert {c.pair for c in check.contacts} == {
        f"left.link{i}–right.link{j}" for i in (3, 4) for j in (3, 4)
    }
    assert "from t = 1.44" in first.describe() and "depth" in first.describe()
    lines: list[str] = []
    with pytest.raises(ReplayError, match=r"not exporting: 4 colliding pairs .*--allow-coll"):
        check_export_collisions(check.contacts, lines.append)
    assert len(lines) == 4 and all(ln.startswith("collision left.link") for ln in lines)
    check_export_collisions([], lines.append)  # nothing colliding: nothing said or raised
    assert len(lines) == 4


def test_object_floor_and_obstacles_are_checked() -> None:
    """The carried object between the tools, the floor and an obstacle: each a kind of its
    own, each named; the grasping links are not paired with the object."""
    arms = _elbow_arms()
    ball = Obstacle("sphere", (0.0, 0.0, 1.2), (0.0, 0.0, 1.2), 0.1)
    scene = Scene(floor=0.0, obstacles=(ball,), object_radius=0.03)
    check = check_collisions(_team(scene, links=((0, 1),)), arms, np.arange(2001) * DT)
    assert set(check.closest) == {"arm-arm", "arm-object", "arm-scene", "self"}
    obj = check.closest["arm-object"]
    assert "object(left-right)" in obj.pair
    assert "link6" not in obj.pair and "link7" not in obj.pair  # the grasping links
    assert check.closest["arm-scene"].pair.endswith(("floor", "obstacle1"))
    assert check.metrics()["arm-arm"]["pair"] == "left.link3–right.link3"
    assert check.summary().startswith("clearance: arm-arm ")
    # the plot's trace: every 10th sample, never below the exact minimum, reaching it within
    # what a link moves in 10 ms
    assert check.trace_t.shape == (201,) and set(check.trace) == set(check.closest)
    for kind, c in check.closest.items():
        assert check.trace[kind].min() >= c.distance
        assert check.trace[kind].min() <= c.distance + 0.01


def _tf(M: pin.SE3) -> coal.Transform3s:
    return coal.Transform3s(np.array(M.rotation), np.array(M.translation))


@pytest.mark.parametrize("name", ["kuka_lwr4", "iiwa14"])
def test_the_urdfs_collision_geometry_is_the_checks(name: str) -> None:
    """The <collision> elements gpdmp writes into its KUKA URDFs (a cylinder and two spheres
    per link: a capsule) are the capsules of the check: read back by Pinocchio as a collision
    model, the least coal distance between the parts of two links of two arms (any parts: a
    capsule is their union) equals ours, at random configurations, to 1e-9 m."""
    from gpdmp_cli.robot.make_urdf import urdf_path

    rng = np.random.default_rng(5)
    arms = []
    for base in ((-0.3, 0.0, 0.0, 0.0, 0.0, 0.0), (0.3, 0.1, 0.0, 0.0, 0.0, np.pi)):
        robot = load_robot(name, base)
        model = pin.buildModelFromUrdf(str(urdf_path(name)))
        geom = pin.buildGeomFromUrdf(model, str(urdf_path(name)), pin.COLLISION)
        parts = {}  # link name -> its geometry objects
        for i, g in enumerate(geom.geometryObjects):
            parts.setdefault(model.frames[g.parentFrame].name, []).append(i)
        arms.append((robot, model, geom, parts, base))
    assert sorted(arms[0][3]) == [f"link_{j}" for j in range(1, 8)]  # the base has none
    compared = 0
    for _ in range(10):
        q = [rng.uniform(r.lower, r.upper) for r, *_ in arms]
        placed = []
        for (_, model, geom, parts, base), qa in zip(arms, q, strict=True):
            data, gdata = model.createData(), pin.GeometryData(geom)
            pin.updateGeometryPlacements(model, data, geom, gdata, qa)
            M = pin.SE3(pin.rpy.rpyToMatrix(*base[3:]), np.array(base[:3]))
            placed.append((geom, gdata, parts, M))
        X = [
            arm_points(arm_capsules(r, "a"), qa[None])[0]
            for (r, *_), qa in zip(arms, q, strict=True)
        ]
        radius = arm_capsules(arms[0][0], "a").radii
        for j in (2, 4, 6):
            for k in (3, 5):
                ours = (
                    segment_distance(X[0][j], X[0][j + 1], X[1][k], X[1][k + 1])
                    - radius[j]
                    - radius[k]
                )
                (g1, d1, p1, M1), (g2, d2, p2, M2) = placed
                ref = min(
                    coal.distance(g1.geometryObjects[a].geometry, _tf(M1 * d1.oMg[a]),
                                  g2.geometryObjects[b].geometry, _tf(M2 * d2.oMg[b]),
                                  coal.DistanceRequest(), coal.DistanceResult())
                    for a in p1[f"link_{j + 1}"] for b in p2[f"link_{k + 1}"]
                )  # fmt: skip
                if ours > 1e-3:  # apart (overlapping unions have no single depth)
                    np.testing.assert_allclose(ref, ours, atol=1e-9)
                    compared += 1
    assert compared >= 40


def test_the_check_takes_the_points_the_ik_found() -> None:
    """An arm that brings its capsule points (``ArmReplay.points``, from the IK's FK) is
    checked on them: the same check as on the points of its own sweep, and a moved copy of
    them moves the result (so they are used, not computed again)."""
    arms = _elbow_arms()
    t = np.arange(arms[0].q.shape[0]) * DT

    def summary(check):
        return [(c.kind, c.pair, c.distance, c.time) for c in check.closest.values()], [
            (c.pair, c.first, c.depth) for c in check.contacts
        ]

    plain = check_collisions(_team(), arms, t)
    own = [arm_points(arm_capsules(a.robot, a.name), a.q) for a in arms]
    given = [SimpleNamespace(**vars(a), points=p) for a, p in zip(arms, own, strict=True)]
    assert summary(check_collisions(_team(), given, t)) == summary(plain)
    away = [given[0], SimpleNamespace(**vars(arms[1]), points=own[1] + [0.0, 10.0, 0.0])]
    assert check_collisions(_team(), away, t).closest["arm-arm"].distance > 9.0
    short = [SimpleNamespace(**vars(a), points=p[:10]) for a, p in zip(arms, own, strict=True)]
    assert summary(check_collisions(_team(), short, t)) == summary(plain)  # not its q's: swept
