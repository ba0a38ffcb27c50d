"""Knowledge-based cooperation: the formation coupling, the kappa/eta schemes (12)-(16) and
the velocity hand-over.

Formation coupling c_i, one kind per link (i, j) with weight delta_ij:
    distance      c_i = - sum_j delta_ij (x_i - x_j) / ||x_i - x_j|| (||x_i - x_j|| - d_ij)
                  eq. (7) of [Fanger2016]: only the distance is kept
    displacement  c_i = - sum_j delta_ij ((x_i - x_j) - r_ij)
                  the whole relative position r_ij is kept (displacement-based formation
                  control, Oh, Park and Ahn, Automatica 2015); a link's ``offset`` is
                  r = x_second - x_first, so r_ij = -offset for i the first agent
    pose          the relative pose of the two tool frames, T_a^T T_b = (R_ab, r_ab) in the
                  first agent's tool frame, is kept (agents with an orientation,
                  ``core.dmp.orientation``; R_i = exp(e_i) G_i). Position part: the
                  displacement form with the offset turned with the object,
                      r_world = (R_a r_ab + R_b R_ab^T r_ab) / 2   (both grasps' view of it),
                  c_a -= delta (x_a - x_b + r_world), c_b += the same; rotation part, in world
                  angular-velocity units: delta_rot = log(R_a R_ab R_b^T) (the turn that takes
                  R_b to where a's grasp wants it), c_b += delta delta_rot, c_a -= the same.
                  An agent's rotation coordinates move by J_l(e)^-1 c (J_l the left Jacobian
                  of SO(3): omega = J_l(e) e'), so the coupling turns the tool frames exactly
                  as c says (``rotation_rate``)
sigma_hat_i = mean over dims of clip((sigma_i - sigma_n,i) / (sigma_f,i - sigma_n,i), 0, 1)

Schemes for kappa_i (eq. (5)); kappa_max is the value of the config; eps = certainty_floor:
    none      kappa_i = 0 (and eta_i = 0, no hand-over: no cooperation at all)
    constant  kappa_i = kappa_max / N
    dynamic   kappa_i = kappa_max (sigma_hat_i + eps) / sum_j (sigma_hat_j + eps) (eq. (16),
              N-agent form, regularised by eps; the sum is over the team, so
              sum_i kappa_i = kappa_max (eq. (15)), or over i and its neighbours with
              normalize = "neighbours"); equal shares when the sum is < 1e-9
    leader    the leader gets 0, all others kappa_max (eq. (14)); the leader is the agent with
              the lowest sigma_hat (lowest index on ties) when eps = 0; with eps > 0 another
              agent takes over only once its sigma_hat is lower than the leader's by more than
              eps (decided once per control step), so two agents that are both certain do not
              swap the lead at every step
eta_i (eq. (6)): "constant" uses eta for every cooperating agent; "dynamic" follows the same
shape as kappa: eta_i = eta_max * kappa_i / kappa_max (eq. (13)).

Velocity hand-over (gpdmp, beyond the paper): an agent's velocity state z_i is pulled towards
its neighbours' in proportion to its own uncertainty,
    h_i = rho sigma_hat_i sum_j delta_ij P_ij (z_j - z_i),   added to tau z_i' (eq. (4)),
so that an agent that follows while it has no data enters its own taught part with the team's
velocity rather than the one its spring integrated with f = 0. P_ij keeps what the link's
formation keeps: the whole relative velocity for a displacement link (P = I), only its
component along the link for a distance link (P = u u^T, u = (x_i - x_j)/‖x_i - x_j‖), so a
distance formation may still rotate. rho = handover_rate [1], a rate per unit of tau like
alpha (with tau = 1 s it is in 1/s); rho = 0 is the paper's model.

The functions here are the numpy reference; ``core.team.rollout`` has the compiled twin used by the
replay loop, and the tests check that the two agree. Shapes: N agents, n dims, L links.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from gpdmp_cli.core.choices import check_choice
from gpdmp_cli.errors import ReplayError

SCHEMES = ("none", "constant", "dynamic", "leader")
NORMALIZES = ("team", "neighbours")
ETA_SCHEMES = ("constant", "dynamic")
FORMATIONS = ("distance", "displacement", "pose")
SCHEME_CODES = {name: code for code, name in enumerate(SCHEMES)}
NORMALIZE_CODES = {name: code for code, name in enumerate(NORMALIZES)}
ETA_CODES = {name: code for code, name in enumerate(ETA_SCHEMES)}
FORMATION_CODES = {name: code for code, name in enumerate(FORMATIONS)}
#: Below this total normalised uncertainty everyone is "certain" and shares are equal.
CERTAIN_SUM = 1e-9
#: Table I: the phase-slowing gain eta of eq. (6).
ETA = 0.0005


def default_kappa_max(n_agents: int) -> float:
    """Table I's kappa_max = 5 N for a team of ``n_agents``."""
    return 5.0 * n_agents


