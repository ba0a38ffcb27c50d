"""Tests of gpdmp's extensions of the paper's cooperation: the displacement formation, the
velocity hand-over, the certainty floor, pushes, and the per-link metrics; the compiled loop
against the numpy twin (tests/core/reference_rollout.py) for every new term."""

from __future__ import annotations

import functools
import itertools

import numpy as np
import pytest
from examples import examples
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from reference_rollout import reference_rollout

from gpdmp_cli.core.dmp.dmp import DmpParams
from gpdmp_cli.core.gp import gp
from gpdmp_cli.core.gp.gp import Hyper
from gpdmp_cli.core.gp.phase_table import PhaseTable
from gpdmp_cli.core.gp.predictor import table_from_gp
from gpdmp_cli.core.team.cooperation import (
    Cooperation,
    coupling,
    gains,
    handover,
    leader_sequence,
    next_leader,
    offsets_along,
)
from gpdmp_cli.core.team.rollout import AgentDynamics, Push, rollout
from gpdmp_cli.core.team.team_metrics import link_errors, push_recovery
from gpdmp_cli.errors import ReplayError


def _coop(N: int, links=(), **kw) -> Cooperation:
    L = len(links)
    kw.setdefault("distance", np.ones(L))
    kw.setdefault("weight", np.ones(L))
    return Cooperation(n_agents=N, links=np.array(links, dtype=np.int64).reshape(L, 2), **kw)


# --- displacement coupling --------------------------------------------------------------------


def test_displacement_coupling_is_the_negative_gradient_of_its_energy() -> None:
    """c = -grad 1/2 sum w ‖(x_j - x_i) - r‖^2, r = offset = desired x_second - x_first."""
    rng = np.random.default_rng(1)
    x = rng.normal(size=(3, 3))
    links = [(0, 1), (1, 2), (0, 2)]
    off = rng.normal(size=(3, 3))
    w = np.array([1.0, 2.0, 0.5])
    coop = _coop(3, links, weight=w, formation=("displacement",) * 3, offset=off)

    def energy(y: np.ndarray) -> float:
        return sum(
            0.5 * wk * float(np.sum((y[j] - y[i] - r) ** 2))
            for (i, j), r, wk in zip(links, off, w, strict=True)
        )

    eps = 1e-6
    grad = np.zeros_like(x)
    for i, k in itertools.product(range(3), range(3)):
        e = np.zeros_like(x)
        e[i, k] = eps
        grad[i, k] = (energy(x + e) - energy(x - e)) / (2 * eps)
    # a quadratic: central differences are exact up to rounding ~1e-16 |E| / eps ~ 1e-10
    assert_allclose(coupling(x, coop), -grad, rtol=0, atol=1e-8)
    # zero in formation, whatever the rotation of a distance formation would allow
    y = np.array([[0.0, 0, 0], [0, 0, 0], [0, 0, 0]])
    y[1] = y[0] + off[0]
    y[2] = y[1] + off[1]
    coop2 = _coop(2, [(0, 1)], formation=("displacement",), offset=off[:1])
    assert_allclose(coupling(y[:2], coop2), 0.0, atol=1e-15)


def test_distance_and_displacement_differ_across_the_link() -> None:
    """Two agents 1 apart along x; the second moved 0.1 along y. The distance barely changed
    (second order), so eq. (7) hardly pulls; the displacement form pulls it back fully."""
    x = np.array([[0.0, 0.0], [1.0, 0.1]])
    dist = _coop(2, [(0, 1)], formation=("distance",))
    disp = _coop(2, [(0, 1)], formation=("displacement",), offset=np.array([[1.0, 0.0]]))
    c_dist, c_disp = coupling(x, dist), coupling(x, disp)
    assert_allclose(c_disp, [[0.0, 0.1], [0.0, -0.1]], atol=1e-15)  # w ((x_j - x_i) - r)
    # |x1 - x0| - 1 = 0.005: the distance pull is 20x weaker, and mostly along x
    assert np.linalg.norm(c_dist[1]) < 0.06 * np.linalg.norm(c_disp[1])


