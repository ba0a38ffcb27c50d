"""The reduced-rank GP's hyperparameter fit: :func:`fit_hilbert` and its result.

Type-II maximum likelihood on the approximate LML of ``core.gp.hilbert.likelihood``, by the
multi-start L-BFGS-B search of ``core.gp.optimise`` shared with ``core.gp.gp.fit_gp``. Two things
differ from the exact fit: the spectral cutoff is chosen once for the whole search box (the
largest sigma_f and the smallest sigma_n it may reach), and the length-scale's lower bound is
raised to the smallest length-scale max_basis functions resolve. With extra noise the search
runs on the homoscedastic likelihood and one local run refines on the heteroscedastic one.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from gpdmp_cli.core.gp.gp_data import check_data, check_extra, rms
from gpdmp_cli.core.gp.hilbert.basis import posterior_basis, spectral_cutoff
from gpdmp_cli.core.gp.hilbert.likelihood import HilbertEvaluator
from gpdmp_cli.core.gp.hilbert.posterior import HilbertPosterior, hilbert_posterior
from gpdmp_cli.core.gp.hilbert.projection import GramCache
from gpdmp_cli.core.gp.hyper import Hyper, SearchSpace, check_fit_args
from gpdmp_cli.core.gp.limits import MAX_BASIS
from gpdmp_cli.core.gp.optimise import Search, maximise, restart_points, restart_rng
from gpdmp_cli.errors import FitError


@dataclass(frozen=True)
class HilbertFitResult:
    """Outcome of :func:`fit_hilbert`, like :class:`~gpdmp_cli.core.gp.gp.FitResult`.

    posterior; log_marginal_likelihood [nats] of the posterior's basis; n_evaluations; starts;
    converged; message; cutoff: w_M l used; lengthscale_floor: the smallest length-scale the
    search could reach within max_basis (> the lower bound asked for when it was raised).
    """

    posterior: HilbertPosterior
    log_marginal_likelihood: float
    n_evaluations: int
    starts: int
    converged: bool
    message: str
    cutoff: float
    lengthscale_floor: float


def _search_cutoff(m: int, y: np.ndarray, space: SearchSpace) -> float:
    """w_M l for every basis of the search: :func:`spectral_cutoff` at the largest sigma_f
    (and at least RMS(y)) and the smallest sigma_n the search may reach."""
    b, start = space.bounds, space.start
    sf_hi = b["signal_std"][1] if "signal_std" in b else start.signal_std
    sn_lo = b["noise_std"][0] if "noise_std" in b else start.noise_std
    return spectral_cutoff(m, max(sf_hi, start.signal_std, rms(y)), min(sn_lo, start.noise_std))


def _raise_lengthscale_floor(space: SearchSpace, floor: float, max_basis: int) -> SearchSpace:
    """The space with the lengthscale's lower bound raised to floor (if it is searched)."""
    if "lengthscale" not in space.bounds:
        return space
    lo, hi = space.bounds["lengthscale"]
    if floor > hi:
        raise FitError(
            f"the reduced-rank GP resolves length-scales down to {floor:.3g} with max_basis = "
            f"{max_basis}, above the lengthscale upper bound {hi:.3g}; raise [gp] max_basis"
        )
    return space.with_bounds("lengthscale", max(lo, floor), hi)


def _search(
    ev: HilbertEvaluator,
    space: SearchSpace,
    restarts: int,
    rng: np.random.Generator | None,
) -> Search:
    """The search from start and restarts on ev's likelihood; with extra noise the starts
    run on the homoscedastic likelihood (projections cached per octave, O(M^3) per
    evaluation) and one local run on the heteroscedastic one (O(m M) per evaluation) starts
    from its optimum."""
    free = space.free
    log_lo, log_hi = space.log_bounds()
    theta0 = space.theta0()
    starts = restart_points(theta0[free], log_lo, log_hi, restarts, restart_rng(rng))
    ev_search = ev
    if ev.extra is not None:
        ev_search = HilbertEvaluator(ev.X, ev.y, None, ev.cutoff, ev.max_basis, ev.grams)
    search = maximise(ev_search, theta0, free, starts, log_lo, log_hi)
    if ev_search is ev:
        return search
    x0 = search.best.x if search.best is not None else starts[0]
    refined = maximise(ev, theta0, free, [x0], log_lo, log_hi)
    return Search(refined.best, search.n_evaluations + refined.n_evaluations)


def fit_hilbert(
    X: np.ndarray, y: np.ndarray, start: Hyper, optimize: frozenset[str] | set[str],
    bounds: Mapping[str, tuple[float, float]], restarts: int = 2, extra: np.ndarray | None = None,
    *, max_basis: int = MAX_BASIS, grams: GramCache | None = None,
    rng: np.random.Generator | None = None,
) -> HilbertFitResult:  # fmt: skip
    """Maximise the approximate LML over the hyperparameters in optimize; the arguments and
    semantics of :func:`~gpdmp_cli.core.gp.gp.fit_gp`, plus max_basis and grams (L-BFGS-B in log
    space, ``core.gp.optimise``; restarts drawn from rng, where None means
    np.random.default_rng(0), a fresh generator per call, so that fits are reproducible and
    equal to those made before rng existed). The lengthscale lower bound is raised to the
    smallest length-scale max_basis functions resolve (reported as lengthscale_floor). grams:
    a :class:`GramCache` of X shared with the agent's other dimensions.

    With extra noise the start and the restarts are optimised on the homoscedastic
    likelihood (extra = 0; its projections are cached, O(M^3) per evaluation), and the best of
    them is the start of one L-BFGS-B run on the heteroscedastic likelihood (O(m M) per
    evaluation): at m = 120 000 this is seconds instead of minutes. The result is a local
    optimum of the heteroscedastic likelihood; converged/message are that run's.
    """
    X, y = check_data(X, y)
    extra = check_extra(extra, X.shape[0])
    free = check_fit_args(optimize, restarts)
    space = SearchSpace.of(start, optimize, bounds)
    cutoff = _search_cutoff(X.shape[0], y, space)
    ev = HilbertEvaluator(X, y, extra, cutoff, max_basis, grams)
    floor = ev.smallest_lengthscale() if free[0] else start.lengthscale
    if not free.any():
        post = hilbert_posterior(X, y, start, extra, cutoff=cutoff, max_basis=max_basis)
        return HilbertFitResult(
            post, post.log_marginal_likelihood, 0, 0, True, "no optimisation", cutoff, floor
        )
    space = _raise_lengthscale_floor(space, floor, max_basis)
    search = _search(ev, space, restarts, rng)
    n_starts = 1 + int(restarts)
    best = search.best
    if best is None:
        raise FitError(
            f"reduced-rank GP hyperparameter optimisation failed from all {n_starts} start(s) "
            f"(m = {X.size}); check the data for non-finite values or narrow the bounds"
        )
    hyper = space.hyper_at(best.x)
    post = hilbert_posterior(
        X,
        y,
        hyper,
        extra,
        cutoff=cutoff,
        max_basis=max(max_basis, posterior_basis(X, hyper, cutoff).n),
    )
    return HilbertFitResult(
        posterior=post,
        log_marginal_likelihood=post.log_marginal_likelihood,
        n_evaluations=search.n_evaluations,
        starts=n_starts,
        converged=best.converged,
        message=best.message,
        cutoff=cutoff,
        lengthscale_floor=floor,
    )
