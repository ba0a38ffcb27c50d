"""Tests of gpdmp_cli.core.gp.lwr: the LWR baseline of Sim 1 (fit, derivative, f -> 0) and its
place in training and replay (no variance: no knowledge-based cooperation)."""

from __future__ import annotations

import numpy as np
import pytest
from examples import examples
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.core.dmp.dmp import DmpParams
from gpdmp_cli.core.dmp.train import train_agent
from gpdmp_cli.core.gp.lwr import LwrModel, default_n_basis, fit_lwr
from gpdmp_cli.core.team.cooperation import Cooperation
from gpdmp_cli.core.team.model import TeamModel
from gpdmp_cli.core.team.replay import replay
from gpdmp_cli.errors import FitError, ReplayError


def _target(X: np.ndarray) -> np.ndarray:
    """A smooth forcing term over the log-phase that vanishes as s -> 0 (like real targets of a
    motion that ends at rest): (m,) -> (m, 2)."""
    s = np.exp(X)
    return np.stack([s * np.sin(3.0 * X), 2.0 * s * (1.0 + X) * np.exp(-0.2 * X**2)], axis=1)


X_TRAIN = np.linspace(-5.0, 0.0, 501)  # 100 s at gamma = 0.05, 5 Hz


def _rmse_rel(model: LwrModel) -> np.ndarray:
    Y = _target(X_TRAIN)
    f, _ = model.evaluate(X_TRAIN)
    return np.sqrt(np.mean((f - Y) ** 2, axis=0)) / np.ptp(Y, axis=0)


def test_fit_reproduces_a_smooth_target() -> None:
    model = fit_lwr(X_TRAIN, _target(X_TRAIN))
    assert model.centres.shape == (default_n_basis(501),) == (100,)
    # LWR is a local weighted average, biased by curvature within a basis width: ~1 % of the
    # range with 100 basis functions here (measured 1.5 % and 0.4 %); 3 % would still be a fit,
    # a wrong weight formula or basis placement is ~100 %
    assert np.all(_rmse_rel(model) <= 0.03)
    # and more basis functions fit better (the bias shrinks with the width)
    errs = [float(_rmse_rel(fit_lwr(X_TRAIN, _target(X_TRAIN), B)).max()) for B in (25, 50, 200)]
    assert errs[0] > errs[1] > errs[2]


def test_derivative_matches_finite_differences() -> None:
    model = fit_lwr(X_TRAIN, _target(X_TRAIN), 40)
    u = np.random.default_rng(0).uniform(-7.0, 0.5, 300)
    _, df = model.evaluate(u)
    h = 1e-5
    fd = (model.evaluate(u + h)[0] - model.evaluate(u - h)[0]) / (2 * h)
    # central differences: truncation ~h^2 |f'''| (f''' ~ f / width^3, width >~ 0.05 in s~)
    # ~1e-6 |f|, rounding ~1e-16 |f| / h ~1e-11
    assert_allclose(df, fd, rtol=1e-5, atol=1e-6 * np.max(np.abs(model.weights)))


@settings(max_examples=examples(30), deadline=None)
@given(st.floats(-200.0, 0.0), st.integers(0, 10_000))
def test_forcing_term_vanishes_with_the_phase(s_log: float, seed: int) -> None:
    """f = s * (a convex combination of the weights): |f| <= s max|w|, so f -> 0 as s~ -> -inf."""
    rng = np.random.default_rng(seed)
    Y = rng.normal(scale=10.0, size=(X_TRAIN.shape[0], 2))
    model = fit_lwr(X_TRAIN, Y, 30)
    f, df = model.evaluate(np.array([s_log]))
    wmax = float(np.max(np.abs(model.weights)))
    # 1 + 1e-12: the normalisation p / sum(p) may round to slightly above a convex combination
    assert np.all(np.abs(f) <= np.exp(s_log) * wmax * (1 + 1e-12))
    assert np.all(np.isfinite(df))
    if s_log < -60.0:
        assert np.all(np.abs(f) <= 1e-25 * wmax)