def test_offsets_along_the_starts() -> None:
    starts = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0], [3.0, 4.0, 0.0]])
    off = offsets_along(starts, np.array([[0, 1], [1, 2]]), np.array([10.0, 2.0]))
    assert_allclose(off[0], [6.0, 8.0, 0.0], rtol=1e-15)  # 10 along (3, 4)/5
    assert_allclose(off[1], [2.0, 0.0, 0.0], rtol=1e-15)  # coincident: the first axis


def test_cooperation_validates_formation_settings() -> None:
    with pytest.raises(ReplayError, match="displacement link needs its offset"):
        _coop(2, [(0, 1)], formation=("displacement",))
    with pytest.raises(ReplayError, match="one of"):
        _coop(2, [(0, 1)], formation=("rigid",))
    with pytest.raises(ReplayError, match="handover_rate must be a finite number >= 0"):
        _coop(2, [(0, 1)], handover_rate=-1.0)
    with pytest.raises(ReplayError, match=r"offset must be \(L, n\)"):
        _coop(2, [(0, 1)], formation=("displacement",), offset=np.array([[np.nan, 0.0]]))
    assert _coop(2, [(0, 1)]).paper_mode
    assert not _coop(2, [(0, 1)], certainty_floor=0.01).paper_mode


# --- velocity hand-over -----------------------------------------------------------------------


def test_handover_pulls_an_uncertain_agent_towards_its_neighbours() -> None:
    x = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    z = np.array([[1.0, 2.0], [0.0, 0.0], [0.0, -1.0]])
    sig = np.array([1.0, 0.0, 0.5])
    off = np.array([[1.0, 0.0], [0.0, 1.0]])
    coop = _coop(
        3, [(0, 1), (1, 2)], weight=np.array([2.0, 1.0]), formation=("displacement",) * 2,
        offset=off, handover_rate=3.0, scheme="constant",
    )  # fmt: skip
    h = handover(x, z, sig, coop)
    # agent 0: 3 * 1.0 * 2 (z1 - z0); agent 1: sigma_hat 0, nothing; agent 2: 3 * 0.5 (z1 - z2)
    assert_allclose(h, [[-6.0, -12.0], [0.0, 0.0], [0.0, 1.5]], rtol=1e-15)
    # a distance link hands over the velocity along the link only: link 0 is along x
    dist = _coop(2, [(0, 1)], handover_rate=3.0, scheme="constant")
    h2 = handover(x[:2], z[:2], np.ones(2), dist)
    assert_allclose(h2, [[-3.0, 0.0], [3.0, 0.0]], atol=1e-15)
    # no cooperation: no hand-over
    assert np.all(handover(x[:2], z[:2], np.ones(2), _coop(2, [(0, 1)], scheme="none",
                                                      handover_rate=3.0)) == 0)  # fmt: skip


# --- certainty floor --------------------------------------------------------------------------


def test_certainty_floor_stops_the_swaps_and_keeps_a_clear_leader() -> None:
    coop0 = _coop(2, [(0, 1)], kappa_max=10.0)
    coop = _coop(2, [(0, 1)], kappa_max=10.0, certainty_floor=0.01)
    # both certain, the roles swap with sigma_hat's rounding-level noise under eq. (16) ...
    for sig in (np.array([1e-4, 2e-4]), np.array([2e-4, 1e-4])):
        k0, _ = gains(sig, coop0)
        k, _ = gains(sig, coop)
        assert abs(k0[0] - k0[1]) > 3.0
        # ... and share ~equally with the floor: within 1 % of kappa_max / 2
        assert_allclose(k, 5.0, rtol=0.01)
    # one clearly uncertain: the paper's behaviour, the certain one follows with ~eps kappa_max
    k, _ = gains(np.array([1e-4, 1.0]), coop)
    assert k[0] < 0.011 * 10.0 and k[1] > 0.989 * 10.0


