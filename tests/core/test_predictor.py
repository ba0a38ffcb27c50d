"""Tests of gpdmp_cli.core.gp.predictor: the Hermite table against the exact GP posterior.

The table replaces the exact posterior in the replay loop, so it must agree with
GPPosterior.predict (mean, and predictive std sqrt(V + sigma_n^2)) over everything a replay
visits: log-phase from 0 (the start, s0 = 1) down to far beyond the data, gaps included, and
beyond both table ends. Proposition 1 of [Fanger2016] needs the log-phase tails to be the prior
(mean 0); for a raw-phase GP the low tail is the GP at s = 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from numpy.testing import assert_allclose

from gpdmp_cli.core.dmp.dmp import DmpParams
from gpdmp_cli.core.gp import gp
from gpdmp_cli.core.gp.gp import GPPosterior, Hyper
from gpdmp_cli.core.gp.phase_table import PhaseTable, hermite
from gpdmp_cli.core.gp.predictor import (
    _build,
    _uniform_nodes,
    table_from_function,
    table_from_gp,
)
from gpdmp_cli.core.team.cooperation import Cooperation, normalised_sigma
from gpdmp_cli.core.team.rollout import AgentDynamics, rollout

# The acceptance bound of the brief: the table's error is at most 1e-6 sigma_f. The build aims
# at 1e-7 (its tol) measured at interval midpoints; 1e-6 leaves a factor 10 for the true maximum
# of the cubic Hermite error lying off the midpoint and for rounding in the exact reference.
REL_TOL = 1e-6


@dataclass(frozen=True)
class Case:
    """One predictor setting: inputs X (GP input units) and one Hyper per output dimension."""

    name: str
    X: np.ndarray
    hypers: tuple[Hyper, ...]
    kind: str = "log_phase"


def _log_phase_inputs(rng: np.random.Generator, m: int, lo: float, hi: float, gaps) -> np.ndarray:
    """m sorted log-phases in [lo, hi] (open loop: evenly spread in time) minus the gaps."""
    X = np.sort(rng.uniform(lo, hi, m))
    for a, b in gaps:
        X = X[(a > X) | (b < X)]
    return X


def _targets(rng: np.random.Generator, X: np.ndarray, h: Hyper) -> np.ndarray:
    """A signal of the GP's own scale, varying over a few length-scales, plus noise of sigma_n."""
    w = 1.0 / max(h.lengthscale, 1e-3)
    clean = h.signal_std * (np.sin(0.7 * w * X) + 0.5 * np.cos(0.23 * w * X + 1.0))
    return clean + h.noise_std * rng.standard_normal(X.shape[0])


def _cases() -> list[Case]:
    rng = np.random.default_rng(20161009)
    cases = [
        Case(
            "short-lengthscale-gap",
            _log_phase_inputs(rng, 300, -5.0, 0.0, [(-3.5, -2.0)]),
            (Hyper(0.05, 1.0, 0.01),),
        ),
        Case(
            "long-lengthscale",
            _log_phase_inputs(rng, 120, -5.0, 0.0, []),
            (Hyper(2.0, 0.3, 1e-3),),
        ),
        Case(
            # data ends before s~ = 0 (taught late) and has two gaps; large signal scale
            "two-gaps-late-start",
            _log_phase_inputs(rng, 200, -6.0, -1.0, [(-5.0, -4.2), (-3.0, -2.0)]),
            (Hyper(0.5, 20.0, 0.2),),
        ),
        Case(
            "three-dims-different-hypers",
            _log_phase_inputs(rng, 250, -5.0, 0.0, [(-2.5, -1.5)]),
            (Hyper(0.1, 1.0, 0.01), Hyper(1.0, 5.0, 0.05), Hyper(0.3, 0.2, 0.002)),
        ),
        Case(
            "phase-input",
            np.exp(_log_phase_inputs(rng, 200, -5.0, 0.0, [(-3.0, -2.0)])),
            (Hyper(0.1, 2.0, 0.01),),
            "phase",
        ),
        Case(
            "phase-input-two-dims",
            np.exp(_log_phase_inputs(rng, 150, -4.0, 0.0, [(-1.0, -0.5)])),
            (Hyper(0.05, 1.0, 0.01), Hyper(0.3, 3.0, 0.03)),
            "phase",
        ),
    ]
    return cases


