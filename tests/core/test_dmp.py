"""Tests of gpdmp_cli.core.dmp.dmp (phase, forcing targets eq. (3), training set) and of the DMP
as a whole: trained on its own exact forcing targets it reproduces the demonstration, reaches a
moved goal, replays slower with tau, and converges to its goal (Proposition 1)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from examples import examples
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.core.dmp.dmp import DmpParams, forcing_targets, log_phase, phase, training_set
from gpdmp_cli.core.dmp.model import AgentModel
from gpdmp_cli.core.dmp.train import train_agent
from gpdmp_cli.core.gp import gp
from gpdmp_cli.core.gp.gp import Hyper
from gpdmp_cli.core.team.cooperation import Cooperation
from gpdmp_cli.core.team.model import TeamModel
from gpdmp_cli.core.team.replay import replay
from gpdmp_cli.core.team.rollout import AgentDynamics, Rollout, rollout
from gpdmp_cli.errors import FitError

#: Synthetic movements that do not come to rest, or random fits: the diagnostics they draw
#: (tests/core/test_diagnostics.py tests those) are not what these tests are about.
SYNTHETIC = pytest.mark.filterwarnings("ignore::gpdmp_cli.errors.GpdmpWarning")

TABLE_I = DmpParams(alpha=0.1, beta=0.025, gamma=0.05, tau=1.0)


@dataclass(frozen=True)
class Smooth:
    """x(t) = x0 + ramp * S(t) + sum_k a_k exp(-(t - c_k)^2 / (2 w_k^2)), per dimension, with
    S a tanh step from ~0 to ~1 over [0, D]; analytic derivatives. Arrays (n,) or (K, n)."""

    x0: np.ndarray
    ramp: np.ndarray
    amp: np.ndarray
    centre: np.ndarray
    width: np.ndarray
    D: float

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = t[:, None]
        w = self.D / 8.0  # tanh((t - D/2) / w) reaches tanh(4) = 0.9993 at the ends
        th = np.tanh((t - self.D / 2) / w)
        S = 0.5 * (1 + th)
        dS = 0.5 * (1 - th**2) / w
        ddS = -(th * (1 - th**2)) / w**2
        x = self.x0 + self.ramp * S
        xd = self.ramp * dS
        xdd = self.ramp * ddS
        for a, c, wk in zip(self.amp, self.centre, self.width, strict=True):
            u = (t - c) / wk
            g = np.exp(-0.5 * u**2)
            x = x + a * g
            xd = xd + a * g * (-u / wk)
            xdd = xdd + a * g * (u**2 - 1) / wk**2
        return x, xd, xdd


def _demo(traj: Smooth, rate: float = 5.0, mask: np.ndarray | None = None) -> Demonstration:
    t = np.arange(round(traj.D * rate) + 1) / rate
    x, xd, xdd = traj(t)
    m = np.ones(t.shape[0], dtype=bool) if mask is None else mask
    return Demonstration(t=t, x=x, xd=xd, xdd=xdd, mask=m, source="analytic")


SIM1_LIKE = Smooth(
    x0=np.array([20.0, -5.0]),
    ramp=np.array([180.0, 40.0]),
    amp=np.array([[30.0, -15.0]]),
    centre=np.array([[55.0, 45.0]]),
    width=np.array([[7.0, 9.0]]),
    D=100.0,
)


def _train(
    demo: Demonstration,
    lengthscale: float,
    signal_std: float,
    noise_std: float,
    params: DmpParams = TABLE_I,
) -> AgentModel:
    return train_agent(
        "a",
        [demo],
        params,
        hyper={
            "lengthscale": (lengthscale,),
            "signal_std": (signal_std,),
            "noise_std": (noise_std,),
        },
        optimize=frozenset(),
    )


def _solo(
    agent: AgentModel, params: DmpParams, goal: np.ndarray, duration: float, dt: float
) -> Rollout:
    coop = Cooperation(1, np.zeros((0, 2), dtype=np.int64), np.zeros(0), np.zeros(0), "none")
    n = agent.n_dims
    # z = tau x' is invariant under a change of tau (x' scales by tau_train / tau)
    z0 = (agent.params.tau * agent.v0).reshape(1, n)
    return rollout(
        [AgentDynamics(params, agent.table)],
        coop,
        agent.start.reshape(1, n),
        z0,
        goal.reshape(1, n),
        duration,
        dt,
    )


# --- phase and forcing targets ----------------------------------------------------------------


def test_phase_and_log_phase() -> None:
    p = DmpParams(gamma=0.2, tau=2.0, s0=0.7)
    t = np.linspace(0.0, 30.0, 7)
    assert_allclose(phase(t, p), 0.7 * np.exp(-0.1 * t), rtol=1e-15)
    assert_allclose(log_phase(t, p), np.log(0.7) - 0.1 * t, rtol=1e-15, atol=1e-15)


def test_forcing_targets_of_analytic_trajectories() -> None:
    p = DmpParams(alpha=0.4, beta=0.1, gamma=0.05, tau=1.5)  # critically damped: beta = alpha/4
    goal = np.array([3.0, -1.0])
    t = np.linspace(0.0, 50.0, 101)[:, None]
    # The unforced DMP's own solution x = g + (A + B t) e^(-w t), w = alpha / (2 tau), needs no
    # forcing: its targets are 0.
    w = p.alpha / (2 * p.tau)
    A, B = np.array([-2.0, 4.0]), np.array([0.3, -0.1])
    e = np.exp(-w * t)
    x = goal + (A + B * t) * e
    xd = (B - w * (A + B * t)) * e
    xdd = (-2 * w * B + w**2 * (A + B * t)) * e
    assert_allclose(forcing_targets(x, xd, xdd, goal, p), 0.0, atol=1e-14)
    # A constant-speed line x = c t: f = -alpha (beta (g - c t) - tau c), by hand
    c = np.array([2.0, -0.5])
    f = forcing_targets(c * t, np.broadcast_to(c, (101, 2)), np.zeros((101, 2)), goal, p)
    assert_allclose(f, -p.alpha * (p.beta * (goal - c * t) - p.tau * c), rtol=1e-14)
    # A parabola x = t^2: tau^2 x'' = 2 tau^2 enters as is
    f = forcing_targets(t**2, 2 * t, np.full_like(t, 2.0), goal[:1], p)
    assert_allclose(
        f, 2 * p.tau**2 - p.alpha * (p.beta * (goal[0] - t**2) - p.tau * 2 * t), rtol=1e-14
    )


def test_training_set_pools_masked_samples() -> None:
    p = DmpParams(gamma=0.1)
    a = _demo(SIM1_LIKE, rate=1.0)
    mask = np.zeros(a.t.shape[0], dtype=bool)
    mask[10:30] = True
    b = _demo(SIM1_LIKE, rate=2.0, mask=np.arange(201) % 3 == 0)
    b = Demonstration(t=b.t, x=b.x + 1.0, xd=b.xd, xdd=b.xdd, mask=b.mask, source="b")
    a = Demonstration(t=a.t + 5.0, x=a.x, xd=a.xd, xdd=a.xdd, mask=mask, source="a")  # t0 = 5
    ts = training_set([a, b], p)
    assert ts.X.shape == (20 + 67,)
    # each demonstration on its own time from its start; its own last sample as its goal
    assert_allclose(ts.X[:20], -0.1 * np.arange(10, 30), rtol=1e-15)
    assert_allclose(ts.Y[:20], forcing_targets(a.x, a.xd, a.xdd, a.x[-1], p)[10:30], rtol=1e-15)
    assert_allclose(ts.Y[20:], forcing_targets(b.x, b.xd, b.xdd, b.x[-1], p)[b.mask], rtol=1e-15)
    assert_allclose(ts.goal, 0.5 * (a.x[-1] + b.x[-1]), rtol=1e-15)
    assert_allclose(ts.start, 0.5 * (a.x[0] + b.x[0]), rtol=1e-15)
    assert ts.duration == 100.0


def test_dmp_errors() -> None:
    with pytest.raises(FitError, match="DMP parameter tau must be finite and > 0, got 0"):
        DmpParams(tau=0.0)
    with pytest.raises(FitError, match="alpha must be finite"):
        DmpParams(alpha=float("nan"))
    with pytest.raises(FitError, match="no demonstrations"):
        training_set([], TABLE_I)
    d = _demo(SIM1_LIKE, mask=np.zeros(501, dtype=bool))
    with pytest.raises(FitError, match="no training samples"):
        training_set([d], TABLE_I)


# --- the DMP trained on its own forcing targets ----------------------------------------------

#: fixed hyperparameters for SIM1_LIKE: length-scale 0.1 in log-phase = 2 s at gamma = 0.05
#: (10 samples per length-scale at 5 Hz); sigma_f of the targets' scale (~1); tiny noise
SIM1_HYPER = (0.1, 1.0, 1e-4)


@pytest.fixture(scope="module")
def sim1_like() -> AgentModel:
    return _train(_demo(SIM1_LIKE), *SIM1_HYPER)


def test_rollout_reproduces_the_demonstration(sim1_like: AgentModel) -> None:
    agent = sim1_like
    demo = agent.demos[0]
    dt = 0.05  # RK4 at the slow Table I gains (time-scales >= 2 s): error ~(dt / 2 s)^4 ~ 4e-7
    ro = _solo(agent, TABLE_I, agent.goal, 100.0, dt)
    x = ro.x[:: round(0.2 / dt), 0]  # the demonstration's 5 Hz samples
    assert x.shape == demo.x.shape
    rng = np.ptp(demo.x, axis=0)
    err = np.max(np.abs(x - demo.x), axis=0)
    # the GP interpolates the exact targets between the 5 Hz samples to ~3e-7 (fit RMSE, the
    # noise 1e-4 is a bound); the position error this causes is measured at ~2e-8 of the range:
    # 1e-6 leaves room, a wrong sign or time scale anywhere is O(1)
    assert np.all(err <= 1e-6 * rng), err / rng


def test_moved_goal_is_reached(sim1_like: AgentModel) -> None:
    agent = sim1_like
    shift = np.array([-60.0, 25.0])
    goal = agent.goal + shift
    # beyond the data's end (100 s) f decays within ~8 length-scales (16 s); the spring then
    # settles in 10 / sqrt(alpha beta) = 200 s
    duration, dt = 100.0 + 16.0 + 200.0, 0.05
    ro = _solo(agent, TABLE_I, goal, duration, dt)
    rng = np.ptp(ro.x[:, 0], axis=0)
    # critically damped: (1 + 10) e^-10 = 5e-4 of the offset left after 200 s
    assert np.all(np.abs(ro.x[-1, 0] - goal) <= 1e-3 * rng)
    # Open loop f depends on t only, so the DMP is linear in g: moving the goal adds the
    # spring's step response (g' - g)(1 - (1 + w t) e^(-w t)), w = alpha / (2 tau), to the path.
    ro0 = _solo(agent, TABLE_I, agent.goal, duration, dt)
    w = TABLE_I.alpha / (2 * TABLE_I.tau)
    t = ro.t[:, None]
    step = shift * (1 - (1 + w * t) * np.exp(-w * t))
    # RK4 error of both runs, ~1e-11 of the range (see the tau test)
    assert_allclose(ro.x[:, 0] - ro0.x[:, 0], step, rtol=0, atol=1e-8 * rng.max())


def test_tau_two_replays_twice_as_slowly(sim1_like: AgentModel) -> None:
    agent = sim1_like
    dt = 0.05
    ro1 = _solo(agent, TABLE_I, agent.goal, 150.0, dt)
    slow = DmpParams(alpha=0.1, beta=0.025, gamma=0.05, tau=2.0)
    ro2 = _solo(agent, slow, agent.goal, 300.0, dt)
    # x_2(2 t) = x_1(t): the same path twice as slowly; the two runs differ only by the RK4
    # error of a step dt on time-scales of >= 2 s (>= 4 s for tau = 2): ~(dt / 2 s)^4 ~ 4e-7
    # relative per unit time-scale, measured ~3e-12 of the range; 1e-8 is safe and still far
    # below any tau mistake (O(1))
    rng = np.ptp(ro1.x[:, 0], axis=0)
    assert_allclose(ro2.x[::2], ro1.x, rtol=0, atol=1e-8 * rng.max())
    assert_allclose(ro2.phase[::2], ro1.phase, rtol=1e-12)  # ln s linear in t: exact
    assert_allclose(2.0 * ro2.xd[::2], ro1.xd, rtol=0, atol=1e-8 * rng.max())  # x_2' = x_1' / 2


def test_replay_with_tau_scales_time(sim1_like: AgentModel) -> None:
    """The user path: replay(team, tau=2) starts with the right z (z = tau x' is invariant),
    lasts twice as long by default and is compared with the demonstration at scaled times."""
    agent = sim1_like
    coop = Cooperation(1, np.zeros((0, 2), dtype=np.int64), np.zeros(0), np.zeros(0), "none")
    team = TeamModel(agents=(agent,), cooperation=coop, dt=0.05)
    r1 = replay(team)
    r2 = replay(team, tau=2.0)
    assert r1.metrics["duration"] == pytest.approx(150.0)
    assert r2.metrics["duration"] == pytest.approx(300.0)
    rng = float(np.ptp(agent.demos[0].x, axis=0).max())
    assert_allclose(r2.rollout.x[::2], r1.rollout.x, rtol=0, atol=1e-8 * rng)  # as above
    m1, m2 = r1.metrics["agents"]["a"], r2.metrics["agents"]["a"]
    assert m1["tracking_rmse"] <= 1e-6 * rng  # as in test_rollout_reproduces_the_demonstration
    # the same path at twice the times: equal up to the 1e-8 above
    assert m2["tracking_rmse"] == pytest.approx(m1["tracking_rmse"], rel=0, abs=1e-8 * rng)


# --- Proposition 1 as a property ---------------------------------------------------------------


@st.composite
def _demos(draw: st.DrawFn) -> Smooth:
    n = draw(st.integers(1, 2))
    K = draw(st.integers(1, 3))
    D = draw(st.floats(40.0, 100.0))
    arr = lambda lo, hi, shape: np.array(  # noqa: E731
        draw(
            st.lists(st.floats(lo, hi), min_size=int(np.prod(shape)), max_size=int(np.prod(shape)))
        )
    ).reshape(shape)
    return Smooth(
        x0=arr(-50.0, 50.0, (n,)),
        ramp=arr(-100.0, 100.0, (n,)),
        amp=arr(-40.0, 40.0, (K, n)),
        centre=D * arr(0.3, 0.7, (K, n)),
        width=D * arr(0.04, 0.1, (K, n)),
        D=D,
    )


@settings(max_examples=examples(15), deadline=None)
@given(
    traj=_demos(),
    lengthscale=st.floats(0.05, 1.0),
    signal_std=st.floats(0.1, 10.0),
    goal_shift=st.floats(-1.0, 1.0),
    tau=st.floats(0.5, 2.0),
)
@SYNTHETIC
def test_proposition_1_goal_is_reached(
    traj: Smooth, lengthscale: float, signal_std: float, goal_shift: float, tau: float
) -> None:
    """Proposition 1: with the log-phase input and a zero prior mean, f -> 0 beyond the data and
    every rollout converges to its goal, whatever the data, the hyperparameters, the goal and
    tau. Horizon: the data's end (D tau), 8 length-scales of log-phase (8 l tau / gamma) for f
    to vanish, and 10 tau / sqrt(alpha beta) for the spring to settle. dt = 0.05 s: RK4 on
    time-scales >= 1 s (l tau / gamma >= 0.5 s only for the shortest l and tau, where f is
    tabulated smoothly) is accurate to ~1e-5, far below the 1e-3 asserted."""
    p = TABLE_I
    demo = _demo(traj, rate=2.0)
    assume(float(np.ptp(demo.x, axis=0).max()) > 1.0)  # a motion, not a point
    agent = _train(demo, lengthscale, signal_std, 1e-2 * signal_std)
    rng_demo = float(np.ptp(demo.x, axis=0).max())
    goal = agent.goal + goal_shift * rng_demo
    horizon = traj.D * tau + 8 * lengthscale * tau / p.gamma + 10 * tau / np.sqrt(p.alpha * p.beta)
    replay_p = DmpParams(alpha=p.alpha, beta=p.beta, gamma=p.gamma, tau=tau)
    ro = _solo(agent, replay_p, goal, horizon, 0.05)

    # f -> 0: the exact posterior (not the table's tail) at the final phase
    s_end = float(np.log(ro.phase[-1, 0]))
    assert s_end < agent.X.min() - 8 * lengthscale
    scale = float(np.max(np.abs(agent.Y)))
    for d in range(agent.n_dims):
        post = gp.posterior(
            agent.X, agent.Y[:, d], Hyper(lengthscale, signal_std, 1e-2 * signal_std)
        )
        f_end, _ = post.predict(np.array([s_end]))
        # the SE kernel 8 length-scales beyond the data is e^-32 ~ 1e-14 (measured |f| < 1e-70
        # over 150 examples: the phase keeps running during the spring's settling time)
        assert abs(f_end[0]) <= 1e-10 * max(scale, signal_std)
    # ...and the goal is reached, to 1e-3 of the motion's range (critically damped spring:
    # (1 + 10) e^-10 = 5e-4 of the remaining offset after the last 10 / sqrt(alpha beta) tau)
    motion = float(np.max(np.ptp(np.concatenate([ro.x[:, 0], goal[None]]), axis=0)))
    assert np.all(np.abs(ro.x[-1, 0] - goal) <= 1e-3 * motion)
