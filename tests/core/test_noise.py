"""Several demonstrations per agent: heteroscedastic GP noise from their spread (core.gp.noise)."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel

from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.core.dmp.dmp import DmpParams, log_phase
from gpdmp_cli.core.dmp.train import train_agent
from gpdmp_cli.core.gp.gp import Hyper, log_marginal_likelihood, posterior
from gpdmp_cli.core.gp.noise import spread_noise
from gpdmp_cli.core.team.cooperation import normalised_sigma

RNG = np.random.default_rng(7)
X = np.sort(RNG.uniform(-3.0, 0.0, 80))
Y = np.sin(2.0 * X) + 0.05 * RNG.standard_normal(80)
EXTRA = RNG.uniform(0.0, 0.01, 80)
HYPER = Hyper(lengthscale=0.4, signal_std=1.2, noise_std=0.05)


def test_heteroscedastic_posterior_equals_scikit_learn_with_an_alpha_vector() -> None:
    gpr = GaussianProcessRegressor(
        ConstantKernel(HYPER.signal_std**2, "fixed") * RBF(HYPER.lengthscale, "fixed"),
        alpha=HYPER.noise_std**2 + EXTRA,
        optimizer=None,
    ).fit(X[:, None], Y)
    post = posterior(X, Y, HYPER, EXTRA)
    q = np.linspace(-4.0, 1.0, 41)
    mean, var = post.predict(q)
    ref_mean, ref_std = gpr.predict(q[:, None], return_std=True)
    # same linear algebra up to rounding: 1e-10 relative on an O(1) signal
    np.testing.assert_allclose(mean, ref_mean, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(var, ref_std**2, atol=1e-10)
    assert post.log_marginal_likelihood == pytest.approx(gpr.log_marginal_likelihood_value_)


def test_heteroscedastic_gradient_matches_finite_differences() -> None:
    theta = np.log([HYPER.lengthscale, HYPER.signal_std, HYPER.noise_std])
    _, grad = log_marginal_likelihood(X, Y, theta, extra=EXTRA)
    fd = []
    for k in range(3):
        e = np.zeros(3)
        e[k] = 1e-6
        hi = log_marginal_likelihood(X, Y, theta + e, extra=EXTRA)[0]
        lo = log_marginal_likelihood(X, Y, theta - e, extra=EXTRA)[0]
        fd.append((hi - lo) / 2e-6)
    # central differences at h = 1e-6 on an LML of O(100): truncation + rounding ~1e-6
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-6)


def _demo(t: np.ndarray, x: np.ndarray) -> Demonstration:
    xd = np.gradient(x, t, edge_order=2)
    xdd = np.gradient(xd, t, edge_order=2)
    return Demonstration(
        t=t, x=x[:, None], xd=xd[:, None], xdd=xdd[:, None], mask=np.ones(t.size, dtype=bool)
    )


def test_sigma_hat_is_higher_where_demonstrations_disagree() -> None:
    """Two demonstrations agree except around t = 50 s, where one makes a detour: sigma_hat
    must be higher there than where they agree (a homoscedastic GP could not tell)."""
    t = np.linspace(0.0, 100.0, 1001)
    base = 100.0 * np.tanh((t - 50.0) / 15.0)
    detour = 30.0 * np.exp(-0.5 * ((t - 50.0) / 6.0) ** 2)
    demos = [_demo(t, base), _demo(t, base + detour)]
    p = DmpParams()
    hyper = {"lengthscale": (0.1,), "signal_std": (1.0,), "noise_std": (0.01,)}
    agent = train_agent("a", demos, p, hyper=hyper, optimize=frozenset())
    assert agent.extra_noise is not None and agent.extra_noise.shape == (2002, 1)
    s_agree = log_phase(np.array([10.0, 90.0]), p)
    s_disagree = log_phase(np.array([50.0]), p)
    _, std_a = agent.table.evaluate(s_agree)
    _, std_d = agent.table.evaluate(s_disagree)
    assert std_a is not None and std_d is not None
    sig_a = normalised_sigma(std_a, agent.table.noise_std, agent.table.signal_std)
    sig_d = normalised_sigma(std_d, agent.table.noise_std, agent.table.signal_std)
    assert sig_d[0] > 0.3 and sig_a.max() < 0.05, (sig_d, sig_a)
    # one demonstration: the paper's homoscedastic GP, no extra noise
    single = train_agent("b", demos[:1], p, hyper=hyper, optimize=frozenset())
    assert single.extra_noise is None


def test_spread_vanishes_where_fewer_than_two_demonstrations_have_data() -> None:
    u = np.linspace(0.0, -5.0, 501)
    f = np.sin(u)[:, None]
    first = u > -2.0  # demo 1 taught only early, demo 2 everywhere but different
    model = spread_noise([(u, f, first), (u, f + 1.0, np.ones_like(first))])
    assert model is not None
    v, _ = model.evaluate(np.array([-1.0, -4.0]))
    # inside the overlap the spread of two samples 1 apart is var = 0.5; 2 (of 3.0) log-phase
    # units from the overlap's edge the Gaussian smoothing (rho = 0.05) has decayed to ~0
    assert v[0, 0] == pytest.approx(0.5, rel=1e-3)
    assert v[1, 0] < 1e-12


def test_windowed_evaluation_equals_the_full_sum() -> None:
    """SpreadNoise.evaluate sums only the bumps within 9 rho: the same as all of them to
    ~1e-17 of the peak (exp(-40.5)), and 0 at s~ = -inf."""
    from gpdmp_cli.core.gp.noise import SpreadNoise

    rng = np.random.default_rng(7)
    centres = -3.0 + 0.01 * np.arange(400)
    weights = rng.uniform(0.0, 2.0, (400, 2))
    sp = SpreadNoise(centres=centres, weights=weights, rho=0.04)
    u = np.concatenate([rng.uniform(-4.0, 2.0, 500), [-np.inf, centres[0], centres[-1]]])
    v, dv = sp.evaluate(u)
    finite = np.isfinite(u)
    d = (u[finite, None] - centres[None, :]) / sp.rho
    phi = np.exp(-0.5 * d * d)
    # the dropped bumps weigh < 2 exp(-40.5) of the largest weight; the rest is rounding
    np.testing.assert_allclose(v[finite], phi @ weights, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(dv[finite], (-d / sp.rho * phi) @ weights, rtol=1e-12, atol=1e-12)
    assert np.all(v[~finite] == 0.0) and np.all(dv[~finite] == 0.0)


def test_smoothing_does_not_shrink_with_the_sampling_rate() -> None:
    """The same two demonstrations at 10 Hz and at 1 kHz: rho is at least 1/200 of the span,
    so at 1 kHz it is not 5 ms (where v would follow the sensor noise), and the spread model is
    the same function at both rates."""
    rng = np.random.default_rng(3)
    models = {}
    for rate in (10.0, 1000.0):
        u = np.arange(0.0, -5.0, -0.05 / rate)  # 100 s at gamma = 0.05
        f = np.sin(u)[:, None]
        detour = 0.5 * np.exp(-0.5 * ((u + 2.5) / 0.3) ** 2)[:, None]
        noise = 0.1 * rng.standard_normal(f.shape)  # sensor noise, independent per sample
        mask = np.ones(u.size, dtype=bool)
        models[rate] = spread_noise([(u, f, mask), (u, f + detour + noise, mask)])
    slow, fast = models[10.0], models[1000.0]
    assert slow is not None and fast is not None
    assert fast.rho == pytest.approx(5.0 / 200.0, rel=1e-4)  # span 5 - one spacing
    q = np.linspace(-4.5, -0.5, 200)
    v_slow, v_fast = slow.evaluate(q)[0][:, 0], fast.evaluate(q)[0][:, 0]
    # E[v] = detour^2 / 2 + noise variance (0.01) / 2; at 1 kHz every sample counts (bins of
    # ~125 samples; measured max error 0.004), at 10 Hz ~5 samples per rho (measured 0.028)
    truth = 0.5 * (0.5 * np.exp(-0.5 * ((q + 2.5) / 0.3) ** 2)) ** 2 + 0.005
    assert np.max(np.abs(v_fast - truth)) < 0.01
    assert np.max(np.abs(v_slow - truth)) < 0.05
