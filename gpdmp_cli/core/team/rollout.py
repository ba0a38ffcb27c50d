"""The cooperative rollout, eqs. (4)-(6), compiled with numba.

    tau z_i' = alpha_i (beta_i (g_i - x_i) - z_i) + f_i(s~_i) + h_i  eq. (4) + velocity hand-over
    tau x_i' = z_i + kappa_i c_i                                     eq. (5)
    tau s~_i' = -gamma_i / (1 + ||eta_i c_i||^2)                      eq. (6) with its minus sign,
                                                                      written for s~ = ln s

c_i is the formation coupling of each link's kind (eq. (7) for "distance", the displacement
form otherwise) and h_i = rho sigma_hat_i sum_j delta_ij (z_j - z_i) the hand-over (zero in the
paper's model); see ``core.team.cooperation``, the numpy reference of every term.

Integrator: classic fourth-order Runge-Kutta with a fixed step dt on the state (x, z, s~) of the
whole team; f, sigma_hat, kappa, eta, c and h are re-evaluated at every stage, so the phase is
integrated together with the state (f at stage k sees the phase of stage k, never one step
early). The phase is integrated as s~ = ln s: open loop this is exact (linear in t). Sample k of
the output is the state at t_k = k dt and the signals evaluated at that state; T = steps + 1.
A push (``Push``) moves an agent's x at the start of its step, before that sample is taken.
The leader of the leader scheme with a certainty floor is decided once per step, at stage 0.

A single agent without links is the plain DMP of eqs. (1)-(2). Shapes: N agents, n dims, T samples,
L links, P pushes.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from gpdmp_cli.core.dmp.dmp import DmpParams
from gpdmp_cli.core.gp.phase_table import PhaseTable
from gpdmp_cli.core.team.cooperation import (
    ETA_CODES,
    FORMATION_CODES,
    NORMALIZE_CODES,
    SCHEME_CODES,
    Cooperation,
)
from gpdmp_cli.core.team.rollout_kernel import (
    RK4_STEP_LIMIT,
    AgentTables,
    Gains,
    LinkTables,
    Outputs,
    PushTable,
    _loop,
)
from gpdmp_cli.errors import ReplayError
from gpdmp_cli.native import prefer

#: The offline loop, from the native library where it is built (``gpdmp_cli.native``).
_LOOP = prefer(_loop)


@dataclass(frozen=True, eq=False)
class AgentDynamics:
    """What the rollout needs of one agent: its DMP gains and its tabulated forcing term."""

    params: DmpParams
    table: PhaseTable


@dataclass(frozen=True)
class Push:
    """At the first control step at or after ``t`` [s], agent ``agent`` (index) is moved by
    ``dx`` (n,) [position unit]; its velocity state z is unchanged."""

    agent: int
    t: float
    dx: tuple[float, ...]


@dataclass(frozen=True, eq=False)
class Rollout:
    """t (T,) [s]; x, xd, c (T, N, n); phase s (T, N) (not ln s); sigma_hat, kappa, eta (T, N);
    leader (T,) index of the leading agent (the compiled twin of
    ``core.team.cooperation.leader_sequence``; -1: no agent has a variance).

    sigma_hat is NaN for an agent without variance (LWR).

    With orientations (``core.team.replay`` splits the state): x, xd, c hold the positions
    only, rot (T, N, 3) the rotation coordinates e [rad], rot_rate their e' [rad/s], c_rot the
    rotation coupling (world angular-velocity units), quat (T, N, 4) the tool orientations
    exp(e) G (w, x, y, z); all None for a position-only team.
    """

    t: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    phase: np.ndarray
    sigma_hat: np.ndarray
    kappa: np.ndarray
    eta: np.ndarray
    c: np.ndarray
    leader: np.ndarray
    rot: np.ndarray | None = None
    rot_rate: np.ndarray | None = None
    c_rot: np.ndarray | None = None
    quat: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class PackedTeam:
    """The team's tables and gains as arrays for the compiled loop (built once per replay).
    fastest_rate [1/s]: a bound on the decay rate of the team's fastest mode (``fastest_rate``)."""

    agents: AgentTables
    links: LinkTables
    gains: Gains
    need_sigma: bool
    n_agents: int
    n_dims: int
    fastest_rate: float
    n_pos: int = 0