def test_leader_hysteresis() -> None:
    sig = np.array([[0.001, 0.5], [0.002, 0.001], [0.003, 0.001], [0.5, 0.001], [0.6, 0.5]])
    # the paper: lowest sigma_hat at every sample
    assert leader_sequence(sig, 0.0).tolist() == [0, 1, 1, 1, 1]
    # with a floor 0.01: the second agent leads only once it is more certain by more than it
    assert leader_sequence(sig, 0.01).tolist() == [0, 0, 0, 1, 1]
    assert next_leader(np.array([0.2, 0.1]), 0, 0.05) == 1
    assert next_leader(np.array([0.2, 0.16]), 0, 0.05) == 0


# --- the compiled loop against the numpy twin -------------------------------------------------

WINDOWS = [(-0.8, 0.0), (-2.0, -0.6), (-3.2, -1.8)]


@functools.cache
def _table(agent: int, n: int) -> PhaseTable:
    rng = np.random.default_rng(100 * agent + n)
    a, b = WINDOWS[agent]
    X = np.linspace(a, b, 25)
    posts = []
    for d in range(n):
        h = Hyper(0.25 + 0.1 * d, 0.5 + d, 0.02 * (1 + d))
        y = h.signal_std * np.sin(3.0 * X + agent + d) + 0.2 * rng.standard_normal(X.shape[0])
        posts.append(gp.posterior(X, y, h))
    return table_from_gp(posts, "log_phase")


CASES = [
    pytest.param(
        (formation, scheme, rho, eps),
        id=f"{formation}-{scheme}-{rho}-{eps}",
        # every term at once in the fast tier; each term alone in the full suite
        marks=() if (rho, eps) == (7.0, 0.05) else pytest.mark.slow,
    )
    for formation in ("displacement", "distance", "mixed")
    for scheme in ("constant", "dynamic", "neighbours", "leader")
    for rho, eps in ((0.0, 0.05), (7.0, 0.0), (7.0, 0.05))
]


@pytest.mark.parametrize("case", CASES)
def test_compiled_rollout_matches_the_numpy_twin(case: tuple[str, str, float, float]) -> None:
    formation, scheme, rho, eps = case
    N, n = 3, 2
    rng = np.random.default_rng(7)
    links = [(0, 1), (1, 2), (0, 2)]
    kinds = {"mixed": ("displacement", "distance", "displacement")}.get(formation, (formation,) * 3)
    coop = _coop(
        N,
        links,
        distance=rng.uniform(0.5, 2.0, 3),
        weight=rng.uniform(0.5, 1.5, 3),
        scheme="dynamic" if scheme == "neighbours" else scheme,
        normalize="neighbours" if scheme == "neighbours" else "team",
        kappa_max=6.0,
        eta=0.05,
        formation=kinds,
        offset=rng.normal(size=(3, n)),
        handover_rate=rho,
        certainty_floor=eps,
    )
    agents = [
        AgentDynamics(DmpParams(alpha=1.0, beta=0.25, gamma=1.0 + 0.1 * i), _table(i, n))
        for i in range(N)
    ]
    x0 = rng.normal(scale=2.0, size=(N, n))
    z0 = rng.normal(size=(N, n))
    goal = rng.normal(scale=2.0, size=(N, n))
    pushes = [Push(1, 1.0, (0.3, -0.2)), Push(2, 2.005, (-0.1, 0.4))]
    ro = rollout(agents, coop, x0, z0, goal, 2.5, 0.025, pushes)
    ref = reference_rollout(agents, coop, x0, z0, goal, 2.5, 0.025, pushes)
    # The same equations and the same RK4 in float64, in a different order of operations:
    # roundings of ~1e-16 carried through 100 smooth steps stay below 1e-11.
    assert_allclose(ro.x, ref["x"], rtol=0, atol=1e-10)
    assert_allclose(ro.xd, ref["xd"], rtol=0, atol=1e-10)
    assert_allclose(np.log(ro.phase), ref["lns"], rtol=0, atol=1e-12)
    assert_allclose(ro.sigma_hat, ref["sigma"], rtol=0, atol=1e-10)
    assert_allclose(ro.kappa, ref["kappa"], rtol=0, atol=1e-9)
    assert_allclose(ro.eta, ref["eta"], rtol=0, atol=1e-12)
    assert_allclose(ro.c, ref["c"], rtol=0, atol=1e-10)
    assert np.array_equal(ro.leader, leader_sequence(ro.sigma_hat, eps))
    # the pushes happened at the first step at or after their time: t = 1.0 and 2.025
    for p, k in ((pushes[0], 40), (pushes[1], 81)):
        jump = ro.x[k, p.agent] - ro.x[k - 1, p.agent]
        assert_allclose(jump, p.dx, atol=0.05)  # the push, plus one step of motion
    # the test exercises what it claims
    assert np.ptp(ro.sigma_hat) > 0.3
    if scheme == "leader":
        assert len(set(ro.leader.tolist())) > 1


