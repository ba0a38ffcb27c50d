"""The collision check of a robot replay: the least distance of every pair of capsules
(``robot.collision``) over the whole replay, per pair kind.

Pairs, with a team's arms, links of two arms that both have robots (their carried object) and
its ``core.team.model.Scene``:

- "arm-arm": every link of one arm with every link of another;
- "arm-object": the object of a link between two arms — a capsule between their tool points,
  radius ``Scene.object_radius`` (None: OBJECT_RADIUS_FRACTION x the link's distance) — with
  every link of every arm except the grasping ones of its two arms: the last two links, and
  any link whose far end is nearer the tool along the chain than its radius + the object's +
  NEAR_GAP (it touches the object in every configuration: the LWR's link 5 ends 0.078 m
  above its flange);
- "arm-scene": every link with the floor plane (except each arm's first link, which stands on
  its mount) and with every obstacle (spheres and capsules as capsules; a box by the least
  signed distance of the link's axis to it, ``robot.collision.box_distance``, minus the
  link's radius);
- "self": links of one arm more than one joint apart (|i - j| >= 2), except the pairs that
  already touch at the robot's neutral configuration (``RobotModel.q_neutral``) and the pairs
  whose links in between are shorter than both radii + NEAR_GAP: neighbours in one housing
  (the LWR's links 4 and 6, 0.19 m of link 5 between two 0.08 m radii), within a few
  centimetres of each other by construction of the capsules, not by the motion.

Every control step counts, exactly, but not every one is computed (``bounded_sweep``): every
STRIDE-th sample first, then between two of them only the pairs that might come closer there
than their least distance so far (or than 0). The bound: within an interval, joint i turns by
at most Delta_i = sum |q_i(k+1) - q_i(k)| over its steps, and a rotation by theta about an
axis moves a point at distance rho from it by 2 rho sin(theta / 2) <= rho theta; a point of
link j lies within the chain length R_ij (the links i..j) of joint i's axis in every
configuration, so it moves by at most delta_j = sum_{i <= j} R_ij Delta_i (a point of the
carried object: the larger of its two tools'), and a pair's distance cannot fall below
max(d(start), d(end)) - delta_1 - delta_2. Pairs whose bound stays above both 0 and the least
distance of their kind at the STRIDE-th samples are skipped there; the closest pair per kind
and every collision (first time, depth) are those of the sweep of every sample (tests).
Between two control steps (what the robot's controller interpolates) the same bound holds with
the step's own Delta: on Exp 2 no link point moves more than 0.46 mm in 10 ms.

Cost on Exp 2 (150 s at 1 kHz, two LWRs, 77 pairs): 0.12-0.18 s (the joint-origin FK of both
arms in threads ~0.05 s, the bounded sweep ~0.06 s), ~5 % of ``gpdmp replay``'s 2.5 s.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gpdmp_cli.core.team.model import OBJECT_RADIUS_FRACTION, TeamModel
from gpdmp_cli.native import prefer
from gpdmp_cli.robot.avoid import BOX, FLOOR, OTHER, OWN, Avoidance
from gpdmp_cli.robot.collision import (
    arm_capsules,
    arm_points,
    arm_points_into,
    bounded_sweep,
    environment,
    pair_distances,
)

#: [m] Links nearer each other along the chain than their radii + this are not paired (module
#: docstring): 5 cm, so that no pair is close to [ik] min_distance (3 cm) by construction.
NEAR_GAP = 0.05
#: Every STRIDE-th control step is computed first (module docstring): 10 (10 ms at 1 kHz, in
#: which Exp 2's links move by < 1 cm).
STRIDE = 10
#: The pair kinds, in the order they are reported.
PAIR_KINDS = ("arm-arm", "arm-object", "arm-scene", "self")
#: The sweeps from the native library where it is built (``gpdmp_cli.native``).
_BOUNDED_SWEEP = prefer(bounded_sweep)
_PAIR_DISTANCES = prefer(pair_distances)


@dataclass(frozen=True)
class Clearance:
    """The closest approach of one pair: kind (PAIR_KINDS), pair "a–b" (capsule names),
    distance [m] (< 0: overlap by that depth), time [s] of that sample."""

    kind: str
    pair: str
    distance: float
    time: float


@dataclass(frozen=True)
class Contact:
    """A pair that collides: kind, pair, first [s] the first sample with distance < 0,
    depth [m] > 0 its deepest overlap, at [s]."""

    kind: str
    pair: str
    first: float
    depth: float
    at: float

    def describe(self) -> str:
        """One line: the pair, when it first collides, how deep."""
        return (
            f"collision {self.pair} ({self.kind}) from t = {self.first:.3f} s, depth "
            f"{1e3 * self.depth:.1f} mm (deepest at t = {self.at:.3f} s)"
        )


@dataclass(frozen=True, eq=False)
class ContactShapes:
    """Where the colliding pairs of a check collide, for drawing them. X (T, P, 3) [m]: the
    check's capsule end points; ends (K, 2, 2) int: per contact k (in the order of
    ``CollisionCheck.contacts``) the points of its two capsules in X (-1 for a floor or box:
    the link is drawn alone);
    radii (K, 2) [m]; colliding (T, K) bool: distance < 0 at that sample."""

    X: np.ndarray
    ends: np.ndarray
    radii: np.ndarray
    colliding: np.ndarray

    def segments(self, idx: np.ndarray) -> np.ndarray:
        """(S, K, 2, 2, 3) [m] the two capsules' segments of every contact at samples idx
        (a floor's or a box's member: a point at its link's first end, of radius 0)."""
        X = self.X[idx]
        out = X[:, np.maximum(self.ends, 0)]  # (S, K, 2, 2, 3)
        alone = self.ends[:, 1, 0] < 0
        out[:, alone, 1] = out[:, alone, 0, :1]
        return out


@dataclass(frozen=True)
class CollisionCheck:
    """closest: per kind that has pairs, its closest pair; contacts: every colliding pair;
    pairs: how many pairs were checked; samples: how many samples; seconds: the check's
    time; trace_t (S,) [s], trace {kind: (S,) [m]}: the least distance of each kind at every
    STRIDE-th sample (a plot; the exact minimum is ``closest``); shapes: the contacts'
    capsules and when they collide (None: no contact)."""

    closest: dict[str, Clearance]
    contacts: list[Contact]
    pairs: int
    samples: int
    seconds: float
    trace_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    trace: dict[str, np.ndarray] = field(default_factory=dict)
    shapes: ContactShapes | None = None

    def metrics(self) -> dict[str, Any]:
        """metrics.json's "collision": per kind {distance, pair, time}, and the contacts."""
        return {
            **{k: {"distance": c.distance, "pair": c.pair, "time": c.time}
               for k, c in self.closest.items()},
            "contacts": [{"pair": c.pair, "first": c.first, "depth": c.depth}
                         for c in self.contacts],
        }  # fmt: skip

    def summary(self) -> str:
        """One line: the closest distance per kind [mm], with its pair and time."""
        parts = [f"{k} {1e3 * c.distance:.0f} mm ({c.pair}, t = {c.time:.2f} s)"
                 for k, c in self.closest.items()]  # fmt: skip
        return "clearance: " + ("; ".join(parts) if parts else "no pairs")


class _Pairs:
    """The capsules of a replay (end points in one (T, P, 3) array) and the pairs to check."""

    def __init__(self) -> None:
        self.caps: list[tuple[int, int]] = []
        self.radii: list[float] = []
        self.names: list[str] = []
        self.pairs: list[tuple[int, int]] = []
        self.kinds: list[str] = []
        self.X = np.empty((0, 0, 3))  # (T, P, 3) [m]: every capsule's end points
        self.width = 0
        self.moves: list[np.ndarray | None] = []  # per capsule: delta (S - 1,) [m] or None
        self.links: dict[int, tuple[int, int, int]] = {}  # arm -> first capsule, n, tool point
        self.env = environment(None, [])  # the floor and the boxes (robot.collision)
        self.special: dict[int, int] = {}  # a floor's or box's capsule -> its code in pairs

    def reserve(self, p: int) -> int:
        """The index of the first of p more points of X."""
        self.width += p
        return self.width - p

    def capsule(
        self, a: int, b: int, radius: float, name: str, move: np.ndarray | None = None
    ) -> int:
        self.caps.append((a, b))
        self.moves.append(move)
        self.radii.append(radius)
        self.names.append(name)
        return len(self.caps) - 1

    def pair(self, c1: int, c2: int, kind: str) -> None:
        self.pairs.append((c1, c2))
        self.kinds.append(kind)


def _self_pairs(arm: Any, P: _Pairs, first: int) -> None:
    """The self pairs of ``arm`` (capsules first .. first + n - 1): more than one joint apart
    and not touching at the neutral configuration (module docstring)."""
    caps = arm_capsules(arm.robot, arm.name)
    X0 = arm_points(caps, arm.robot.q_neutral[None, :])
    n = arm.robot.nq
    idx = np.array([(j, j + 1) for j in range(n)], dtype=np.int64)
    pairs = np.array([(i, j) for i in range(n) for j in range(i + 2, n)], dtype=np.int64)
    if pairs.shape[0] == 0:
        return
    d = np.empty(pairs.shape[0])
    km, kf = np.empty(pairs.shape[0], dtype=np.int64), np.empty(pairs.shape[0], dtype=np.int64)
    # the replay's sweep on this one sample (a kernel of its own would compile for seconds)
    K = pairs.shape[0]
    _BOUNDED_SWEEP(X0, idx, caps.radii, pairs, np.zeros(K, dtype=np.int64),
                  environment(None, []), np.zeros(1, dtype=np.int64), np.zeros((0, n)), d, km,
                  kf, np.empty((1, 1)))  # fmt: skip
    length = _lengths(X0[0])
    for (i, j), dist in zip(pairs, d, strict=True):
        if dist > 0.0 and length[i + 1 : j].sum() >= caps.radii[i] + caps.radii[j] + NEAR_GAP:
            P.pair(first + int(i), first + int(j), "self")


def _lengths(X: np.ndarray) -> np.ndarray:
    """(n + 1,) [m]: the lengths of the segments between the points X (n + 2, 3) of an arm
    (``arm_points``): its n links, then flange -> tool. Fixed by the chain, not by q."""
    return np.linalg.norm(np.diff(X, axis=0), axis=1)


def _grasping(arm: Any, obj_radius: float) -> int:
    """How many of ``arm``'s last links grasp its carried object (module docstring)."""
    caps = arm_capsules(arm.robot, arm.name)
    length = _lengths(arm_points(caps, arm.robot.q_neutral[None, :])[0])
    n = arm.robot.nq
    to_tool = np.cumsum(length[::-1])[::-1]  # to_tool[j]: from point j to the tool
    near = [j for j in range(n) if to_tool[j + 1] < caps.radii[j] + obj_radius + NEAR_GAP]
    return max(2, n - min(near, default=n))


def check_collisions(team: TeamModel, arms: Sequence[Any], t: np.ndarray) -> CollisionCheck:
    """The collision check (module docstring) of a replay: ``arms`` the ArmReplays (None per
    Cartesian agent, in agent order), t (T,) [s] their sample times."""
    t0 = time.perf_counter()
    P, ks = _scene_pairs(team, arms, t)
    return _sweep(P, t, ks, t0)


def avoidance(team: TeamModel, arms: Sequence[Any], t: np.ndarray, i: int) -> Avoidance:
    """What arm i (an index into ``arms``) must keep away from (``robot.avoid``): every pair
    of the check that has one of its links, the other capsules where ``arms`` (and the
    carried objects between their tools) are now."""
    P, _ = _scene_pairs(team, arms, t)
    first, n, _ = P.links[i]
    own = range(first, first + n)
    pairs: list[tuple[int, int, int]] = []
    other: dict[int, int] = {}  # capsule of the check -> its index in Avoidance.other_caps
    for c1, c2 in P.pairs:
        if c1 not in own:
            c1, c2 = c2, c1
        if c1 not in own:
            continue
        code = P.special.get(c2, 0)
        if code == -1:
            pairs.append((c1 - first, FLOOR, 0))
        elif code < -1:
            pairs.append((c1 - first, BOX, -2 - code))
        elif c2 in own:
            pairs.append((c1 - first, OWN, c2 - first))
        else:
            pairs.append((c1 - first, OTHER, other.setdefault(c2, len(other))))
    caps = sorted(other, key=other.__getitem__)
    arm = arms[i]
    return Avoidance(
        pairs=np.array(pairs, dtype=np.int64).reshape(-1, 3),
        other=P.X,
        other_caps=np.array([P.caps[c] for c in caps], dtype=np.int64).reshape(-1, 2),
        other_radius=np.array([P.radii[c] for c in caps]),
        link_radius=np.array(P.radii[first : first + n]),
        flange=arm_capsules(arm.robot, arm.name).flange,
        env=P.env,
        margin=team.ik.min_distance,
    )


def scene_layout(nq: Sequence[int | None], obstacles: int) -> tuple[int, list[int | None]]:
    """The points of a check's scene (``_scene_pairs``): (P, the first point of each arm) for
    the arms of nq joints in agent order (None: a Cartesian agent, no points), each with its
    nq + 2 points (joint origins, flange, tool point: ``robot.collision.arm_points``), then
    two per obstacle. The IK can write the arms' points there (``solve_trajectory``'s
    points_into), so that the check sweeps no FK of its own."""
    first: list[int | None] = []
    width = 0
    for n in nq:
        first.append(None if n is None else width)
        width += 0 if n is None else n + 2
    return width + 2 * obstacles, first


def _shared_points(
    arms: Sequence[Any], first: list[int | None], T: int, width: int
) -> np.ndarray | None:
    """The (T, width, 3) array whose views the arms' ``points`` are, each at its place of
    ``scene_layout`` (the IK of ``robot.arms.solve_arms`` wrote them there), or None."""
    owner = None
    for arm, base in zip(arms, first, strict=True):
        if arm is None:
            continue
        pts = getattr(arm, "points", None)
        if pts is None:
            return None
        X = pts.base
        if not isinstance(X, np.ndarray) or (owner is not None and X is not owner):
            return None
        if X.shape != (T, width, 3) or not X.flags.c_contiguous or base is None:
            return None
        if pts.__array_interface__ != X[:, base : base + arm.robot.nq + 2].__array_interface__:
            return None
        owner = X
    return owner


def _scene_pairs(team: TeamModel, arms: Sequence[Any], t: np.ndarray) -> tuple[_Pairs, np.ndarray]:
    """The capsules of the check, their end points along the replay and its pairs; the
    samples computed first (every STRIDE-th and the last)."""
    P = _Pairs()
    T = t.shape[0]
    ks = np.arange(0, T, STRIDE, dtype=np.int64)
    if ks[-1] != T - 1:
        ks = np.append(ks, T - 1)  # (not np.unique: numpy 2.4's imports numpy.ma, 10-30 ms)
    links: dict[int, tuple[int, int, int]] = {}  # agent -> first capsule, n, tool point
    tool_moves: dict[int, np.ndarray] = {}
    present = [(i, arm) for i, arm in enumerate(arms) if arm is not None]
    nq = [None if arm is None else arm.robot.nq for arm in arms]
    width, first_point = scene_layout(nq, len(team.scene.obstacles))
    boxes: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    shared = _shared_points(arms, first_point, T, width)
    P.X = shared if shared is not None else np.empty((T, width, 3))
    jobs = []
    for i, arm in present:
        caps = arm_capsules(arm.robot, arm.name)
        n = arm.robot.nq
        base = P.reserve(n + 2)
        assert base == first_point[i]  # scene_layout's order
        if shared is None:  # else the IK wrote them there
            points = getattr(arm, "points", None)  # the IK's own FK of q (ArmReplay)
            if points is not None and points.shape == (T, n + 2, 3):
                P.X[:, base : base + n + 2] = points
            else:
                jobs.append((caps, arm.q, P.X, base))
        first = len(P.caps)
        length = _lengths(arm_points(caps, arm.robot.q_neutral[None, :])[0])
        moves = _moves(arm.q, length, ks)
        for j in range(n):
            P.capsule(base + j, base + j + 1, float(caps.radii[j]), caps.names[j], moves[:, j])
        links[i] = (first, n, base + n + 1)
        tool_moves[i] = moves[:, n]
        _self_pairs(arm, P, first)
    if jobs:
        with ThreadPoolExecutor(max_workers=min(len(jobs), os.cpu_count() or 1)) as pool:
            list(pool.map(lambda job: arm_points_into(*job), jobs))  # compiled, nogil
    ids = sorted(links)
    for a, i in enumerate(ids):
        for j in ids[a + 1 :]:
            fi, ni, _ = links[i]
            fj, nj, _ = links[j]
            for ci in range(fi, fi + ni):
                for cj in range(fj, fj + nj):
                    P.pair(ci, cj, "arm-arm")
    coop, scene = team.cooperation, team.scene
    for e, (i, j) in enumerate(np.asarray(coop.links, dtype=int).reshape(-1, 2)):
        if int(i) not in links or int(j) not in links:
            continue
        radius = scene.object_radius or OBJECT_RADIUS_FRACTION * float(coop.distance[e])
        name = f"object({team.names[i]}-{team.names[j]})"
        move = np.maximum(tool_moves[int(i)], tool_moves[int(j)])
        obj = P.capsule(links[int(i)][2], links[int(j)][2], radius, name, move)
        for k in ids:
            fk, nk, _ = links[k]
            grasp = _grasping(arms[k], radius) if k in (int(i), int(j)) else 0
            for c in range(fk, fk + nk - grasp):
                P.pair(c, obj, "arm-object")
    for o, ob in enumerate(scene.obstacles):
        base = P.reserve(2)
        P.X[:, base : base + 2] = np.array([ob.a, ob.b], dtype=float)
        c_ob = P.capsule(base, base + 1, ob.radius, f"obstacle{o + 1}")
        if ob.kind == "box":
            P.special[c_ob] = -2 - len(boxes)
            boxes.append((np.asarray(ob.a), ob.rotation(), np.asarray(ob.half)))
        for k in ids:
            fk, nk, _ = links[k]
            for c in range(fk, fk + nk):
                P.pair(c, c_ob, "arm-scene")
    if scene.floor is not None:
        floor = P.capsule(0, 0, 0.0, "floor")
        P.special[floor] = -1
        for k in ids:
            fk, nk, _ = links[k]
            for c in range(fk + 1, fk + nk):
                P.pair(c, floor, "arm-scene")
    P.links = links
    P.env = environment(scene.floor, boxes)
    return P, ks


def _moves(q: np.ndarray, length: np.ndarray, ks: np.ndarray) -> np.ndarray:
    """(S - 1, n + 1) [m]: per interval ks[s]..ks[s + 1], the most a point of link j (and,
    last, the tool point) can move (module docstring) along q (T, n) [rad]; length (n + 1,)
    from ``_lengths``."""
    n = q.shape[1]
    turn = np.concatenate([np.zeros((1, n)), np.cumsum(np.abs(np.diff(q, axis=0)), axis=0)])
    Delta = np.diff(turn[ks], axis=0)  # (S - 1, n) [rad]
    R = np.zeros((n, n + 1))  # R[i, j]: chain length from joint i to the far end of j
    for j in range(n + 1):
        for i in range(min(j, n - 1) + 1):
            R[i, j] = length[i : j + 1].sum()
    return np.asarray(Delta @ R)


def _sweep(P: _Pairs, t: np.ndarray, ks: np.ndarray, t0: float) -> CollisionCheck:
    """Run ``bounded_sweep`` over P's pairs and collect the results."""
    K = len(P.pairs)
    if K == 0:
        return CollisionCheck({}, [], 0, t.shape[0], time.perf_counter() - t0)
    X = P.X
    pairs = np.array(P.pairs, dtype=np.int64)
    pairs[:, 1] = [P.special.get(int(c2), int(c2)) for c2 in pairs[:, 1]]
    d = np.empty(K)
    kmin, kfirst = np.empty(K, dtype=np.int64), np.empty(K, dtype=np.int64)
    delta = np.zeros((ks.shape[0] - 1, len(P.caps)))
    for c, move in enumerate(P.moves):
        if move is not None:
            delta[:, c] = move
    group = np.array([PAIR_KINDS.index(k) for k in P.kinds], dtype=np.int64)
    least = np.empty((ks.shape[0], len(PAIR_KINDS)))
    _BOUNDED_SWEEP(X, np.array(P.caps, dtype=np.int64), np.array(P.radii), pairs, group, P.env,
                  ks, delta, d, kmin, kfirst, least)  # fmt: skip
    closest: dict[str, Clearance] = {}
    contacts = []
    hits: list[int] = []
    for kind in PAIR_KINDS:
        sel = [p for p in range(K) if P.kinds[p] == kind]
        if not sel:
            continue
        best = min(sel, key=lambda p: d[p])
        closest[kind] = Clearance(kind, _name(P, best), float(d[best]), float(t[kmin[best]]))
        hit = [p for p in sel if kfirst[p] >= 0]
        hits += hit
        contacts += [
            Contact(kind, _name(P, p), float(t[kfirst[p]]), float(-d[p]), float(t[kmin[p]]))
            for p in hit
        ]
    trace = {k: least[:, PAIR_KINDS.index(k)].copy() for k in closest}
    shapes = _shapes(P, pairs, hits) if hits else None
    return CollisionCheck(closest, contacts, K, t.shape[0], time.perf_counter() - t0, t[ks],
                          trace, shapes)  # fmt: skip


def _shapes(P: _Pairs, pairs: np.ndarray, hits: list[int]) -> ContactShapes:
    """The ContactShapes of the pairs ``hits`` (indices into ``pairs``, the sweep's)."""
    caps = np.array(P.caps, dtype=np.int64)
    sel = pairs[hits]
    d = np.empty((P.X.shape[0], len(hits)))
    _PAIR_DISTANCES(P.X, caps, np.array(P.radii), sel, P.env, d)
    ends = np.full((len(hits), 2, 2), -1, dtype=np.int64)
    radii = np.zeros((len(hits), 2))
    for h, (c1, c2) in enumerate(sel):
        ends[h, 0], radii[h, 0] = caps[c1], P.radii[c1]
        if c2 >= 0:
            ends[h, 1], radii[h, 1] = caps[c2], P.radii[c2]
    return ContactShapes(P.X, ends, radii, d < 0.0)


def _name(P: _Pairs, p: int) -> str:
    c1, c2 = P.pairs[p]
    return f"{P.names[c1]}–{P.names[c2]}"
