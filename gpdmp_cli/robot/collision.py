"""Collision capsules of the arms and their distances (compiled).

Every arm is a serial chain (``robot.chain``). Its link j (j = 1..n) is the capsule of radius r
around the segment from joint j's origin to joint j+1's (link n: to the flange), all in the
world frame; a zero-length segment is a sphere. The distance of two capsules is the distance
of their segments minus both radii (< 0: they overlap, by that depth) — the closed form of
[Ericson2005] Sec. 5.1.9 (``segment_distance``); a capsule's distance to the plane z = z0 is
min(z_a, z_b) - z0 - r. The tests compare both with coal (``coal.distance`` of
``coal.Capsule``s).

Radii ``LINK_RADIUS`` [m]: half the widest public link dimension of each arm, rounded up by
~1 cm (a capsule around the joint-origin segment must also hold the motor housings that stand
out of it):

| robot | link width [m] | source | r [m] |
|---|---|---|---|
| kuka_lwr4 | 0.12-0.14 (links 2-6) | KUKA LWR 4+ specification, link drawings | 0.08 |
| iiwa14 | 0.13-0.16 (A2-A4 housings) | KUKA LBR iiwa 14 R820 datasheet | 0.085 |
| panda | 0.11-0.12 | Franka Panda datasheet; example-robot-data collision meshes | 0.07 |
| ur5 | 0.09-0.12 (shoulder, elbow) | UR5 technical drawing; ERD collision meshes | 0.07 |
| kinova | 0.07-0.09 | Kinova Jaco2 6-DoF spec sheet; ERD collision meshes | 0.05 |
| xarm7 | 0.10-0.12 | UFactory xArm 7 user manual; ERD collision meshes | 0.065 |

The LWR's last link (joint 7 to the flange, of zero length: a sphere) is the flange disk,
63 mm across (DIN ISO 9409-1-A50): radius ``FLANGE_RADIUS`` 0.045 m; the wrist housing above
it is link 6. The other arms' last links are housings of the link width.

The capsules follow the joint-origin segments, not the meshes: where a robot's joint axes are
offset from the link (UR5's shoulder and elbow offsets of 0.12-0.14 m) the capsules are an
approximation; the check's margin ``[ik] min_distance`` covers a few centimetres of it.

[Ericson2005] C. Ericson, Real-Time Collision Detection, Morgan Kaufmann 2005.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from gpdmp_cli.errors import IKError
from gpdmp_cli.native import prefer
from gpdmp_cli.native.jit import njit
from gpdmp_cli.robot.chain import Chain, chain_of, joint_transform
from gpdmp_cli.robot.models import RobotModel

#: Capsule radius [m] of every link, per robot (module docstring).
LINK_RADIUS = {
    "kuka_lwr4": 0.08,
    "iiwa14": 0.085,
    "panda": 0.07,
    "ur5": 0.07,
    "kinova": 0.05,
    "xarm7": 0.065,
}

#: Radius [m] of the last link where it is a flange disk, not a housing (module docstring).
FLANGE_RADIUS = {"kuka_lwr4": 0.045}


class ArmCapsules(NamedTuple):
    """One arm's links as capsules. placements (n, 4, 4), axes (n, 3): its chain
    (``robot.chain``); flange (4, 4), tool (4, 4): the flange and the tool frame in joint n's
    frame; radii (n,) [m] per link; names: "<prefix>.link1" .. "<prefix>.link<n>"."""

    placements: np.ndarray
    axes: np.ndarray
    flange: np.ndarray
    tool: np.ndarray
    radii: np.ndarray
    names: tuple[str, ...]


def arm_capsules(robot: RobotModel, prefix: str) -> ArmCapsules:
    """The capsules of ``robot``'s links, named after ``prefix`` (the agent)."""
    chain = chain_of(robot.model, robot.tool_frame)
    if chain is None:  # load_robot only loads serial revolute chains
        raise IKError(f"robot {robot.name!r} is not a serial chain: no collision capsules")
    flange = flange_of(robot, chain)
    n = robot.nq
    names = tuple(f"{prefix}.link{j + 1}" for j in range(n))
    radii = np.full(n, LINK_RADIUS[robot.name])
    radii[-1] = FLANGE_RADIUS.get(robot.name, radii[-1])
    return ArmCapsules(chain.placements, chain.axes, flange, chain.tool, radii, names)


def flange_of(robot: RobotModel, chain: Chain) -> np.ndarray:
    """(4, 4): the flange in joint n's frame, ``chain``'s tool frame without ``robot.tool``
    (the tool point's offset from the flange)."""
    back = np.eye(4)
    back[:3, 3] = -robot.tool
    return np.ascontiguousarray(chain.tool @ back)


