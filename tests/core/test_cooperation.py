"""Tests of gpdmp_cli.core.team.cooperation (coupling eq. (7), kappa/eta schemes eqs. (12)-(16)) and
of its compiled twin inside the rollout."""

from __future__ import annotations

import functools
import itertools

import numpy as np
import pytest
from examples import examples
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from gpdmp_cli.core.dmp.dmp import DmpParams
from gpdmp_cli.core.gp import gp
from gpdmp_cli.core.gp.gp import Hyper
from gpdmp_cli.core.gp.phase_table import PhaseTable
from gpdmp_cli.core.gp.predictor import table_from_gp
from gpdmp_cli.core.team.cooperation import (
    CERTAIN_SUM,
    Cooperation,
    coupling,
    gains,
    normalised_sigma,
)
from gpdmp_cli.core.team.rollout import AgentDynamics, rollout
from gpdmp_cli.errors import ReplayError

SCHEMES = ["none", "constant", "dynamic", "leader"]


def _coop(N: int, links=(), distance=(), weight=None, **kw) -> Cooperation:
    L = len(links)
    return Cooperation(
        n_agents=N,
        links=np.array(links, dtype=np.int64).reshape(L, 2),
        distance=np.array(distance, dtype=float).reshape(L),
        weight=np.ones(L) if weight is None else np.array(weight, dtype=float),
        **kw,
    )


# --- coupling term, eq. (7) -------------------------------------------------------------------


def test_coupling_matches_hand_computation_for_three_agents() -> None:
    # x0 = (0, 0), x1 = (3, 4), x2 = (6, 0): |x0 - x1| = 5, |x1 - x2| = 5, |x0 - x2| = 6.
    x = np.array([[0.0, 0.0], [3.0, 4.0], [6.0, 0.0]])
    coop = _coop(3, [(0, 1), (1, 2), (0, 2)], [4.0, 6.0, 5.0], [1.0, 2.0, 0.5])
    # link 0-1: too far by 1, unit (x0 - x1)/5 = (-0.6, -0.8): c0 += (0.6, 0.8), c1 -= (0.6, 0.8)
    # link 1-2: too close by 1, w = 2, unit (x1 - x2)/5 = (-0.6, 0.8): c1 += 2 (-0.6, 0.8),
    #           c2 -= 2 (-0.6, 0.8)
    # link 0-2: too far by 1, w = 0.5, unit (-1, 0): c0 += (0.5, 0), c2 -= (0.5, 0)
    expected = np.array([[1.1, 0.8], [-1.8, 0.8], [0.7, -1.6]])
    c = coupling(x, coop)
    assert_allclose(c, expected, rtol=0, atol=1e-14)  # a few roundings of O(1) numbers
    # each link acts on its two agents with equal and opposite pushes
    assert_allclose(c.sum(axis=0), 0.0, atol=1e-14)


def test_coupling_vanishes_in_formation_and_restores_it() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(4, 3))
    links = [(0, 1), (1, 2), (2, 3), (0, 3)]
    d = [float(np.linalg.norm(x[i] - x[j])) for i, j in links]
    assert_allclose(coupling(x, _coop(4, links, d)), 0.0, atol=1e-14)
    # Stretch every link: a small step along c reduces every |d_ij error| (gradient descent on
    # 1/2 sum w (|x_i - x_j| - d)^2, whose negative gradient c is).
    coop = _coop(4, links, [0.5 * v for v in d])

    def energy(y: np.ndarray) -> float:
        return sum(
            0.5 * (np.linalg.norm(y[i] - y[j]) - dd) ** 2
            for (i, j), dd in zip(links, coop.distance, strict=True)
        )

    c = coupling(x, coop)
    eps = 1e-6
    grad = np.zeros_like(x)
    for i, k in itertools.product(range(4), range(3)):
        e = np.zeros_like(x)
        e[i, k] = eps
        grad[i, k] = (energy(x + e) - energy(x - e)) / (2 * eps)
    # central differences: error ~eps^2 |E'''| ~1e-12, rounding ~1e-16 |E| / eps ~1e-10
    assert_allclose(c, -grad, rtol=1e-7, atol=1e-8)