def is_paper_mode(kinds: Iterable[str], handover_rate: float, certainty_floor: float) -> bool:
    """True for the paper's model: every link kind "distance" (eq. (7)), no velocity hand-over
    (rho = 0) and no certainty floor (eps = 0)."""
    return all(k == "distance" for k in kinds) and handover_rate == 0.0 and certainty_floor == 0.0


@dataclass(frozen=True, eq=False)
class Cooperation:
    """The team's cooperation settings.

    links: (L, 2) agent indices (first, second); distance: (L,) d_ij [position unit];
    weight: (L,) delta_ij [1]; formation: (L,) "distance" | "displacement" per link (None:
    every link "distance", the paper's eq. (7)); offset: (L, n) desired x_second - x_first
    [position unit], needed by displacement links and used by every link's displacement and
    tilt metrics (None: no such metrics for distance links). relative_position (L, 3) [m]
    and relative_rotation (L, 3, 3): a pose link's T_first^T T_second, the second tool's
    position and rotation in the first tool's frame (needed by pose links; rows of other links
    unused). kappa_max, eta, eta_max,
    handover_rate (rho), certainty_floor (eps) [1]. The defaults are the paper's model.
    """

    n_agents: int
    links: np.ndarray
    distance: np.ndarray
    weight: np.ndarray
    scheme: str = "dynamic"
    kappa_max: float = 10.0
    normalize: str = "team"
    eta: float = ETA
    eta_scheme: str = "constant"
    eta_max: float = ETA
    formation: tuple[str, ...] | None = None
    offset: np.ndarray | None = None
    handover_rate: float = 0.0
    certainty_floor: float = 0.0
    relative_position: np.ndarray | None = None
    relative_rotation: np.ndarray | None = None

    def __post_init__(self) -> None:
        check_choice(self.scheme, SCHEMES, "cooperation scheme", ReplayError)
        check_choice(self.normalize, NORMALIZES, "normalize", ReplayError)
        check_choice(self.eta_scheme, ETA_SCHEMES, "eta_scheme", ReplayError)
        L = self.links.shape[0]
        if self.links.shape != (L, 2) or self.distance.shape != (L,) or self.weight.shape != (L,):
            raise ReplayError("links must be (L, 2) with distance and weight (L,)")
        if L and (self.links.min() < 0 or self.links.max() >= self.n_agents):
            raise ReplayError(f"a link names an agent index outside 0..{self.n_agents - 1}")
        kinds = ("distance",) * L if self.formation is None else tuple(self.formation)
        object.__setattr__(self, "formation", kinds)
        if len(kinds) != L or set(kinds) - set(FORMATIONS):
            raise ReplayError(f"formation must give one of {list(FORMATIONS)} per link")
        if self.offset is not None:
            off = np.asarray(self.offset, dtype=float)
            if off.ndim != 2 or off.shape[0] != L or not np.all(np.isfinite(off)):
                raise ReplayError(f"offset must be (L, n) finite numbers with L = {L}")
            object.__setattr__(self, "offset", off)
        elif "displacement" in kinds:
            raise ReplayError("a displacement link needs its offset (desired x_second - x_first)")
        if "pose" in kinds:
            rp, rr = self.relative_position, self.relative_rotation
            if rp is None or rr is None:
                raise ReplayError("a pose link needs its relative position and rotation")
            rp = np.asarray(rp, dtype=float)
            rr = np.asarray(rr, dtype=float)
            if rp.shape != (L, 3) or rr.shape != (L, 3, 3) or not np.all(np.isfinite(rr)):
                raise ReplayError(
                    f"a pose link's relative pose must be (L, 3) and (L, 3, 3), L = {L}"
                )
            orth = np.abs(np.einsum("lij,lik->ljk", rr, rr) - np.eye(3)).max()
            if orth > 1e-6 or not np.all(np.isfinite(rp)):
                raise ReplayError("a pose link's relative rotation is not a rotation matrix")
            object.__setattr__(self, "relative_position", rp)
            object.__setattr__(self, "relative_rotation", rr)
        for name in ("kappa_max", "eta", "eta_max", "handover_rate", "certainty_floor"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ReplayError(f"{name} must be a finite number >= 0, got {v}")

    @property
    def kinds(self) -> tuple[str, ...]:
        """The formation kind of every link (L,)."""
        assert self.formation is not None  # set by __post_init__
        return self.formation

    @property
    def paper_mode(self) -> bool:
        """True for the paper's model (:func:`is_paper_mode`)."""
        return is_paper_mode(self.kinds, self.handover_rate, self.certainty_floor)

    def neighbours(self) -> np.ndarray:
        """(N, N) bool adjacency (undirected)."""
        A = np.zeros((self.n_agents, self.n_agents), dtype=bool)
        A[self.links[:, 0], self.links[:, 1]] = True
        A[self.links[:, 1], self.links[:, 0]] = True
        return A

    def weights(self) -> np.ndarray:
        """(N, N) symmetric link weights delta_ij (0 where there is no link)."""
        W = np.zeros((self.n_agents, self.n_agents))
        W[self.links[:, 0], self.links[:, 1]] = self.weight
        W[self.links[:, 1], self.links[:, 0]] = self.weight
        return W


def offsets_along(starts: np.ndarray, links: np.ndarray, distance: np.ndarray) -> np.ndarray:
    """(L, n) offsets of length d_ij along the direction of the starts (N, n) of each link's
    agents, x_second - x_first (the first axis where they coincide)."""
    out = np.zeros((links.shape[0], starts.shape[1]))
    for e, (i, j) in enumerate(links):
        rel = starts[j] - starts[i]
        norm = float(np.linalg.norm(rel))
        out[e] = rel * (distance[e] / norm) if norm > 0 else np.eye(rel.size)[0] * distance[e]
    return out


def normalised_sigma(
    sigma: np.ndarray, noise_std: np.ndarray, signal_std: np.ndarray
) -> np.ndarray:
    """sigma_hat = mean over dims of clip((sigma - sigma_n) / (sigma_f - sigma_n), 0, 1).

    sigma, noise_std, signal_std: (..., n) -> (...,).
    """
    span = np.maximum(signal_std - noise_std, 1e-300)
    return np.clip((sigma - noise_std) / span, 0.0, 1.0).mean(axis=-1)


def so3_exp(e: np.ndarray) -> np.ndarray:
    """Rotation vector e (3,) [rad] -> rotation matrix (3, 3) (Rodrigues)."""
    th = float(np.linalg.norm(e))
    K = _hat(e)
    if th < 1e-8:
        return np.eye(3) + K + 0.5 * K @ K
    return np.eye(3) + math.sin(th) / th * K + (1.0 - math.cos(th)) / th**2 * K @ K


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) -> rotation vector (3,) [rad], angle in [0, π]."""
    v = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = float(np.linalg.norm(v))
    c = 0.5 * (float(np.trace(R)) - 1.0)
    th = math.atan2(s, c)
    if s > 1e-6 or c > 0.0:
        return v * (th / s if s > 1e-12 else 1.0)
    # near π: the axis from the largest diagonal of (R + I) / 2 = u u^T (sign from v)
    B = 0.5 * (R + np.eye(3))
    k = int(np.argmax(np.diag(B)))
    u = B[:, k] / math.sqrt(max(B[k, k], 1e-300))
    if float(u @ v) < 0.0:
        u = -u
    return th * u


def _hat(e: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -e[2], e[1]], [e[2], 0.0, -e[0]], [-e[1], e[0], 0.0]])


def left_jacobian(e: np.ndarray) -> np.ndarray:
    """J_l(e) (3, 3) of SO(3): the world angular velocity of exp(e) G is J_l(e) e'."""
    th = float(np.linalg.norm(e))
    K = _hat(e)
    if th < 1e-6:
        return np.eye(3) + 0.5 * K + K @ K / 6.0
    return np.eye(3) + (1.0 - math.cos(th)) / th**2 * K + (th - math.sin(th)) / th**3 * K @ K


