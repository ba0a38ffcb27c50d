"""Collision avoidance in the IK: a repulsive joint motion in the null space of the tool task.

A 7-joint arm tracking a 6-D tool pose keeps one degree of freedom (the elbow's swivel about
the shoulder-wrist line); tracking positions only, four. Per control step, before the DLS
iterations of ``robot.ik``, each pair p of a link with something it must not touch (another
arm's link, the carried object, an obstacle, the floor, its own links more than one joint
apart; ``robot.clearance``) at distance d_p below the influence distance d_i pushes the arm
away along the gradient of its distance, weighted by how deep it is in the band:

    g = sum_p w_p grad_q d_p,    w_p = (d_i - d_p) / (d_i - d_s),   d_i = d_s + INFLUENCE

(d_s: ``[ik] min_distance``; grad_q d_p = J_c1^T n - J_c2^T n, c1, c2 the closest points, n
the unit normal from c2 to c1, J_c the position Jacobian of a point fixed to its link: column
i = w_i x (c - o_i); c2's term only for the arm's own links). The motion is g projected into
the null space of the task Jacobian, N g = g - J^T (J J^T + lambda I)^-1 J g (the damped
pseudo-inverse of ``robot.ik``'s step), scaled to at most

    min(1, max_p w_p) x SPEED_FRACTION x (the slowest joint's velocity limit) x dt

per joint and step: zero where every pair is at d_i or farther, full speed at d_s and below.
That target is shrunk near a joint limit (``limit_step``: it slows to a stop there instead of
being clipped), and the motion follows it with its joint velocity changing by at most
ACCEL_FRACTION of each joint's acceleration limit (``rate_limit``): no step in the commanded
joint velocity when a pair enters or leaves the band. A step that the damped projector lets
through but that moves the tool (NULL_LEAK: g has no share in the null space, e.g. a stretched
wrist, joints 5 and 7 in line, has no swivel) is refused. The DLS iterations that follow bring
the tool back within the IK tolerance (the null-space motion moves it only to second order).
This is the redundancy resolution of [Maciejewski1985] (A. A. Maciejewski, C. A. Klein,
"Obstacle avoidance for kinematically redundant manipulators in dynamically varying
environments", IJRR 4(3), 1985) with the distance gradient of
[Khatib1986] (O. Khatib, "Real-time obstacle avoidance for manipulators and mobile robots",
IJRR 5(1), 1986) and the influence band of [Faverjon1987] (B. Faverjon, P. Tournassoud, "A
local based approach for path planning of manipulators with a high number of degrees of
freedom", ICRA 1987). The tool itself never yields: a pair that the null space cannot clear
(a tool target inside an obstacle, arms whose tools meet) stays, and the replay's collision
check reports it.

The other arms and the object are given as capsules along the replay, the floor and boxes
in ``env`` (``robot.collision.environment``): the other arms' links from their current joint
trajectories, as ``robot.arms.avoid_collisions`` solves the arms one after the other, each
against the others' latest trajectories.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from gpdmp_cli.native.jit import njit
from gpdmp_cli.robot.collision import box_distance, box_sdf, closest_parameters
from gpdmp_cli.robot.linalg import cholesky_solve

#: [m] The influence band above [ik] min_distance in which a pair starts to push (module
#: docstring): 5 cm, so that the swivel reaches full speed by the time a pair reaches the margin.
INFLUENCE = 0.05
#: The null-space motion's most per joint and second, as a fraction of the slowest joint's
#: velocity limit (module docstring).
SPEED_FRACTION = 0.25
#: The most the null-space motion's joint velocity changes per second, as a fraction of each
#: joint's acceleration limit (module docstring): the rest is left to the taught motion.
ACCEL_FRACTION = 0.5
#: N g below this fraction of g (largest entries) is rounding, not a direction (``null_step``).
NULL_RTOL = 1e-6
#: ... and a step that moves the tool by more than this fraction of |J| |dq| is not in the
#: null space (g's share along J's smallest singular directions that the damping lets through,
#: when g has none along the null space: a stretched wrist).
NULL_LEAK = 1e-3
#: [m^2] The damping of the null-space projector: small, so that it lets through ~1e-10 / s^2
#: of g's share along a singular value s of J.
NULL_DAMPING = 1e-12
#: Pair kinds in ``Avoidance.pairs``: another capsule (given along the replay), one of the
#: arm's own links, the floor plane, a box obstacle.
OTHER, OWN, FLOOR, BOX = 0, 1, 2, 3


class Avoidance(NamedTuple):
    """What one arm must keep away from, for ``robot.ik.solve_trajectory``. pairs (K, 3) int:
    (own link j, kind OTHER | OWN | FLOOR | BOX, index: a capsule of ``other_caps``, an own
    link, unused, a box of env); other (T or 1, P, 3) [m]: points at every sample (or fixed);
    other_caps (M, 2) int: each capsule's two points in ``other``; other_radius (M,) [m];
    link_radius (n,) [m]: the arm's own capsules (``robot.collision``); flange (4, 4): the
    flange in joint n's frame; env: the floor and the boxes (``robot.collision.environment``);
    margin [m]: d_s, [ik] min_distance."""

    pairs: np.ndarray
    other: np.ndarray
    other_caps: np.ndarray
    other_radius: np.ndarray
    link_radius: np.ndarray
    flange: np.ndarray
    env: np.ndarray
    margin: float


@njit(cache=True, nogil=True, inline="always")
def _add_gradient(O, J, upto, cx, cy, cz, nx, ny, nz, wgt, g):  # pragma: no cover (compiled)
    """g[i] += wgt n . (w_i x (c - o_i)) for the joints i < upto that move point c (w_i: the
    angular rows of the Jacobian J)."""
    for i in range(upto):
        rx, ry, rz = cx - O[i, 0], cy - O[i, 1], cz - O[i, 2]
        g[i] += wgt * (J[3, i] * (ry * nz - rz * ny) + J[4, i] * (rz * nx - rx * nz)
                       + J[5, i] * (rx * ny - ry * nx))  # fmt: skip


@njit(cache=True, nogil=True, inline="always")
def _sphere(a, b, r, S, c):  # pragma: no cover (compiled)
    """S[c] <- the bounding sphere (centre, radius) of the capsule a-b of radius r."""
    dx, dy, dz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    S[c, 0] = a[0] + 0.5 * dx
    S[c, 1] = a[1] + 0.5 * dy
    S[c, 2] = a[2] + 0.5 * dz
    S[c, 3] = 0.5 * np.sqrt(dx * dx + dy * dy + dz * dz) + r


@njit(cache=True, nogil=True, inline="always")
def _spheres(O, r, S):  # pragma: no cover (compiled)
    """S (n, 4) <- the bounding spheres of the links O[j]..O[j + 1] of radii r (n,)."""
    for j in range(r.shape[0]):
        _sphere(O[j], O[j + 1], r[j], S, j)


@njit(cache=True, nogil=True)
def avoid_gradient(
    O, J, k, pairs, other, caps, other_r, link_r, env, d_in, d_s, g, S_own, S_other
):  # pragma: no cover
    """g (n,) <- sum_p w_p grad_q d_p over the pairs within the influence distance d_in at
    sample k (module docstring); returns max_p w_p (0: no pair within d_in). O (n + 1, 3),
    J (6, n): the arm's joint origins and flange, and its tool Jacobian
    (``robot.chain.chain_fk_points``); S_own (n, 4), S_other (M, 4): scratch for each capsule's
    bounding sphere (centre, radius)."""
    g[:] = 0.0
    wmax = 0.0
    kk = k if other.shape[0] > 1 else 0
    _spheres(O, link_r, S_own)  # a pair whose spheres are d_in apart is left out
    for c in range(caps.shape[0]):
        _sphere(other[kk, caps[c, 0]], other[kk, caps[c, 1]], other_r[c], S_other, c)
    for p in range(pairs.shape[0]):
        j, kind, o = pairs[p, 0], pairs[p, 1], pairs[p, 2]
        ax, ay, az = O[j, 0], O[j, 1], O[j, 2]
        d1x, d1y, d1z = O[j + 1, 0] - ax, O[j + 1, 1] - ay, O[j + 1, 2] - az
        if kind == BOX:
            o15 = 1 + 15 * o
            d, s = box_distance(env, o15, ax, ay, az, O[j + 1, 0], O[j + 1, 1], O[j + 1, 2])
            d -= link_r[j]
            if d >= d_in:
                continue
            cx, cy, cz = ax + s * d1x, ay + s * d1y, az + s * d1z
            nx, ny, nz = _box_normal(env, o15, cx, cy, cz)
            wgt = (d_in - d) / (d_in - d_s)
            wmax = max(wmax, wgt)
            _add_gradient(O, J, j + 1, cx, cy, cz, nx, ny, nz, wgt, g)
            continue
        if kind == FLOOR:
            s = 0.0 if az <= O[j + 1, 2] else 1.0
            cx, cy, cz = ax + s * d1x, ay + s * d1y, az + s * d1z
            d = cz - env[0] - link_r[j]
            if d >= d_in:
                continue
            wgt = (d_in - d) / (d_in - d_s)
            wmax = max(wmax, wgt)
            _add_gradient(O, J, j + 1, cx, cy, cz, 0.0, 0.0, 1.0, wgt, g)
            continue
        S2 = S_own if kind == OWN else S_other
        mx, my, mz = S_own[j, 0] - S2[o, 0], S_own[j, 1] - S2[o, 1], S_own[j, 2] - S2[o, 2]
        reach = S_own[j, 3] + S2[o, 3] + d_in
        if mx * mx + my * my + mz * mz >= reach * reach:
            continue
        if kind == OWN:
            ux, uy, uz = O[o, 0], O[o, 1], O[o, 2]
            d2x, d2y, d2z = O[o + 1, 0] - ux, O[o + 1, 1] - uy, O[o + 1, 2] - uz
            r2 = link_r[o]
        else:
            a, b = caps[o, 0], caps[o, 1]
            ux, uy, uz = other[kk, a, 0], other[kk, a, 1], other[kk, a, 2]
            d2x, d2y, d2z = other[kk, b, 0] - ux, other[kk, b, 1] - uy, other[kk, b, 2] - uz
            r2 = other_r[o]
        s, t = closest_parameters(ax, ay, az, d1x, d1y, d1z, ux, uy, uz, d2x, d2y, d2z)
        cx, cy, cz = ax + s * d1x, ay + s * d1y, az + s * d1z
        ex, ey, ez = ux + t * d2x, uy + t * d2y, uz + t * d2z
        nx, ny, nz = cx - ex, cy - ey, cz - ez
        dist = np.sqrt(nx * nx + ny * ny + nz * nz)
        d = dist - link_r[j] - r2
        if d >= d_in or dist < 1e-12:  # (segments that cross have no normal: left to the check)
            continue
        nx, ny, nz = nx / dist, ny / dist, nz / dist
        wgt = (d_in - d) / (d_in - d_s)
        wmax = max(wmax, wgt)
        _add_gradient(O, J, j + 1, cx, cy, cz, nx, ny, nz, wgt, g)
        if kind == OWN:
            _add_gradient(O, J, o + 1, ex, ey, ez, nx, ny, nz, -wgt, g)
    return wmax


@njit(cache=True, nogil=True)
def _box_normal(env, o, x, y, z):  # pragma: no cover (compiled)
    """The gradient of the signed distance to the box at env[o:o + 15] at the world point
    (x, y, z): outside, the unit vector from the box's nearest point; inside, the outward
    normal of the nearest face."""
    _, u, v, w = box_sdf(env, o, x, y, z)
    h0, h1, h2 = env[o + 12], env[o + 13], env[o + 14]
    cu, cv, cw = min(max(u, -h0), h0), min(max(v, -h1), h1), min(max(w, -h2), h2)
    gu, gv, gw = u - cu, v - cv, w - cw
    n = np.sqrt(gu * gu + gv * gv + gw * gw)
    if n > 1e-12:
        gu, gv, gw = gu / n, gv / n, gw / n
    else:  # inside (or on the surface): the face nearest to the point
        eu, ev, ew = abs(u) - h0, abs(v) - h1, abs(w) - h2
        gu, gv, gw = 0.0, 0.0, 0.0
        if eu >= ev and eu >= ew:
            gu = 1.0 if u >= 0 else -1.0
        elif ev >= ew:
            gv = 1.0 if v >= 0 else -1.0
        else:
            gw = 1.0 if w >= 0 else -1.0
    # back to the world: R (gu, gv, gw)
    return (env[o + 3] * gu + env[o + 4] * gv + env[o + 5] * gw,
            env[o + 6] * gu + env[o + 7] * gv + env[o + 8] * gw,
            env[o + 9] * gu + env[o + 10] * gv + env[o + 11] * gw)  # fmt: skip


@njit(cache=True, nogil=True)
def null_step(J, g, nr, wr, damping, size, dq):  # pragma: no cover (compiled)
    """dq (nq,) <- N g scaled to at most ``size`` [rad] per joint (module docstring): N the
    damped null-space projector of the first nr rows of J (6, nq) (its angular rows times wr
    [m/rad]), damping [m^2] its lambda. J is not changed. Returns False (dq = 0) when N g
    vanishes, below NULL_RTOL |g|, or is not in the null space (NULL_LEAK): no motion of the
    joints keeps the tool and moves the arm away (a 7-joint arm whose wrist is stretched has
    no elbow swivel)."""
    nv = J.shape[1]
    Jl = np.empty((nr, nv))
    for i in range(nr):
        f = wr if i >= 3 else 1.0
        for k in range(nv):
            Jl[i, k] = f * J[i, k]
    A = np.empty((nr, nr))
    y = np.empty(nr)
    for i in range(nr):
        s = 0.0
        for k in range(nv):
            s += Jl[i, k] * g[k]
        y[i] = s
        for j in range(i + 1):
            s = 0.0
            for k in range(nv):
                s += Jl[i, k] * Jl[j, k]
            A[i, j] = s
        A[i, i] += damping
    cholesky_solve(A, y, nr)  # y <- (J J^T + lambda I)^-1 J g
    big = 0.0
    top = 0.0
    n2 = 0.0
    for k in range(nv):
        v = g[k]
        for i in range(nr):
            v -= Jl[i, k] * y[i]
        dq[k] = v
        big = max(big, abs(v))
        top = max(top, abs(g[k]))
        n2 += v * v
    moves = 0.0  # |J dq| / (|J|_F |dq|): 0 for a motion in the null space
    norm_j = 0.0
    for i in range(nr):
        s = 0.0
        for k in range(nv):
            s += Jl[i, k] * dq[k]
            norm_j += Jl[i, k] * Jl[i, k]
        moves += s * s
    if big <= NULL_RTOL * top or moves > (NULL_LEAK * NULL_LEAK) * norm_j * n2:
        dq[:] = 0.0
        return False
    for k in range(nv):
        dq[k] *= size / big
    return True


@njit(cache=True, nogil=True)
def limit_step(target, q, lims, band):  # pragma: no cover (compiled)
    """target (nq,) scaled, in place, by min_i clip(room_i / band_i, 0, 1), room_i the
    distance [rad] from q_i to the limit that target_i moves it towards: the null-space
    motion slows down to a stop at a joint limit instead of being clipped there."""
    f = 1.0
    for i in range(q.shape[0]):
        if target[i] > 0.0:
            room = lims[1, i] - q[i]
        elif target[i] < 0.0:
            room = q[i] - lims[0, i]
        else:
            continue
        f = min(f, max(0.0, room / band[i]))
    for i in range(q.shape[0]):
        target[i] *= f


@njit(cache=True, nogil=True)
def rate_limit(step, target, most):  # pragma: no cover (compiled)
    """step (nq,) <- step moved towards target by at most most (nq,) per joint, in place;
    True if the new step is not zero."""
    moved = False
    for i in range(step.shape[0]):
        d = min(most[i], max(-most[i], target[i] - step[i]))
        step[i] += d
        if step[i] != 0.0:
            moved = True
    return moved
