"""Tests of gpdmp_cli.core.team.rollout: the compiled cooperative RK4 rollout of eqs. (4)-(6)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from gpdmp_cli.config import config_from_text
from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.core.dmp.dmp import DmpParams
from gpdmp_cli.core.gp import gp
from gpdmp_cli.core.gp.gp import Hyper
from gpdmp_cli.core.gp.phase_table import PhaseTable
from gpdmp_cli.core.gp.predictor import table_from_gp
from gpdmp_cli.core.team.cooperation import Cooperation, leader_sequence
from gpdmp_cli.core.team.replay import replay
from gpdmp_cli.core.team.rollout import AgentDynamics, Rollout, rollout
from gpdmp_cli.errors import GpdmpError, ReplayError
from gpdmp_cli.pipeline.train import train_team


def _zero_table(n: int, sf: float = 1.0, sn: float = 0.01) -> PhaseTable:
    """f = 0 everywhere and the prior std: an agent that knows nothing (a pure spring-damper)."""
    G = 3
    prior = np.full(n, np.hypot(sf, sn))
    return PhaseTable(
        lo=-1.0,
        h=0.5,
        mean=np.zeros((G, n)),
        dmean=np.zeros((G, n)),
        std=np.tile(prior, (G, 1)),
        dstd=np.zeros((G, n)),
        tail_lo_mean=np.zeros(n),
        tail_lo_std=prior,
        tail_hi_mean=np.zeros(n),
        tail_hi_std=prior,
        noise_std=np.full(n, sn),
        signal_std=np.full(n, sf),
    )


def _coop(N: int, links, distance, **kw) -> Cooperation:
    L = len(links)
    return Cooperation(
        n_agents=N,
        links=np.array(links, dtype=np.int64).reshape(L, 2),
        distance=np.array(distance, dtype=float).reshape(L),
        weight=np.ones(L),
        **kw,
    )


NO_LINKS = dict(links=[], distance=[])


def test_single_agent_is_the_critically_damped_spring() -> None:
    """f = 0, no links: x(t) = g + (x0 - g)(1 + w t) e^(-w t), w = alpha / (2 tau) (beta = alpha/4);
    the open-loop phase is s0 exp(-gamma t / tau)."""
    p = DmpParams(alpha=0.8, beta=0.2, gamma=0.3, tau=2.0, s0=0.5)
    x0 = np.array([[1.0, -3.0]])
    goal = np.array([[4.0, 2.0]])
    ro = rollout(
        [AgentDynamics(p, _zero_table(2))],
        _coop(1, scheme="none", **NO_LINKS),
        x0,
        np.zeros((1, 2)),
        goal,
        duration=40.0,
        dt=0.01,
    )
    w = p.alpha / (2 * p.tau)
    t = ro.t[:, None]
    expected = goal + (x0 - goal) * (1 + w * t) * np.exp(-w * t)
    # RK4 global error ~ (w dt)^4 w t ~ 1e-11 of the motion (5 units)
    assert_allclose(ro.x[:, 0], expected, rtol=0, atol=1e-8)
    xd = (x0 - goal) * (-(w**2) * t) * np.exp(-w * t)
    assert_allclose(ro.xd[:, 0], xd, rtol=0, atol=1e-8)
    # ln s is linear in t: RK4 integrates it exactly (up to rounding)
    assert_allclose(ro.phase[:, 0], p.s0 * np.exp(-p.gamma * ro.t / p.tau), rtol=1e-12)
    assert ro.t[-1] == pytest.approx(40.0, rel=1e-12)
    assert np.all(ro.kappa == 0.0) and np.all(ro.c == 0.0)


def test_leader_sequence() -> None:
    nan = np.nan
    sig = np.array([[0.3, 0.1, 0.5], [0.2, 0.2, 0.9], [nan, 0.4, 0.1], [nan, nan, nan]])
    # lowest sigma_hat leads; ties go to the lowest index; NaN (no variance) never leads;
    # nobody with a variance: -1
    assert leader_sequence(sig, 0.0).tolist() == [1, 0, 2, -1]


def _taught_table(window: tuple[float, float], n: int = 1) -> PhaseTable:
    """A GP taught (f = 0 targets) in one window of log-phase: certain there, not elsewhere."""
    X = np.linspace(*window, 30)
    posts = [gp.posterior(X, np.zeros_like(X), Hyper(0.2, 1.0, 0.01)) for _ in range(n)]
    return table_from_gp(posts, "log_phase")


def test_leader_scheme_in_a_rollout() -> None:
    """Eq. (14): at every sample the most certain agent has kappa 0, the others kappa_max, and the
    leadership moves with the knowledge (agent 0 is taught early, agent 1 late)."""
    p = DmpParams(alpha=1.0, beta=0.25, gamma=1.0)
    agents = [
        AgentDynamics(p, _taught_table((-1.5, 0.0))),
        AgentDynamics(p, _taught_table((-4.0, -2.5))),
    ]
    coop = _coop(2, [(0, 1)], [1.0], scheme="leader", kappa_max=10.0)
    ro = rollout(
        agents,
        coop,
        np.array([[0.0], [1.5]]),
        np.zeros((2, 1)),
        np.array([[0.0], [1.0]]),
        duration=3.5,
        dt=0.01,
    )
    lead = ro.leader
    assert set(lead.tolist()) == {0, 1}
    assert lead[0] == 0 and lead[-1] == 1
    T = ro.t.shape[0]
    rows = np.arange(T)
    assert np.all(ro.kappa[rows, lead] == 0.0)
    assert np.all(ro.kappa[rows, 1 - lead] == 10.0)


def _ring(N: int, radius: float, centre: np.ndarray) -> np.ndarray:
    ang = 2 * np.pi * np.arange(N) / N
    return centre + radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)


@pytest.mark.parametrize("scheme", ["constant", "dynamic"])
def test_ring_of_five_converges_to_formation_and_goals(scheme: str) -> None:
    """Five agents in a ring (a pentagon, each linked to its two neighbours) start perturbed
    from the formation and move it to a new place: the coupling restores the formation faster
    than the agents' own springs would, and everyone reaches its goal."""
    N = 5
    rng = np.random.default_rng(5)
    start = _ring(N, 2.0, np.zeros(2))
    goal = _ring(N, 2.0, np.array([10.0, 5.0]))
    x0 = start + rng.normal(scale=0.4, size=start.shape)
    side = 2 * 2.0 * np.sin(np.pi / N)
    links = [(i, (i + 1) % N) for i in range(N)]
    p = DmpParams(alpha=2.0, beta=0.5, gamma=0.5)
    windows = [(-1.0 - 0.5 * i, -0.5 * i) for i in range(N)]  # knowledge differs by agent
    agents = [AgentDynamics(p, _taught_table(w, 2)) for w in windows]
    duration, dt = 20.0, 0.01

    def run(s: str) -> tuple[Rollout, np.ndarray]:
        coop = _coop(N, links, [side] * N, scheme=s, kappa_max=5.0 * N, eta=0.01)
        ro = rollout(agents, coop, x0, np.zeros((N, 2)), goal, duration, dt)
        a, b = np.array(links).T
        err = np.abs(np.linalg.norm(ro.x[:, a] - ro.x[:, b], axis=2) - side).max(axis=1)
        return ro, err

    ro, err = run(scheme)
    _, err_alone = run("none")
    assert np.all(np.isfinite(ro.x))
    assert err[0] > 0.2  # the perturbation really breaks the formation
    # formation error decreases: after 1 s it has shrunk 10x, and it never comes back
    k1 = round(1.0 / dt)
    assert err[k1] < 0.1 * err[0]
    assert np.max(err[k1:]) < 0.1 * err[0]
    # the coupling is what restores it: the uncoupled team is still further off at 1 s
    assert err[k1] < 0.5 * err_alone[k1]
    # goals: critically damped with w = alpha / (2 tau) = 1/s, after 20 s the residual is
    # ~(1 + w t) e^(-w t) ~ 4e-8 of the ~11-unit move: 1e-5 leaves room for the coupling
    assert np.max(np.linalg.norm(ro.x[-1] - goal, axis=1)) < 1e-5
    assert err[-1] < 1e-5  # formation and goals agree: the same residual as above