def arm_points(arm: ArmCapsules, Q: np.ndarray) -> np.ndarray:
    """(T, n + 2, 3) [m]: along Q (T, n) [rad], the world positions of joint 1..n's origins,
    the flange and the tool point (capsule j is points j-1 .. j)."""
    Q = np.ascontiguousarray(Q, dtype=np.float64)
    out = np.empty((Q.shape[0], Q.shape[1] + 2, 3))
    _CHAIN_POINTS(arm.placements, arm.axes, arm.flange, arm.tool, Q, out, 0)
    return out


def arm_points_into(arm: ArmCapsules, Q: np.ndarray, out: np.ndarray, base: int) -> None:
    """``arm_points`` into out[:, base:base + n + 2] (out (T, P, 3) C-contiguous, the points
    of the whole scene); releases the GIL."""
    _CHAIN_POINTS(arm.placements, arm.axes, arm.flange, arm.tool,
                  np.ascontiguousarray(Q, dtype=np.float64), out, base)  # fmt: skip


@njit(cache=True, nogil=True)
def _chain_points(placements, axes, flange, tool, Q, out, base):  # pragma: no cover (compiled)
    """out[:, base:base + n + 2] (out (T, P, 3) C-contiguous; one signature for a whole scene
    and for one arm, not one per view) <- the joint origins, flange and tool along Q (T, n):
    (FK) of ``robot.chain`` with T_j's translation taken before joint j's rotation."""
    n = Q.shape[1]
    T = np.empty((4, 4))
    M = np.empty((4, 4))
    for k in range(Q.shape[0]):
        T[:, :] = 0.0
        for r in range(4):
            T[r, r] = 1.0
        for j in range(n):
            joint_transform(T, placements, axes, j, Q[k, j], M)  # M[:3, 3]: joint origin
            for r in range(3):
                out[k, base + j, r] = M[r, 3]
        for r in range(3):
            out[k, base + n, r] = (T[r, 0] * flange[0, 3] + T[r, 1] * flange[1, 3]
                                   + T[r, 2] * flange[2, 3] + T[r, 3])  # fmt: skip
            out[k, base + n + 1, r] = (T[r, 0] * tool[0, 3] + T[r, 1] * tool[1, 3]
                                       + T[r, 2] * tool[2, 3] + T[r, 3])  # fmt: skip


def segment_distance(p: np.ndarray, q: np.ndarray, u: np.ndarray, w: np.ndarray) -> float:
    """Distance [m] between segments p-q and u-w (each point (3,) [m]); ``_segments``."""
    X = np.ascontiguousarray(np.stack([p, q, u, w]), dtype=np.float64)[None]
    return float(_segments(X, 0, 0, 1, 2, 3))


@njit(cache=True, nogil=True, inline="always")
def closest_parameters(px, py, pz, d1x, d1y, d1z, ux, uy, uz, d2x, d2y, d2z):  # pragma: no cover
    """(s, t) in [0, 1]^2 of the closest points p + s d1 and u + t d2 of two segments (start
    and direction, each as 3 floats): [Ericson2005] Sec. 5.1.9, ClosestPtSegmentSegment, with
    the degenerate (point) cases."""
    rx, ry, rz = px - ux, py - uy, pz - uz
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    eps = 1e-18
    s = 0.0
    t = 0.0
    if a <= eps and e <= eps:
        pass
    elif a <= eps:
        t = min(max(f / e, 0.0), 1.0)
    else:
        c = d1x * rx + d1y * ry + d1z * rz
        if e <= eps:
            s = min(max(-c / a, 0.0), 1.0)
        else:
            b = d1x * d2x + d1y * d2y + d1z * d2z
            denom = a * e - b * b  # >= 0; 0 for parallel segments: any s, take 0
            if denom > 1e-14 * a * e:
                s = min(max((b * f - c * e) / denom, 0.0), 1.0)
            t = (b * s + f) / e
            if t < 0.0:
                t = 0.0
                s = min(max(-c / a, 0.0), 1.0)
            elif t > 1.0:
                t = 1.0
                s = min(max((b - c) / a, 0.0), 1.0)
    return s, t