def fastest_rate(agents: Sequence[AgentDynamics], coop: Cooperation) -> float:
    """Bound [1/s] on the fastest decay rate of the team's linearised dynamics: the spring
    alpha / tau plus the largest coupling gain (kappa_max for c, rho for the hand-over) times
    the largest eigenvalue of the weighted graph Laplacian, which is at most the largest
    deg_i + deg_j over the links (Anderson and Morley 1985), over the smallest tau."""
    tau = min(a.params.tau for a in agents)
    spring = max(a.params.alpha / a.params.tau for a in agents)
    if coop.scheme == "none" or coop.links.shape[0] == 0:
        return spring
    deg = coop.weights().sum(axis=1)
    lam = max(deg[i] + deg[j] for i, j in coop.links)
    return spring + max(coop.kappa_max, coop.handover_rate) * float(lam) / tau


def _agent_tables(
    agents: Sequence[AgentDynamics], goal: np.ndarray, goal_rot: np.ndarray | None
) -> AgentTables:
    N = len(agents)
    n = agents[0].table.n_dims
    G = max(a.table.n_nodes for a in agents)
    rot = np.repeat(np.eye(3)[None], N, axis=0) if goal_rot is None else goal_rot
    t = AgentTables(
        gains=np.zeros((N, 6)),
        n_nodes=np.zeros(N, dtype=np.int64),
        nodes=np.zeros((N, G, 4, n)),
        tails=np.zeros((N, 4, n)),
        noise_std=np.ones((N, n)),
        signal_std=np.ones((N, n)),
        has_var=np.zeros(N, dtype=np.bool_),
        goal=np.ascontiguousarray(goal, dtype=float),
        goal_rot=np.ascontiguousarray(rot, dtype=float),
        has_rot=np.full(N, goal_rot is not None),
    )
    for i, a in enumerate(agents):
        tb, p = a.table, a.params
        g = tb.n_nodes
        t.n_nodes[i] = g
        t.gains[i] = (p.alpha, p.beta, p.gamma, p.tau, tb.lo, tb.h)
        t.nodes[i, :g, 0] = tb.mean
        t.nodes[i, :g, 1] = tb.dmean
        t.tails[i, 0] = tb.tail_lo_mean
        t.tails[i, 2] = tb.tail_hi_mean
        if tb.std is not None and tb.dstd is not None:
            t.has_var[i] = True
            t.nodes[i, :g, 2] = tb.std
            t.nodes[i, :g, 3] = tb.dstd
            t.tails[i, 1] = tb.tail_lo_std
            t.tails[i, 3] = tb.tail_hi_std
            t.noise_std[i] = tb.noise_std
            t.signal_std[i] = tb.signal_std
    return t


def _link_tables(coop: Cooperation, n: int, oriented: bool) -> LinkTables:
    links = coop.links.astype(np.int64).reshape(-1, 2)
    L = links.shape[0]
    offset = np.zeros((L, n)) if coop.offset is None else coop.offset
    if offset.shape != (L, n):
        raise ReplayError(f"link offsets have {offset.shape[1]} components, the team has {n} dims")
    pose = "pose" in coop.kinds
    if pose and not (oriented and n == 3):
        raise ReplayError(
            "a pose link needs agents with an orientation and x, y, z positions; train on "
            'demonstrations with orientation, or use formation "displacement"'
        )
    rp = np.zeros((L, 3)) if coop.relative_position is None else coop.relative_position
    rr = (
        np.repeat(np.eye(3)[None], L, axis=0)
        if coop.relative_rotation is None
        else coop.relative_rotation
    )
    return LinkTables(
        first=np.ascontiguousarray(links[:, 0]),
        second=np.ascontiguousarray(links[:, 1]),
        kind=np.array([FORMATION_CODES[k] for k in coop.kinds], dtype=np.int64).reshape(L),
        distance=coop.distance.astype(float),
        offset=np.ascontiguousarray(offset, dtype=float),
        weight=coop.weight.astype(float),
        neighbours=coop.neighbours(),
        rel_pos=np.ascontiguousarray(rp, dtype=float),
        rel_back=np.ascontiguousarray(np.einsum("lji,lj->li", rr, rp), dtype=float),
        rel_rot=np.ascontiguousarray(rr, dtype=float),
        n_pos=n,
        any_pose=pose,
    )