def test_fit_errors() -> None:
    X = np.linspace(-1.0, 0.0, 10)
    with pytest.raises(FitError, match=r"LWR needs X \(m,\) and Y \(m, n\) with m >= 2"):
        fit_lwr(X, np.zeros(10))
    with pytest.raises(FitError, match="NaN or inf"):
        fit_lwr(X, np.full((10, 1), np.nan))
    with pytest.raises(FitError, match="at least 2 basis functions, got 1"):
        fit_lwr(X, np.zeros((10, 1)), 1)
    with pytest.raises(FitError, match="span no phase range"):
        fit_lwr(np.zeros(10), np.zeros((10, 1)))


# --- in training and replay ---------------------------------------------------------------


def _demo(offset: float) -> Demonstration:
    t = np.linspace(0.0, 100.0, 501)
    th = np.tanh((t - 50.0) / 10.0)
    x = (offset + 100.0 * th)[:, None]
    xd = (10.0 * (1 - th**2))[:, None]
    xdd = (-2.0 * th * (1 - th**2))[:, None]
    return Demonstration(t=t, x=x, xd=xd, xdd=xdd, mask=np.ones(501, dtype=bool), source="sim2")


@pytest.fixture(scope="module")
def lwr_team() -> TeamModel:
    p = DmpParams()
    agents = tuple(
        train_agent(f"agent{i}", [_demo(200.0 + 100.0 * i)], p, regressor="lwr") for i in (1, 2)
    )
    coop = Cooperation(2, np.array([[0, 1]]), np.array([100.0]), np.ones(1), "dynamic", 10.0)
    return TeamModel(agents=agents, cooperation=coop, dt=0.01)


def test_lwr_table_matches_the_model(lwr_team: TeamModel) -> None:
    a = lwr_team.agents[0]
    assert a.lwr is not None and not a.table.has_variance
    u = np.random.default_rng(0).uniform(a.table.lo - 2.0, 0.0, 2000)
    f_table, std = a.table.evaluate(u)
    assert std is None
    f_exact, _ = a.lwr.evaluate(u)
    # the table's bound (1e-7 of the targets' max) with a factor 10 of margin; below the table
    # the tail 0 stands in for s max|w| < 1e-9 of the scale (see train_agent)
    scale = float(np.max(np.abs(a.Y)))
    assert np.max(np.abs(f_table - f_exact)) <= 1e-6 * scale


def test_lwr_dmp_reproduces_and_reaches_its_goal(lwr_team: TeamModel) -> None:
    r = replay(lwr_team, scheme="none")
    for i, a in enumerate(lwr_team.agents):
        m = r.metrics["agents"][a.name]
        rng = float(np.ptp(a.demos[0].x))
        # the LWR fit is ~1 % off in f, which the spring-damper low-passes: measured 0.2 % of
        # the range; 1 % is still "reproduces", a broken f is tens of %
        assert m["tracking_rmse"] <= 0.01 * rng
        # 1.5 x the demonstration (150 s): 50 s after the data f ~ s max|w| is ~1e-3 of its
        # peak; measured 1e-4 of the range
        assert m["goal_error"] <= 1e-3 * rng
        assert np.all(np.isnan(r.rollout.sigma_hat[:, i]))  # no variance
    assert np.all(r.rollout.leader == -1)


def test_constant_cooperation_works_without_variance(lwr_team: TeamModel) -> None:
    r = replay(lwr_team, scheme="constant")
    assert_allclose(r.rollout.kappa, 5.0, rtol=1e-15)  # kappa_max / N, no sigma needed
    # both demonstrations have the same shape 100 apart: the formation is kept (measured 2e-13)
    assert r.metrics["formation_error_max"] < 1e-6


@pytest.mark.parametrize("scheme", ["dynamic", "leader"])
def test_knowledge_based_cooperation_needs_a_variance(lwr_team: TeamModel, scheme: str) -> None:
    with pytest.raises(
        ReplayError,
        match=rf"cooperation '{scheme}' needs each agent's GP variance, but an agent's forcing "
        r'term has none \(regressor "lwr"\); use --cooperation none or constant',
    ):
        replay(lwr_team, scheme=scheme)


def test_dynamic_eta_needs_a_variance(lwr_team: TeamModel) -> None:
    from dataclasses import replace

    team = replace(lwr_team, cooperation=replace(lwr_team.cooperation, eta_scheme="dynamic"))
    with pytest.raises(ReplayError, match="needs each agent's GP variance"):
        replay(team, scheme="constant")