def test_coincident_agents_get_a_finite_push_apart() -> None:
    x = np.array([[1.0, 2.0], [1.0, 2.0]])
    coop = _coop(2, [(0, 1)], [3.0], [2.0])
    c = coupling(x, coop)
    assert np.all(np.isfinite(c))
    # the guard's direction is +e1 for agent i, -e1 for agent j, magnitude w d
    assert_allclose(c, [[6.0, 0.0], [-6.0, 0.0]], rtol=1e-15)
    y = x + 1e-3 * c
    assert np.linalg.norm(y[0] - y[1]) > 0.0  # they separate


# --- kappa and eta schemes, eqs. (13)-(16) ----------------------------------------------------


def test_none_and_constant_schemes() -> None:
    sig = np.array([0.1, 0.9, 0.5])
    kappa, eta = gains(sig, _coop(3, scheme="none", kappa_max=15.0))
    assert kappa.tolist() == [0.0, 0.0, 0.0] and eta.tolist() == [0.0, 0.0, 0.0]
    coop = _coop(3, scheme="constant", kappa_max=15.0, eta=0.002)
    kappa, eta = gains(sig, coop)
    assert_allclose(kappa, [5.0, 5.0, 5.0], rtol=1e-15)  # kappa_max / N
    assert_allclose(eta, [0.002] * 3, rtol=1e-15)  # eta_scheme "constant"


@settings(max_examples=examples(60), deadline=None)
@given(
    st.lists(st.floats(0.0, 1.0), min_size=1, max_size=6),
    st.floats(0.1, 100.0),
)
def test_dynamic_team_shares_sum_to_kappa_max(sig: list[float], kappa_max: float) -> None:
    """Eq. (15): with team normalisation sum_i kappa_i = kappa_max whatever the sigma_hat."""
    s = np.array(sig)
    coop = _coop(len(sig), scheme="dynamic", kappa_max=kappa_max)
    kappa, _ = gains(s, coop)
    assert np.all(kappa >= 0.0)
    assert_allclose(kappa.sum(), kappa_max, rtol=1e-12)  # a division and a sum: rounding
    if s.sum() >= CERTAIN_SUM:
        # eq. (16), N-agent form; atol for subnormal sigma_hat, where rtol is meaningless
        assert_allclose(kappa, kappa_max * s / s.sum(), rtol=1e-12, atol=1e-300)


def test_dynamic_equal_shares_when_everyone_is_certain() -> None:
    coop = _coop(4, scheme="dynamic", kappa_max=20.0)
    for sig in (np.zeros(4), np.full(4, 1e-11), np.array([0.0, 2e-10, 0.0, 1e-10])):
        kappa, _ = gains(sig, coop)
        assert_allclose(kappa, [5.0] * 4, rtol=1e-15)


@settings(max_examples=examples(60), deadline=None)
@given(
    st.lists(st.floats(0.01, 1.0), min_size=2, max_size=5),
    st.integers(0, 4),
    st.floats(0.05, 0.95),
)
def test_dynamic_kappa_decreases_with_own_knowledge(
    sig: list[float], who: int, factor: float
) -> None:
    """First bullet under eq. (13): the more an agent knows (lower sigma_hat), the less it
    follows the others: kappa_i is increasing in sigma_hat_i, the others' fixed."""
    s = np.array(sig)
    i = who % len(sig)
    coop = _coop(len(sig), scheme="dynamic", kappa_max=10.0, eta_scheme="dynamic", eta_max=0.01)
    k_before, e_before = gains(s, coop)
    s2 = s.copy()
    s2[i] *= factor  # agent i learns: its uncertainty drops
    k_after, e_after = gains(s2, coop)
    assert k_after[i] < k_before[i]
    assert e_after[i] < e_before[i]  # eta (13) has the same shape