def left_jacobian_inv(e: np.ndarray) -> np.ndarray:
    """J_l(e)^-1 (3, 3); finite up to |e| = π - 1e-6 (the coefficient is capped beyond)."""
    th = min(float(np.linalg.norm(e)), math.pi - 1e-6)
    K = _hat(e)
    if th < 1e-6:
        return np.eye(3) - 0.5 * K + K @ K / 12.0
    a = 1.0 / th**2 - (1.0 + math.cos(th)) / (2.0 * th * math.sin(th))
    return np.eye(3) - 0.5 * K + a * K @ K


def frames(x: np.ndarray, goal_rot: np.ndarray | None, n_pos: int) -> np.ndarray | None:
    """The agents' tool rotations R_i = exp(e_i) G_i (N, 3, 3) from their rotation coordinates
    x[:, n_pos:] and goal rotations goal_rot (N, 3, 3), or None without orientation."""
    if goal_rot is None or x.shape[1] == n_pos:
        return None
    return np.stack([so3_exp(x[i, n_pos:]) @ goal_rot[i] for i in range(x.shape[0])])


def rotation_rate(x: np.ndarray, c: np.ndarray, n_pos: int) -> np.ndarray:
    """c (N, n_state) with each agent's rotation rows mapped by J_l(e_i)^-1: how the coupling
    moves the rotation coordinates (positions as they are)."""
    out = c.copy()
    if x.shape[1] > n_pos:
        for i in range(x.shape[0]):
            out[i, n_pos:] = left_jacobian_inv(x[i, n_pos:]) @ c[i, n_pos:]
    return out


