"""Exact GP regression with a squared-exponential kernel on one input dimension.

This is the forcing-term regressor of [Fanger2016] (Fanger, Umlauft, Hirche, IROS 2016): one
zero-mean GP per output dimension, input the log-phase s~ (eq. (11)), kernel eq. (8), posterior
mean eq. (9) and variance eq. (10). The algorithm is Alg. 2.1 of Rasmussen & Williams,
*Gaussian Processes for Machine Learning*, 2006 ([RW2006]); the gradient of the log marginal
likelihood is their eq. (5.9).

Notation
========

================  ======================================================================
X  (m,)           training inputs (GP-input units, e.g. log-phase [-] or time [s])
y  (m,)           training targets (target units, e.g. the forcing term [unit/s^2])
Xs (q,)           query inputs
l                 length-scale ``lengthscale`` [GP-input units]
sigma_f           signal std ``signal_std`` [target units]; prior variance sigma_f^2
sigma_n           noise std ``noise_std`` [target units]
k(a, b)           sigma_f^2 exp(-(a - b)^2 / (2 l^2))                        eq. (8)
K  (m, m)         k(X, X); K_y = K + (sigma_n^2 + jitter) I
L  (m, m)         lower Cholesky factor, L L^T = K_y
alpha (m,)        K_y^-1 y
k* (m, q)         k(X, Xs)
mean(Xs)  (q,)    k*^T alpha                                                 eq. (9)
V(Xs)     (q,)    sigma_f^2 - diag(k*^T K_y^-1 k*), latent (noise-free)      eq. (10)
theta (3,)        log([l, sigma_f, sigma_n]): natural logs of the stds, not variances
================  ======================================================================

``jitter`` is an extra diagonal term, 0.0 unless K + sigma_n^2 I is numerically singular; it is
escalated from 1e-10 sigma_f^2 by factors of 10 up to 1e-6 sigma_f^2 and recorded in the
posterior. Pure numpy/scipy; no I/O. Errors are :class:`~gpdmp_cli.errors.FitError`.

Layout
======

This module holds the posterior (:func:`posterior`, [RW2006] Alg. 2.1 l.1-6) and the fit
(:func:`fit_gp`, type-II maximum likelihood), and is the public face of the exact GP: it
re-exports the names of the modules it is built on, ::

    core.gp.hyper     Hyper, HYPER_NAMES, default_bounds, default_start, check_fit_args
    core.gp.gp_data   validators of the training data
    core.gp.kernel    se_kernel, the jittered Cholesky of K_y     eq. (8), Alg. 2.1 l.2
    core.gp.gp_lml    log_marginal_likelihood                     Alg. 2.1 l.7, eq. (5.9)
    core.gp.optimise  the multi-start L-BFGS-B search (shared with core.gp.hilbert)
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack, solve_triangular

from gpdmp_cli.core.gp.gp_data import check_data, check_extra
from gpdmp_cli.core.gp.gp_lml import LmlEvaluator, log_marginal_likelihood
from gpdmp_cli.core.gp.hyper import (
    HYPER_NAMES,
    Hyper,
    SearchSpace,
    check_fit_args,
    default_bounds,
    default_start,
)
from gpdmp_cli.core.gp.kernel import LOG_2PI, cholesky_with_jitter, se_kernel, sq
from gpdmp_cli.core.gp.optimise import maximise, restart_points, restart_rng
from gpdmp_cli.errors import FitError

__all__ = [
    "HYPER_NAMES",
    "FitResult",
    "GPPosterior",
    "Hyper",
    "check_fit_args",
    "default_bounds",
    "default_start",
    "fit_gp",
    "kernel_ratio",
    "log_marginal_likelihood",
    "posterior",
    "posteriors",
    "se_kernel",
]

_PREDICT_CHUNK = 1 << 22  # elements of one k* block in predict (32 MB of float64)


def _fail_message(m: int, hyper: Hyper) -> str:
    overflow = not math.isfinite(sq(hyper.signal_std))
    return (
        f"GP covariance K + sigma_n^2 I is not positive definite (m = {m}, "
        f"lengthscale = {hyper.lengthscale:.6g}, signal_std = {hyper.signal_std:.6g}, "
        f"noise_std = {hyper.noise_std:.6g}), even with jitter up to 1e-6 signal_std^2"
        + (" (signal_std^2 overflows float64)" if overflow else "")
        + "; raise noise_std, lower the lengthscale, or remove duplicate inputs"
        + ("; multiply the targets by a smaller scale" if overflow else "")
    )


@dataclass(frozen=True, eq=False)
class GPPosterior:
    """A conditioned GP, ready to predict; built by :func:`posterior`.

    X: (m,) training inputs [GP-input units]; y: (m,) targets [target units];
    hyper: the kernel hyperparameters; L: (m, m) lower Cholesky factor of
    K + (sigma_n^2 + jitter) I; alpha: (m,) (K + (sigma_n^2 + jitter) I)^-1 y;
    jitter: extra diagonal beyond sigma_n^2 [target units^2], 0.0 normally.
    extra: (m,) per-sample noise variances beyond sigma_n^2 [target units^2] (heteroscedastic
    noise, e.g. the spread between demonstrations), or None; L and alpha include them.
    """

    X: np.ndarray
    y: np.ndarray
    hyper: Hyper
    L: np.ndarray
    alpha: np.ndarray
    jitter: float
    extra: np.ndarray | None = None

    def __post_init__(self) -> None:
        m = self.X.shape[0] if self.X.ndim == 1 else -1
        if (
            m < 1
            or self.y.shape != (m,)
            or self.L.shape != (m, m)
            or self.alpha.shape != (m,)
            or not (math.isfinite(self.jitter) and self.jitter >= 0)
        ):
            raise FitError(
                "inconsistent GP posterior: expected X (m,), y (m,), L (m, m), alpha (m,), "
                f"jitter >= 0; got X {self.X.shape}, y {self.y.shape}, L {self.L.shape}, "
                f"alpha {self.alpha.shape}, jitter {self.jitter!r}"
            )

    @property
    def m(self) -> int:
        """Number of training samples."""
        return int(self.X.shape[0])

    def predict(
        self, Xs: np.ndarray | float, return_var: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Posterior mean, eq. (9), and latent variance, eq. (10), of [Fanger2016].

        Xs: (q,) or scalar query inputs [GP-input units]. Returns (mean, var), each shaped like
        Xs: mean [target units] and latent variance V [target units^2], without sigma_n^2
        (add hyper.noise_std**2 for the predictive variance of a noisy observation), clipped
        at >= 0; var is None when return_var is False. Cost O(m q) for the mean and O(m^2 q)
        for the variance, processed in blocks of about 4e6 kernel entries.
        """
        Xs_arr = np.asarray(Xs, dtype=float)
        if Xs_arr.ndim > 1:
            raise FitError(f"GP query inputs must be a scalar or (q,), got shape {Xs_arr.shape}")
        if not np.all(np.isfinite(Xs_arr)):
            raise FitError("GP query inputs contain NaN or inf")
        shape = Xs_arr.shape
        xs = Xs_arr.reshape(-1)
        q = xs.shape[0]
        h = self.hyper
        sf2 = sq(h.signal_std)
        mean = np.empty(q)
        var = np.empty(q) if return_var else None
        step = max(1, _PREDICT_CHUNK // self.m)
        for start in range(0, q, step):
            sl = slice(start, min(q, start + step))
            Ks = se_kernel(self.X, xs[sl], h.lengthscale, h.signal_std)  # k* (m, c)
            mean[sl] = Ks.T @ self.alpha  # [RW2006] Alg. 2.1 l.4: f* = k*^T alpha, eq. (9)
            if var is not None:
                # [RW2006] Alg. 2.1 l.5: v = L \ k*
                v = solve_triangular(self.L, Ks, lower=True, check_finite=False, overwrite_b=True)
                # [RW2006] Alg. 2.1 l.6: V = k(x*, x*) - v^T v, eq. (10)
                var[sl] = sf2 - np.einsum("ij,ij->j", v, v)
        if var is not None:
            np.maximum(var, 0.0, out=var)
            return mean.reshape(shape), var.reshape(shape)
        return mean.reshape(shape), None

    def inverse(self) -> np.ndarray:
        """(m, m) symmetric (K + sigma_n^2 I + jitter I)^-1 [1 / target units^2], via dpotri.

        The precomputed inverse the paper's 1 kHz controller used; O(m^3).
        """
        inv, info = lapack.dpotri(self.L, lower=1)
        if info != 0:
            raise FitError(f"inverting the GP covariance failed (LAPACK dpotri info = {info})")
        inv = np.tril(inv)
        inv += np.tril(inv, -1).T  # dpotri fills only the lower triangle
        return inv

    @property
    def log_marginal_likelihood(self) -> float:
        """log p(y | X, hyper) [nats], [RW2006] Alg. 2.1 l.7."""
        m = self.m
        return float(
            -0.5 * (self.y @ self.alpha) - np.sum(np.log(np.diagonal(self.L))) - 0.5 * m * LOG_2PI
        )


def posterior(
    X: np.ndarray, y: np.ndarray, hyper: Hyper, extra: np.ndarray | None = None
) -> GPPosterior:
    """Condition the GP on data, [RW2006] Alg. 2.1 l.1-3.

    X: (m,) inputs [GP-input units]; y: (m,) targets [target units]; extra: (m,) per-sample
    noise variances added to sigma_n^2 (heteroscedastic noise) or None. Returns a
    :class:`GPPosterior`. Raises FitError on bad data or when K + sigma_n^2 I cannot be
    factorised even with jitter up to 1e-6 sigma_f^2. One column of :func:`posteriors`.
    """
    return posteriors(X, [y], [hyper], [extra])[0]


def posteriors(
    X: np.ndarray,
    ys: Sequence[np.ndarray],
    hypers: Sequence[Hyper],
    extras: Sequence[np.ndarray | None],
) -> list[GPPosterior]:
    """:func:`posterior` of several target columns on the same inputs X, one per
    (y, hyper, extra) in order.

    Columns whose K_y are the same up to their signal variance, K_y = sigma_f^2 (E + (r +
    jitter') I + diag(extra) / sigma_f^2) with E = exp(-D^2 / (2 l^2)) and r = (sigma_n /
    sigma_f)^2 (equal l, and r and extra / sigma_f^2 within SHARE_RTOL: a multi-output fit
    at fixed data-derived or given hyperparameters), share one kernel matrix and one O(m^3)
    factorisation: the first one's K_y is factorised as it stands, as [RW2006] Alg. 2.1
    l.2, and column i, with K_y = rho K_y,first (rho = sigma_f,i^2 / sigma_f,first^2), has L
    = sqrt(rho) L_first and alpha = (L_first L_first^T)^-1 y / rho. A column equal in
    sigma_f to the first (rho = 1) is therefore bit for bit its own fit.
    """
    X, _ = check_data(X, ys[0])
    m = X.shape[0]
    cols = []
    for y, hyper, extra in zip(ys, hypers, extras, strict=True):
        y = check_data(X, y)[1]
        extra = check_extra(extra, m)
        cols.append((y, hyper, extra, *_unit(hyper, extra)))
    out: list[GPPosterior | None] = [None] * len(cols)
    for group in _unit_groups(cols):
        _, h0, extra0, sf2_0, _, _ = cols[group[0]]
        E = se_kernel(X, X, h0.lengthscale, 1.0)
        L, jitter0 = cholesky_with_jitter(E, np.empty_like(E), sf2_0, sq(h0.noise_std), extra0)
        del E
        if L is None:
            raise FitError(_fail_message(m, h0))
        for k, i in enumerate(group):
            y, hyper, extra, sf2, _, _ = cols[i]
            rho = sf2 / sf2_0  # K_y of column i = rho K_y of the first (1.0 for the first)
            alpha, info = lapack.dpotrs(L, y, lower=1)  # Alg. 2.1 l.3: L^T \ (L \ y)
            alpha /= rho
            if info != 0 or not np.all(np.isfinite(alpha)):
                raise FitError(_fail_message(m, hyper))
            Li = L if k == 0 else L * (hyper.signal_std / h0.signal_std)
            out[i] = GPPosterior(X=X, y=y, hyper=hyper, L=Li, alpha=alpha,
                                 jitter=float(jitter0 * rho), extra=extra)  # fmt: skip
        for i in group:  # read-only once every column has its copy of the factor
            post = out[i]
            assert post is not None
            for a in (post.y, post.L, post.alpha):
                a.flags.writeable = False
    X.flags.writeable = False
    return [p for p in out if p is not None]


#: Unit matrices of :func:`posteriors` within this relative difference share a factorisation:
#: float64's rounding of sigma_n / sigma_f (the default sigma_n = sigma_f / 100 of two
#: dimensions differs by an ulp in one case in twenty), far below the factorisation's own
#: backward error (~m eps |K_y|).
SHARE_RTOL = 4e-16


def _unit(hyper: Hyper, extra: np.ndarray | None) -> tuple[float, float, np.ndarray | None]:
    """(sigma_f^2, r = (sigma_n / sigma_f)^2, extra / sigma_f^2 or None) of a K_y at unit
    signal variance; r NaN when sigma_f^2 over- or underflows float64."""
    sf2 = sq(hyper.signal_std)
    r = sq(hyper.noise_std / hyper.signal_std) if math.isfinite(sf2) and sf2 > 0 else math.nan
    return sf2, r, None if extra is None or not math.isfinite(r) else extra / sf2


def _close(a: float | np.ndarray, b: float | np.ndarray) -> bool:
    return bool(np.all(np.abs(np.subtract(a, b)) <= SHARE_RTOL * np.abs(b)))


def _same_unit(h: Hyper, r: float, unit: np.ndarray | None, h0: Hyper, r0: float,
               unit0: np.ndarray | None) -> bool:  # fmt: skip
    return (
        math.isfinite(r) and math.isfinite(r0) and h.lengthscale == h0.lengthscale
        and _close(r, r0)
        and ((unit is None and unit0 is None)
             or (unit is not None and unit0 is not None and _close(unit, unit0)))
    )  # fmt: skip


def _unit_groups(cols: list[tuple]) -> list[list[int]]:
    """Indices of the columns of :func:`posteriors` grouped by their unit matrix: the same
    length-scale, and r and extra / sigma_f^2 equal within SHARE_RTOL; a column with no
    finite r is a group of its own."""
    groups: list[list[int]] = []
    for i, (_, h, _, _, r, unit) in enumerate(cols):
        for g in groups:
            _, h0, _, _, r0, unit0 = cols[g[0]]
            if _same_unit(h, r, unit, h0, r0, unit0):
                g.append(i)
                break
        else:
            groups.append([i])
    return groups


def kernel_ratio(a: GPPosterior, b: GPPosterior) -> float | None:
    """rho = sigma_f,b^2 / sigma_f,a^2 when b's K_y is rho times a's (the same inputs,
    length-scale, and noise ratio, extra noise and jitter relative to sigma_f^2, within
    SHARE_RTOL: the columns :func:`posteriors` factorised once), else None. Then b's
    latent variance is rho times a's, and b's mean is a's kernel row times rho alpha_b."""
    sa, ra, ua = _unit(a.hyper, a.extra)
    sb, rb, ub = _unit(b.hyper, b.extra)
    if not (a.X is b.X or np.array_equal(a.X, b.X)):
        return None
    if not (_same_unit(b.hyper, rb, ub, a.hyper, ra, ua)
            and _close(b.jitter / sb, a.jitter / sa)):  # fmt: skip
        return None  # (_same_unit is False for a NaN r: an over- or underflowing sigma_f^2)
    return sb / sa


@dataclass(frozen=True)
class FitResult:
    """Outcome of :func:`fit_gp`.

    posterior: the GP at the best hyperparameters; log_marginal_likelihood [nats] there;
    n_evaluations: LML evaluations by the optimiser, summed over all starts (0 if none);
    starts: starting points optimised;
    converged: whether the best start's optimiser reported success; message: its message.
    """

    posterior: GPPosterior
    log_marginal_likelihood: float
    n_evaluations: int
    starts: int
    converged: bool
    message: str


def fit_gp(
    X: np.ndarray,
    y: np.ndarray,
    start: Hyper,
    optimize: frozenset[str] | set[str],
    bounds: Mapping[str, tuple[float, float]],
    restarts: int = 2,
    extra: np.ndarray | None = None,
    *,
    rng: np.random.Generator | None = None,
) -> FitResult:
    """Type-II maximum likelihood: maximise the LML over the hyperparameters named in optimize.

    X: (m,) inputs [GP-input units]; y: (m,) targets [target units]; start: initial (and, for
    the parameters not optimised, fixed) hyperparameters; optimize: subset of HYPER_NAMES;
    bounds: {name: (low, high)} for every optimised name (e.g. :func:`default_bounds`);
    restarts: extra starting points beyond ``start``, drawn log-uniformly within the bounds of
    the free parameters from rng; extra: (m,) per-sample noise variances added to sigma_n^2
    (heteroscedastic noise) or None. rng: the generator of the restarts (consumed: its state
    advances); None means np.random.default_rng(0), a fresh generator per call, so that fits
    are reproducible and equal to those made before rng existed.

    L-BFGS-B with the analytic gradient in theta = log([l, sigma_f, sigma_n]) within the log
    bounds (``core.gp.optimise``); a start outside the bounds is clipped into them. The best
    start is kept. With an empty optimize, returns posterior(X, y, start) with starts = 0.
    """
    X, y = check_data(X, y)
    extra = check_extra(extra, X.shape[0])
    free = check_fit_args(optimize, restarts)
    if not free.any():
        post = posterior(X, y, start, extra)
        return FitResult(post, post.log_marginal_likelihood, 0, 0, True, "no optimisation")

    space = SearchSpace.of(start, optimize, bounds)
    log_lo, log_hi = space.log_bounds()
    theta0 = space.theta0()
    starts = restart_points(theta0[free], log_lo, log_hi, restarts, restart_rng(rng))
    # The (m, m) work buffers of the evaluator live only as long as the search.
    search = maximise(LmlEvaluator(X, y, extra), theta0, free, starts, log_lo, log_hi)
    best = search.best
    if best is None:
        raise FitError(
            f"GP hyperparameter optimisation failed from all {len(starts)} start(s) "
            f"(m = {X.size}): the covariance was never positive definite; raise the noise_std "
            "bounds, lower the lengthscale bounds, or remove duplicate inputs"
        )
    post = posterior(X, y, space.hyper_at(best.x), extra)
    return FitResult(
        posterior=post,
        log_marginal_likelihood=post.log_marginal_likelihood,
        n_evaluations=search.n_evaluations,
        starts=len(starts),
        converged=best.converged,
        message=best.message,
    )
