"""Reduced-rank GP (core.gp.hilbert) against the exact GP (core.gp.gp), finite differences and
direct sums; and through train_agent and the model file.

Gradient of the approximate LML (the formulas in ``_Evaluator``). With Z = I + S A S,
S = diag(s), bt = S b, a = Z^-1 bt and LML = -1/2 (y^T Lambda^-1 y - bt^T a + sum log lam +
log|Z| + m log 2 pi):

- d log s_j: dZ = E_j P + P E_j with P = Z - I, so d log|Z| = 2 (Z^-1 P)_jj = 2 (1 - Z^-1_jj);
  d(bt^T Z^-1 bt) = 2 a_j bt_j - 2 a_j (P a)_j = 2 a_j^2 (P a = bt - a). Hence
  dLML / d log s_j = a_j^2 - 1 + Z^-1_jj; log s_j = log sigma_f + log(2 pi) / 4 + log(l) / 2
  - (w_j l)^2 / 4 gives the chain rule to log l and log sigma_f.
- t = log sigma_n^2 with Lambda = sigma_n^2 I: P and bt scale as e^-t, so
  dLML/dt = -1/2 (-y^T y / sigma_n^2 + a^T bt + a^T a + m - M + tr Z^-1).

The tests check these against central differences of the LML itself, not against each other.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.linalg import solve_triangular

from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.core.dmp.dmp import DmpParams
from gpdmp_cli.core.dmp.fit_notes import TABLE_TOL, render_notes
from gpdmp_cli.core.dmp.train import train_agent
from gpdmp_cli.core.gp.gp import (
    HYPER_NAMES,
    Hyper,
    default_bounds,
    default_start,
    fit_gp,
    log_marginal_likelihood,
    posterior,
)
from gpdmp_cli.core.gp.hilbert import (
    Basis,
    GramCache,
    features,
    fit_hilbert,
    hilbert_lml,
    hilbert_posterior,
    make_basis,
    spectral_cutoff,
)
from gpdmp_cli.core.gp.hilbert import trig_sums as _trig_sums
from gpdmp_cli.core.gp.hilbert.basis import posterior_basis
from gpdmp_cli.core.gp.hilbert.projection import groups_for, project
from gpdmp_cli.core.gp.hilbert.solve import (
    REFINE_ABOVE,
    SOLVERS,
    condition,
    rounding_bounds,
    solve,
    solve_qr,
)
from gpdmp_cli.core.gp.hilbert.sums import residual_sums, sine_series
from gpdmp_cli.core.gp.limits import NORMAL_EQUATIONS_TOL
from gpdmp_cli.core.gp.predictor import table_from_gp
from gpdmp_cli.errors import FitError

#: Synthetic movements that do not come to rest, or random fits: the diagnostics they draw
#: (tests/core/test_diagnostics.py tests those) are not what these tests are about.
SYNTHETIC = pytest.mark.filterwarnings("ignore::gpdmp_cli.errors.GpdmpWarning")

HYP = Hyper(lengthscale=1.3, signal_std=2.0, noise_std=0.01)


def signal(X: np.ndarray) -> np.ndarray:
    return 3.0 * np.sin(X) * np.exp(0.1 * X) + 0.5 * np.cos(2.3 * X)


@pytest.fixture(scope="module")
def big() -> tuple[np.ndarray, np.ndarray]:
    """m = 5 000 over 20 log-phase units (15 length-scales) with a 2-unit gap."""
    rng = np.random.default_rng(1)
    X = np.sort(rng.uniform(-20.0, 0.0, 5_400))
    X = X[(X < -12.0) | (X > -10.0)][:5_000]
    return X, signal(X) + 0.01 * rng.standard_normal(X.size)


@pytest.mark.slow
def test_posterior_matches_exact_gp_at_5000_samples(big: tuple) -> None:
    """The issue's bound: mean and std within 1e-3 sigma_f of the exact GP, same hyperparameters,
    over the data, the gap and 10 length-scales beyond (where the predictor table reaches)."""
    X, y = big
    exact = posterior(X, y, HYP)
    approx = hilbert_posterior(X, y, HYP)
    u = np.linspace(X.min() - 13.0, X.max() + 13.0, 1_500)
    me, ve = exact.predict(u)
    ma, va = approx.predict(u)
    sf, sn2 = HYP.signal_std, HYP.noise_std**2
    err_mean = np.max(np.abs(me - ma)) / sf
    err_std = np.max(np.abs(np.sqrt(ve + sn2) - np.sqrt(va + sn2))) / sf
    assert err_mean < 1e-3 and err_std < 1e-3
    # Far tighter in fact (measured 1e-7 / 1e-9): the basis drops < 1e-20 of the prior.
    assert err_mean < 1e-5 and err_std < 1e-6
    assert approx.M < 200  # ~3 features per length-scale over data + 2 x 15 l, not m


@pytest.mark.slow
def test_lml_and_gradient_match_exact(big: tuple) -> None:
    X, y = big
    for h in (HYP, Hyper(0.7, 1.0, 0.05), Hyper(3.1, 5.0, 0.02)):
        theta = h.as_log()
        f, g = hilbert_lml(X, y, theta)
        fe, ge = log_marginal_likelihood(X, y, theta)
        # LMLs of ~1e4 nats; the approximation's share is below 1e-3 nats.
        assert abs(f - fe) < 1e-3
        assert_allclose(g, ge, rtol=1e-6, atol=1e-3)


def _fd(fn, theta: np.ndarray, step: float = 1e-5) -> np.ndarray:
    out = np.empty(3)
    for j in range(3):
        e = np.zeros(3)
        e[j] = step
        out[j] = (fn(theta + e) - fn(theta - e)) / (2 * step)
    return out


@pytest.mark.parametrize("hetero", [False, True])
def test_gradient_is_the_derivative_of_the_approximate_lml(hetero: bool) -> None:
    rng = np.random.default_rng(2)
    X = np.sort(rng.uniform(-10.0, 0.0, 800))
    y = signal(X) + 0.02 * rng.standard_normal(X.size)
    extra = 1e-3 * (1.0 + np.sin(X)) ** 2 if hetero else None
    # l = 1.3 lies inside the octave [1, 2): the basis is the same at theta +- step.
    theta = HYP.as_log()
    _, g = hilbert_lml(X, y, theta, extra=extra)
    fd = _fd(lambda t: hilbert_lml(X, y, t, np.zeros(3, bool), extra=extra)[0], theta)
    # central differences of an LML of ~2e3 nats at step 1e-5: ~1e-5 relative noise
    assert_allclose(g, fd, rtol=1e-5, atol=1e-4)
    _, g_l = hilbert_lml(X, y, theta, np.array([True, False, False]), extra=extra)
    assert_allclose(g_l, g[:1])


@pytest.mark.slow
def test_fit_reaches_the_exact_optimum() -> None:
    rng = np.random.default_rng(3)
    X = np.sort(rng.uniform(-15.0, 0.0, 1_200))
    y = signal(X) + 0.01 * rng.standard_normal(X.size)
    b = default_bounds(X, y)
    start = default_start(X, y, b)
    opt = frozenset(HYPER_NAMES)
    approx = fit_hilbert(X, y, start, opt, b, restarts=1)
    exact = fit_gp(X, y, start, opt, b, restarts=1)
    at_approx = log_marginal_likelihood(X, y, approx.posterior.hyper.as_log())[0]
    # the exact LML at the reduced-rank optimum is the exact optimum to within 1e-3 nats
    assert at_approx > exact.log_marginal_likelihood - 1e-3
    assert_allclose(approx.posterior.hyper.lengthscale, exact.posterior.hyper.lengthscale,
                    rtol=1e-3)  # fmt: skip
    assert approx.lengthscale_floor <= b["lengthscale"][1]


def test_heteroscedastic_posterior_matches_exact() -> None:
    rng = np.random.default_rng(4)
    X = np.sort(rng.uniform(-12.0, 0.0, 1_500))
    y = signal(X) + 0.02 * rng.standard_normal(X.size)
    extra = 0.05 * np.exp(-((X + 6.0) ** 2))  # two demonstrations disagreeing around -6
    exact = posterior(X, y, HYP, extra)
    approx = hilbert_posterior(X, y, HYP, extra)
    u = np.linspace(-20.0, 8.0, 800)
    me, ve = exact.predict(u)
    ma, va = approx.predict(u)
    assert np.max(np.abs(me - ma)) < 1e-5 * HYP.signal_std
    assert np.max(np.abs(np.sqrt(ve) - np.sqrt(va))) < 1e-5 * HYP.signal_std
    assert_allclose(approx.log_marginal_likelihood, exact.log_marginal_likelihood, atol=1e-3)


def test_tiny_noise_at_60000_samples_stays_positive_definite() -> None:
    """sigma_f / sigma_n = 2.5e4 at m = 60 000: a plain running sum made A indefinite here
    (Z's smallest eigenvalue -0.17); the compensated sums keep Z >= I - 2e-3."""
    X = np.linspace(-50.0, 0.0, 60_000)
    rng = np.random.default_rng(5)
    y = 2.0 * np.sin(1.2 * X + 1.0) * np.exp(0.02 * X) + 1e-3 * rng.standard_normal(X.size)
    h = Hyper(3.4, 25.5, 1e-3)
    post = hilbert_posterior(X, y, h)
    assert post.lift == 0.0
    m, v = post.predict(X[::997])
    assert np.all(np.isfinite(m)) and v is not None and np.all(v >= 0)
    assert np.max(np.abs(m - y[::997])) < 1e-2  # noise 1e-3, signal ~2


def test_trig_sums_and_features_match_direct_evaluation() -> None:
    rng = np.random.default_rng(6)
    theta = rng.uniform(0.0, np.pi, 3_001)
    w = rng.uniform(0.5, 2.0, (2, theta.size))
    C, S = _trig_sums(theta, w, w[::-1].copy(), 81, 70)
    n = np.arange(81)
    C_ref = np.cos(np.outer(n, theta)) @ w.T
    S_ref = np.sin(np.outer(np.arange(1, 71), theta)) @ w[::-1].T
    # sums of ~3e3 terms of size ~1: absolute rounding ~1e-12
    assert_allclose(C, C_ref, rtol=0, atol=1e-10)
    assert_allclose(S, S_ref, rtol=0, atol=1e-10)
    sn, cs = features(theta[:50], 200)
    j = np.arange(1, 201)
    assert_allclose(sn, np.sin(np.outer(theta[:50], j)), atol=1e-12)
    assert_allclose(cs, np.cos(np.outer(theta[:50], j)), atol=1e-12)
    c = rng.standard_normal(200)
    # 13 queries: one whole lane block of 8 and a partial one
    assert_allclose(sine_series(theta[:13], c), np.sin(np.outer(theta[:13], j)) @ c, atol=1e-11)
    # the residual projected back: sum_i r_i sin(j theta_i), r = (ysum - count f) / lam
    q = theta[:37]
    ysum, count, lam = rng.standard_normal(37), rng.integers(1, 4, 37).astype(float), w[0, :37]
    sines = np.sin(np.outer(q, j))
    ref = sines.T @ ((ysum - count * (sines @ c)) / lam)
    assert_allclose(residual_sums(q, c, ysum, count, lam), ref, rtol=0, atol=1e-10)


def _cholesky_ld(Z: np.ndarray) -> np.ndarray:
    """Lower Cholesky factor of Z in long double (numpy's linalg has none)."""
    L = np.zeros_like(Z)
    for j in range(Z.shape[0]):
        L[j, j] = np.sqrt(Z[j, j] - L[j, :j] @ L[j, :j])
        L[j + 1 :, j] = (Z[j + 1 :, j] - L[j + 1 :, :j] @ L[j, :j]) / L[j, j]
    return L


def _forward_ld(L: np.ndarray, B: np.ndarray) -> np.ndarray:
    out = np.zeros_like(B)
    for i in range(L.shape[0]):
        out[i] = (B[i] - L[i, :i] @ out[:i]) / L[i, i]
    return out


@pytest.mark.slow  # the long-double reference: ~4 s per ratio
@pytest.mark.parametrize("ratio", [100.0, 1e3, 3e3, 1e4])
def test_posterior_rounding_against_a_long_double_reference(ratio: float) -> None:
    """The reduced-rank posterior on one basis (m = 3 000, sigma_f / sigma_n 100..1e4)
    against the same posterior in long double (64-bit mantissa): the refined mean is at
    least 10x closer than the factor's own solve (the semi-normal equations of the QR route),
    the normal equations' std error is within their bound, and hilbert_posterior takes the
    normal equations exactly when that bound is within NORMAL_EQUATIONS_TOL."""
    LD = np.longdouble
    X = np.linspace(-2.0, 0.0, 3_000)
    h = Hyper(0.03, 1.0, 1.0 / ratio)
    rng = np.random.default_rng(int(ratio))
    y = np.sin(X / h.lengthscale * 0.7) * np.cos(X / h.lengthscale * 0.3)
    y = y + h.noise_std * rng.standard_normal(X.size)
    c = spectral_cutoff(X.size, 1.0, h.noise_std)
    basis = posterior_basis(X, h, c)
    lam = np.full(X.size, h.noise_std**2)
    s = basis.sqrt_spectrum(h)
    # the reference: Z = I + B^T B, B = Lambda^-1/2 Phi diag(s), all in long double
    half = LD(basis.half_width)
    th = (X.astype(LD) - LD(basis.centre) + half) * (LD(np.pi) / (2 * half))
    B = np.sin(np.outer(th, np.arange(1, basis.n + 1, dtype=LD))) / np.sqrt(half)
    B *= s.astype(LD) / LD(h.noise_std)
    L = _cholesky_ld(B.T @ B + np.eye(basis.n, dtype=LD))
    a_ref = _forward_ld(L.T[::-1, ::-1], _forward_ld(L, B.T @ (y / h.noise_std))[::-1])[::-1]
    p, _ = features(basis.angle(np.linspace(-2.3, 0.3, 300)), basis.n)
    p *= s / math.sqrt(basis.half_width)  # diag(s) phi(x): mean = p . a, V = |L^-1 p|^2
    v_ref = np.sum(_forward_ld(L, p.T.astype(LD)) ** 2, axis=0)

    def mean_err(a: np.ndarray) -> float:
        return float(np.max(np.abs(p.astype(LD) @ (a.astype(LD) - a_ref))))

    def std_err(L_Z: np.ndarray) -> float:
        v = np.sum(solve_triangular(L_Z, p.T, lower=True) ** 2, axis=0)
        sn2 = h.noise_std**2
        return float(np.max(np.abs(np.sqrt(v + sn2) - np.sqrt(v_ref + LD(sn2)))))

    g, lam_u = groups_for(X, lam)
    P = project(basis, g, y, lam, lam_u)
    ne = solve(P.A, P.b, s, P.yWy, P.sum_log_lam, X.size)
    qr = solve_qr(basis, X, y, lam, s)
    assert ne is not None and qr is not None and ne.lift == 0.0
    std_bound, mean_bound = rounding_bounds(condition(ne, s, P.A), ne.a)
    assert std_err(ne.L_Z) <= std_bound
    assert mean_err(ne.a) <= mean_bound
    post = hilbert_posterior(X, y, h, basis=basis)
    assert post.rounding_bound == pytest.approx(std_bound, rel=1e-9)
    assert post.solver == SOLVERS[0 if std_bound <= NORMAL_EQUATIONS_TOL else 1]
    assert post.solver == ("normal equations" if ratio <= 1e3 else "streamed QR")
    own = mean_err(ne.a if post.solver == SOLVERS[0] else qr.a)
    if mean_bound <= REFINE_ABOVE:  # sigma_f / sigma_n = 100: the factor's solve is enough
        assert post.refinement is None and own <= 0.1 * REFINE_ABOVE
    else:
        assert post.refinement is not None
        assert mean_err(post.weights / s) <= 0.1 * own
    assert NORMAL_EQUATIONS_TOL <= TABLE_TOL  # the rounding stays within the table's bound


def test_basis_choice() -> None:
    assert spectral_cutoff(10, 1.0, 1.0) >= 6.0
    assert spectral_cutoff(60_000, 100.0, 1e-6) > spectral_cutoff(1_000, 100.0, 1e-6)
    b = make_basis(-5.0, 0.0, 0.5, 2.5, 10.0)
    assert b.centre == -2.5 and b.half_width == 5.0
    assert b.omega[-1] * 0.5 >= 10.0  # reaches the cutoff
    s = b.sqrt_spectrum(Hyper(0.5, 2.0, 0.1))
    # the features' prior variance sum_j s_j^2 phi_j(x)^2 is sigma_f^2 away from the ends
    sn, _ = features(b.angle(np.array([-2.5, -1.0])), b.n)
    assert_allclose((sn**2 / b.half_width) @ s**2, 4.0, rtol=1e-10)


def test_errors() -> None:
    with pytest.raises(FitError, match="invalid basis"):
        Basis(0.0, -1.0, 3)
    with pytest.raises(FitError, match="spectral_cutoff needs"):
        spectral_cutoff(0, 1.0, 1.0)
    X = np.linspace(-10.0, 0.0, 500)
    with pytest.raises(FitError, match="max_basis"):
        hilbert_posterior(X, np.sin(X), Hyper(0.01, 1.0, 0.1), max_basis=100)
    with pytest.raises(FitError, match=r"raise \[gp\] max_basis"):
        fit_hilbert(X, np.sin(X), Hyper(0.01, 1.0, 0.1), frozenset({"lengthscale"}),
                    {"lengthscale": (0.001, 0.002)}, max_basis=64)  # fmt: skip
    with pytest.raises(FitError, match="GramCache was made for other inputs"):
        fit_hilbert(X, np.sin(X), HYP, frozenset({"lengthscale"}), {"lengthscale": (0.5, 5.0)},
                    grams=GramCache(X[:10]))  # fmt: skip


@pytest.mark.slow
def test_gram_cache_is_shared_and_exact() -> None:
    X = np.linspace(-8.0, 0.0, 2_000)
    grams = GramCache(X)
    opt = frozenset(HYPER_NAMES)
    b = default_bounds(X, np.sin(X))
    for y in (np.sin(X), np.cos(1.5 * X)):
        shared = fit_hilbert(X, y, default_start(X, y, b), opt, b, restarts=0, grams=grams)
        alone = fit_hilbert(X, y, default_start(X, y, b), opt, b, restarts=0)
        assert shared.posterior.hyper == alone.posterior.hyper
    assert len(grams._grams) >= 1


def test_table_of_exact_posterior_matches_exact_with_tiny_noise() -> None:
    """The table of an exact posterior (kernel expanded in the sine basis) against the exact
    GP's stable predict, at sigma_f / sigma_n = 1e5 where an explicit K^-1 loses the variance."""
    X = np.linspace(-6.0, 0.0, 1_000)
    y = signal(X)
    h = Hyper(0.8, 3.0, 3e-5)
    post = posterior(X, y, h)
    table = table_from_gp([post])
    u = np.linspace(-14.0, 7.9, 1_777)
    m_t, s_t = table.evaluate(u)
    m_e, v_e = post.predict(u)
    assert v_e is not None and s_t is not None
    assert np.max(np.abs(m_t[:, 0] - m_e)) < 1e-6 * h.signal_std
    assert np.max(np.abs(s_t[:, 0] - np.sqrt(v_e + h.noise_std**2))) < 1e-6 * h.signal_std


def _demo(T: int, phase_shift: float = 0.0) -> Demonstration:
    t = np.linspace(0.0, 20.0, T)
    x = np.stack([np.sin(0.5 * t + phase_shift), 0.3 * t + np.cos(0.8 * t)], axis=1)
    xd = np.gradient(x, t, axis=0)
    xdd = np.gradient(xd, t, axis=0)
    return Demonstration(t=t, x=x, xd=xd, xdd=xdd, mask=np.ones(T, bool), source="synthetic")


@SYNTHETIC
@pytest.mark.slow
def test_train_agent_switches_above_exact_max_and_says_so() -> None:
    p = DmpParams(alpha=10.0, beta=2.5, gamma=1.0, tau=20.0)
    demos = [_demo(2_500)]
    hyper = {"lengthscale": (0.2,), "noise_std": (0.01,)}  # signal_std: RMS of the targets
    approx = train_agent("a", demos, p, hyper=hyper, optimize=frozenset(), exact_max=1_000)
    exact = train_agent("a", demos, p, hyper=hyper, optimize=frozenset(), method="exact")
    assert approx.gp_method == "hilbert" and exact.gp_method == "exact"
    assert approx.basis is not None and approx.basis_weights is not None
    assert any("reduced-rank GP" in n and "error estimate" in n for n in render_notes(approx))
    assert any("auto: m > exact_max = 1000" in n for n in render_notes(approx))
    u = np.linspace(float(approx.X.min()) - 3.0, float(approx.X.max()) + 3.0, 2_000)
    ma, sa = approx.table.evaluate(u)
    me, se = exact.table.evaluate(u)
    assert sa is not None and se is not None
    sf = approx.signal_std  # (2,), the targets' RMS: 86 and 207
    # sigma_f / sigma_n = 2e4 with 500 samples per length-scale: the exact GP itself is only
    # good to ~1e-4 sigma_f here (iterative refinement of its solve moves the mean by 4e-4
    # sigma_f 3 length-scales beyond the data). The bound, 1e-3 sigma_f, holds.
    assert np.all(np.max(np.abs(ma - me), axis=0) < 1e-3 * sf)
    assert np.all(np.max(np.abs(sa - se), axis=0) < 1e-6 * sf)
    # the stored weights reproduce the mean: mean(x) = sum_j w_j sin(j theta(x)) / sqrt(L)
    c, half, n = approx.basis[0]
    b = Basis(c, half, n)
    near = u[(u > approx.X.min() - 1.0) & (u < approx.X.max() + 1.0)]  # inside the table
    sn, _ = features(b.angle(near), n)
    mean = sn @ approx.basis_weights[0] / math.sqrt(half)
    # the table's interpolation error bound: 1e-7 min sigma_f, or the posterior's error
    # estimate where larger (here, sigma_f / sigma_n = 2e4: "predictor table to within ...")
    tol = next((float(n.split()[4]) for n in render_notes(approx)
                if n.startswith("predictor table to within")), 1e-7)  # fmt: skip
    assert tol == 1e-6  # the estimate (7e-4 of min sigma_f) is above the cap
    assert_allclose(mean, approx.table.evaluate(near)[0][:, 0], rtol=0, atol=tol * sf.min())


@SYNTHETIC
@pytest.mark.slow
def test_train_agent_several_demonstrations_reduced_rank() -> None:
    p = DmpParams(alpha=10.0, beta=2.5, gamma=1.0, tau=20.0)
    demos = [_demo(1_500), _demo(1_500, phase_shift=0.05)]
    model = train_agent("a", demos, p, restarts=0, exact_max=1_000)
    assert model.gp_method == "hilbert" and model.extra_noise is not None
    assert model.X.shape[0] == 3_000
    assert np.all(np.isfinite(model.log_marginal_likelihood))


@SYNTHETIC
def test_auto_below_exact_max_searches_reduced_rank_and_reports_exact_lml() -> None:
    p = DmpParams(alpha=10.0, beta=2.5, gamma=1.0, tau=20.0)
    model = train_agent("a", [_demo(600)], p, restarts=0)
    assert model.gp_method == "exact"
    lines = [n for n in render_notes(model) if "log marginal likelihood at the fitted" in n]
    assert len(lines) == 2  # one per dimension


@pytest.mark.slow
@pytest.mark.parametrize("noise", ["homo", "hetero", "hetero-per-sample"])
def test_equal_inputs_are_merged_exactly(noise: str) -> None:
    """Three demonstrations sharing their inputs (resampled at one rate): the projections sum
    over the 900 distinct inputs; LML, gradient and posterior equal the exact GP's on all
    2 700 samples. Extra noise that is not a function of the input alone (per-sample) is not
    merged and must give the exact result too."""
    rng = np.random.default_rng(11)
    x = np.sort(rng.uniform(-9.0, 0.0, 900))
    X = np.concatenate([x, x, x])
    y = signal(X) + 0.05 * rng.standard_normal(X.size)
    extra = None
    if noise == "hetero":
        extra = 0.01 * np.exp(-((X + 4.0) ** 2))
    elif noise == "hetero-per-sample":
        extra = 0.01 * np.exp(-((X + 4.0) ** 2)) + 1e-3 * rng.uniform(size=X.size)
    h = Hyper(1.3, 2.0, 0.05)
    f, g = hilbert_lml(X, y, h.as_log(), extra=extra)
    fe, ge = log_marginal_likelihood(X, y, h.as_log(), extra=extra)
    assert abs(f - fe) < 1e-4
    assert_allclose(g, ge, rtol=1e-6, atol=1e-4)
    exact = posterior(X, y, h, extra)
    approx = hilbert_posterior(X, y, h, extra)
    u = np.linspace(-15.0, 6.0, 700)
    me, ve = exact.predict(u)
    ma, va = approx.predict(u)
    assert np.max(np.abs(me - ma)) < 1e-6 * h.signal_std
    assert np.max(np.abs(np.sqrt(ve) - np.sqrt(va))) < 1e-6 * h.signal_std
    assert_allclose(approx.log_marginal_likelihood, exact.log_marginal_likelihood, atol=1e-4)


@pytest.mark.slow
def test_heteroscedastic_search_reaches_the_full_search_optimum() -> None:
    """fit_hilbert searches with extra noise on the homoscedastic likelihood and refines on
    the heteroscedastic one; its optimum must be as good as L-BFGS-B from the same starts run
    directly on the heteroscedastic likelihood (hilbert_lml), within 1e-3 nats."""
    import scipy.optimize

    rng = np.random.default_rng(12)
    X = np.sort(rng.uniform(-12.0, 0.0, 1_500))
    extra = 0.5 * np.exp(-((X + 6.0) ** 2))  # demonstrations disagree strongly around -6
    y = signal(X) + np.sqrt(0.02**2 + extra) * rng.standard_normal(X.size)
    b = default_bounds(X, y)
    start = default_start(X, y, b)
    opt = frozenset(HYPER_NAMES)
    two_stage = fit_hilbert(X, y, start, opt, b, restarts=2, extra=extra)
    # the same box as fit_hilbert's: the lengthscale from the floor max_basis features resolve
    lo = np.log([max(b["lengthscale"][0], two_stage.lengthscale_floor), b["signal_std"][0],
                 b["noise_std"][0]])  # fmt: skip
    hi = np.log([b[k][1] for k in HYPER_NAMES])
    starts = [np.clip(start.as_log(), lo, hi), *np.random.default_rng(0).uniform(lo, hi, (2, 3))]
    best = -math.inf
    for x0 in starts:
        res = scipy.optimize.minimize(
            lambda t: tuple(-v for v in hilbert_lml(X, y, t, extra=extra)), x0, jac=True,
            method="L-BFGS-B", bounds=list(zip(lo, hi, strict=True)),
        )  # fmt: skip
        best = max(best, -res.fun)
    at_two_stage = hilbert_lml(X, y, two_stage.posterior.hyper.as_log(), extra=extra)[0]
    assert at_two_stage > best - 1e-3
    # and the heteroscedastic optimum is not the homoscedastic one: sigma_n is smaller
    homo = fit_hilbert(X, y, start, opt, b, restarts=2)
    assert two_stage.posterior.hyper.noise_std < 0.8 * homo.posterior.hyper.noise_std


@SYNTHETIC
@pytest.mark.slow
def test_table_tolerance_follows_the_reduced_rank_error_estimate() -> None:
    """Here (fixed l = 0.05, sigma_n = 8) the reduced-rank posterior's error estimate (1.9e-7
    sigma_f in dim 1: 4.7e-7 of the smaller sigma_f) exceeds the table's 1e-7: the table is
    built to the estimate, says so, and every interval meets it. (The optimised fit of this
    demonstration, which an earlier version of this test used, now estimates 4e-10: its
    estimate had been the semi-normal equations' rounding, which the refined mean removed.)"""
    p = DmpParams(alpha=10.0, beta=2.5, gamma=1.0, tau=20.0)
    hyper = {"lengthscale": (0.05,), "noise_std": (8.0,)}
    model = train_agent("a", [_demo(3_000)], p, hyper=hyper, optimize=frozenset(),
                        exact_max=1_000)  # fmt: skip
    assert model.gp_method == "hilbert"
    tol_note = [n for n in render_notes(model) if n.startswith("predictor table to within")]
    assert len(tol_note) == 1
    tol = float(tol_note[0].split()[4])
    assert 1e-7 < tol < 1e-6
    worst = max(model.table.error_mean, model.table.error_std) / float(np.min(model.signal_std))
    assert worst <= tol * 1.0001
    assert not any("predictor table's interpolation error" in n for n in render_notes(model))
