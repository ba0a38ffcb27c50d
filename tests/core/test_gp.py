"""Tests of gpdmp_cli.core.gp.gp: references (scikit-learn), finite differences, properties,
errors."""

from __future__ import annotations

import numpy as np
import pytest
from examples import examples
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, WhiteKernel
from sklearn.gaussian_process.kernels import ConstantKernel as C

from gpdmp_cli.core.gp import gp
from gpdmp_cli.core.gp.gp import HYPER_NAMES, Hyper
from gpdmp_cli.errors import FitError

FREE_MASKS = [
    (True, True, True),
    (True, False, False),
    (False, True, False),
    (False, False, True),
    (True, False, True),
    (False, True, True),
]


def _data(m: int = 40, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Irregular inputs on [0, 10] and a smooth signal of std ~2 with noise 0.1."""
    rng = np.random.default_rng(seed)
    X = np.sort(rng.uniform(0.0, 10.0, m))
    y = 2.0 * np.sin(X) + np.cos(2.5 * X) + 0.1 * rng.standard_normal(m)
    return X, y


def _sk_kernel(h: Hyper, bounds: dict[str, tuple[float, float]] | None = None):
    """ConstantKernel(sigma_f^2) * RBF(l) + WhiteKernel(sigma_n^2), with squared std bounds."""
    if bounds is None:
        return C(h.signal_std**2, "fixed") * RBF(h.lengthscale, "fixed") + WhiteKernel(
            h.noise_std**2, "fixed"
        )
    sq = {k: (lo**2, hi**2) for k, (lo, hi) in bounds.items()}
    return C(h.signal_std**2, sq["signal_std"]) * RBF(
        h.lengthscale, bounds["lengthscale"]
    ) + WhiteKernel(h.noise_std**2, sq["noise_std"])


# --- references ------------------------------------------------------------------------------


def test_predict_matches_sklearn() -> None:
    X, y = _data()
    h = Hyper(lengthscale=0.9, signal_std=1.7, noise_std=0.2)
    Xs = np.linspace(-3.0, 13.0, 101)  # inside, between and far outside the data
    post = gp.posterior(X, y, h)
    mean, var = post.predict(Xs)

    # alpha = sigma_n^2 without a WhiteKernel: sklearn's std is then the latent std.
    ref = GaussianProcessRegressor(
        C(h.signal_std**2, "fixed") * RBF(h.lengthscale, "fixed"),
        alpha=h.noise_std**2,
        optimizer=None,
    ).fit(X[:, None], y)
    ref_mean, ref_std = ref.predict(Xs[:, None], return_std=True)
    # Both solve the same well-conditioned (cond ~1e3) system by Cholesky: agreement is limited
    # by rounding, ~1e-13; 1e-8 relative leaves room for BLAS differences. The absolute part
    # covers means that are ~0 far from the data.
    assert_allclose(mean, ref_mean, rtol=1e-8, atol=1e-8 * h.signal_std)
    assert_allclose(var, ref_std**2, rtol=0, atol=1e-8 * h.signal_std**2)

    # With a WhiteKernel sklearn's std includes the noise: subtract sigma_n^2.
    ref_w = GaussianProcessRegressor(_sk_kernel(h), alpha=0.0, optimizer=None).fit(X[:, None], y)
    ref_mean_w, ref_std_w = ref_w.predict(Xs[:, None], return_std=True)
    assert_allclose(mean, ref_mean_w, rtol=1e-8, atol=1e-8 * h.signal_std)
    assert_allclose(var, ref_std_w**2 - h.noise_std**2, rtol=0, atol=1e-8 * h.signal_std**2)


def test_lml_and_gradient_match_sklearn() -> None:
    X, y = _data()
    h = Hyper(lengthscale=1.3, signal_std=0.9, noise_std=0.25)
    wide = dict.fromkeys(HYPER_NAMES, (1e-3, 1e3))  # free (not "fixed") so theta has 3 entries
    ref = GaussianProcessRegressor(_sk_kernel(h, wide), alpha=0.0, optimizer=None).fit(
        X[:, None], y
    )
    names = [p.name for p in ref.kernel_.hyperparameters]
    assert names == ["k1__k1__constant_value", "k1__k2__length_scale", "k2__noise_level"]
    # sklearn theta = log([sigma_f^2, l, sigma_n^2]).
    ref_lml, ref_grad = ref.log_marginal_likelihood(ref.kernel_.theta, eval_gradient=True)

    lml, grad = gp.log_marginal_likelihood(X, y, h.as_log())
    # d/dlog sigma = 2 d/dlog sigma^2; reorder to (l, sigma_f, sigma_n).
    expected = np.array([ref_grad[1], 2.0 * ref_grad[0], 2.0 * ref_grad[2]])
    # Same O(m^3) algebra in a different order (our sigma_f term uses alpha^T K alpha = y^T
    # alpha): rounding is ~1e-12 of the LML's magnitude (~50); 1e-9 relative is generous.
    assert_allclose(lml, ref_lml, rtol=1e-10)
    assert_allclose(grad, expected, rtol=1e-8, atol=1e-9 * abs(ref_lml))
    assert_allclose(gp.posterior(X, y, h).log_marginal_likelihood, lml, rtol=1e-12)


@pytest.mark.parametrize("free", FREE_MASKS)
def test_gradient_matches_finite_differences(free: tuple[bool, bool, bool]) -> None:
    X, y = _data(m=30, seed=2)
    theta = np.log([0.7, 1.5, 0.3])
    mask = np.array(free)
    lml, grad = gp.log_marginal_likelihood(X, y, theta, free=mask)
    assert grad.shape == (mask.sum(),)
    h = 1e-5  # central differences: truncation ~h^2 |f'''| ~1e-9, rounding ~eps |f| / h ~1e-10
    fd = []
    for j in np.flatnonzero(mask):
        e = np.zeros(3)
        e[j] = h
        hi, _ = gp.log_marginal_likelihood(X, y, theta + e, free=mask)
        lo, _ = gp.log_marginal_likelihood(X, y, theta - e, free=mask)
        fd.append((hi - lo) / (2 * h))
    assert_allclose(grad, fd, rtol=1e-6, atol=1e-7)
    full_lml, full_grad = gp.log_marginal_likelihood(X, y, theta)
    assert lml == full_lml
    assert_allclose(grad, full_grad[mask], rtol=1e-12, atol=1e-12)  # same algebra


def test_fit_reaches_sklearn_optimum() -> None:
    X, y = _data(m=80, seed=3)
    bounds = gp.default_bounds(X, y)
    start = gp.default_start(X, y, bounds)
    fit = gp.fit_gp(X, y, start, set(HYPER_NAMES), bounds, restarts=2)

    ref = GaussianProcessRegressor(
        _sk_kernel(start, bounds), alpha=0.0, n_restarts_optimizer=3, random_state=0
    ).fit(X[:, None], y)
    # Both stop on L-BFGS-B's relative-reduction test (2.2e-9 |LML| ~ 1e-7 here), so equal
    # optima can differ by ~1e-7; the brief's margin is 1e-6.
    assert fit.log_marginal_likelihood >= ref.log_marginal_likelihood_value_ - 1e-6
    assert fit.starts == 3 and fit.n_evaluations > 3 and fit.converged
    h = fit.posterior.hyper
    for name in HYPER_NAMES:
        lo, hi = bounds[name]
        assert lo <= getattr(h, name) <= hi
    # The optimum is a stationary point of the free parameters (interior here).
    _, grad = gp.log_marginal_likelihood(X, y, h.as_log())
    assert np.max(np.abs(grad)) < 1e-2


def test_fit_subset_keeps_fixed_and_is_deterministic() -> None:
    X, y = _data(m=50, seed=4)
    bounds = gp.default_bounds(X, y)
    start = Hyper(lengthscale=0.5, signal_std=1.0, noise_std=0.1)
    a = gp.fit_gp(X, y, start, {"lengthscale", "signal_std"}, bounds, restarts=2)
    b = gp.fit_gp(X, y, start, frozenset({"lengthscale", "signal_std"}), bounds, restarts=2)
    assert a.posterior.hyper == b.posterior.hyper  # restarts come from default_rng(0)
    assert a.posterior.hyper.noise_std == 0.1
    # Fixing noise at 0.1 cannot beat the fully free optimum.
    full = gp.fit_gp(X, y, start, set(HYPER_NAMES), bounds, restarts=2)
    assert full.log_marginal_likelihood >= a.log_marginal_likelihood - 1e-6


def test_restarts_escape_a_local_optimum() -> None:
    # A fast sine (period ~1) started at the longest length-scale with all-noise std: from
    # there L-BFGS-B settles in the "everything is noise" basin; a restart finds the signal.
    rng = np.random.default_rng(1)
    X = np.sort(rng.uniform(0.0, 10.0, 60))
    y = np.sin(6 * X) + 0.1 * rng.standard_normal(60)
    bounds = gp.default_bounds(X, y)
    start = Hyper(bounds["lengthscale"][1], 1.0, 1.0)
    trapped = gp.fit_gp(X, y, start, set(HYPER_NAMES), bounds, restarts=0)
    best = gp.fit_gp(X, y, start, set(HYPER_NAMES), bounds, restarts=2)
    assert trapped.posterior.hyper.noise_std > 0.5  # noise explains the data
    assert best.log_marginal_likelihood > trapped.log_marginal_likelihood + 10.0
    assert best.posterior.hyper.noise_std == pytest.approx(0.1, rel=0.5)  # the true noise


def test_fit_without_optimisation_and_clipped_start() -> None:
    X, y = _data(m=20)
    start = Hyper(lengthscale=1.0, signal_std=2.0, noise_std=0.1)
    res = gp.fit_gp(X, y, start, set(), {}, restarts=5)
    assert res.posterior.hyper == start and res.starts == 0 and res.n_evaluations == 0
    assert res.log_marginal_likelihood == gp.posterior(X, y, start).log_marginal_likelihood

    # A start above the lengthscale bounds is clipped into them; with the bounds collapsed to
    # one value the result must be exactly that value.
    res = gp.fit_gp(X, y, Hyper(50.0, 2.0, 0.1), {"lengthscale"}, {"lengthscale": (0.8, 0.8)})
    assert res.posterior.hyper.lengthscale == pytest.approx(0.8, rel=1e-12)


def test_inverse_and_chunked_predict(monkeypatch: pytest.MonkeyPatch) -> None:
    X, y = _data(m=25)
    h = Hyper(0.8, 1.2, 0.15)
    post = gp.posterior(X, y, h)
    Ky = gp.se_kernel(X, X, h.lengthscale, h.signal_std) + h.noise_std**2 * np.eye(25)
    inv = post.inverse()
    assert_allclose(inv, inv.T, rtol=0, atol=0)  # symmetrised exactly
    # cond(K_y) ~1e3: the inverse is accurate to ~1e-13 relative of its largest entry.
    assert_allclose(inv, np.linalg.inv(Ky), rtol=1e-9, atol=1e-10 * np.abs(inv).max())
    Xs = np.linspace(-1.0, 11.0, 37)
    mean, var = post.predict(Xs)
    monkeypatch.setattr(gp, "_PREDICT_CHUNK", 50)  # 2 queries per block
    mean_c, var_c = post.predict(Xs)
    # The same solves per query; a BLAS kernel may order a product's sums differently for
    # another block width (processor-dependent): ~cond(K_y) eps (|mean|, sigma_f^2) ~ 3e-13.
    assert_allclose(mean_c, mean, rtol=0, atol=1e-12)
    assert var_c is not None and var is not None
    assert_allclose(var_c, var, rtol=0, atol=1e-12)
    m0, v0 = post.predict(3.0)
    assert np.shape(m0) == () and np.shape(v0) == ()
    assert post.predict(Xs, return_var=False)[1] is None
    # A factor built with a smaller sigma_f than hyper says (mismatched loaded data) gives
    # sigma_f^2 - v^T v ~ 4 - 16 / 1.44 < 0 at the data: predict clips the variance at 0.
    mismatched = gp.GPPosterior(X, y, Hyper(0.8, 2.0, 0.15), post.L, post.alpha, 0.0)
    _, v_bad = mismatched.predict(X)
    assert v_bad is not None and np.all(v_bad >= 0) and np.any(v_bad == 0)


def test_jitter_escalation_on_duplicates() -> None:
    # Duplicated input with sigma_n^2 = 1e-24 below rounding of sigma_f^2 = 1: K_y is singular in
    # float64, so jitter must kick in; the mean at the duplicate is then the average target.
    X = np.array([0.0, 0.0, 1.0])
    y = np.array([1.0, 3.0, 0.0])
    post = gp.posterior(X, y, Hyper(lengthscale=0.5, signal_std=1.0, noise_std=1e-12))
    assert 0 < post.jitter <= 1e-6
    mean, var = post.predict(np.array([0.0, 1.0]))
    assert var is not None
    # Effective noise ~sqrt(jitter) ~1e-5: the two duplicates are averaged to that accuracy.
    assert_allclose(mean, [2.0, 0.0], atol=1e-6)
    assert np.all(var < 1e-6)


def test_single_sample_and_default_bounds() -> None:
    X, y = np.array([0.5]), np.array([2.0])
    b = gp.default_bounds(X, y)
    assert b["lengthscale"] == (1e-3, 1e3)
    assert b["signal_std"] == pytest.approx((2e-3, 2e2))
    res = gp.fit_gp(X, y, gp.default_start(X, y, b), set(HYPER_NAMES), b, restarts=1)
    assert np.isfinite(res.log_marginal_likelihood)

    X = np.array([6.5, 0.0, 1.0, 1.0, 3.0, 6.0])  # sorted unique spacings 1, 2, 3, 0.5
    y = np.zeros(6)
    b = gp.default_bounds(X, y)
    assert b["lengthscale"] == (0.75, 13.0)  # half the median spacing 1.5; twice the range
    assert b["noise_std"] == (1e-6, 1.0)  # all-zero targets fall back to scale 1
    s = gp.default_start(X, y, b)
    assert s == Hyper(0.75, 1.0, 1e-2)  # range / 10 = 0.65 clipped up to 0.75


# --- properties ------------------------------------------------------------------------------


@st.composite
def _spaced_problem(draw):
    """Inputs at least one length-scale apart (cond(K) <~ 1e2) and arbitrary targets."""
    ell = draw(st.floats(0.05, 20.0))
    sf = draw(st.floats(0.1, 100.0))
    n = draw(st.integers(1, 12))
    gaps = draw(st.lists(st.floats(1.0, 4.0), min_size=n, max_size=n))
    x0 = draw(st.floats(-10.0, 10.0))
    X = x0 + ell * np.cumsum(gaps)
    y = sf * np.array(draw(st.lists(st.floats(-3.0, 3.0), min_size=n, max_size=n)))
    return X, y, ell, sf


@settings(max_examples=examples(40), deadline=None)
@given(_spaced_problem())
def test_noise_free_points_are_interpolated(problem) -> None:
    X, y, ell, sf = problem
    sn = 1e-4 * sf
    mean, var = gp.posterior(X, y, Hyper(ell, sf, sn)).predict(X)
    assert var is not None
    # Residual y - mean = sn^2 (K + sn^2 I)^-1 y, at most sn^2 / lambda_min(K) |y| with
    # lambda_min >~ 1e-2 sf^2 for gaps >= l: <= 1e-6 |y|_max; 1e-5 sf leaves a margin.
    assert_allclose(mean, y, rtol=0, atol=1e-5 * sf)
    # Exactly, V(x_i) = [sn^2 K (K + sn^2 I)^-1]_ii <= sn^2 = 1e-8 sf^2 (vs the prior sf^2).
    assert np.all(var <= 2 * sn**2)


@settings(max_examples=examples(40), deadline=None)
@given(_spaced_problem(), st.floats(0.01, 1.0))
def test_far_from_data_reverts_to_prior(problem, noise) -> None:
    X, y, ell, sf = problem
    post = gp.posterior(X, y, Hyper(ell, sf, noise * sf))
    far = np.array([X.min() - 12 * ell, X.max() + 12 * ell, X.max() + 1e3 * ell])
    mean, var = post.predict(far)
    assert var is not None
    # k* <= sf^2 exp(-72) ~ 5e-32 sf^2 at 12 l, and |alpha| <= |y| / sn^2 <= 3e4 / sf: the
    # prior mean 0 and variance sf^2 are exact to far below 1e-12.
    assert_allclose(mean, 0.0, rtol=0, atol=1e-12 * sf)
    assert_allclose(var, sf**2, rtol=1e-12)
    # Everywhere, 0 <= V <= sf^2 (the data can only reduce the prior variance).
    _, v_all = post.predict(np.linspace(X.min() - 3 * ell, X.max() + 3 * ell, 50))
    assert v_all is not None
    assert np.all(v_all >= 0) and np.all(v_all <= sf**2 * (1 + 1e-12))


# --- errors ----------------------------------------------------------------------------------


def test_nan_in_targets() -> None:
    X, y = _data(m=10)
    y[4] = np.nan
    with pytest.raises(FitError, match=r"targets y contain 1 non-finite value.*index 4"):
        gp.posterior(X, y, Hyper(1.0, 1.0, 0.1))
    with pytest.raises(FitError, match="non-finite"):
        gp.fit_gp(X, y, Hyper(1.0, 1.0, 0.1), {"lengthscale"}, gp.default_bounds(X, X))


def test_length_mismatch_and_shapes() -> None:
    with pytest.raises(FitError, match="X has 3, y has 2"):
        gp.posterior(np.arange(3.0), np.ones(2), Hyper(1.0, 1.0, 0.1))
    with pytest.raises(FitError, match=r"must be 1-D \(m,\).*X.ravel\(\)"):
        gp.log_marginal_likelihood(np.ones((3, 1)), np.ones(3), np.zeros(3))
    with pytest.raises(FitError, match="at least one training sample"):
        gp.default_bounds(np.array([]), np.array([]))
    with pytest.raises(FitError, match="boolean mask of shape"):
        gp.log_marginal_likelihood(np.arange(3.0), np.ones(3), np.zeros(3), free=[1, 0, 1])


def test_impossible_cholesky() -> None:
    # Duplicated inputs, sigma_n^2 underflowing to 0 and sigma_f^2 = 1e320 overflowing to inf:
    # K is all inf, no jitter can make it positive definite.
    X, y = np.zeros(2), np.ones(2)
    with pytest.raises(
        FitError, match=r"not positive definite \(m = 2, .*signal_std = 1e\+160.*remove duplicate"
    ):
        gp.posterior(X, y, Hyper(lengthscale=1.0, signal_std=1e160, noise_std=1e-300))
    # Inside the optimiser a failure is -inf, not an exception...
    lml, grad = gp.log_marginal_likelihood(X, y, np.log([1.0, 1e160, 1e-300]))
    assert lml == -np.inf and np.array_equal(grad, np.zeros(3))
    # ...and a fit that never finds a valid point says so.
    with pytest.raises(FitError, match="failed from all 3 start"):
        gp.fit_gp(
            X,
            y,
            Hyper(1.0, 1e160, 1e-300),
            {"signal_std"},
            {"signal_std": (1e160, 1e170)},
            restarts=2,
        )


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({"lengthscale": -1.0}, "lengthscale must be finite and > 0, got -1.0"),
        ({"signal_std": 0.0}, "signal_std must be finite and > 0"),
        ({"noise_std": float("nan")}, "noise_std must be finite and > 0"),
        ({"noise_std": "a"}, "noise_std must be a number"),
        ({"lengthscale": "1.0"}, "lengthscale must be a number"),  # no silent str parsing
        ({"signal_std": True}, "signal_std must be a number"),
    ],
)
def test_bad_hyperparameters(kwargs: dict, pattern: str) -> None:
    values = {"lengthscale": 1.0, "signal_std": 1.0, "noise_std": 0.1, **kwargs}
    with pytest.raises(FitError, match=pattern):
        Hyper(**values)


def test_bad_fit_arguments() -> None:
    X, y = _data(m=10)
    start = Hyper(1.0, 1.0, 0.1)
    b = gp.default_bounds(X, y)
    with pytest.raises(FitError, match=r"unknown hyperparameter\(s\) \['sigma'\]"):
        gp.fit_gp(X, y, start, {"sigma"}, b)
    with pytest.raises(FitError, match="no bounds given for the free hyperparameter 'noise_std'"):
        gp.fit_gp(X, y, start, {"noise_std"}, {"lengthscale": (0.1, 1.0)})
    with pytest.raises(FitError, match="0 < low <= high"):
        gp.fit_gp(X, y, start, {"noise_std"}, {"noise_std": (1.0, 0.1)})
    with pytest.raises(FitError, match="restarts must be a whole number"):
        gp.fit_gp(X, y, start, {"noise_std"}, b, restarts=-1)


@pytest.mark.parametrize("hetero", [False, True])
def test_the_fit_rmse_from_the_weights_is_that_of_the_mean_at_the_data(hetero: bool) -> None:
    """``train._fit_rmse`` of an exact posterior uses y - K_f alpha = (sigma_n^2 + jitter +
    extra) alpha instead of forming K_f again; the reference is the mean predicted at X."""
    from gpdmp_cli.core.dmp.train import _fit_rmse

    rng = np.random.default_rng(3)
    X = np.sort(rng.uniform(0.0, 1.0, 400))
    y = np.sin(6.0 * X) + 0.01 * rng.normal(size=400)
    extra = 1e-4 * rng.uniform(size=400) if hetero else None
    post = gp.posterior(X, y, Hyper(lengthscale=0.1, signal_std=1.0, noise_std=0.01), extra)
    direct = float(np.sqrt(np.mean((post.predict(X, return_var=False)[0] - y) ** 2)))
    assert _fit_rmse(post, X, y) == pytest.approx(direct, rel=1e-9)


# --- columns sharing one factorisation (``posteriors``) -----------------------------------


def _columns() -> tuple[np.ndarray, list[np.ndarray], list[Hyper]]:
    """Three target columns on one input set: the first two with the data-derived kind of
    hyperparameters (the same l, sigma_n = sigma_f / 100, sigma_f their RMS), the third with
    another length-scale."""
    rng = np.random.default_rng(7)
    X = np.sort(rng.uniform(0.0, 10.0, 300))
    ys = [78.3 * np.sin(X), 34.29 * np.cos(0.7 * X), np.sin(3.0 * X)]
    hs = []
    for y, ell in zip(ys, (0.9, 0.9, 0.4), strict=True):
        s = float(np.sqrt(np.mean(y**2)))
        hs.append(Hyper(lengthscale=ell, signal_std=s, noise_std=1e-2 * s))
    return X, ys, hs


def test_columns_with_one_kernel_up_to_scale_share_a_factor_and_match_their_own_fits() -> None:
    """The reference of each column is its own posterior (K_y factorised as it stands) and
    scikit-learn's; the shared columns' factors are one factor scaled by sigma_f."""
    X, ys, hs = _columns()
    posts = gp.posteriors(X, ys, hs, [None] * 3)
    own = [gp.posterior(X, y, h) for y, h in zip(ys, hs, strict=True)]
    a, b, c = posts
    # one factor: L_b / sigma_f,b is L_a / sigma_f,a; the third column has its own
    assert_allclose(a.L / hs[0].signal_std, b.L / hs[1].signal_std, rtol=0, atol=1e-15)
    assert np.array_equal(c.L, own[2].L) and np.array_equal(c.alpha, own[2].alpha)
    assert gp.kernel_ratio(a, b) == pytest.approx((hs[1].signal_std / hs[0].signal_std) ** 2)
    assert gp.kernel_ratio(a, c) is None
    Xs = np.linspace(-2.0, 12.0, 57)
    for p, q, h, y in zip(posts, own, hs, ys, strict=True):
        mean, var = p.predict(Xs)
        ref_mean, ref_var = q.predict(Xs)
        assert_allclose(mean, ref_mean, rtol=1e-9, atol=1e-9 * h.signal_std)
        assert_allclose(var, ref_var, rtol=0, atol=1e-9 * h.signal_std**2)
        assert p.log_marginal_likelihood == pytest.approx(q.log_marginal_likelihood, rel=1e-10)
        sk = GaussianProcessRegressor(_sk_kernel(h), alpha=0.0, optimizer=None)
        sk_mean = sk.fit(X[:, None], y).predict(Xs[:, None])
        assert_allclose(mean, sk_mean, rtol=1e-7, atol=1e-7 * h.signal_std)


def test_a_noise_ratio_off_by_more_than_rounding_is_not_shared() -> None:
    X, ys, hs = _columns()
    h1 = Hyper(hs[0].lengthscale, hs[1].signal_std, hs[1].noise_std * (1.0 + 1e-12))
    a, b = gp.posteriors(X, ys[:2], [hs[0], h1], [None, None])
    assert gp.kernel_ratio(a, b) is None
    own = gp.posterior(X, ys[1], h1)
    assert np.array_equal(b.L, own.L) and np.array_equal(b.alpha, own.alpha)


def test_columns_share_with_extra_noise_in_proportion_and_not_without() -> None:
    """Per-sample noise variances that scale with sigma_f^2 keep the kernels proportional (one
    factor); the same variances on both columns do not (a factor each, as their own fits)."""
    X, ys, hs = _columns()
    rng = np.random.default_rng(11)
    e0 = hs[0].noise_std ** 2 * rng.uniform(0.5, 2.0, X.shape[0])
    rho = (hs[1].signal_std / hs[0].signal_std) ** 2
    for extra1, shared in ((rho * e0, True), (e0, False)):
        a, b = gp.posteriors(X, ys[:2], hs[:2], [e0, extra1])
        assert (gp.kernel_ratio(a, b) is not None) is shared
        own = gp.posterior(X, ys[1], hs[1], extra1)
        mean, var = b.predict(X[::7])
        ref_mean, ref_var = own.predict(X[::7])
        assert_allclose(mean, ref_mean, rtol=1e-9, atol=1e-9 * hs[1].signal_std)
        assert_allclose(var, ref_var, rtol=0, atol=1e-9 * hs[1].signal_std ** 2)
        if not shared:
            assert np.array_equal(b.alpha, own.alpha)


def test_a_signal_variance_that_overflows_is_refused_alone() -> None:
    X, ys, hs = _columns()
    huge = Hyper(hs[0].lengthscale, 1e200, 1e198)
    with pytest.raises(FitError, match="signal_std\\^2 overflows float64"):
        gp.posteriors(X, ys[:2], [hs[0], huge], [None, None])