def pack_team(
    agents: Sequence[AgentDynamics],
    coop: Cooperation,
    goal: np.ndarray,
    goal_rot: np.ndarray | None = None,
) -> PackedTeam:
    """Pack agents (N) and cooperation settings; goal (N, n_state). goal_rot (N, 3, 3): the
    goal rotations of a team with orientation (every agent's state then ends with 3 rotation
    coordinates, ``core.dmp.orientation``), or None."""
    N = len(agents)
    if N == 0:
        raise ReplayError("a team needs at least one agent")
    n = agents[0].table.n_dims
    if any(a.table.n_dims != n for a in agents):
        raise ReplayError("all agents of a team must have the same number of position dimensions")
    if coop.n_agents != N:
        raise ReplayError(f"cooperation settings are for {coop.n_agents} agents, the team has {N}")
    if goal_rot is not None and (n <= 3 or np.shape(goal_rot) != (N, 3, 3)):
        raise ReplayError(f"goal rotations must be ({N}, 3, 3) for agents with 3 rotation dims")
    n_pos = n - 3 if goal_rot is not None else n
    tables = _agent_tables(agents, goal, goal_rot)
    by_scheme = coop.scheme in ("dynamic", "leader") or (
        coop.scheme != "none" and coop.eta_scheme == "dynamic"
    )
    by_handover = coop.scheme != "none" and coop.handover_rate > 0 and coop.links.shape[0] > 0
    if (by_scheme or by_handover) and not tables.has_var.all():
        what = f"cooperation {coop.scheme!r}" if by_scheme else "the velocity hand-over"
        fix = "use --cooperation none or constant" if by_scheme else "use --handover-rate 0"
        raise ReplayError(
            f"{what} needs each agent's GP variance, but an agent's forcing term has none "
            f'(regressor "lwr"); {fix}, or train with regressor = "gp"'
        )
    gains = Gains(
        scheme=SCHEME_CODES[coop.scheme],
        normalize=NORMALIZE_CODES[coop.normalize],
        eta_scheme=ETA_CODES[coop.eta_scheme],
        kappa_max=float(coop.kappa_max),
        eta=float(coop.eta),
        eta_max=float(coop.eta_max),
        handover_rate=float(coop.handover_rate),
        certainty_floor=float(coop.certainty_floor),
    )
    return PackedTeam(
        agents=tables,
        links=_link_tables(coop, n_pos, goal_rot is not None),
        gains=gains,
        need_sigma=bool(by_scheme or by_handover),
        n_agents=N,
        n_dims=n,
        fastest_rate=fastest_rate(agents, coop),
        n_pos=n_pos,
    )


def _push_table(
    pushes: Sequence[Push], N: int, n: int, dt: float, steps: int, n_state: int | None = None
) -> PushTable:
    """Pushes -> control steps (the first step at or after t), sorted by step; dx (n,) of the
    positions, padded with zeros to n_state (rotation coordinates are not pushed)."""
    n_state = n if n_state is None else n_state
    rows = []
    for p in pushes:
        if not 0 <= p.agent < N:
            raise ReplayError(f"a push names agent index {p.agent}, the team has {N} agents")
        dx = np.asarray(p.dx, dtype=float).ravel()
        if dx.shape != (n,) or not np.all(np.isfinite(dx)):
            raise ReplayError(f"a push needs {n} finite components, got {list(p.dx)}")
        if not (math.isfinite(p.t) and p.t >= 0):
            raise ReplayError(f"a push time must be >= 0 seconds, got {p.t}")
        step = math.ceil(p.t / dt - 1e-9)
        if step > steps:
            raise ReplayError(
                f"a push at t = {p.t} s is after the end of the replay ({steps * dt:.6g} s)"
            )
        rows.append((step, p.agent, np.concatenate([dx, np.zeros(n_state - n)])))
    rows.sort(key=lambda r: r[0])
    return PushTable(
        step=np.array([r[0] for r in rows], dtype=np.int64),
        agent=np.array([r[1] for r in rows], dtype=np.int64),
        dx=np.array([r[2] for r in rows], dtype=float).reshape(len(rows), n_state),
    )