def _graph(kind: str, N: int) -> list[tuple[int, int]]:
    if kind == "chain":
        return [(i, i + 1) for i in range(N - 1)]
    if kind == "ring":
        return [(i, (i + 1) % N) for i in range(N)]
    return [(i, j) for i in range(N) for j in range(i + 1, N)]  # complete


@pytest.mark.parametrize("graph", ["chain", "ring", "complete"])
@pytest.mark.parametrize("scheme", ["constant", "dynamic"])
def test_ten_agents_in_3d_keep_any_graph_and_reach_their_goals(graph: str, scheme: str) -> None:
    """Ten 3-D agents with different knowledge, linked as a chain, a ring or a complete graph
    (45 links, rigid), start perturbed from a formation taken from a random configuration and
    carry it to a new place at 1 kHz: every link's length is restored and every goal reached."""
    N = 10
    rng = np.random.default_rng(10)
    shape = rng.uniform(-2.0, 2.0, size=(N, 3))
    links = _graph(graph, N)
    a, b = np.array(links).T
    dist = np.linalg.norm(shape[a] - shape[b], axis=1)
    x0 = shape + rng.normal(scale=0.3, size=shape.shape)
    goal = shape + np.array([8.0, -3.0, 2.0])
    p = DmpParams(alpha=2.0, beta=0.5, gamma=0.5)
    agents = [AgentDynamics(p, _taught_table((-1.0 - 0.3 * i, -0.3 * i), 3)) for i in range(N)]
    coop = _coop(N, links, dist, scheme=scheme, kappa_max=5.0 * N, eta=0.01)
    dt = 1e-3
    ro = rollout(agents, coop, x0, np.zeros((N, 3)), goal, 20.0, dt)
    err = np.abs(np.linalg.norm(ro.x[:, a] - ro.x[:, b], axis=2) - dist).max(axis=1)
    alone = rollout(agents, _coop(N, links, dist, scheme="none"), x0, np.zeros((N, 3)), goal,
                    2.0, dt)  # fmt: skip
    err_alone = np.abs(np.linalg.norm(alone.x[:, a] - alone.x[:, b], axis=2) - dist).max(axis=1)
    assert np.all(np.isfinite(ro.x))
    assert err[0] > 0.3  # the perturbation breaks the formation
    k1 = round(1.0 / dt)
    assert err[k1] < 0.1 * err[0] and np.max(err[k1:]) < 0.1 * err[0]
    assert err[k1] < 0.5 * err_alone[k1]  # the coupling restores it, not the springs alone
    # critically damped, w = 1/s: after 20 s the residual is ~4e-8 of the ~9-unit move
    assert np.max(np.linalg.norm(ro.x[-1] - goal, axis=1)) < 1e-5
    assert err[-1] < 1e-5


