"""The replay reaches its goal and stays there: the data-derived DMP gains
(``core.dmp.dmp.gains_for_duration``) and the forcing term's rest gate
(``core.gp.predictor.rest_gate``), against closed forms and on trained movements."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from examples import examples
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from test_rollout import _zero_table

from gpdmp_cli.config import config_from_text
from gpdmp_cli.core.demos.preprocess import process_recording
from gpdmp_cli.core.dmp.dmp import gains_for_duration
from gpdmp_cli.core.dmp.train import rest_gate_span
from gpdmp_cli.core.gp.predictor import rest_gate
from gpdmp_cli.core.team.cooperation import Cooperation
from gpdmp_cli.core.team.replay import replay
from gpdmp_cli.core.team.rollout import AgentDynamics, rollout
from gpdmp_cli.errors import FitError
from gpdmp_cli.pipeline.train import gains_line, train_team
from gpdmp_cli.testing.motion import reach_path


def test_gains_scale_with_the_duration_and_keep_what_is_given() -> None:
    p = gains_for_duration(4.0)
    assert (p.alpha, p.beta, p.gamma, p.tau, p.s0) == (6.25, 1.5625, 1.25, 1.0, 1.0)
    q = gains_for_duration(100.0, tau=2.0)  # time scale: alpha and gamma scale with tau
    assert (q.alpha, q.beta, q.gamma) == (0.5, 0.125, 0.1)
    r = gains_for_duration(4.0, alpha=2.0)  # beta follows a given alpha (critically damped)
    assert (r.alpha, r.beta, r.gamma) == (2.0, 0.5, 1.25)
    kept = gains_for_duration(4.0, alpha=0.1, beta=0.025, gamma=0.05)  # Table I as given
    assert (kept.alpha, kept.beta, kept.gamma) == (0.1, 0.025, 0.05)
    with pytest.raises(FitError, match="duration must be > 0 s"):
        gains_for_duration(0.0)


@pytest.mark.parametrize("duration", [0.5, 3.0, 100.0])
def test_an_error_settles_within_half_the_duration(duration: float) -> None:
    """With f = 0 the DMP is the critically damped spring (x - g)(t) = e0 (1 + w t) e^(-w t),
    w = alpha / (2 tau): with alpha = 25 tau / D an error at the end of a demonstration is
    (1 + 6.25) e^-6.25 = 1.40 % of itself half a duration later."""
    p = gains_for_duration(duration)
    coop = Cooperation(1, np.zeros((0, 2), int), np.zeros(0), np.zeros(0), scheme="none")
    dt = duration / 2000
    ro = rollout(
        [AgentDynamics(p, _zero_table(1))], coop, np.array([[1.0]]), np.array([[0.0]]),
        np.array([[0.0]]), duration, dt,
    )  # fmt: skip
    w = p.alpha / (2 * p.tau)
    # RK4 at 1 000 steps per settling time: its error is ~(w dt)^4 / 120 ~ 1e-12 per step
    assert_allclose(ro.x[:, 0, 0], (1 + w * ro.t) * np.exp(-w * ro.t), rtol=0, atol=1e-9)
    half = ro.x[1000, 0, 0]
    assert half == pytest.approx(7.25 * math.exp(-6.25), rel=1e-8)  # 0.01398


def test_the_gate_is_a_smootherstep_from_zero_to_one() -> None:
    u = np.array([-3.0, -2.0, -1.5, -1.0, 0.0])
    w, dw = rest_gate(u, -2.0, -1.0)
    assert_allclose(w, [0.0, 0.0, 0.5, 1.0, 1.0], rtol=0, atol=1e-15)  # symmetric at the middle
    assert_allclose(dw, [0.0, 0.0, 1.875, 0.0, 0.0], rtol=0, atol=1e-15)  # 30/16 per unit
    fine = np.linspace(-2.2, -0.8, 2001)
    w, dw = rest_gate(fine, -2.0, -1.0)
    fd = np.gradient(w, fine)
    assert_allclose(dw[1:-1], fd[1:-1], rtol=0, atol=2e-5)  # central differences, h = 7e-4
    assert np.all(np.diff(w) >= 0)


def _reach_team(rate: float, duration: float, noise: float, rest: float = 0.0, seed: int = 0):
    """A trained one-agent team on a minimum-jerk reach (0.3 m) recorded at ``rate`` [Hz] for
    ``duration`` [s] with ``rest`` [s] at rest at each end and white noise ``noise`` [m]."""
    t = np.arange(0.0, duration + 2 * rest + 1e-9, 1.0 / rate)
    x = reach_path(t - rest, duration)
    x = x + noise * np.random.default_rng(seed).normal(size=x.shape)
    cfg = config_from_text('[[agent]]\nname = "a"\n', Path("."))
    demo = process_recording(t, x, None, cfg.record, "reach")
    team = train_team(cfg, {"a": [demo]})
    goal = reach_path(np.array([duration]), duration)[0]
    return team, goal, float(t[-1])


def test_a_clean_reach_stays_at_its_goal() -> None:
    """The issue's case: a clean 10 s reach at 100 Hz, goal within 0.05 mm at 2, 3 and 5 times
    its duration (before the gate and the derived gains: 0.44-2.2 mm, drifting)."""
    team, goal, T = _reach_team(100.0, 10.0, 0.0)
    a = team.agents[0]
    assert a.params.alpha == pytest.approx(2.5)  # 25 / 10 s
    for k in (2.0, 3.0, 5.0):
        r = replay(team, duration=k * T)
        err = float(np.linalg.norm(r.rollout.x[-1, 0] - goal))
        assert err <= 5e-5, (k, err)  # the target
        assert err <= 1e-7, (k, err)  # measured 1e-11 m (2026-12-24); 10^4 of margin
    # beyond the gate's far end (and the table interval that holds it) f is exactly 0
    span = rest_gate_span(a.X, a.virtual)
    assert span is not None
    zero, one = span
    f, _ = a.table.evaluate(np.linspace(zero - 20.0, zero - a.table.h, 50))
    assert np.all(f == 0.0)
    assert np.any(a.table.evaluate(np.array([one + 1.0]))[0] != 0.0)  # the movement is not


def test_gains_line_says_what_was_derived() -> None:
    team, _, _ = _reach_team(50.0, 4.0, 0.0)
    cfg = config_from_text('[dmp]\ngamma = 2.0\n[[agent]]\nname = "a"\n', Path("."))
    line = gains_line(team, cfg)
    assert line is not None and "derived from the longest demonstration (4 s)" in line
    assert "gamma as given" in line
    given = config_from_text(
        '[dmp]\nalpha = 1.0\nbeta = 0.25\ngamma = 1.0\n[[agent]]\nname = "a"\n', Path(".")
    )
    assert gains_line(team, given) is None


@pytest.mark.slow
@settings(max_examples=examples(6), deadline=None)
@given(
    rate=st.sampled_from([10.0, 30.0, 100.0, 1000.0]),
    duration=st.floats(2.0, 20.0),
    factor=st.floats(1.5, 5.0),
    seed=st.integers(0, 2**16),
)
def test_any_reach_that_ends_at_rest_converges_to_its_goal(
    rate: float, duration: float, factor: float, seed: int
) -> None:
    """Random reaches (rate 10 Hz - 1 kHz, 2-20 s, 1 s at rest at each end, noise 2e-5 m):
    every default, the replay at 1.5-5x the recording ends within 1 mm of the true goal (the
    issue's target for arms), and no farther from the model's goal (the recording's last
    position, within the noise of the true one) than at 1.5x: it does not drift away."""
    team, goal, T = _reach_team(rate, duration, 2e-5, rest=1.0, seed=seed)
    errs, to_model = [], []
    for k in (1.5, factor):
        r = replay(team, duration=k * T)
        errs.append(float(np.linalg.norm(r.rollout.x[-1, 0] - goal)))
        to_model.append(float(np.linalg.norm(r.rollout.x[-1, 0] - team.agents[0].goal)))
    assert max(errs) <= 1e-3, errs
    assert to_model[1] <= to_model[0] + 1e-9, to_model
