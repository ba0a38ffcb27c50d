"""The reduced-rank GP conditioned on data: :class:`HilbertPosterior` and its constructor.

Notation of ``core.gp.hilbert``. The posterior of the feature weights is N(s * a, diag(s) Z^-1
diag(s)), so the mean at x is phi(x)^T (s * a) (O(M) per query) and the latent variance
|L_Z^-1 (s * phi(x))|^2 (O(M^2)); Z is factorised on the wider posterior basis (data +-
PREDICT_REACH length-scales) by the normal equations or, where their rounding would show in
the std, the streamed QR, and the weights refined against the data
(``core.gp.hilbert.solve.solve_posterior``).
No (m,) array is kept: a posterior is M numbers and an (M, M) factor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_triangular

from gpdmp_cli.core.gp.gp_data import check_data, check_extra, rms
from gpdmp_cli.core.gp.hilbert.basis import (
    Basis,
    beyond_tails,
    posterior_basis,
    prior_beyond_tails,
    spectral_cutoff,
)
from gpdmp_cli.core.gp.hilbert.solve import solve_posterior
from gpdmp_cli.core.gp.hilbert.sums import features, sine_series
from gpdmp_cli.core.gp.hyper import Hyper
from gpdmp_cli.core.gp.limits import MAX_BASIS
from gpdmp_cli.errors import FitError


@dataclass(frozen=True, eq=False)
class HilbertPosterior:
    """A reduced-rank GP conditioned on data, ready to predict; built by :func:`hilbert_posterior`.

    basis: the M features; hyper: kernel hyperparameters; s (M,): sqrt of the spectral density
    at the basis frequencies; L_Z (M, M): lower Cholesky factor of Z; weights (M,): the
    posterior mean of the feature weights s * a [target units sqrt(GP-input units)];
    x_min, x_max: range of the training inputs; m: number of training samples;
    log_marginal_likelihood: the approximate LML on this basis [nats]; lift: the diagonal
    added to Z when rounding had made it indefinite (0: neither solver of a posterior lifts;
    kept for the record); solver: how Z was factorised (``core.gp.hilbert.solve.SOLVERS``);
    rounding_bound: the normal equations' bound on their rounding error of the std
    [signal_std] (inf where they failed); refinement: the last correction of the mean's
    iterative refinement [signal_std] (``core.gp.hilbert.solve.refine_mean``; None: not needed).
    Stores no (m,) array.
    """

    basis: Basis
    hyper: Hyper
    s: np.ndarray
    L_Z: np.ndarray
    weights: np.ndarray
    x_min: float
    x_max: float
    m: int
    log_marginal_likelihood: float
    lift: float = 0.0
    solver: str = "streamed QR"
    rounding_bound: float = math.inf
    refinement: float | None = None

    @property
    def M(self) -> int:
        """Number of basis functions."""
        return self.basis.n

    def predict_with_derivatives(
        self, Xs: np.ndarray, chunk: int = 8192
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Xs (q,) -> mean, dmean/dx, latent variance V, dV/dx, each (q,). O(M^2) per query.

        Inputs more than TAIL_LENGTHSCALES (10) length-scales from the data get the prior
        (mean 0, V = sigma_f^2), as exact there as the table's tails (``core.gp.predictor``).
        """
        xs = np.asarray(Xs, dtype=float).reshape(-1)
        q = xs.shape[0]
        out = [np.empty(q) for _ in range(4)]
        bs = self.basis
        sqL = math.sqrt(bs.half_width)
        om = bs.omega
        for i0 in range(0, q, chunk):
            sl = slice(i0, min(q, i0 + chunk))
            sn, cs = features(bs.angle(xs[sl]), bs.n)
            phi = sn * (self.s / sqL)  # s * phi (c, M)
            dphi = cs * (self.s * om / sqL)
            out[0][sl] = sn @ (self.weights / sqL)
            out[1][sl] = cs @ (self.weights * om / sqL)
            v = solve_triangular(self.L_Z, phi.T, lower=True, check_finite=False)
            dv = solve_triangular(self.L_Z, dphi.T, lower=True, check_finite=False)
            out[2][sl] = np.einsum("ij,ij->j", v, v)
            out[3][sl] = 2.0 * np.einsum("ij,ij->j", v, dv)
        # Beyond TAIL_LENGTHSCALES from the data the prior is exact to ~exp(-50) and the
        # Dirichlet basis, REACH closer to its ends, is not: give the prior there.
        return prior_beyond_tails(out, xs, self.x_min, self.x_max, self.hyper)

    def predict(
        self, Xs: np.ndarray | float, return_var: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Posterior mean and latent variance (no sigma_n^2), each shaped like Xs."""
        Xs_arr = np.asarray(Xs, dtype=float)
        if Xs_arr.ndim > 1 or not np.all(np.isfinite(Xs_arr)):
            raise FitError(f"GP query inputs must be a finite scalar or (q,), got {Xs_arr.shape}")
        if not return_var:
            return self._mean(Xs_arr.reshape(-1)).reshape(Xs_arr.shape), None
        mean, _, var, _ = self.predict_with_derivatives(Xs_arr.reshape(-1))
        return mean.reshape(Xs_arr.shape), var.reshape(Xs_arr.shape)

    def _mean(self, xs: np.ndarray) -> np.ndarray:
        """The mean alone, O(M) per query (the prior's 0 where predict_with_derivatives has it)."""
        bs = self.basis
        out = sine_series(bs.angle(xs), self.weights / math.sqrt(bs.half_width))
        out[beyond_tails(xs, self.x_min, self.x_max, self.hyper.lengthscale)] = 0.0
        return out


def hilbert_posterior(
    X: np.ndarray,
    y: np.ndarray,
    hyper: Hyper,
    extra: np.ndarray | None = None,
    *,
    cutoff: float | None = None,
    basis: Basis | None = None,
    max_basis: int = MAX_BASIS,
) -> HilbertPosterior:
    """Condition the reduced-rank GP on data: X, y (m,); extra (m,) or None.

    basis: default :func:`posterior_basis` with cutoff (default :func:`spectral_cutoff` for
    this sigma_f and sigma_n). Refuses a basis of more than max_basis functions.
    """
    X, y = check_data(X, y)
    extra = check_extra(extra, X.shape[0])
    if basis is None:
        c = (
            cutoff
            if cutoff is not None
            else spectral_cutoff(X.shape[0], max(hyper.signal_std, rms(y)), hyper.noise_std)
        )
        basis = posterior_basis(X, hyper, c)
    if basis.n > max_basis:
        raise FitError(
            f"the reduced-rank GP would need {basis.n} basis functions (max_basis = {max_basis}) "
            f"for lengthscale {hyper.lengthscale:.3g} over inputs spanning "
            f"{float(np.ptp(X)):.3g}; raise [gp] max_basis or the lengthscale"
        )
    lam = np.full(X.shape[0], hyper.noise_std**2) if extra is None else hyper.noise_std**2 + extra
    s = basis.sqrt_spectrum(hyper)
    sol, solver, bound, step = solve_posterior(basis, X, y, lam, s)
    if sol is None:
        raise FitError(f"reduced-rank GP: non-finite likelihood for {hyper} (m = {X.shape[0]})")
    for arr in (s, sol.L_Z):
        arr.flags.writeable = False
    weights = s * sol.a  # the weights' posterior mean diag(s) Z^-1 diag(s) b
    weights.flags.writeable = False
    return HilbertPosterior(
        basis=basis,
        hyper=hyper,
        s=s,
        L_Z=sol.L_Z,
        weights=weights,
        x_min=float(np.min(X)),
        x_max=float(np.max(X)),
        m=int(X.shape[0]),
        log_marginal_likelihood=sol.lml,
        lift=sol.lift,
        solver=solver,
        rounding_bound=bound,
        refinement=step,
    )