def test_coincident_starts_separate_to_the_desired_distance() -> None:
    p = DmpParams(alpha=2.0, beta=0.5, gamma=0.5)
    agents = [AgentDynamics(p, _zero_table(2)) for _ in range(2)]
    coop = _coop(2, [(0, 1)], [1.0], scheme="constant", kappa_max=4.0)
    x0 = np.zeros((2, 2))
    goal = np.array([[0.5, 0.0], [-0.5, 0.0]])
    ro = rollout(agents, coop, x0, np.zeros((2, 2)), goal, duration=15.0, dt=0.01)
    assert np.all(np.isfinite(ro.x)) and np.all(np.isfinite(ro.c))
    dist = np.linalg.norm(ro.x[:, 0] - ro.x[:, 1], axis=1)
    assert dist[1] > 0.0
    assert dist[-1] == pytest.approx(1.0, abs=1e-4)  # formation and goals agree here


def test_eta_slows_the_phase() -> None:
    """Eq. (6): tau d(ln s)/dt = -gamma / (1 + ||eta c||^2); with a formation error the phase
    runs slower than open loop."""
    p = DmpParams(alpha=1.0, beta=0.25, gamma=0.5)
    agents = [AgentDynamics(p, _zero_table(1)) for _ in range(2)]
    coop = _coop(2, [(0, 1)], [1.0], scheme="constant", kappa_max=0.2, eta=0.5)
    dt = 0.01
    ro = rollout(
        agents,
        coop,
        np.array([[0.0], [4.0]]),
        np.zeros((2, 1)),
        np.array([[0.0], [4.0]]),
        duration=5.0,
        dt=dt,
    )
    lns = np.log(ro.phase)
    rate = (lns[2:] - lns[:-2]) / (2 * dt)
    ec2 = np.sum((ro.eta[1:-1, :, None] * ro.c[1:-1]) ** 2, axis=2)
    expected = -p.gamma / (p.tau * (1.0 + ec2))
    # central differences of a smooth ln s: ~dt^2 |lns'''| ~1e-6 of the rate
    assert_allclose(rate, expected, rtol=1e-4)
    assert np.all(lns[-1] > -p.gamma * ro.t[-1] / p.tau + 0.1)  # clearly behind open loop