CASES = _cases()
#: the three-dimension case costs as much as all others together: the full suite only
SLOW_CASES = {"three-dims-different-hypers"}


def _params(cases: list[Case]) -> list:
    return [
        pytest.param(c, id=c.name, marks=pytest.mark.slow if c.name in SLOW_CASES else ())
        for c in cases
    ]


def _posteriors(case: Case, seed: int = 1) -> list[GPPosterior]:
    rng = np.random.default_rng(seed)
    return [gp.posterior(case.X, _targets(rng, case.X, h), h) for h in case.hypers]


def _exact(posts: list[GPPosterior], kind: str, s_log: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact posterior mean and predictive std (q, n) at log-phases s_log (q,)."""
    u = s_log if kind == "log_phase" else np.exp(s_log)
    means, stds = [], []
    for p in posts:
        m, v = p.predict(u)
        assert v is not None
        means.append(m)
        stds.append(np.sqrt(v + p.hyper.noise_std**2))
    return np.stack(means, axis=1), np.stack(stds, axis=1)


def _queries(table: PhaseTable, X: np.ndarray, kind: str, rng: np.random.Generator) -> np.ndarray:
    """Random log-phases over what a replay visits: 0 down to far beyond the data and the table.

    For the log-phase: uniform over [table lo - 5, 0] (past the low table end, where the tail
    takes over) and extra points in and between the data; also points just above the data and
    beyond the high table end (a phase above s0 is never visited, but the tail must still hold).
    For the phase: s~ down to -60 (s = 1e-26), below the table's low end ln(1e-9 l).
    """
    s_data = X if kind == "log_phase" else np.log(X)
    low = table.lo - 5.0 if kind == "log_phase" else -60.0
    parts = [
        rng.uniform(low, 0.0, 2000),
        rng.uniform(s_data.min() - 0.5, min(s_data.max() + 0.5, 0.0), 2000),
        rng.uniform(table.hi - 0.5, table.hi + 2.0, 200),
        np.array([table.lo, table.hi, 0.0, table.lo - 1e-9, table.hi + 1e-9]),
    ]
    return np.concatenate(parts)


@pytest.mark.parametrize("case", _params(CASES))
def test_table_matches_exact_posterior(case: Case) -> None:
    posts = _posteriors(case)
    table = table_from_gp(posts, case.kind)
    q = _queries(table, case.X, case.kind, np.random.default_rng(7))
    mean, std = table.evaluate(q)
    ref_mean, ref_std = _exact(posts, case.kind, q)
    assert std is not None
    sf = np.array([h.signal_std for h in case.hypers])
    err_mean = np.max(np.abs(mean - ref_mean) / sf, axis=0)
    err_std = np.max(np.abs(std - ref_std) / sf, axis=0)
    assert np.all(err_mean <= REL_TOL), err_mean
    assert np.all(err_std <= REL_TOL), err_std
    # the build's own midpoint check is consistent with what we measured (it is a lower bound)
    assert table.error_mean <= REL_TOL * sf.min()
    assert table.error_std <= REL_TOL * sf.min()


@pytest.mark.parametrize("case", _params([c for c in CASES if c.kind == "log_phase"]))
def test_log_phase_tails_are_the_prior(case: Case) -> None:
    """Proposition 1: as s~ -> -inf the mean is 0 and the std sqrt(sigma_f^2 + sigma_n^2)."""
    posts = _posteriors(case)
    table = table_from_gp(posts, case.kind)
    sf = np.array([h.signal_std for h in case.hypers])
    sn = np.array([h.noise_std for h in case.hypers])
    prior_std = np.sqrt(sf**2 + sn**2)
    far = np.array([-1e6, -1e3, table.lo - 1.0])
    mean, std = table.evaluate(far)
    assert np.all(mean == 0.0)  # the tail is set to exactly the prior mean
    assert_allclose(std, np.broadcast_to(prior_std, std.shape), rtol=1e-15)
    # ... and the exact GP agrees: 10 length-scales beyond the data the SE kernel is ~2e-22,
    # so K^-1 y (|alpha| up to ~1e5 here) contributes < 1e-12 sigma_f.
    ref_mean, ref_std = _exact(posts, case.kind, np.array([table.lo]))
    assert np.all(np.abs(ref_mean[0]) <= 1e-12 * sf)
    assert_allclose(ref_std[0], prior_std, rtol=1e-12)
    # Above the data (s~ -> +inf, never visited) the tail is also the prior.
    mean_hi, std_hi = table.evaluate(np.array([table.hi + 1.0, 1e3]))
    assert np.all(mean_hi == 0.0)
    assert_allclose(std_hi, np.broadcast_to(prior_std, std_hi.shape), rtol=1e-15)


def test_phase_low_tail_is_the_gp_at_zero_phase() -> None:
    """Raw phase input: below the table the value is m(s = 0), which is not 0 in general."""
    rng = np.random.default_rng(3)
    X = np.exp(_log_phase_inputs(rng, 150, -5.0, 0.0, []))  # s down to 0.0067 < l
    h = Hyper(0.1, 1.0, 0.01)
    y = 0.8 + 0.2 * np.sin(20 * X)  # non-zero where s -> 0 (e.g. an agent not at rest)
    post = gp.posterior(X, y, h)
    table = table_from_gp([post], "phase")
    assert table.lo < np.log(1e-8 * h.lengthscale)  # the table reaches (almost) s = 0
    m0, v0 = post.predict(np.array([0.0]))
    assert v0 is not None
    for s_log in (table.lo - 1.0, -200.0, -1e6):
        mean, std = table.evaluate(s_log)
        assert std is not None
        # the tail is computed from the same formulas at s = 0: rounding only
        assert_allclose(mean[0, 0], m0[0], rtol=1e-12, atol=1e-12 * h.signal_std)
        # the table's variance uses the explicit inverse, predict the Cholesky solve: they
        # differ by ~cond(K) eps sigma_f^2 (~1e-9 sigma_f in the std here, near sigma_n)
        assert_allclose(std[0, 0], np.sqrt(v0[0] + h.noise_std**2), rtol=0, atol=REL_TOL)
    # The paper's argument for the log transform: m(0) is the data's value near s = 0, not 0.
    assert abs(m0[0]) > 0.5


def test_refined_phase_table_meets_its_tolerance() -> None:
    """Asking for tol = 1e-9 forces four refinements (~3e5 nodes) on a raw-phase GP.

    Regression test: the table's spacing must be the h its nodes were computed on (h0 / 2^4),
    not nodes[1] - nodes[0], whose rounding error of ~ulp(|lo|) (lo = ln(1e-9 l) ~ -25 for the
    raw phase) node k sees k times. With the exact h the interpolant is within ~1e-13 sigma_f
    of the GP here; with the recovered one it was ~6e-9 sigma_f off, the midpoint check (same
    wrong step) could not converge, and the build returned a table above its tol.
    """
    rng = np.random.default_rng(0)
    h = Hyper(0.05, 1.0, 0.01)
    X = np.exp(np.sort(rng.uniform(-5.0, 0.0, 100)))
    y = np.sin(X / h.lengthscale) + h.noise_std * rng.standard_normal(X.shape[0])
    post = gp.posterior(X, y, h)
    table = table_from_gp([post], "phase", tol=1e-9)
    q = np.log(np.linspace(0.3, 1.0, 20001))  # the start of a replay, where the data is dense
    mean, _ = table.evaluate(q)
    ref, _ = _exact([post], "phase", q)
    # the build either meets the tolerance it was asked for or raises FitError
    assert table.error_mean <= 1e-9 * h.signal_std
    assert np.max(np.abs(mean - ref)) <= 1e-9 * h.signal_std


def test_refinement_reuses_the_last_rounds_points_bit_for_bit() -> None:
    """Each halving of the spacing makes the last round's nodes and midpoints the new nodes:
    the build evaluates only the new midpoints, and the tabulated values are those of a
    direct evaluation at the final nodes, bit for bit."""
    asked: list[int] = []

    def exact(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, None, None]:
        asked.append(x.shape[0])
        return np.sin(3.0 * x)[:, None], 3.0 * np.cos(3.0 * x)[:, None], None, None

    lo, hi = -7.3, 0.4
    nodes, h, vals, err, _ = _build(lambda step: _uniform_nodes(lo, hi, step), exact, 1.0,
                                    1.0, 1e-5, 4)  # fmt: skip
    assert err <= 1e-5 and h == 1.0 / 2**4  # four halvings (Hermite error ~ 81 h^4 / 384)
    G = [_uniform_nodes(lo, hi, 1.0 / 2**k).shape[0] for k in range(5)]
    assert asked == [G[0]] + [g - 1 for g in G]  # the nodes once, then midpoints only
    ref = exact(nodes)
    assert np.array_equal(vals[0], ref[0]) and np.array_equal(vals[1], ref[1])


def test_hermite_is_exact_for_cubics_and_constant_outside() -> None:
    """Cubic Hermite reproduces a cubic from its values and derivatives exactly."""
    lo, h = -2.0, 0.25
    nodes = lo + h * np.arange(17)

    def cubic(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return 0.5 * u**3 - u**2 + 3.0 * u - 1.0, 1.5 * u**2 - 2.0 * u + 3.0

    v, d = cubic(nodes)
    u = np.random.default_rng(0).uniform(lo, nodes[-1], 500)
    out = hermite(lo, h, v[:, None], d[:, None], np.array([7.0]), np.array([9.0]), u)
    assert_allclose(out[:, 0], cubic(u)[0], rtol=1e-12, atol=1e-12)  # exact up to rounding
    tails = hermite(
        lo,
        h,
        v[:, None],
        d[:, None],
        np.array([7.0]),
        np.array([9.0]),
        np.array([lo - 1e-9, nodes[-1] + 1e-9]),
    )
    assert tails[:, 0].tolist() == [7.0, 9.0]


def test_table_from_function_tails_and_accuracy() -> None:
    """The variance-free table (LWR): 0 below lo, f(hi) above hi, accurate in between."""

    def fn(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = np.exp(u)
        f = np.stack([s * np.sin(3 * u), 2 * s], axis=1)
        df = np.stack([s * np.sin(3 * u) + 3 * s * np.cos(3 * u), 2 * s], axis=1)
        return f, df

    table = table_from_function(fn, -8.0, 0.5, 0.02, 2.0)
    assert not table.has_variance
    u = np.random.default_rng(1).uniform(-8.0, 0.5, 3000)
    mean, std = table.evaluate(u)
    assert std is None
    assert np.max(np.abs(mean - fn(u)[0])) <= REL_TOL * 2.0  # relative to its scale argument
    below, _ = table.evaluate(np.array([-8.5, -1e3]))
    assert np.all(below == 0.0)
    above, _ = table.evaluate(np.array([0.6]))
    assert_allclose(above[0], fn(np.array([table.hi]))[0][0], rtol=1e-12)


@pytest.mark.slow
def test_rollout_interpolation_matches_table() -> None:
    """The compiled interpolation of the rollout is PhaseTable.evaluate.

    sigma_hat: recorded at every sample (stage 1), compared with normalised_sigma of the
    table's std at the recorded phases. f: not recorded, but with kappa = 0 the rollout's
    z = tau xd is, so f = tau z' - alpha (beta (g - x) - z) by central differences of z.
    The phase runs from s~ = 0 to below the table's low end (into the tail) with gamma = 1.
    """
    case = next(c for c in CASES if c.name == "three-dims-different-hypers")
    posts = _posteriors(case)
    table = table_from_gp(posts, "log_phase")
    p = DmpParams(alpha=2.0, beta=0.5, gamma=1.0, tau=1.5)
    duration = 1.05 * (-table.lo) * p.tau / p.gamma  # reaches s~ = 1.05 lo, beyond the table
    dt = 2e-3
    n = table.n_dims
    coop = Cooperation(1, np.zeros((0, 2), dtype=np.int64), np.zeros(0), np.zeros(0), "none")
    goal = np.array([[1.0, -2.0, 0.5]])
    ro = rollout(
        [AgentDynamics(p, table)], coop, np.zeros((1, n)), np.zeros((1, n)), goal, duration, dt
    )
    s_log = np.log(ro.phase[:, 0])
    assert s_log[-1] < table.lo  # the tail was visited
    mean, std = table.evaluate(s_log)
    assert std is not None
    ref_sig = normalised_sigma(std, table.noise_std, table.signal_std)
    # the same cubic in the same float64 operations (up to the order of one product):
    # agreement to rounding; the ln(exp(s~)) round trip of the recorded phase adds ~1e-16
    assert_allclose(ro.sigma_hat[:, 0], ref_sig, rtol=1e-10, atol=1e-12)
    assert np.ptp(ref_sig) > 0.5  # sigma_hat actually varied (data, gap, tail)

    z = p.tau * ro.xd[:, 0]  # kappa = 0: tau x' = z
    dz = (z[2:] - z[:-2]) / (2 * dt)
    x = ro.x[1:-1, 0]
    f_est = p.tau * dz - p.alpha * (p.beta * (goal[0] - x) - z[1:-1])
    sf = table.signal_std
    # central difference: error ~ dt^2/6 |z'''|; z''' ~ f'' ~ f (gamma/(tau l))^2 <= 1e2 f for
    # l = 0.1: ~1e-4 sigma_f. A wrong table, tail or index in the compiled twin is O(sigma_f).
    assert np.all(np.max(np.abs(f_est - mean[1:-1]), axis=0) <= 1e-3 * sf)


def test_posteriors_sharing_a_kernel_tabulate_as_each_would_alone() -> None:
    """``table_from_gp`` evaluates columns with one kernel up to sigma_f^2 (``gp.posteriors``
    factorised them once) with one evaluator; the reference is each column tabulated from its
    own posterior alone. A table of a column on its own is what it was before the grouping:
    its evaluator is that column's."""
    from gpdmp_cli.core.gp.posterior_derivatives import grouped_evaluators

    rng = np.random.default_rng(5)
    X = np.sort(rng.uniform(-4.6, 0.0, 400))
    ys = [60.0 * np.sin(2.0 * X), 25.0 * np.cos(3.0 * X)]
    hs = [Hyper(lengthscale=0.3, signal_std=s, noise_std=s / 100) for s in (60.0, 25.0)]
    posts = gp.posteriors(X, ys, hs, [None, None])
    groups = grouped_evaluators(posts)
    assert [g.members for g in groups] == [(0, 1)]
    shared = table_from_gp(posts)
    alone = [table_from_gp([gp.posterior(X, y, h)]) for y, h in zip(ys, hs, strict=True)]
    for d, t in enumerate(alone):
        assert (t.lo, t.h, t.mean.shape[0]) == (shared.lo, shared.h, shared.mean.shape[0])
        for name in ("mean", "dmean", "std", "dstd"):
            ref = getattr(t, name)[:, 0]
            assert_allclose(getattr(shared, name)[:, d], ref, rtol=0,
                            atol=1e-9 * np.max(np.abs(ref)), err_msg=f"dim {d} {name}")  # fmt: skip
    # a column with a kernel of its own (another noise ratio) has its own evaluator, bit for
    # bit the one it has alone
    from gpdmp_cli.core.gp.posterior_derivatives import derivative_evaluator

    c = gp.posterior(X, np.sin(5.0 * X), Hyper(lengthscale=0.3, signal_std=1.0, noise_std=0.05))
    groups = grouped_evaluators([posts[0], c, posts[1]])
    assert [g.members for g in groups] == [(0, 2), (1,)]
    u = np.linspace(-6.0, 1.0, 333)
    got = groups[1](u)
    ref = derivative_evaluator(c)(u)
    for k in range(4):
        assert np.array_equal(np.squeeze(got[k]), ref[k])