def test_leader_scheme() -> None:
    coop = _coop(4, scheme="leader", kappa_max=20.0, eta_scheme="dynamic", eta_max=0.004)
    kappa, eta = gains(np.array([0.7, 0.2, 0.9, 0.4]), coop)
    assert kappa.tolist() == [20.0, 0.0, 20.0, 20.0]  # eq. (14): the leader has kappa_L = 0
    assert_allclose(eta, [0.004, 0.0, 0.004, 0.004], rtol=1e-15)
    # ties: the lowest index leads
    kappa, _ = gains(np.array([0.5, 0.1, 0.1, 0.3]), coop)
    assert kappa.tolist() == [20.0, 0.0, 20.0, 20.0]


def test_neighbours_normalisation_on_a_chain() -> None:
    # chain 0 - 1 - 2 - 3: agent i normalises over itself and its neighbours
    coop = _coop(
        4,
        [(0, 1), (1, 2), (2, 3)],
        [1.0] * 3,
        scheme="dynamic",
        kappa_max=8.0,
        normalize="neighbours",
    )
    s = np.array([0.2, 0.4, 0.1, 0.3])
    expected = 8.0 * np.array(
        [0.2 / (0.2 + 0.4), 0.4 / (0.2 + 0.4 + 0.1), 0.1 / (0.4 + 0.1 + 0.3), 0.3 / (0.1 + 0.3)]
    )
    assert_allclose(gains(s, coop)[0], expected, rtol=1e-14)
    # everyone certain: equal shares within each neighbourhood (sizes 2, 3, 3, 2)
    assert_allclose(gains(np.zeros(4), coop)[0], 8.0 * np.array([1 / 2, 1 / 3, 1 / 3, 1 / 2]))


def test_eta_schemes() -> None:
    s = np.array([0.2, 0.6])
    coop = _coop(2, scheme="dynamic", kappa_max=10.0, eta=0.001, eta_scheme="constant")
    assert_allclose(gains(s, coop)[1], [0.001, 0.001], rtol=1e-15)
    coop = _coop(2, scheme="dynamic", kappa_max=10.0, eta_scheme="dynamic", eta_max=0.004)
    # eta_i = eta_max kappa_i / kappa_max
    assert_allclose(gains(s, coop)[1], [0.001, 0.003], rtol=1e-14)


def test_normalised_sigma() -> None:
    sn = np.array([0.01, 0.1])
    sf = np.array([1.0, 2.0])
    # dim 0 at (0.01 + 0.99/2): 0.5; dim 1 clipped below (0.05 < sn) -> 0: mean 0.25
    assert_allclose(normalised_sigma(np.array([0.505, 0.05]), sn, sf), 0.25, rtol=1e-14)
    # prior std sqrt(sf^2 + sn^2) > sf clips to 1
    prior = np.sqrt(sf**2 + sn**2)
    assert_allclose(normalised_sigma(prior, sn, sf), 1.0, rtol=1e-15)
    assert_allclose(normalised_sigma(sn, sn, sf), 0.0, atol=1e-15)


def test_invalid_settings_raise() -> None:
    with pytest.raises(ReplayError, match="unknown cooperation scheme 'fast'"):
        _coop(2, scheme="fast")
    with pytest.raises(ReplayError, match="unknown normalize 'all'"):
        _coop(2, normalize="all")
    with pytest.raises(ReplayError, match="unknown eta_scheme 'x'"):
        _coop(2, eta_scheme="x")
    with pytest.raises(ReplayError, match=r"outside 0\.\.1"):
        _coop(2, [(0, 2)], [1.0])
    with pytest.raises(ReplayError, match=r"links must be \(L, 2\)"):
        Cooperation(2, np.zeros((1, 3), dtype=np.int64), np.ones(1), np.ones(1))


# --- the compiled twin inside the rollout -----------------------------------------------------