def test_rollout_errors() -> None:
    p = DmpParams()
    one = [AgentDynamics(p, _zero_table(1))]
    coop = _coop(1, scheme="none", **NO_LINKS)
    z = np.zeros((1, 1))
    with pytest.raises(ReplayError, match=r"dt must be > 0 seconds, got 0\.0"):
        rollout(one, coop, z, z, z, 1.0, 0.0)
    with pytest.raises(ReplayError, match="duration must be > 0 seconds"):
        rollout(one, coop, z, z, z, -1.0, 0.01)
    with pytest.raises(ReplayError, match="shorter than one step"):
        rollout(one, coop, z, z, z, 0.001, 0.01)
    with pytest.raises(ReplayError, match="too many"):
        rollout(one, coop, z, z, z, 1e6, 1e-3)
    with pytest.raises(ReplayError, match="at least one agent"):
        rollout([], coop, z, z, z, 1.0, 0.01)
    with pytest.raises(ReplayError, match="cooperation settings are for 1 agents, the team has 2"):
        rollout(one * 2, coop, np.zeros((2, 1)), np.zeros((2, 1)), np.zeros((2, 1)), 1.0, 0.01)
    mixed = [AgentDynamics(p, _zero_table(1)), AgentDynamics(p, _zero_table(2))]
    with pytest.raises(ReplayError, match="same number of position dimensions"):
        rollout(mixed, _coop(2, scheme="none", **NO_LINKS), z, z, z, 1.0, 0.01)


def test_team_of_mixed_dimensions_fails_with_a_gpdmp_error() -> None:
    cfg = config_from_text(
        "[gp]\nlengthscale = 0.5\nsignal_std = 1.0\nnoise_std = 0.01\noptimize = false\n"
        '[cooperation]\nscheme = "none"\n[replay]\ndt = 0.05\n'
        '[[agent]]\nname = "a"\n[[agent]]\nname = "b"\n',
        Path("."),
    )
    t = np.linspace(0.0, 100.0, 201)

    def demo(n: int) -> Demonstration:
        th = np.tanh((t - 50.0) / 10.0)
        x = np.tile(th[:, None], (1, n))
        xd = np.tile((0.1 * (1 - th**2))[:, None], (1, n))
        xdd = np.tile((-0.02 * th * (1 - th**2))[:, None], (1, n))
        return Demonstration(t=t, x=x, xd=xd, xdd=xdd, mask=np.ones(201, dtype=bool))

    # a 1-D and a 2-D agent (e.g. one recording with x only, one with x, y)
    with pytest.raises(GpdmpError, match="dimension"):
        team = train_team(cfg, {"a": [demo(1)], "b": [demo(2)]})
        replay(team)
