"""Inverse kinematics along a Cartesian tool-point trajectory: damped least squares (DLS).

Per iteration, with J the tool-frame Jacobian in LOCAL_WORLD_ALIGNED (rows: d p_world/dq, then
the world angular velocity) and the error e = [p* - p; l log3(R* R^T)] (orientation rows only
when an orientation is tracked: R* is the tool orientation at q_init ("hold") or the sample's
own target rotation ("taught")):

    dq = J_l^T (J_l J_l^T + lambda I)^-1 e,   lambda = damping + ||e||^2 / 2,   q <- clip(q + dq)

J_l is J with its three angular rows times l [m/rad], the rotation weight: a radian of tool
rotation counts as l metres of tool motion. For a taught orientation l = tol / angle_tol (both
errors measured in their own tolerances, 0.1 m/rad with the defaults 1e-5 m and 1e-4 rad), so
neither the position nor the rotation is met at the other's expense; "hold" keeps l = 1 m/rad.

lambda is the Levenberg-Marquardt damping of [Sugihara2011] (T. Sugihara, "Solvability-unconcerned
inverse kinematics by the Levenberg-Marquardt method", IEEE T-RO 27(5), 2011): ~damping on a
tracked trajectory (Gauss-Newton, quadratic convergence), strong far from the target, so an
unreachable target makes the arm stretch towards it instead of oscillating. Joints are clamped
at their position limits after every step. Sample k starts from sample k-1 or, when the two
previous samples converged, from the first-order prediction 2 q_{k-1} - q_{k-2}; the iteration
stops as soon as the error meets tol (checked before the first step, so a good prediction costs
no step at all). The linear algebra of a step is one compiled (numba) call; for the serial
revolute arms gpdmp loads (``robot.chain``) the whole trajectory is one compiled loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from gpdmp_cli.errors import ConfigError, IKError
from gpdmp_cli.native import prefer
from gpdmp_cli.native.jit import njit
from gpdmp_cli.robot.avoid import (
    ACCEL_FRACTION,
    INFLUENCE,
    NULL_DAMPING,
    SPEED_FRACTION,
    Avoidance,
    avoid_gradient,
    limit_step,
    null_step,
    rate_limit,
)
from gpdmp_cli.robot.chain import chain_fk_points, chain_of
from gpdmp_cli.robot.collision import flange_of
from gpdmp_cli.robot.linalg import cholesky_solve
from gpdmp_cli.robot.models import RobotModel

_LWA = pin.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True, eq=False)
class IKResult:
    """IK solution of a trajectory of T samples.

    q (T, nq) [rad]; residual (T,) [m]: tool position error at q; orientation_error (T,) [rad]:
    angle from the held or taught orientation (NaN when free); converged (T,): residual <= tol (and
    angle <= angle_tol when held); at_limit (T,): a joint sits at a position limit;
    velocity_exceeded (T,): some |q_k - q_{k-1}| / dt above the velocity limit (sample 0 is
    compared with q_init); iterations (T,): DLS steps taken; avoided (T,): the null-space
    avoidance moved the arm at that sample (``robot.avoid``; None: no avoidance asked for);
    tool (T, 3, 4): the tool pose [R | p] (world, [m]) at q, from the iteration's last forward
    kinematics (the same arithmetic as ``robot.models.tool_positions`` and ``tool_rotations``
    of q: no second sweep); points (T, nq + 2, 3) [m]: from the same forward kinematics, the
    joint origins, the flange and the tool point (``robot.collision.arm_points`` of q, bit for
    bit: the collision check's capsules; None for a robot that is not a ``robot.chain``).
    """

    q: np.ndarray
    residual: np.ndarray
    orientation_error: np.ndarray
    converged: np.ndarray
    at_limit: np.ndarray
    velocity_exceeded: np.ndarray
    iterations: np.ndarray
    avoided: np.ndarray | None = None
    tool: np.ndarray | None = None
    points: np.ndarray | None = None


@njit(cache=True, nogil=True)
def dls_scratch():  # pragma: no cover (compiled)
    """The scratch S of the DLS iteration, made once per trajectory (or per online arm):
    T, M (4, 4) for the chain FK (``robot.chain.chain_fk_points``), e (6,), r (3, 3), A (6, 6)
    for a step (``_dls_step``)."""
    return np.empty((4, 4)), np.empty((4, 4)), np.empty(6), np.empty((3, 3)), np.empty((6, 6))


@njit(cache=True, _nrt=False)
def _dls_step(J, H, P, kp, R_des, kr, q, lims, par, out, do_step, force, e, r,
              A):  # fmt: skip  # pragma: no cover (compiled)
    """Error at q (from J (6, nq) and tool pose H (4, 4)) against the target P[kp] and the
    rotation R_des[kr] (P (T, 3), R_des (T or 1, 3, 3): the tables and the indices, not views,
    which cost numba two atomic reference-count calls each; ``robot.chain.joint_transform``);
    out = [|e_p|, angle]. True if it meets tol (and not force); else, if do_step, one clamped
    DLS step on q in place (then False). par: tol, angle_tol, damping, hold (0/1: track the
    rotation), rotation weight [m/rad]; lims (2, nq); e (6,), r (3, 3), A (6, 6):
    ``dls_scratch``'s (nothing allocated; e[:nr], A[:nr, :nr] used). J's angular rows are
    scaled in place."""
    hold = par[3] > 0.5
    wr = par[4]
    nr = 6 if hold else 3
    nv = q.shape[0]
    for i in range(3):
        e[i] = P[kp, i] - H[i, 3]
    n2 = e[0] * e[0] + e[1] * e[1] + e[2] * e[2]
    out[0] = np.sqrt(n2)
    out[1] = np.nan
    if hold:  # log3(R_des R^T), R = H[:3, :3]; angle by atan2 (exact near 0, unlike arccos)
        for i in range(3):
            for j in range(3):
                r[i, j] = (R_des[kr, i, 0] * H[j, 0] + R_des[kr, i, 1] * H[j, 1]
                           + R_des[kr, i, 2] * H[j, 2])  # fmt: skip
        e[3] = 0.5 * (r[2, 1] - r[1, 2])  # = sin(angle) * axis
        e[4] = 0.5 * (r[0, 2] - r[2, 0])
        e[5] = 0.5 * (r[1, 0] - r[0, 1])
        s = np.sqrt(e[3] * e[3] + e[4] * e[4] + e[5] * e[5])
        th = np.arctan2(s, 0.5 * (r[0, 0] + r[1, 1] + r[2, 2] - 1.0))
        f = 1.0 if s < 1e-12 else th / s  # near angle = pi the axis is lost: any axis does
        for i in range(3, 6):
            e[i] *= f * wr
            for k in range(nv):
                J[i, k] *= wr
        out[1] = th
        n2 += wr * wr * th * th
    converged = out[0] <= par[0] and (not hold or out[1] <= par[1])
    if converged and not force:
        return True
    if not do_step:
        return converged
    # A: J J^T + lambda I, then its Cholesky factor in the lower triangle
    for i in range(nr):
        for j in range(i + 1):
            s = 0.0
            for k in range(nv):
                s += J[i, k] * J[j, k]
            A[i, j] = s
        A[i, i] += par[2] + 0.5 * n2
    cholesky_solve(A, e, nr)  # e <- (J J^T + lambda I)^-1 e
    for k in range(nv):
        v = q[k]
        for i in range(nr):
            v += J[i, k] * e[i]
        q[k] = min(lims[1, k], max(lims[0, k], v))
    return False


@njit(cache=True, nogil=True, _nrt=False)
def _record(k, q, out, H, O, Q, res, Ht, Pts, base):  # pragma: no cover (compiled)
    """Sample k's result: Q[k] <- q, res[:, k] <- out, Ht[k] <- H[:3] when Ht has rows, and
    Pts[k, base:] <- the rows of O (joint origins and flange), then the tool point, when Pts
    has rows (H and O are the FK of q: the iteration ends on one). Element by element: a row
    assignment (Q[k] = q) makes numba compile its shape-mismatch message, 3 s of string
    code."""
    for i in range(q.shape[0]):
        Q[k, i] = q[i]
    res[0, k] = out[0]
    res[1, k] = out[1]
    if Ht.shape[0] > 0:
        for r in range(3):
            for c in range(4):
                Ht[k, r, c] = H[r, c]
    if Pts.shape[0] > 0:
        m = O.shape[0]
        for j in range(m):
            for r in range(3):
                Pts[k, base + j, r] = O[j, r]
        for r in range(3):
            Pts[k, base + m, r] = H[r, 3]


@njit(cache=True)
def _predict(q, q1, q2, lims):  # pragma: no cover (compiled)
    """q <- clip(2 q1 - q2), in place."""
    for k in range(q.shape[0]):
        q[k] = min(lims[1, k], max(lims[0, k], 2.0 * q1[k] - q2[k]))


@njit(cache=True, _nrt=False)
def _predict_at(q, Q, k, lims):  # pragma: no cover (compiled)
    """``_predict`` from Q[k - 1] and Q[k - 2] (Q (T, nq)), without their views."""
    for i in range(q.shape[0]):
        q[i] = min(lims[1, i], max(lims[0, i], 2.0 * Q[k - 1, i] - Q[k - 2, i]))


@njit(cache=True, nogil=True, inline="always")
def _iterate(placements, axes, tool, P, k, q, R_des, par, lims, n, min_iter, H, J, out, conv,
             its, ready, T, M, e, r, A, flange, O):  # fmt: skip  # pragma: no cover (compiled)
    """The DLS iteration of sample k (at most n steps, at least min(min_iter, n)) from q, in
    place; conv[k], its[k] <- converged, steps taken. ready: H, J (and O) are already those
    of q; T .. A: ``dls_scratch``'s arrays; O (n + 1, 3) <- the joint origins and the point
    of ``flange`` at each FK (``robot.chain.chain_fk_points``; O with 0 rows: not asked
    for)."""
    it = 0
    kr = k if R_des.shape[0] > 1 else 0
    while it <= n:
        if it > 0 or not ready:
            chain_fk_points(placements, axes, tool, flange, q, H, J, O, T, M)
        if _dls_step(J, H, P, k, R_des, kr, q, lims, par, out, it < n, it < min(min_iter, n),
                     e, r, A):  # fmt: skip
            conv[k] = True
            break
        it += 1
    its[k] = min(it, n)


@njit(cache=True, nogil=True)
def _track_chain(placements, axes, tool, P, q, R_des, par, lims, n_first, max_iter, min_iter,
                 predictor, Q, res, conv, its, Ht, flange, Pts,
                 base):  # fmt: skip  # pragma: no cover (compiled)
    """``_track``'s loop on a ``robot.chain`` (its FK and Jacobian compiled too): fills Q,
    res, conv, its, Ht, Pts; q (nq,) is the start and is overwritten. R_des (T or 1, 3, 3):
    the target rotation of each sample (one for all when it has one)."""
    nq = q.shape[0]
    O = np.empty((nq + 1 if Pts.shape[0] > 0 else 0, 3))
    track_on(placements, axes, tool, P, q, R_des, par, lims, n_first, max_iter, min_iter,
             predictor, Q, res, conv, its, Ht, np.empty((4, 4)), np.empty((6, nq)),
             np.empty(2), dls_scratch(), flange, O, Pts, base)  # fmt: skip


@njit(cache=True, nogil=True, _nrt=False)
def track_on(placements, axes, tool, P, q, R_des, par, lims, n_first, max_iter, min_iter,
             predictor, Q, res, conv, its, Ht, H, J, out, S, flange, O, Pts,
             base):  # fmt: skip  # pragma: no cover (compiled)
    """``_track_chain`` on the caller's scratch (nothing allocated): H (4, 4), J (6, nq), out
    (2,), S ``dls_scratch``, O (nq + 1, 3) or (0, 3) (the online IK keeps them in its
    state). Ht (T, 3, 4) <- the tool pose at each sample's q (the last FK of its iteration),
    or (0, 3, 4): not asked for; Pts[:, base:base + nq + 2] (Pts (T, P, 3)) <- the joint
    origins, the point of ``flange`` (4, 4, in joint nq's frame) and the tool point there (O
    then has nq + 1 rows; a collision scene's points: ``robot.clearance``), or Pts with 0
    rows: not asked for."""
    T, M, e, r, A = S
    for k in range(P.shape[0]):
        if predictor and k >= 2 and conv[k - 1] and conv[k - 2]:
            _predict_at(q, Q, k, lims)
        n = n_first if k == 0 else max_iter
        _iterate(placements, axes, tool, P, k, q, R_des, par, lims, n, min_iter, H, J, out, conv,
                 its, False, T, M, e, r, A, flange, O)  # fmt: skip
        _record(k, q, out, H, O, Q, res, Ht, Pts, base)


@njit(cache=True, nogil=True)
def _track_avoiding(placements, axes, tool, P, q, R_des, par, lims, n_first, max_iter, min_iter,
                    predictor, Q, res, conv, its, Ht, flange, pairs, other, caps, other_r, link_r,
                    env, av_par, av_acc, av_band, avoided, Pts,
                    base):  # fmt: skip  # pragma: no cover (compiled)
    """``_track_chain`` with the null-space avoidance of ``robot.avoid`` before each
    sample's iteration: pairs .. link_r, env an ``Avoidance``, av_par = (influence distance,
    margin, most null-space motion per joint and step [rad]), av_acc (nq,) [rad]: the most the
    null-space step may change per step and joint, av_band (nq,) [rad]: how far from a joint
    limit its target starts to shrink; avoided (T,) <- the samples where it moved the arm;
    Ht, Pts, base as ``track_on``'s.
    The null-space motion replaces the previous step's in the predictor's extrapolation, so
    that the swivel runs at its own speed, not at the sum of all earlier ones."""
    nq = q.shape[0]
    H = np.empty((4, 4))
    J = np.empty((6, nq))
    out = np.empty(2)
    O = np.empty((nq + 1, 3))
    g = np.empty(nq)
    step = np.zeros(nq)
    target = np.zeros(nq)
    S_own = np.empty((nq, 4))
    S_other = np.empty((caps.shape[0], 4))
    T, M, e, r, A = dls_scratch()
    nr = 6 if par[3] > 0.5 else 3
    for k in range(P.shape[0]):
        if predictor and k >= 2 and conv[k - 1] and conv[k - 2]:
            _predict_at(q, Q, k, lims)
            for i in range(nq):  # the previous null-space step is not extrapolated
                q[i] = min(lims[1, i], max(lims[0, i], q[i] - step[i]))
        chain_fk_points(placements, axes, tool, flange, q, H, J, O, T, M)
        w = avoid_gradient(O, J, k, pairs, other, caps, other_r, link_r, env, av_par[0],
                           av_par[1], g, S_own, S_other)  # fmt: skip
        target[:] = 0.0
        if w > 0.0:
            null_step(J, g, nr, par[4], NULL_DAMPING, av_par[2] * min(1.0, w), target)
            limit_step(target, q, lims, av_band)
        moved = rate_limit(step, target, av_acc)
        if moved:
            avoided[k] = True
            for i in range(nq):
                q[i] = min(lims[1, i], max(lims[0, i], q[i] + step[i]))
        n = n_first if k == 0 else max_iter
        _iterate(placements, axes, tool, P, k, q, R_des, par, lims, n, min_iter, H, J, out, conv,
                 its, not moved, T, M, e, r, A, flange, O)  # fmt: skip
        _record(k, q, out, H, O, Q, res, Ht, Pts, base)


def _check_q(robot: RobotModel, q_init: np.ndarray) -> np.ndarray:
    q = np.array(q_init, dtype=float).reshape(-1)
    if q.shape != (robot.nq,) or not np.all(np.isfinite(q)):
        raise IKError(f"q_init must be {robot.nq} finite joint angles [rad], got {q_init!r}")
    bad = np.flatnonzero((q < robot.lower - 1e-9) | (q > robot.upper + 1e-9))
    if bad.size:
        j = int(bad[0])
        raise IKError(
            f"q_init of {robot.name}: joint {robot.joint_names[j]} = {q[j]:.4f} rad is outside "
            f"[{robot.lower[j]:.4f}, {robot.upper[j]:.4f}]; start within the joint limits"
        )
    return np.clip(q, robot.lower, robot.upper)


def _check_targets(p_world: np.ndarray) -> np.ndarray:
    """p_world as a C-contiguous finite (T, 3) float array [m], T >= 1."""
    P = np.ascontiguousarray(p_world, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] < 1 or not np.all(np.isfinite(P)):
        raise IKError(f"p_world must be a finite (T, 3) array in metres, got shape {P.shape}")
    return P


def _check_rotations(R_world: np.ndarray, T: int) -> np.ndarray:
    """R_world as a C-contiguous finite (T, 3, 3) array of rotation matrices."""
    R = np.ascontiguousarray(R_world, dtype=float)
    if R.shape != (T, 3, 3) or not np.all(np.isfinite(R)):
        raise IKError(f"R_world must be a finite ({T}, 3, 3) array of rotations, got {R.shape}")
    err = np.abs(np.einsum("kij,kil->kjl", R, R) - np.eye(3)).max()
    if err > 1e-6:
        raise IKError(f"R_world holds matrices that are not rotations (|R^T R - I| = {err:.3g})")
    return R


def _check_settings(
    dt: float, tol: float, angle_tol: float, damping: float, max_iter: int,
    max_iter_first: int | None, on_unreachable: str,
) -> None:  # fmt: skip
    """The options of ``solve_trajectory``, each with the range it must be in."""
    if not (np.isfinite(dt) and dt > 0):
        raise IKError(f"dt must be a finite sample period > 0 s, got {dt}")
    for key, v in (("tol", tol), ("angle_tol", angle_tol), ("damping", damping)):
        if not (np.isfinite(v) and v > 0):
            raise IKError(f"{key} must be a finite number > 0, got {v}")
    if max_iter < 0 or (max_iter_first is not None and max_iter_first < 0):
        raise IKError(f"max_iter and max_iter_first must be >= 0, got {max_iter}, {max_iter_first}")
    if on_unreachable not in ("report", "raise"):
        raise ConfigError(f"on_unreachable must be 'report' or 'raise', got {on_unreachable!r}")


@dataclass(frozen=True, eq=False)
class _Track:
    """What the per-sample loop found: q (T, nq) [rad]; error (2, T): tool position error [m]
    and angle [rad] (NaN when not held); converged (T,); iterations (T,): DLS steps; tool
    (T, 3, 4): the tool pose at q; points (T, nq + 2, 3) or None (``IKResult``)."""

    q: np.ndarray
    error: np.ndarray
    converged: np.ndarray
    iterations: np.ndarray
    tool: np.ndarray
    avoided: np.ndarray | None = None
    points: np.ndarray | None = None


def _track(
    robot: RobotModel, P: np.ndarray, q_start: np.ndarray, par: np.ndarray, n_first: int,
    max_iter: int, min_iter: int, predictor: bool, R_world: np.ndarray | None = None,
    avoid: Avoidance | None = None, dt: float = 1.0,
    points_into: tuple[np.ndarray, int] | None = None,
) -> _Track:  # fmt: skip
    """The DLS iteration of the module docstring at every sample of P (T, 3) [m], warm-started
    from the previous sample (or the predictor), from q_start (nq,) [rad]. par: the
    ``_dls_step`` parameters (tol, angle_tol, damping, hold, rotation weight); n_first,
    max_iter: DLS steps at sample 0 and at the others; min_iter: steps taken even when the
    start meets tol. R_world (T, 3, 3): target rotations, or None (the tool's at q_start).
    avoid: the null-space avoidance of ``robot.avoid`` (a chain only), dt [s] its time step.
    points_into: (X (T, P, 3), base): the points of ``IKResult.points`` go to X[:, base:base +
    nq + 2] (a collision scene's array, ``robot.clearance.scene_layout``), else to their own."""
    q = q_start.copy()
    m, d, fid, nq, T = robot.model, robot.data, robot.tool_frame, robot.nq, P.shape[0]
    lims = np.ascontiguousarray(np.stack([robot.lower, robot.upper]))
    if R_world is None:
        pin.forwardKinematics(m, d, q)
        R_des = np.ascontiguousarray(pin.updateFramePlacement(m, d, fid).rotation)[None]
    else:
        R_des = np.ascontiguousarray(R_world, dtype=float)
    Q = np.empty((T, nq))
    res = np.empty((2, T))
    conv = np.zeros(T, dtype=bool)
    its = np.zeros(T, dtype=np.int64)
    Ht = np.empty((T, 3, 4))
    chain = chain_of(m, fid)
    if avoid is not None and chain is None:
        raise IKError(f"robot {robot.name!r} is not a serial chain: no collision avoidance")
    if chain is not None:
        flange = flange_of(robot, chain)
        X, base = points_into if points_into is not None else (np.empty((T, nq + 2, 3)), 0)
        points = X[:, base : base + nq + 2]
    if chain is not None and avoid is not None:
        speed = SPEED_FRACTION * float(np.min(robot.velocity_limit))  # [rad/s]
        accel = ACCEL_FRACTION * robot.acceleration_limit  # (nq,) [rad/s^2]
        av_par = np.array([avoid.margin + INFLUENCE, avoid.margin, speed * dt])
        avoided = np.zeros(T, dtype=bool)
        _TRACK_AVOIDING(*chain, P, q, R_des, par, lims, n_first, max_iter, min_iter, predictor,
                        Q, res, conv, its, Ht, flange, avoid.pairs,
                        np.ascontiguousarray(avoid.other, dtype=float), avoid.other_caps,
                        avoid.other_radius, avoid.link_radius, avoid.env, av_par, accel * dt * dt,
                        2.0 * speed * speed / (2.0 * accel), avoided, X, base)  # fmt: skip
        return _Track(Q, res, conv, its, Ht, avoided, points)
    if chain is not None:  # the whole loop compiled (robot.chain); the same iteration
        _TRACK_CHAIN(*chain, P, q, R_des, par, lims, n_first, max_iter, min_iter, predictor,
                     Q, res, conv, its, Ht, flange, X, base)  # fmt: skip
        return _Track(Q, res, conv, its, Ht, points=points)
    out = np.empty(2)
    _T, _M, e, r, A = dls_scratch()
    for k in range(T):
        if predictor and k >= 2 and conv[k - 1] and conv[k - 2]:
            _predict(q, Q[k - 1], Q[k - 2], lims)
        kr = k if R_des.shape[0] > 1 else 0
        n = n_first if k == 0 else max_iter
        for it in range(n + 1):
            J = pin.computeFrameJacobian(m, d, q, fid, _LWA)
            H = pin.updateFramePlacement(m, d, fid).homogeneous  # (the fastest way to oMf)
            if _dls_step(J, H, P, k, R_des, kr, q, lims, par, out, it < n,
                         it < min(min_iter, n), e, r, A):  # fmt: skip
                conv[k] = True
                break
        Q[k] = q
        res[:, k] = out
        its[k] = it
        Ht[k] = H[:3]  # the FK of q: the iteration ends on one
    return _Track(Q, res, conv, its, Ht)


def solve_trajectory(
    robot: RobotModel,
    p_world: np.ndarray,
    q_init: np.ndarray,
    *,
    dt: float,
    hold_orientation: bool = True,
    tol: float = 1e-5,
    angle_tol: float = 1e-4,
    max_iter: int = 50,
    damping: float = 1e-6,
    max_iter_first: int | None = None,
    predictor: bool = True,
    min_iter: int = 1,
    on_unreachable: str = "report",
    agent: str | None = None,
    R_world: np.ndarray | None = None,
    rotation_weight: float | None = None,
    avoid: Avoidance | None = None,
    points_into: tuple[np.ndarray, int] | None = None,
) -> IKResult:
    """Joint trajectory whose tool point follows p_world (T, 3) [m, world], from q_init (nq,).

    dt [s]: sample period (for the velocity flags). hold_orientation: also keep the tool
    orientation of FK(q_init). R_world (T, 3, 3): instead, track these tool rotations (world
    frame; the taught orientation), sample by sample. rotation_weight [m/rad]: the weight l of
    the module docstring (default tol / angle_tol with R_world, 1 when held).
    tol [m], angle_tol [rad]: convergence. max_iter: DLS steps per
    sample; max_iter_first (default 4 max_iter) for sample 0, which may start far from q_init.
    damping [m²]: lambda floor. predictor: warm-start from 2 q_{k-1} - q_{k-2}. min_iter: DLS
    steps taken at every sample even when the warm start already meets tol (1, the default,
    keeps q smooth at the control rate: without it q moves in tol-sized jumps whenever the
    error creeps past tol, which finite differences turn into acceleration spikes).
    on_unreachable: "report" (flag it in the result) or "raise" (IKError with
    unreachable_report, once the whole trajectory is solved; agent names the arm in that
    message, default robot.name). avoid: keep away from these capsules through the null space
    (``robot.avoid``; ``avoid.other`` has T samples or one). points_into: (X (T, P, 3)
    C-contiguous, base): write ``IKResult.points`` into X[:, base:base + nq + 2] (it is then
    that view), for the collision check of the replay's arms (``robot.clearance``).
    """
    P = _check_targets(p_world)
    _check_settings(dt, tol, angle_tol, damping, max_iter, max_iter_first, on_unreachable)
    q_start = _check_q(robot, q_init)
    R_des = None if R_world is None else _check_rotations(R_world, P.shape[0])
    if rotation_weight is None:
        rotation_weight = 1.0 if R_des is None else tol / angle_tol
    if not (np.isfinite(rotation_weight) and rotation_weight > 0):
        raise IKError(f"rotation_weight must be a finite number > 0 m/rad, got {rotation_weight}")
    hold = hold_orientation or R_des is not None
    par = np.array([tol, angle_tol, damping, 1.0 if hold else 0.0, float(rotation_weight)])
    n_first = 4 * max_iter if max_iter_first is None else max_iter_first
    if avoid is not None and avoid.other.shape[0] not in (1, P.shape[0]):
        raise IKError(f"avoid.other must have 1 or {P.shape[0]} samples, got {avoid.other.shape}")
    if points_into is not None:
        X, base = points_into
        T, n = P.shape[0], robot.nq + 2
        fits = X.ndim == 3 and X.shape[0] == T and X.shape[2] == 3 and 0 <= base <= X.shape[1] - n
        if X.dtype != np.float64 or not X.flags.c_contiguous or not fits:
            raise IKError(
                f"points_into must be a C-contiguous ({T}, P, 3) float array with {n} points "
                f"from point {base}, got {X.dtype} {X.shape}"
            )
    track = _track(robot, P, q_start, par, n_first, max_iter, min_iter, predictor, R_des,
                   avoid, dt, points_into)  # fmt: skip
    Q = track.q
    dQ = np.abs(np.diff(Q, axis=0, prepend=q_start[None, :])) / dt
    result = IKResult(
        q=Q,
        residual=track.error[0],
        orientation_error=track.error[1],
        converged=track.converged,
        at_limit=np.any((Q <= robot.lower) | (Q >= robot.upper), axis=1),
        velocity_exceeded=np.any(dQ > robot.velocity_limit, axis=1),
        iterations=track.iterations,
        avoided=track.avoided,
        tool=track.tool,
        points=track.points,
    )
    if on_unreachable == "raise":
        msg = unreachable_report(result, np.arange(P.shape[0]) * dt, agent or robot.name, tol)
        if msg is not None:
            raise IKError(msg)
    return result


def solve_point(
    robot: RobotModel,
    p_world: np.ndarray,
    q_init: np.ndarray,
    *,
    hold_orientation: bool = True,
    tol: float = 1e-5,
    max_iter: int = 200,
    damping: float = 1e-6,
    R_world: np.ndarray | None = None,
) -> tuple[np.ndarray, float, bool]:
    """One target p_world (3,) [m] from q_init (nq,) [rad] -> (q (nq,), residual [m], converged).
    R_world (3, 3): also reach this tool rotation (else hold_orientation keeps q_init's)."""
    p = np.asarray(p_world, dtype=float).reshape(1, -1)
    R = None if R_world is None else np.asarray(R_world, dtype=float).reshape(1, 3, 3)
    r = solve_trajectory(
        robot,
        p,
        q_init,
        dt=1.0,
        hold_orientation=hold_orientation,
        tol=tol,
        max_iter=max_iter,
        max_iter_first=max_iter,
        damping=damping,
        min_iter=0,
        R_world=R,
    )
    return r.q[0], float(r.residual[0]), bool(r.converged[0])


def unreachable_report(
    result: IKResult, t: np.ndarray, agent_name: str, tol: float, angle_tol: float = 1e-4
) -> str | None:
    """One line on where the arm misses its targets by more than tol [m], or None if it never
    does (or, failing that, where it cannot hold its orientation). t (T,) [s]: sample times.
    Where the orientation is tracked and missed there by more than angle_tol [rad] too, the
    line also gives that miss in degrees: an orientation the arm cannot reach pulls the tool
    point off as well (both are weighed in one least-squares step), and the angle says why."""
    miss = result.residual > tol
    if miss.any():
        first, worst = int(np.argmax(miss)), int(np.argmax(result.residual))
        return (
            f"agent {agent_name!r} cannot reach its target from t = {t[first]:.3f} s: "
            f"worst miss {result.residual[worst]:.3g} m at t = {t[worst]:.3f} s "
            f"({int(miss.sum())} of {miss.size} samples off by more than {tol:g} m)"
            + _orientation_miss(result, miss, t, angle_tol)
        )
    if not result.converged.all():
        bad = ~result.converged
        first = int(np.argmax(bad))
        ang = np.where(bad, np.nan_to_num(result.orientation_error), 0.0)
        worst = int(np.argmax(ang))
        return (
            f"agent {agent_name!r} cannot reach its tool orientation from t = {t[first]:.3f} s: "
            f"worst miss {np.degrees(ang[worst]):.3g} deg at t = {t[worst]:.3f} s "
            f"({int(bad.sum())} of {bad.size} samples)"
        )
    return None


def _orientation_miss(result: IKResult, miss: np.ndarray, t: np.ndarray, angle_tol: float) -> str:
    """'; its tool orientation misses by up to X deg at t = T s' over the samples ``miss``
    (T,) bool, or '' where the orientation is free (NaN) or met there within angle_tol [rad]."""
    ang = np.where(miss, np.nan_to_num(result.orientation_error), 0.0)
    worst = int(np.argmax(ang))
    if ang[worst] <= angle_tol:
        return ""
    return (
        f"; its tool orientation misses by up to {np.degrees(ang[worst]):.3g} deg "
        f"at t = {t[worst]:.3f} s"
    )


# The loops that ``solve_trajectory`` calls, from the native library where it is built
# (``gpdmp_cli.native``).
_TRACK_CHAIN = prefer(_track_chain)
_TRACK_AVOIDING = prefer(_track_avoiding)
