"""The compiled step of the cooperative rollout (``core.team.rollout``): RK4 over (x, z, ln s) of
the whole team in one numba function, so that nothing is called per stage. Its arguments are
grouped in NamedTuples of arrays (built by ``core.team.rollout.pack_team``); every term it evaluates
has a numpy reference in ``core.team.cooperation``, and the tests compare the two.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from gpdmp_cli.core.team.cooperation import (
    CERTAIN_SUM,
    ETA_CODES,
    FORMATION_CODES,
    NORMALIZE_CODES,
    SCHEME_CODES,
)
from gpdmp_cli.native.jit import njit

# The compiled loop compares against these codes; they are the cooperation module's.
_NONE, _CONSTANT, _DYNAMIC, _LEADER = (SCHEME_CODES[s] for s in SCHEME_CODES)
_TEAM = NORMALIZE_CODES["team"]
_ETA_CONSTANT = ETA_CODES["constant"]
_DISPLACEMENT = FORMATION_CODES["displacement"]
_POSE = FORMATION_CODES["pose"]
#: RK4 is stable for a decaying mode of rate r when r dt <= 2.785; the replay refuses steps
#: beyond this (with margin) instead of integrating garbage.
RK4_STEP_LIMIT = 2.5


class AgentTables(NamedTuple):
    """Per-agent arrays of the compiled loop. gains (N, 6): alpha, beta, gamma, tau, table lo,
    table h; n_nodes (N,); nodes (N, G, 4, n): at each table node the forcing term's mean, its
    slope, the predictive std and its slope (``PhaseTable``'s mean, dmean, std, dstd), one
    node's values side by side: a stage reads nodes j and j + 1 of an agent from 2 x 4 n
    adjacent numbers (with it, and the mean and std read in one pass, the native loop takes
    0.71-0.82x of its time with four separate (N, G, n) tables, on Exp 2's 61 826-node table
    at N = 2, 3, 10); tails (N, 4, n): low mean, low std, high mean, high std; noise_std,
    signal_std (N, n); has_var (N,); goal (N, n)."""

    gains: np.ndarray
    n_nodes: np.ndarray
    nodes: np.ndarray
    tails: np.ndarray
    noise_std: np.ndarray
    signal_std: np.ndarray
    has_var: np.ndarray
    goal: np.ndarray
    goal_rot: np.ndarray
    has_rot: np.ndarray


class LinkTables(NamedTuple):
    """Per-link arrays: first, second (L,) agent indices; kind (L,) formation code; distance
    (L,); offset (L, n_pos); weight (L,); neighbours (N, N) bool; a pose link's rel_pos
    r_ab (L, 3), rel_back R_ab^T r_ab (L, 3) and rel_rot R_ab (L, 3, 3); n_pos: the position
    dims of the state (the rest are rotation coordinates); any_pose: a pose link exists."""

    first: np.ndarray
    second: np.ndarray
    kind: np.ndarray
    distance: np.ndarray
    offset: np.ndarray
    weight: np.ndarray
    neighbours: np.ndarray
    rel_pos: np.ndarray
    rel_back: np.ndarray
    rel_rot: np.ndarray
    n_pos: int
    any_pose: bool


class Gains(NamedTuple):
    """Scheme codes and gains (``core.team.cooperation``)."""

    scheme: int
    normalize: int
    eta_scheme: int
    kappa_max: float
    eta: float
    eta_max: float
    handover_rate: float
    certainty_floor: float


class PushTable(NamedTuple):
    """step (P,) control step of each push (sorted); agent (P,); dx (P, n)."""

    step: np.ndarray
    agent: np.ndarray
    dx: np.ndarray


class Outputs(NamedTuple):
    """x, xd, c (T, N, n); lns, sigma, kappa, eta (T, N); leader (T,): filled by the loop."""

    x: np.ndarray
    xd: np.ndarray
    c: np.ndarray
    lns: np.ndarray
    sigma: np.ndarray
    kappa: np.ndarray
    eta: np.ndarray
    leader: np.ndarray


@njit(cache=True)
def _frame(x, p, G, R, Jl, Ji):  # pragma: no cover (compiled)
    """From the rotation coordinates e = x[p:p + 3]: R = exp(e) G, the left Jacobian Jl and
    its inverse Ji (``core.team.cooperation``'s so3_exp, left_jacobian, left_jacobian_inv).
    Each is I + a [e]x + b [e]x^2 with [e]x^2 = e e^T - |e|^2 I; nothing is allocated."""
    e0, e1, e2 = x[p], x[p + 1], x[p + 2]
    t2 = e0 * e0 + e1 * e1 + e2 * e2
    th = np.sqrt(t2)
    if th < 1e-6:
        a, b = 1.0, 0.5  # exp: I + a K + b K^2
        ja, jb = 0.5, 1.0 / 6.0  # Jl: I + ja K + jb K^2
        ia = 1.0 / 12.0  # Ji: I - K / 2 + ia K^2
    else:
        s, c = np.sin(th), np.cos(th)
        a, b = s / th, (1.0 - c) / t2
        ja, jb = b, (th - s) / (t2 * th)
        tc = min(th, np.pi - 1e-6)
        ia = 1.0 / (tc * tc) - (1.0 + np.cos(tc)) / (2.0 * tc * np.sin(tc))
    ev = (e0, e1, e2)
    # K[i, j] for the cross-product matrix of e
    k01, k02, k12 = -e2, e1, -e0
    for i in range(3):
        for j in range(3):
            if i == j:
                k = 0.0
            elif i == 0:
                k = k01 if j == 1 else k02
            elif i == 1:
                k = -k01 if j == 0 else k12
            else:
                k = -k02 if j == 0 else -k12
            k2 = ev[i] * ev[j] - (t2 if i == j else 0.0)
            one = 1.0 if i == j else 0.0
            Jl[i, j] = one + ja * k + jb * k2
            Ji[i, j] = one - 0.5 * k + ia * k2
            R[i, j] = one + a * k + b * k2  # exp(e), times G below
    for i in range(3):
        r0, r1, r2 = R[i, 0], R[i, 1], R[i, 2]
        for j in range(3):
            R[i, j] = r0 * G[0, j] + r1 * G[1, j] + r2 * G[2, j]


@njit(cache=True)
def _turn(Ra, Rab, Rb, A, out):  # pragma: no cover (compiled)
    """out = log(Ra Rab Rb^T) (3,), the rotation vector (``core.team.cooperation.so3_log``);
    A (3, 3) is scratch."""
    for i in range(3):
        for j in range(3):
            A[i, j] = Ra[i, 0] * Rab[0, j] + Ra[i, 1] * Rab[1, j] + Ra[i, 2] * Rab[2, j]

    def m(i, j):  # (Ra Rab Rb^T)[i, j]
        return A[i, 0] * Rb[j, 0] + A[i, 1] * Rb[j, 1] + A[i, 2] * Rb[j, 2]

    v0 = 0.5 * (m(2, 1) - m(1, 2))
    v1 = 0.5 * (m(0, 2) - m(2, 0))
    v2 = 0.5 * (m(1, 0) - m(0, 1))
    s = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    d0, d1, d2 = m(0, 0), m(1, 1), m(2, 2)
    c = 0.5 * (d0 + d1 + d2 - 1.0)
    th = np.arctan2(s, c)
    if s > 1e-6 or c > 0.0:
        f = th / s if s > 1e-12 else 1.0
        out[0], out[1], out[2] = f * v0, f * v1, f * v2
        return
    k = 0  # near pi: the axis from the largest diagonal of (M + I) / 2
    if d1 > d0 and d1 >= d2:
        k = 1
    elif d2 > d0 and d2 > d1:
        k = 2
    bkk = np.sqrt(max(0.5 * (m(k, k) + 1.0), 1e-300))
    u0 = 0.5 * (m(0, k) + (1.0 if k == 0 else 0.0)) / bkk
    u1 = 0.5 * (m(1, k) + (1.0 if k == 1 else 0.0)) / bkk
    u2 = 0.5 * (m(2, k) + (1.0 if k == 2 else 0.0)) / bkk
    if u0 * v0 + u1 * v1 + u2 * v2 < 0.0:
        th = -th
    out[0], out[1], out[2] = th * u0, th * u1, th * u2


@njit(cache=True)
def _certainty(sd, noise, signal):  # pragma: no cover (compiled)
    """One dim's share of sigma_hat: (sd - noise) / (signal - noise) clipped to [0, 1]
    (``core.team.cooperation``)."""
    span = signal - noise
    if span < 1e-300:
        span = 1e-300
    v = (sd - noise) / span
    if v < 0.0:
        return 0.0
    if v > 1.0:
        return 1.0
    return v


class Work(NamedTuple):
    """Scratch arrays of the team's derivatives (``_loop``), allocated once
    per rollout (or per online team): f, c, hz (N, n); sig, kap, eta (N,) (what stage 0
    records); Rf, Jl, Ji (N, 3, 3) the tool frames and Jacobians of a team with orientation;
    turn, wa, wb (3,); scratch (3, 3)."""

    f: np.ndarray
    sig: np.ndarray
    kap: np.ndarray
    eta: np.ndarray
    c: np.ndarray
    hz: np.ndarray
    Rf: np.ndarray
    Jl: np.ndarray
    Ji: np.ndarray
    turn: np.ndarray
    scratch: np.ndarray
    wa: np.ndarray
    wb: np.ndarray


def work_arrays(N: int, n: int) -> Work:
    """The ``Work`` of a team of N agents with n state dims."""
    return Work(
        f=np.empty((N, n)), sig=np.empty(N), kap=np.empty(N), eta=np.empty(N),
        c=np.empty((N, n)), hz=np.zeros((N, n)), Rf=np.empty((N, 3, 3)),
        Jl=np.empty((N, 3, 3)), Ji=np.empty((N, 3, 3)), turn=np.empty(3),
        scratch=np.empty((3, 3)), wa=np.empty(3), wb=np.empty(3),
    )  # fmt: skip


@njit(cache=True)
def _loop(x, z, lns, lead, ag, lk, gn, pushes, need_sigma, dt, steps, out, wk, kx, kz, kl,
          xs, zs, ls, pose):  # fmt: skip  # pragma: no cover
    """The team's RK4 loop, in place: ``steps`` steps from the state (x, z, lns) with the
    leader lead[0] (-1: none yet), samples 0..steps into out (out may hold more rows); on
    return (x, z, lns, lead[0]) are the state at the last sample. wk, kx, kz, kl, xs, zs, ls:
    scratch (``Work``; (4, N, n), (4, N, n), (4, N); copies of the state's shape). One
    function, so nothing is called per stage.

    Two of its arguments may be None, and numba then compiles a variant without the code they
    would need (it drops a branch on ``arg is None`` before typing it):

    - lead and the scratch None (the offline replay, ``core.team.rollout``): no leader yet, and
      the scratch is made here. A compiled function's own arrays run faster than arguments
      (on Exp 2 0.48 against 0.91-0.96 us per agent-step in ``gpdmp replay``'s rollout; why
      was not isolated), so the online team passes its scratch (nothing allocated per step)
      and the replay does not;
    - pose None: the team has no pose link, and the pose terms are compiled out; else
      lk.any_pose (a bool).

    On Exp 2's packed team, against the loop inlined (numba's inline="always") into an
    offline and an online caller, in one sitting: numba's passes 14.5 -> 5.0 s of compile
    (the inlining pass alone took 6.8 s), 11 800 -> 10 000 lines of LLVM IR, and 0.34 -> 0.24
    us per agent-step; the samples are bit-identical."""
    N, n = x.shape
    if wk is None:
        wk = Work(
            np.empty((N, n)), np.empty(N), np.empty(N), np.empty(N), np.empty((N, n)),
            np.zeros((N, n)), np.empty((N, 3, 3)), np.empty((N, 3, 3)), np.empty((N, 3, 3)),
            np.empty(3), np.empty((3, 3)), np.empty(3), np.empty(3),
        )  # fmt: skip
        kx, kz, kl = np.empty((4, N, n)), np.empty((4, N, n)), np.empty((4, N))
        xs, zs, ls = x.copy(), z.copy(), lns.copy()
    L = lk.first.shape[0]
    f, sig, kap, eta, c, hz = wk.f, wk.sig, wk.kap, wk.eta, wk.c, wk.hz
    Rf, Jl, Ji, turn, scratch, wa, wb = wk.Rf, wk.Jl, wk.Ji, wk.turn, wk.scratch, wk.wa, wk.wb
    for i in range(N):
        for d in range(n):
            hz[i, d] = 0.0
    np_ = lk.n_pos
    stage_w = (0.0, 0.5, 0.5, 1.0)
    floor = gn.certainty_floor
    handing = gn.handover_rate > 0.0 and gn.scheme != _NONE
    leader = -1 if lead is None else lead[0]
    next_push = 0
    for k in range(steps + 1):
        while next_push < pushes.step.shape[0] and pushes.step[next_push] <= k:
            a = pushes.agent[next_push]
            for d in range(n):
                x[a, d] += pushes.dx[next_push, d]
            next_push += 1
        for stage in range(4):
            if stage > 0:
                w = stage_w[stage] * dt
                for i in range(N):
                    for d in range(n):
                        xs[i, d] = x[i, d] + w * kx[stage - 1, i, d]
                        zs[i, d] = z[i, d] + w * kz[stage - 1, i, d]
                    ls[i] = lns[i] + w * kl[stage - 1, i]
            else:
                for i in range(N):
                    for d in range(n):
                        xs[i, d] = x[i, d]
                        zs[i, d] = z[i, d]
                    ls[i] = lns[i]
            want_sigma = need_sigma or stage == 0
            # forcing term and predictive std: cubic Hermite on the agent's log-phase table
            for i in range(N):
                lo = ag.gains[i, 4]
                hh = ag.gains[i, 5]
                G = ag.n_nodes[i]
                pos = (ls[i] - lo) / hh
                inside = pos >= 0.0 and pos <= G - 1
                # the mean and (where it is needed) the std in one pass over the dims
                want = ag.has_var[i] and want_sigma
                acc = 0.0
                if inside:
                    j = int(pos)
                    if j > G - 2:
                        j = G - 2
                    t = pos - j
                    t2 = t * t
                    t3 = t2 * t
                    h00 = 2.0 * t3 - 3.0 * t2 + 1.0
                    h10 = (t3 - 2.0 * t2 + t) * hh
                    h01 = -2.0 * t3 + 3.0 * t2
                    h11 = (t3 - t2) * hh
                    for d in range(n):
                        f[i, d] = (
                            h00 * ag.nodes[i, j, 0, d]
                            + h10 * ag.nodes[i, j, 1, d]
                            + h01 * ag.nodes[i, j + 1, 0, d]
                            + h11 * ag.nodes[i, j + 1, 1, d]
                        )
                        if want:
                            sd = (
                                h00 * ag.nodes[i, j, 2, d]
                                + h10 * ag.nodes[i, j, 3, d]
                                + h01 * ag.nodes[i, j + 1, 2, d]
                                + h11 * ag.nodes[i, j + 1, 3, d]
                            )
                            acc += _certainty(sd, ag.noise_std[i, d], ag.signal_std[i, d])
                else:
                    tail = 0 if pos < 0.0 else 2
                    for d in range(n):
                        f[i, d] = ag.tails[i, tail, d]
                        if want:
                            sd = ag.tails[i, tail + 1, d]
                            acc += _certainty(sd, ag.noise_std[i, d], ag.signal_std[i, d])
                sig[i] = acc / n if want else np.nan
            # the leader: lowest sigma_hat (lowest index on ties), with the floor's hysteresis
            if stage == 0:
                best = -1
                for i in range(N):
                    if ag.has_var[i] and (best < 0 or sig[i] < sig[best]):
                        best = i
                if best < 0 or floor == 0.0 or leader < 0 or sig[best] + floor < sig[leader]:
                    leader = best
                out.leader[k] = leader
            # formation coupling, per link kind (eq. (7), the displacement or the pose form)
            for i in range(N):
                for d in range(n):
                    c[i, d] = 0.0
            if pose is not None and pose:  # the tool frames R_i = exp(e_i) G_i, e's Jacobians
                for i in range(N):
                    if ag.has_rot[i]:
                        _frame(xs[i], np_, ag.goal_rot[i], Rf[i], Jl[i], Ji[i])
            for e in range(L):
                a = lk.first[e]
                b = lk.second[e]
                if pose is not None and lk.kind[e] == _POSE:
                    for d in range(3):
                        off = 0.0
                        for k2 in range(3):
                            off += (
                                Rf[a, d, k2] * lk.rel_pos[e, k2] + Rf[b, d, k2] * lk.rel_back[e, k2]
                            )
                        term = lk.weight[e] * (xs[a, d] - xs[b, d] + 0.5 * off)
                        c[a, d] -= term
                        c[b, d] += term
                    _turn(Rf[a], lk.rel_rot[e], Rf[b], scratch, turn)
                    for d in range(3):
                        c[a, np_ + d] -= lk.weight[e] * turn[d]
                        c[b, np_ + d] += lk.weight[e] * turn[d]
                    continue
                if lk.kind[e] == _DISPLACEMENT:
                    for d in range(np_):
                        term = lk.weight[e] * (xs[a, d] - xs[b, d] + lk.offset[e, d])
                        c[a, d] -= term
                        c[b, d] += term
                    continue
                dist2 = 0.0
                for d in range(np_):
                    dd = xs[a, d] - xs[b, d]
                    dist2 += dd * dd
                dist = np.sqrt(dist2)
                mag = lk.weight[e] * (dist - lk.distance[e])
                if dist < 1e-12 * (1.0 + lk.distance[e]):
                    c[a, 0] -= mag
                    c[b, 0] += mag
                else:
                    for d in range(np_):
                        term = mag * (xs[a, d] - xs[b, d]) / dist
                        c[a, d] -= term
                        c[b, d] += term
            # kappa shares, eqs. (14)-(16), with the certainty floor
            if gn.scheme == _NONE:
                for i in range(N):
                    kap[i] = 0.0
            elif gn.scheme == _CONSTANT:
                for i in range(N):
                    kap[i] = 1.0 / N
            elif gn.scheme == _LEADER:
                best = 0
                for i in range(1, N):
                    if sig[i] < sig[best]:
                        best = i
                if floor > 0.0:
                    best = leader  # decided once per step, at stage 0 (below)
                for i in range(N):
                    kap[i] = 1.0
                kap[best] = 0.0
            elif gn.normalize == _TEAM:
                total = 0.0
                for i in range(N):
                    total += sig[i] + floor
                for i in range(N):
                    kap[i] = 1.0 / N if total < CERTAIN_SUM else (sig[i] + floor) / total
            else:
                for i in range(N):
                    total = sig[i] + floor
                    count = 1
                    for jj in range(N):
                        if lk.neighbours[i, jj]:
                            total += sig[jj] + floor
                            count += 1
                    kap[i] = 1.0 / count if total < CERTAIN_SUM else (sig[i] + floor) / total
            for i in range(N):
                if gn.scheme == _NONE:
                    eta[i] = 0.0
                elif gn.eta_scheme == _ETA_CONSTANT:
                    eta[i] = gn.eta
                else:
                    eta[i] = gn.eta_max * kap[i]
                kap[i] *= gn.kappa_max
            # velocity hand-over: rho sigma_hat_i sum_j delta_ij (z_j - z_i); the same link loop
            # as the formation coupling above, written out again: the compiled step inlines both
            if handing:
                for i in range(N):
                    for d in range(n):
                        hz[i, d] = 0.0
                for e in range(L):
                    a = lk.first[e]
                    b = lk.second[e]
                    # a pose link: the neighbour's velocity as a rigid body's
                    if pose is not None and lk.kind[e] == _POSE:
                        w = lk.weight[e]
                        for d in range(3):
                            wa[d] = 0.0
                            wb[d] = 0.0
                            for k2 in range(3):
                                wa[d] += Jl[a, d, k2] * zs[a, np_ + k2]
                                wb[d] += Jl[b, d, k2] * zs[b, np_ + k2]
                        r0 = xs[a, 0] - xs[b, 0]
                        r1 = xs[a, 1] - xs[b, 1]
                        r2 = xs[a, 2] - xs[b, 2]
                        ca = (
                            wb[1] * r2 - wb[2] * r1,
                            wb[2] * r0 - wb[0] * r2,
                            wb[0] * r1 - wb[1] * r0,
                        )
                        cb = (
                            wa[1] * r2 - wa[2] * r1,
                            wa[2] * r0 - wa[0] * r2,
                            wa[0] * r1 - wa[1] * r0,
                        )
                        for d in range(3):
                            hz[a, d] += w * (zs[b, d] + ca[d] - zs[a, d])
                            hz[b, d] += w * (zs[a, d] - cb[d] - zs[b, d])
                            ia = 0.0
                            ib = 0.0
                            for k2 in range(3):
                                ia += Ji[a, d, k2] * wb[k2]
                                ib += Ji[b, d, k2] * wa[k2]
                            hz[a, np_ + d] += w * (ia - zs[a, np_ + d])
                            hz[b, np_ + d] += w * (ib - zs[b, np_ + d])
                        continue
                    if lk.kind[e] == _DISPLACEMENT:
                        for d in range(np_):
                            dz = lk.weight[e] * (zs[b, d] - zs[a, d])
                            hz[a, d] += dz
                            hz[b, d] -= dz
                        continue
                    # a distance link hands over the velocity along the link only
                    dist2 = 0.0
                    along = 0.0
                    for d in range(np_):
                        dd = xs[a, d] - xs[b, d]
                        dist2 += dd * dd
                        along += dd * (zs[b, d] - zs[a, d])
                    if dist2 < 1e-24 * (1.0 + lk.distance[e]) ** 2:
                        continue
                    for d in range(np_):
                        dz = lk.weight[e] * along * (xs[a, d] - xs[b, d]) / dist2
                        hz[a, d] += dz
                        hz[b, d] -= dz
                for i in range(N):
                    r = gn.handover_rate * sig[i]
                    for d in range(n):
                        hz[i, d] *= r
            # eqs. (4)-(6)
            for i in range(N):
                alpha = ag.gains[i, 0]
                beta = ag.gains[i, 1]
                gamma = ag.gains[i, 2]
                tau = ag.gains[i, 3]
                ec2 = 0.0
                for d in range(n):
                    kz[stage, i, d] = (
                        alpha * (beta * (ag.goal[i, d] - xs[i, d]) - zs[i, d]) + f[i, d] + hz[i, d]
                    ) / tau
                    cd = c[i, d]
                    # e' = J_l(e)^-1 omega
                    if pose is not None and pose and d >= np_ and ag.has_rot[i]:
                        cd = 0.0
                        for k2 in range(3):
                            cd += Ji[i, d - np_, k2] * c[i, np_ + k2]
                    kx[stage, i, d] = (zs[i, d] + kap[i] * cd) / tau
                    ec = eta[i] * c[i, d]
                    ec2 += ec * ec
                kl[stage, i] = -gamma / (tau * (1.0 + ec2))
            if stage == 0:
                for i in range(N):
                    for d in range(n):
                        out.x[k, i, d] = x[i, d]
                        out.xd[k, i, d] = kx[0, i, d]
                        out.c[k, i, d] = c[i, d]
                    out.lns[k, i] = lns[i]
                    out.sigma[k, i] = sig[i]
                    out.kappa[k, i] = kap[i]
                    out.eta[k, i] = eta[i]
                if k == steps:
                    break
        if k == steps:
            break
        w6 = dt / 6.0
        for i in range(N):
            for d in range(n):
                x[i, d] += w6 * (kx[0, i, d] + 2.0 * kx[1, i, d] + 2.0 * kx[2, i, d] + kx[3, i, d])
                z[i, d] += w6 * (kz[0, i, d] + 2.0 * kz[1, i, d] + 2.0 * kz[2, i, d] + kz[3, i, d])
            lns[i] += w6 * (kl[0, i] + 2.0 * kl[1, i] + 2.0 * kl[2, i] + kl[3, i])
    if lead is not None:
        lead[0] = leader