def coupling(
    x: np.ndarray, coop: Cooperation, goal_rot: np.ndarray | None = None, n_pos: int | None = None
) -> np.ndarray:
    """Coupling term c (N, n) at team states x (N, n), each link in its formation kind. With
    orientations, x holds n_pos positions then 3 rotation coordinates per agent (goal_rot
    (N, 3, 3) the agents' goal rotations); distance and displacement links act on the
    positions only.

    Guard of a distance link: when two agents coincide (distance < 1e-12 (1 + d_ij)) the
    direction is undefined; the first axis is used (agent i pushed towards +e_1, j towards
    -e_1) so that they separate.
    """
    n_pos = x.shape[1] if n_pos is None else n_pos
    c = np.zeros_like(x)
    R = frames(x, goal_rot, n_pos)
    for e, ((i, j), d, w) in enumerate(zip(coop.links, coop.distance, coop.weight, strict=True)):
        diff = x[i, :n_pos] - x[j, :n_pos]
        if coop.kinds[e] == "pose":
            assert R is not None and coop.relative_rotation is not None
            assert coop.relative_position is not None
            Rab, rab = coop.relative_rotation[e], coop.relative_position[e]
            term = w * (diff + 0.5 * (R[i] + R[j] @ Rab.T) @ rab)
            turn = w * so3_log(R[i] @ Rab @ R[j].T)
            c[i, :n_pos] -= term
            c[j, :n_pos] += term
            c[i, n_pos:] -= turn
            c[j, n_pos:] += turn
            continue
        if coop.kinds[e] == "displacement":
            assert coop.offset is not None  # checked by Cooperation
            term = w * (diff + coop.offset[e])  # (x_i - x_j) - r_ij with r_ij = -offset
        else:
            dist = float(np.linalg.norm(diff))
            if dist < 1e-12 * (1.0 + d):
                unit = np.zeros_like(diff)
                unit[0] = 1.0
            else:
                unit = diff / dist
            term = w * unit * (dist - d)
        c[i, :n_pos] -= term
        c[j, :n_pos] += term
    return c