# --- Proposition 1, extended ------------------------------------------------------------------


@settings(max_examples=examples(25), deadline=None)
@given(
    st.integers(2, 4),
    st.sampled_from(["chain", "complete"]),
    st.sampled_from(["constant", "dynamic"]),
    st.floats(0.0, 50.0),
    st.floats(0.0, 0.2),
    st.integers(0, 2**32 - 1),
)
def test_proposition_1_with_displacement_formation_and_handover(
    N: int, graph: str, scheme: str, rho: float, eps: float, seed: int
) -> None:
    """With displacement links, the hand-over, any certainty floor and goals consistent with
    the offsets (g_j - g_i = offset), every agent converges to its goal (docs/model.md,
    "Carrying an object": beyond the data f = 0 and every sigma_hat = 1, and
    V = 1/2 alpha beta ‖x - g‖^2 + 1/2 ‖z‖^2 decreases for equal kappa)."""
    rng = np.random.default_rng(seed)
    links = [(i, i + 1) for i in range(N - 1)]
    if graph == "complete":
        links = [(i, j) for i in range(N) for j in range(i + 1, N)]
    n = 2
    goal = rng.uniform(-3.0, 3.0, size=(N, n))
    offset = np.array([goal[j] - goal[i] for i, j in links])
    coop = _coop(
        N, links, weight=rng.uniform(0.5, 2.0, len(links)), scheme=scheme, kappa_max=5.0 * N,
        formation=("displacement",) * len(links), offset=offset, handover_rate=rho,
        certainty_floor=eps,
    )  # fmt: skip
    agents = [
        AgentDynamics(DmpParams(alpha=2.0, beta=0.5, gamma=1.0), _table(i % 3, n)) for i in range(N)
    ]
    x0 = rng.uniform(-3.0, 3.0, size=(N, n))
    z0 = rng.normal(size=(N, n))
    ro = rollout(agents, coop, x0, z0, goal, 40.0, 0.002)  # within the RK4 step limit
    move = float(np.max(np.linalg.norm(x0 - goal, axis=1))) + 1.0
    # critically damped at w = alpha / (2 tau) = 1/s: after the ~5 s of data the residual is
    # ~(1 + w t) e^(-w t) ~ 1e-14 of the move 35 s later; 1e-6 leaves room for the coupling
    assert np.max(np.linalg.norm(ro.x[-1] - goal, axis=1)) <= 1e-6 * move
    assert np.all(ro.sigma_hat[-1] == 1.0)  # beyond the data: the prior, sigma_hat = 1


# --- pushes and link metrics ------------------------------------------------------------------