def rollout_packed(
    packed: PackedTeam,
    x0: np.ndarray,
    z0: np.ndarray,
    lns0: np.ndarray,
    duration: float,
    dt: float,
    pushes: Sequence[Push] = (),
    beside: Callable[[], None] | None = None,
) -> Rollout:
    """Integrate the packed team from (x0, z0 (N, n), lns0 (N,)) for ``duration`` [s] at
    ``dt`` [s], applying ``pushes``. beside: called once just before the compiled loop starts
    (the native library's loop releases the GIL: a thread the caller starts there runs its
    Python beside the loop instead of delaying the preparation before it)."""
    if not (np.isfinite(dt) and dt > 0):
        raise ReplayError(f"dt must be > 0 seconds, got {dt}")
    if not (np.isfinite(duration) and duration > 0):
        raise ReplayError(f"duration must be > 0 seconds, got {duration}")
    steps = round(duration / dt)
    if steps < 1:
        raise ReplayError(f"duration {duration} s is shorter than one step of {dt} s")
    if steps > 50_000_000:
        raise ReplayError(f"{steps} steps is too many; use a larger --dt or a shorter --duration")
    if packed.fastest_rate * dt > RK4_STEP_LIMIT:
        limit = RK4_STEP_LIMIT / packed.fastest_rate
        raise ReplayError(
            f"the control step dt = {dt:g} s is too large for these gains: the team's fastest "
            f"mode decays at up to {packed.fastest_rate:.4g} 1/s (kappa_max, handover rate and "
            f"link weights), and RK4 needs dt <= {limit:.3g} s; use a smaller dt, or lower "
            "kappa_max or the handover rate"
        )
    N, n = packed.n_agents, packed.n_dims
    T = steps + 1
    out = Outputs(
        x=np.empty((T, N, n)),
        xd=np.empty((T, N, n)),
        c=np.empty((T, N, n)),
        lns=np.empty((T, N)),
        sigma=np.empty((T, N)),
        kappa=np.empty((T, N)),
        eta=np.empty((T, N)),
        leader=np.empty(T, dtype=np.int64),
    )
    x, z, lns = (np.array(a, dtype=float, order="C") for a in (x0, z0, lns0))
    pt = _push_table(pushes, N, packed.n_pos or n, float(dt), steps, n)
    if beside is not None:
        beside()
    # no leader yet, the scratch made in the kernel, the pose terms only for pose links
    _LOOP(
        x, z, lns, None, packed.agents, packed.links, packed.gains, pt, packed.need_sigma,
        float(dt), steps, out, None, None, None, None, None, None, None,
        True if packed.links.any_pose else None,
    )  # fmt: skip
    return Rollout(
        t=dt * np.arange(T),
        x=out.x,
        xd=out.xd,
        phase=np.exp(out.lns),
        sigma_hat=out.sigma,
        kappa=out.kappa,
        eta=out.eta,
        c=out.c,
        leader=out.leader,
    )


def rollout(
    agents: Sequence[AgentDynamics],
    coop: Cooperation,
    x0: np.ndarray,
    z0: np.ndarray,
    goal: np.ndarray,
    duration: float,
    dt: float = 1e-3,
    pushes: Sequence[Push] = (),
    goal_rot: np.ndarray | None = None,
    beside: Callable[[], None] | None = None,
) -> Rollout:
    """Cooperative rollout of eqs. (4)-(6). x0, z0, goal: (N, n); duration, dt [s]; goal_rot
    (N, 3, 3): the goal rotations when the state ends with rotation coordinates (``pack_team``);
    beside: ``rollout_packed``'s.

    Each agent's phase starts at its own s0 (ln s0 from its DmpParams).
    """
    packed = pack_team(agents, coop, goal, goal_rot)
    lns0 = np.array([np.log(a.params.s0) for a in agents])
    return rollout_packed(packed, x0, z0, lns0, duration, dt, pushes, beside)


def warm_up(pose: bool = False) -> float:
    """Compile (or load from cache) the rollout kernel of a team without pose links, or with
    ``pose`` that of a team with them (``rollout_kernel._loop``: the pose terms are compiled
    only into the second); returns the time it took [s]."""
    from gpdmp_cli.core.gp.phase_table import PhaseTable

    t0 = time.perf_counter()
    one = np.ones((2, 1))
    tb = PhaseTable(
        lo=-1.0,
        h=1.0,
        mean=one * 0,
        dmean=one * 0,
        std=one,
        dstd=one * 0,
        tail_lo_mean=np.zeros(1),
        tail_lo_std=np.ones(1),
        tail_hi_mean=np.zeros(1),
        tail_hi_std=np.ones(1),
        noise_std=np.full(1, 0.1),
        signal_std=np.ones(1),
    )
    coop = Cooperation(
        n_agents=1,
        links=np.zeros((0, 2), dtype=np.int64),
        distance=np.zeros(0),
        weight=np.zeros(0),
        scheme="none",
    )
    packed = pack_team([AgentDynamics(DmpParams(), tb)], coop, np.zeros((1, 1)))
    # the same arrays for both: a pose-link kernel on a team without one takes none of its terms
    team = replace(packed, links=packed.links._replace(any_pose=pose))
    rollout_packed(team, np.zeros((1, 1)), np.zeros((1, 1)), np.zeros(1), 0.002, 0.001)
    return time.perf_counter() - t0
