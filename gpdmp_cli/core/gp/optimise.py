"""Multi-start L-BFGS-B maximisation of a log-likelihood over log-parameters in a box.

The hyperparameter search of both the exact (``core.gp.gp.fit_gp``) and the reduced-rank
(``core.gp.hilbert.fit_hilbert``) GP, in the way of scikit-learn's ``GaussianProcessRegressor``:

1. theta (p,) log-parameters, of which the ``free`` (p,) ones are searched, each within
   [log low, log high]; the others stay at their value in theta0;
2. the starts: the given start (clipped into the box by the caller), then ``restarts`` points
   drawn log-uniformly within the box from a ``np.random.Generator`` (:func:`restart_points`);
3. from each start, L-BFGS-B on -log-likelihood with its analytic gradient; a non-finite
   log-likelihood (a covariance that did not factorise) makes L-BFGS-B reject the step and end
   at the last finite point instead of raising;
4. the best finite result by objective is kept (the first of equals).

Pure numpy/scipy; no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

#: Seed of the restarts when a fit is given no generator (rng=None): fits are reproducible.
DEFAULT_SEED = 0

LogLikelihood = Callable[[np.ndarray, np.ndarray], tuple[float, np.ndarray]]
"""(theta (p,), free (p,) bool) -> (log-likelihood [nats], its gradient (k,) over theta[free]);
-inf (with any gradient) where it cannot be evaluated."""


def restart_rng(rng: np.random.Generator | None) -> np.random.Generator:
    """``rng``, or np.random.default_rng(DEFAULT_SEED) if it is None."""
    return np.random.default_rng(DEFAULT_SEED) if rng is None else rng


def restart_points(
    x0: np.ndarray, log_lo: np.ndarray, log_hi: np.ndarray, restarts: int, rng: np.random.Generator
) -> list[np.ndarray]:
    """[x0, restarts points uniform in [log_lo, log_hi]]: each (k,) for log bounds (k,).

    Draws restarts * k uniforms from rng (one call), so a generator seeded alike gives the
    same starts.
    """
    return [x0, *rng.uniform(log_lo, log_hi, size=(restarts, log_lo.shape[0]))]


#: What L-BFGS-B's reports that say little mean, and what to do. scipy >= 1.15 reports a failed
#: line search as "ABNORMAL: " with nothing after it (older versions as
#: "ABNORMAL_TERMINATION_IN_LNSRCH"): no step along the search direction increased the
#: log-likelihood enough, which happens where it is flat, not smooth, or dominated by rounding.
LINE_SEARCH_FAILED = (
    "L-BFGS-B's line search found no step that increases the log-likelihood (it is flat, not "
    "smooth or lost in rounding errors near the end point); the fitted values are usually at "
    "or near the optimum: check them, and if the fit looks wrong set starts ([gp] "
    "lengthscale, signal_std, noise_std), narrower [gp] *_bounds, or more [gp] restarts"
)


def describe_report(message: str) -> str:
    """L-BFGS-B's ``message`` made complete: an "ABNORMAL" report (scipy's "ABNORMAL: " has
    nothing after it) gets :data:`LINE_SEARCH_FAILED` after it; an empty report is
    "(no report)"; the others say what they mean already and are kept."""
    text = " ".join(message.split()).rstrip(": ")
    if text.startswith("ABNORMAL"):
        return f"{text}: {LINE_SEARCH_FAILED}"
    return text or "(no report)"


@dataclass(frozen=True)
class Optimum:
    """The best L-BFGS-B run of a search.

    x: (k,) its free log-parameters; log_likelihood [nats] there; converged: whether L-BFGS-B
    reported success; message: its message.
    """

    x: np.ndarray
    log_likelihood: float
    converged: bool
    message: str


@dataclass(frozen=True)
class Search:
    """Outcome of :func:`maximise`: best (None if no start reached a finite log-likelihood)
    and n_evaluations, the log-likelihood evaluations summed over all starts."""

    best: Optimum | None
    n_evaluations: int


def maximise(
    loglik: LogLikelihood,
    theta0: np.ndarray,
    free: np.ndarray,
    starts: Sequence[np.ndarray],
    log_lo: np.ndarray,
    log_hi: np.ndarray,
) -> Search:
    """Maximise loglik over theta[free] by L-BFGS-B from each of starts, within the box.

    theta0: (p,) full log-parameters (the fixed ones are used); free: (p,) bool; starts: (k,)
    vectors of the free log-parameters; log_lo, log_hi: (k,) log bounds. Steps 3-4 of the
    module doc.
    """
    theta = theta0.copy()

    def objective(x: np.ndarray) -> tuple[float, np.ndarray]:
        theta[free] = x
        value, grad = loglik(theta, free)
        if not math.isfinite(value):
            # L-BFGS-B rejects the step and ends at the last finite point; no exception.
            return math.inf, np.zeros_like(x)
        return -value, -grad

    import scipy.optimize  # here, not at import: a replay never optimises (0.2 s of start-up)

    bounds = list(zip(log_lo, log_hi, strict=True))
    best: scipy.optimize.OptimizeResult | None = None
    n_evaluations = 0
    for x0 in starts:
        res = scipy.optimize.minimize(objective, x0, jac=True, method="L-BFGS-B", bounds=bounds)
        n_evaluations += int(res.nfev)
        if math.isfinite(res.fun) and (best is None or res.fun < best.fun):
            best = res
    if best is None:
        return Search(None, n_evaluations)
    optimum = Optimum(best.x, -float(best.fun), bool(best.success), str(best.message))
    return Search(optimum, n_evaluations)