@njit(cache=True, nogil=True, inline="always")
def _segments(X, k, ia, ib, ic, id_):  # pragma: no cover (compiled)
    """Distance [m] between the segments X[k, ia]-X[k, ib] and X[k, ic]-X[k, id_] (X (T, P, 3))
    at their closest points (``closest_parameters``)."""
    px, py, pz = X[k, ia, 0], X[k, ia, 1], X[k, ia, 2]
    ux, uy, uz = X[k, ic, 0], X[k, ic, 1], X[k, ic, 2]
    d1x, d1y, d1z = X[k, ib, 0] - px, X[k, ib, 1] - py, X[k, ib, 2] - pz
    d2x, d2y, d2z = X[k, id_, 0] - ux, X[k, id_, 1] - uy, X[k, id_, 2] - uz
    s, t = closest_parameters(px, py, pz, d1x, d1y, d1z, ux, uy, uz, d2x, d2y, d2z)
    dx = px - ux + d1x * s - d2x * t
    dy = py - uy + d1y * s - d2y * t
    dz = pz - uz + d1z * s - d2z * t
    return np.sqrt(dx * dx + dy * dy + dz * dz)


@njit(cache=True, nogil=True)
def pair_sweep(X, caps, radii, pairs, env, stride, dmin, kmin, kfirst):  # pragma: no cover
    """Every stride-th sample k of X (T, P, 3) [m] (and the last): for each pair
    pairs[i] = (c1, c2) of capsules (caps (m, 2): the indices of their end points in X's
    second axis; radii (m,) [m]; c2 = -1: the floor, c2 <= -2: a box, both in env
    (``environment``)), its distance d [m];
    dmin (K,) <- the least d, kmin (K,) <- its sample, kfirst (K,) <- the first sample with
    d < 0 (-1: none)."""
    T = X.shape[0]
    K = pairs.shape[0]
    for i in range(K):
        dmin[i] = np.inf
        kmin[i] = -1
        kfirst[i] = -1
    k = 0
    while k < T:
        for i in range(K):
            d = _pair_distance(X, k, caps, radii, pairs[i, 0], pairs[i, 1], env)
            if d < dmin[i]:
                dmin[i] = d
                kmin[i] = k
            if d < 0.0 and kfirst[i] < 0:
                kfirst[i] = k
        if k == T - 1:
            break
        k = min(k + stride, T - 1)


#: Golden-section steps of ``box_distance``: the segment parameter to 0.618^60 ~ 3e-13.
BOX_STEPS = 60


def environment(
    floor: float | None, boxes: list[tuple[np.ndarray, np.ndarray, np.ndarray]]
) -> np.ndarray:
    """The env array of the sweeps: [floor (-inf: none), then per box its centre (3,) [m], its
    rotation in the world (3, 3, row by row) and its half sizes (3,) [m]]."""
    out = [-np.inf if floor is None else float(floor)]
    for centre, R, half in boxes:
        out += [*np.asarray(centre, float), *np.asarray(R, float).ravel(), *np.asarray(half, float)]
    return np.array(out)


@njit(cache=True, nogil=True)
def box_sdf(env, o, x, y, z):  # pragma: no cover (compiled)
    """The signed distance [m] of the world point (x, y, z) to the box at env[o:o + 15]
    (< 0 inside), and its point in the box frame."""
    dx, dy, dz = x - env[o], y - env[o + 1], z - env[o + 2]
    u = env[o + 3] * dx + env[o + 6] * dy + env[o + 9] * dz  # R^T (p - c)
    v = env[o + 4] * dx + env[o + 7] * dy + env[o + 10] * dz
    w = env[o + 5] * dx + env[o + 8] * dy + env[o + 11] * dz
    ex, ey, ez = abs(u) - env[o + 12], abs(v) - env[o + 13], abs(w) - env[o + 14]
    ox, oy, oz = max(ex, 0.0), max(ey, 0.0), max(ez, 0.0)
    return np.sqrt(ox * ox + oy * oy + oz * oz) + min(max(ex, max(ey, ez)), 0.0), u, v, w


@njit(cache=True, nogil=True)
def box_distance(env, o, ax, ay, az, bx, by, bz):  # pragma: no cover (compiled)
    """(d [m], s): the least signed distance of the segment a + s (b - a), s in [0, 1], to the
    box at env[o:o + 15], and where. A convex set's signed distance is convex, and so along a
    segment: golden-section search (BOX_STEPS) finds its minimum."""
    lo, hi = 0.0, 1.0
    g = 0.6180339887498949
    s1, s2 = hi - g * (hi - lo), lo + g * (hi - lo)
    dx, dy, dz = bx - ax, by - ay, bz - az
    f1 = box_sdf(env, o, ax + s1 * dx, ay + s1 * dy, az + s1 * dz)[0]
    f2 = box_sdf(env, o, ax + s2 * dx, ay + s2 * dy, az + s2 * dz)[0]
    for _ in range(BOX_STEPS):
        if f1 <= f2:
            hi, s2, f2 = s2, s1, f1
            s1 = hi - g * (hi - lo)
            f1 = box_sdf(env, o, ax + s1 * dx, ay + s1 * dy, az + s1 * dz)[0]
        else:
            lo, s1, f1 = s1, s2, f2
            s2 = lo + g * (hi - lo)
            f2 = box_sdf(env, o, ax + s2 * dx, ay + s2 * dy, az + s2 * dz)[0]
    best, at = (f1, s1) if f1 <= f2 else (f2, s2)
    for s in (0.0, 1.0):  # the ends (a minimum there is only approached by the search)
        f = box_sdf(env, o, ax + s * dx, ay + s * dy, az + s * dz)[0]
        if f < best:
            best, at = f, s
    return best, at