def handover(
    x: np.ndarray, z: np.ndarray, sigma_hat: np.ndarray, coop: Cooperation,
    goal_rot: np.ndarray | None = None, n_pos: int | None = None,
) -> np.ndarray:  # fmt: skip
    """Velocity hand-over h (N, n) at positions x and velocity states z (N, n) with sigma_hat
        (N,): rho sigma_hat_i sum_j delta_ij P_ij (z_j - z_i), P_ij = I for a displacement link and
        the projection on the link direction u u^T for a distance link (coincident agents: 0);
    for a pose link the neighbour's velocity as a rigid body carries it to one's own grasp:
    linear z_b + w_b x (x_a - x_b) (w = J_l(e) z_rot = tau omega), rotation J_l(e_a)^-1 w_b;
        zero for scheme "none"."""
    n_pos = x.shape[1] if n_pos is None else n_pos
    h = np.zeros_like(z)
    if coop.scheme == "none" or coop.handover_rate == 0.0:
        return h
    for e, ((i, j), d, w) in enumerate(zip(coop.links, coop.distance, coop.weight, strict=True)):
        if coop.kinds[e] == "pose":
            wi = left_jacobian(x[i, n_pos:]) @ z[i, n_pos:]
            wj = left_jacobian(x[j, n_pos:]) @ z[j, n_pos:]
            r = x[i, :n_pos] - x[j, :n_pos]
            h[i, :n_pos] += w * (z[j, :n_pos] + np.cross(wj, r) - z[i, :n_pos])
            h[j, :n_pos] += w * (z[i, :n_pos] - np.cross(wi, r) - z[j, :n_pos])
            h[i, n_pos:] += w * (left_jacobian_inv(x[i, n_pos:]) @ wj - z[i, n_pos:])
            h[j, n_pos:] += w * (left_jacobian_inv(x[j, n_pos:]) @ wi - z[j, n_pos:])
            continue
        dz = z[j, :n_pos] - z[i, :n_pos]
        if coop.kinds[e] == "distance":
            diff = x[i, :n_pos] - x[j, :n_pos]
            dist = float(np.linalg.norm(diff))
            if dist < 1e-12 * (1.0 + d):
                continue
            u = diff / dist
            dz = u * float(u @ dz)
        h[i, :n_pos] += w * dz
        h[j, :n_pos] -= w * dz
    return coop.handover_rate * sigma_hat[:, None] * h


def next_leader(sigma_hat: np.ndarray, current: int, floor: float) -> int:
    """The leader after ``current`` (-1: none yet) given sigma_hat (N,): the lowest sigma_hat
    (lowest index on ties); with floor > 0 it takes over only when it is below the current
    leader's by more than ``floor``."""
    best = int(np.argmin(sigma_hat))
    if floor == 0.0 or current < 0:
        return best
    return best if sigma_hat[best] + floor < sigma_hat[current] else current


def leader_sequence(sigma_hat: np.ndarray, floor: float) -> np.ndarray:
    """(T,) leader index per sample for sigma_hat (T, N) (NaN: no variance; -1 where every
    agent lacks it), by ``next_leader`` from the first sample on."""
    s = np.where(np.isnan(sigma_hat), np.inf, sigma_hat)
    none = np.all(np.isinf(s), axis=1)
    if floor == 0.0:
        out = np.argmin(s, axis=1)
    else:
        out = np.empty(s.shape[0], dtype=np.int64)
        current = -1
        for k in range(s.shape[0]):
            current = next_leader(s[k], current, floor)
            out[k] = current
    out[none] = -1
    return out


def kappa_shares(sigma_hat: np.ndarray, coop: Cooperation, leader: int = -1) -> np.ndarray:
    """kappa_i / kappa_max (N,) for the team's scheme, from sigma_hat (N,); ``leader``: the
    current leader for the leader scheme with a certainty floor (-1: the lowest sigma_hat)."""
    N = coop.n_agents
    scheme = coop.scheme
    eps = coop.certainty_floor
    if scheme == "none":
        return np.zeros(N)
    if scheme == "constant":
        return np.full(N, 1.0 / N)
    if scheme == "leader":
        out = np.ones(N)
        out[next_leader(sigma_hat, -1, 0.0) if leader < 0 or eps == 0.0 else leader] = 0.0
        return out
    # dynamic, eq. (16) with the certainty floor
    s = sigma_hat + eps
    if coop.normalize == "team":
        total = float(s.sum())
        return np.full(N, 1.0 / N) if total < CERTAIN_SUM else s / total
    A = coop.neighbours() | np.eye(N, dtype=bool)
    totals = A.astype(float) @ s
    counts = A.sum(axis=1)
    return np.where(totals < CERTAIN_SUM, 1.0 / counts, s / np.maximum(totals, 1e-300))


def gains(
    sigma_hat: np.ndarray, coop: Cooperation, leader: int = -1
) -> tuple[np.ndarray, np.ndarray]:
    """kappa (N,) and eta (N,) for sigma_hat (N,) (``leader`` as in ``kappa_shares``)."""
    share = kappa_shares(sigma_hat, coop, leader)
    kappa = coop.kappa_max * share
    if coop.scheme == "none":
        eta = np.zeros(coop.n_agents)
    elif coop.eta_scheme == "constant":
        eta = np.full(coop.n_agents, coop.eta)
    else:
        eta = coop.eta_max * share
    return kappa, eta