def test_a_push_is_recovered_and_measured() -> None:
    """Two agents in formation; one is pushed by (0, 0.2): the displacement error jumps to 0.2
    and decays with the coupling, and the metrics say when it recovered."""
    p = DmpParams(alpha=1.0, beta=0.25, gamma=0.5)
    X = np.linspace(-1.0, 0.0, 20)
    rest = table_from_gp([gp.posterior(X, np.zeros(20), Hyper(0.2, 1.0, 0.01))] * 2, "log_phase")
    agents = [AgentDynamics(p, rest)] * 2  # f = 0: at their goals they stay put
    off = np.array([[1.0, 0.0]])
    coop = _coop(2, [(0, 1)], formation=("displacement",), offset=off, scheme="constant",
                 kappa_max=4.0, handover_rate=5.0)  # fmt: skip
    x0 = np.array([[0.0, 0.0], [1.0, 0.0]])
    ro = rollout(agents, coop, x0, np.zeros((2, 2)), x0, 10.0, 0.01, [Push(1, 2.0, (0.0, 0.2))])
    err = link_errors(ro.x, coop).displacement[:, 0]
    k0 = 200
    assert err[k0 - 1] < 1e-12 and err[k0] == pytest.approx(0.2, abs=1e-12)
    peak, rec = push_recovery(ro.t, err, k0, ro.t.shape[0])
    assert peak == pytest.approx(0.2, abs=1e-12)
    # kappa = 2 per agent, each link pulls both: the error decays at 2 kappa = 4/s, so it is
    # below 5 % after ln(20)/4 = 0.75 s (the springs hold the agents at their goals meanwhile)
    assert rec is not None and 0.6 < rec < 0.9
    assert err[k0 + round(rec / 0.01)] < 0.05 * 0.2 + 1e-12
    # a push that is never recovered: no coupling
    none = _coop(2, [(0, 1)], formation=("displacement",), offset=off, scheme="none")
    moved = x0 + np.array([[0.0, 0.0], [0.0, 0.2]])  # the second agent's goal moved away
    ro2 = rollout(agents, none, x0, np.zeros((2, 2)), moved, 3.0, 0.01)
    err2 = link_errors(ro2.x, none).displacement[:, 0]
    assert push_recovery(ro2.t, err2, 100, ro2.t.shape[0])[1] is None


def test_link_errors_and_tilt() -> None:
    off = np.array([[0.4, 0.0, 0.0]])
    coop = _coop(2, [(0, 1)], distance=np.array([0.4]), offset=off)
    ang = np.radians([0.0, 1.0, 30.0])
    x = np.zeros((3, 2, 3))
    x[:, 1, 0] = 0.4 * np.cos(ang)
    x[:, 1, 2] = 0.4 * np.sin(ang)  # rotated about y, distance kept
    le = link_errors(x, coop)
    assert_allclose(le.distance[:, 0], 0.0, atol=1e-15)
    assert_allclose(le.tilt_deg[:, 0], [0.0, 1.0, 30.0], rtol=1e-12, atol=1e-12)
    assert_allclose(le.displacement[:, 0], 2 * 0.4 * np.sin(ang / 2), rtol=1e-12, atol=1e-15)
    assert np.array_equal(le.own, le.distance)  # a distance link's own error
    # 1-D: no tilt
    coop1 = _coop(2, [(0, 1)], distance=np.array([1.0]), offset=np.array([[1.0]]))
    le1 = link_errors(np.array([[[0.0], [1.5]]]), coop1)
    assert np.isnan(le1.tilt_deg).all() and le1.displacement[0, 0] == pytest.approx(0.5)


def test_the_step_is_checked_against_the_gains() -> None:
    agents = [AgentDynamics(DmpParams(), _table(i, 1)) for i in range(2)]
    coop = _coop(2, [(0, 1)], kappa_max=10.0, handover_rate=20.0, scheme="constant")
    z = np.zeros((2, 1))
    # rate bound 0.1 + max(10, 20) * (1 + 1) = 40.1 1/s: dt <= 2.5 / 40.1 = 0.0623 s
    with pytest.raises(ReplayError, match=r"dt = 0.1 s is too large.*dt <= 0.0623 s"):
        rollout(agents, coop, z, z, z + 1, 10.0, 0.1)
    rollout(agents, coop, z, z, z + 1, 10.0, 0.06)
    with pytest.raises(ReplayError, match="after the end of the replay"):
        rollout(agents, coop, z, z, z, 1.0, 0.01, [Push(0, 2.0, (0.1,))])
    with pytest.raises(ReplayError, match="1 finite components"):
        rollout(agents, coop, z, z, z, 1.0, 0.01, [Push(0, 0.5, (0.1, 0.2))])