@njit(cache=True, nogil=True)
def _pair_distance(X, k, caps, radii, c1, c2, env):  # pragma: no cover (compiled)
    """The distance [m] of capsule c1 at sample k to capsule c2 (c2 = -1: the plane
    z = env[0]; c2 <= -2: box -2 - c2 of env)."""
    a, b = caps[c1, 0], caps[c1, 1]
    if c2 == -1:
        return min(X[k, a, 2], X[k, b, 2]) - env[0] - radii[c1]
    if c2 < -1:
        d, _ = box_distance(env, 1 + 15 * (-2 - c2), X[k, a, 0], X[k, a, 1], X[k, a, 2],
                            X[k, b, 0], X[k, b, 1], X[k, b, 2])  # fmt: skip
        return d - radii[c1]
    return _segments(X, k, a, b, caps[c2, 0], caps[c2, 1]) - radii[c1] - radii[c2]


@njit(cache=True, nogil=True)
def pair_distances(X, caps, radii, pairs, env, out):  # pragma: no cover (compiled)
    """out (T, K) <- the distance [m] of each pair (as ``pair_sweep``'s) at every sample of X."""
    for k in range(X.shape[0]):
        for i in range(pairs.shape[0]):
            out[k, i] = _pair_distance(X, k, caps, radii, pairs[i, 0], pairs[i, 1], env)


@njit(cache=True, nogil=True)
def bounded_sweep(X, caps, radii, pairs, group, env, ks, delta, dmin, kmin, kfirst, least):
    """What ``pair_sweep`` finds at every sample, computing only what can matter: the
    samples ks (S,) (0 first, T - 1 last) first, then, interval by interval, every sample
    between ks[s] and ks[s + 1] of each pair whose lower bound there,
    max(d(ks[s]), d(ks[s + 1])) - delta[s, c1] - delta[s, c2], is below max(U, 0), U the
    least distance at ks of its group (group (K,) ints: a pair kind). delta (S - 1, m) [m]:
    the most a point of capsule c moves within interval s (``clearance``). A pair left out
    there cannot come nearer than its bound, so that every group's least distance (dmin,
    kmin of its closest pair), every pair's first sample with d < 0 (kfirst) and, for a pair
    that reaches d < 0, its least d are those of the sweep of every sample; the dmin of
    other pairs are upper bounds. least (S, G) <- per group its least d at each ks (a plot's
    signal)."""
    K = pairs.shape[0]
    S = ks.shape[0]
    D = np.empty((S, K))
    G = 0
    for i in range(K):  # not group.max(): numba's max compiles for a second
        G = max(G, group[i] + 1)
    upper_g = np.full(G, np.inf)
    least[:, :] = np.inf
    for s in range(S):
        for i in range(K):
            d = _pair_distance(X, ks[s], caps, radii, pairs[i, 0], pairs[i, 1], env)
            D[s, i] = d
            least[s, group[i]] = min(least[s, group[i]], d)
            upper_g[group[i]] = min(upper_g[group[i]], d)
    upper = np.empty(K)
    for i in range(K):
        upper[i] = upper_g[group[i]]
    for i in range(K):
        dmin[i] = np.inf
        kmin[i] = -1
        kfirst[i] = -1
    for s in range(S):
        for i in range(K):
            c1, c2 = pairs[i, 0], pairs[i, 1]
            d = D[s, i]
            if d < dmin[i]:
                dmin[i] = d
                kmin[i] = ks[s]
            if d < 0.0 and kfirst[i] < 0:
                kfirst[i] = ks[s]
            if s == S - 1:
                continue
            slack = delta[s, c1] + (delta[s, c2] if c2 >= 0 else 0.0)
            if max(d, D[s + 1, i]) - slack >= max(upper[i], 0.0):
                continue
            for k in range(ks[s] + 1, ks[s + 1]):
                d = _pair_distance(X, k, caps, radii, c1, c2, env)
                if d < dmin[i]:
                    dmin[i] = d
                    kmin[i] = k
                if d < 0.0 and kfirst[i] < 0:
                    kfirst[i] = k


#: ``_chain_points`` from the native library where it is built (``gpdmp_cli.native``).
_CHAIN_POINTS = prefer(_chain_points)