#: each agent is taught in a different window of log-phase, so that sigma_hat rises and falls
#: and the ranking of the agents (the leader) changes during the run
WINDOWS = [(-0.8, 0.0), (-2.0, -0.6), (-3.2, -1.8), (-0.4, -0.1)]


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


def _links(N: int) -> list[tuple[int, int]]:
    return {1: [], 2: [(0, 1)], 3: [(0, 1), (1, 2)], 4: [(0, 1), (1, 2), (2, 3), (0, 3)]}[N]


COMBOS = [
    (scheme, normalize, eta_scheme)
    for scheme in SCHEMES
    for normalize in (["team", "neighbours"] if scheme == "dynamic" else ["team"])
    for eta_scheme in ["constant", "dynamic"]
]


@pytest.mark.parametrize("N", [1, 2, 3, 4])
@pytest.mark.parametrize("n", [1, 2, 3])
@pytest.mark.parametrize("combo", COMBOS, ids=lambda c: "-".join(c))
def test_rollout_gains_and_coupling_match_reference(
    combo: tuple[str, str, str], n: int, N: int
) -> None:
    scheme, normalize, eta_scheme = combo
    rng = np.random.default_rng(N * 10 + n)
    links = _links(N)
    coop = _coop(
        N,
        links,
        rng.uniform(0.5, 2.0, len(links)),
        rng.uniform(0.5, 1.5, len(links)),
        scheme=scheme,
        kappa_max=5.0 * N,
        normalize=normalize,
        eta=0.05,
        eta_scheme=eta_scheme,
        eta_max=0.08,
    )
    # gamma = 1: the phase crosses all data windows within the 4 s replay
    agents = [
        AgentDynamics(DmpParams(alpha=1.0, beta=0.25, gamma=1.0 + 0.1 * i), _table(i, n))
        for i in range(N)
    ]
    x0 = rng.normal(scale=2.0, size=(N, n))
    goal = rng.normal(scale=2.0, size=(N, n))
    ro = rollout(agents, coop, x0, np.zeros((N, n)), goal, duration=4.0, dt=0.02)
    T = ro.t.shape[0]
    assert T == 201

    # sigma_hat: the compiled interpolation and normalisation vs the numpy table
    for i, a in enumerate(agents):
        _, std = a.table.evaluate(np.log(ro.phase[:, i]))
        ref = normalised_sigma(std, a.table.noise_std, a.table.signal_std)
        # same cubic, same arithmetic; ln(exp(s~)) of the recorded phase adds ~1e-16
        assert_allclose(ro.sigma_hat[:, i], ref, rtol=1e-10, atol=1e-12)

    ref_kappa = np.empty((T, N))
    ref_eta = np.empty((T, N))
    ref_c = np.empty((T, N, n))
    for k in range(T):
        ref_kappa[k], ref_eta[k] = gains(ro.sigma_hat[k], coop)
        ref_c[k] = coupling(ro.x[k], coop)
    # The same formulas in float64; the compiled code multiplies in a different order
    # (w (d - l) x / d vs w x / d (d - l)): a few roundings, ~1e-15 relative.
    assert_allclose(ro.kappa, ref_kappa, rtol=1e-12, atol=1e-12 * coop.kappa_max)
    assert_allclose(ro.eta, ref_eta, rtol=1e-12, atol=1e-15)
    scale = max(1.0, float(np.max(np.abs(ref_c))))
    assert_allclose(ro.c, ref_c, rtol=1e-12, atol=1e-12 * scale)

    # the test exercises what it claims: coupling present, sigma_hat and the leader varying
    if N > 1:
        assert np.max(np.abs(ro.c)) > 1e-3
        assert np.ptp(ro.sigma_hat) > 0.3
    if scheme == "dynamic" and normalize == "team":
        assert_allclose(ro.kappa.sum(axis=1), coop.kappa_max, rtol=1e-12)  # eq. (15)
    if scheme == "leader" and N > 1:
        assert len(set(ro.leader.tolist())) > 1
