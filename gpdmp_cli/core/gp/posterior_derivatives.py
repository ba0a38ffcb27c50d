"""A posterior's mean, latent variance and their input derivatives at many points.

What the predictor table (``core.gp.predictor``) tabulates: for each query x (q,) the mean m(x),
dm/dx, the latent variance V(x) (eq. (9) and (10) of [Fanger2016]) and dV/dx. Three
evaluators, chosen by :func:`derivative_evaluator`:

- :class:`ExpandedGP`, an exact posterior with its kernel column expanded in the sine basis
  of ``core.gp.hilbert``: O(M^2) per point, while the basis is small against m;
- :class:`WindowedGP`, an exact posterior with the variance term restricted to the training
  points near the query: O(w^2) per point for w points in the window;
- :class:`HilbertGP`, a reduced-rank posterior (``core.gp.hilbert``): O(M^2) per point, from the
  (M, M) factor alone.

Each is a callable x (q,) -> (mean, dmean/dx, V, dV/dx), each (q,).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_triangular

from gpdmp_cli.core.gp.gp import GPPosterior
from gpdmp_cli.core.gp.gp_data import rms
from gpdmp_cli.core.gp.hilbert import (
    Basis,
    HilbertPosterior,
    features,
    posterior_basis,
    prior_beyond_tails,
    spectral_cutoff,
)

#: Window of training points for the variance term, in length-scales either side of a query
#: chunk: the neglected k* entries are < exp(-32) sigma_f^2 ~ 1e-14 sigma_f^2.
VARIANCE_REACH = 8.0
#: The mean's kernel row, in length-scales either side of a query chunk: beyond it
#: exp(-0.5 * 39^2) = exp(-760.5) is 0 in double precision, so the sum is the full one.
MEAN_REACH = 39.0
#: The expansion of :class:`ExpandedGP` is used while its basis has at most this many
#: functions per training sample (beyond, the windowed evaluation is cheaper).
EXPANSION_MAX_RATIO = 0.5


class WindowedGP:
    """Exact GP posterior mean/variance and their input derivatives at many points.

    The variance term k*^T (K + sigma_n^2 I)^-1 k* is computed with k* restricted to the training
    points within VARIANCE_REACH length-scales of the query chunk (the SE kernel is negligible
    beyond), using
    the full inverse's sub-block: O(q w^2) with w the points in the window, instead of O(q m^2).
    The mean uses every training point whose kernel value is not exactly 0 in double precision
    (MEAN_REACH; K^-1 y can oscillate, so no smaller window; see PERFORMANCE.md).
    """

    def __init__(self, post: GPPosterior) -> None:
        order = np.argsort(post.X, kind="stable")
        self.X = post.X[order]
        self.alpha = post.alpha[order]
        self.Kinv = post.inverse()[np.ix_(order, order)]
        self.ell = post.hyper.lengthscale
        self.sf2 = post.hyper.signal_std**2
        self.sn2 = post.hyper.noise_std**2

    def __call__(self, u: np.ndarray, chunk: int = 128) -> tuple[np.ndarray, ...]:
        """u (q,) sorted ascending -> mean, dmean/du, var, dvar/du, each (q,)."""
        q = u.shape[0]
        mean = np.empty(q)
        dmean = np.empty(q)
        var = np.empty(q)
        dvar = np.empty(q)
        reach = VARIANCE_REACH * self.ell
        zero = MEAN_REACH * self.ell
        for a in range(0, q, chunk):
            b = min(a + chunk, q)
            uc = u[a:b]
            j0 = int(np.searchsorted(self.X, uc[0] - zero, side="left"))
            j1 = int(np.searchsorted(self.X, uc[-1] + zero, side="right"))
            diff = uc[:, None] - self.X[None, j0:j1]
            ks = self.sf2 * np.exp(-0.5 * (diff / self.ell) ** 2)
            dks = -diff / self.ell**2 * ks
            mean[a:b] = ks @ self.alpha[j0:j1]  # eq. (9)
            dmean[a:b] = dks @ self.alpha[j0:j1]
            i0 = int(np.searchsorted(self.X, uc[0] - reach, side="left"))
            i1 = int(np.searchsorted(self.X, uc[-1] + reach, side="right"))
            if i1 > i0:
                kw = ks[:, i0 - j0 : i1 - j0]
                kinv_k = kw @ self.Kinv[i0:i1, i0:i1]
                var[a:b] = self.sf2 - np.einsum("ij,ij->i", kinv_k, kw)  # eq. (10)
                dvar[a:b] = -2.0 * np.einsum("ij,ij->i", kinv_k, dks[:, i0 - j0 : i1 - j0])
            else:
                var[a:b] = self.sf2
                dvar[a:b] = 0.0
        np.maximum(var, 0.0, out=var)
        return mean, dmean, var, dvar


class ExpandedGP:
    """Exact GP posterior mean/variance and their input derivatives at many points, with the
    kernel column k(x, X) expanded in the sine basis of ``core.gp.hilbert``:
    k(x, X_i) = sum_j s_j^2 phi_j(x) phi_j(X_i) up to ~1e-20 sigma_f^2 (spectral cutoff of
    :func:`~gpdmp_cli.core.gp.hilbert.spectral_cutoff`, at least 9.5: erfc(9.5 / sqrt 2) ~ 2e-21;
    interval PREDICT_REACH length-scales beyond the data). Then mean(x) = phi(x)^T u with
    u = diag(s^2) Phi^T alpha, and V(x) = sigma_f^2 - |L^-1 k(x, X)|^2 = sigma_f^2 -
    phi(x)^T W phi(x) with W = B^T B, B = L^-1 Phi diag(s^2): O(m^2 M) once and O(M^2) per
    point instead of O(m^2) per point, and the variance in the backward-stable form of
    [RW2006] Alg. 2.1 l.5-6 (an explicit K^-1 loses it when sigma_n << sigma_f).
    basis: :func:`~gpdmp_cli.core.gp.hilbert.posterior_basis` at :func:`expansion_cutoff`.
    """

    def __init__(self, post: GPPosterior, basis: Basis) -> None:
        h = post.hyper
        self.basis = basis
        self.hyper = h
        self.sf2 = h.signal_std**2
        self.x_lo, self.x_hi = float(np.min(post.X)), float(np.max(post.X))
        s2 = self.basis.sqrt_spectrum(h) ** 2
        sn, _ = features(self.basis.angle(post.X), self.basis.n)
        KX = sn * (s2 / np.sqrt(self.basis.half_width))  # (m, M): k(X_i, x) = KX[i] . sin(j t)
        # phi_j(x) = sin(j t(x)) / sqrt(L): the 1 / sqrt(L) of phi(x) goes into u and W.
        self.u = (KX.T @ post.alpha) / np.sqrt(self.basis.half_width)
        B = solve_triangular(post.L, KX, lower=True, check_finite=False, overwrite_b=True)
        self.W = (B.T @ B) / self.basis.half_width

    def __call__(self, x: np.ndarray, chunk: int = 8192) -> tuple[np.ndarray, ...]:
        """x (q,) -> mean, dmean/dx, var, dvar/dx, each (q,); the prior beyond
        TAIL_LENGTHSCALES from the data (as exact there as the table's tails)."""
        q = x.shape[0]
        out = [np.empty(q) for _ in range(4)]
        bs = self.basis
        om = bs.omega
        for i0 in range(0, q, chunk):
            sl = slice(i0, min(q, i0 + chunk))
            sn, cs = features(bs.angle(x[sl]), bs.n)
            dcs = cs * om
            out[0][sl] = sn @ self.u
            out[1][sl] = dcs @ self.u
            Ws = sn @ self.W
            out[2][sl] = self.sf2 - np.einsum("ij,ij->i", Ws, sn)
            out[3][sl] = -2.0 * np.einsum("ij,ij->i", Ws, dcs)
        return prior_beyond_tails(out, x, self.x_lo, self.x_hi, self.hyper)


class HilbertGP:
    """Reduced-rank posterior mean/variance and their input derivatives: O(M) / O(M^2) per
    point, from the M x M factor only (no training data, no m x m matrix)."""

    def __init__(self, post: HilbertPosterior) -> None:
        self.post = post

    def __call__(self, u: np.ndarray) -> tuple[np.ndarray, ...]:
        return self.post.predict_with_derivatives(u)


def expansion_cutoff(post: GPPosterior) -> float:
    """w_M l of the expansion of :class:`ExpandedGP`: :func:`spectral_cutoff`, at least 9.5."""
    h = post.hyper
    scale = max(h.signal_std, rms(post.y))
    return max(9.5, spectral_cutoff(post.m, scale, h.noise_std))


def derivative_evaluator(
    post: GPPosterior | HilbertPosterior,
) -> WindowedGP | ExpandedGP | HilbertGP:
    """The evaluator of ``post``: :class:`HilbertGP` for a reduced-rank posterior; for an exact
    one :class:`ExpandedGP` while its basis has at most EXPANSION_MAX_RATIO functions per
    training sample, else :class:`WindowedGP`."""
    if isinstance(post, HilbertPosterior):
        return HilbertGP(post)
    basis = posterior_basis(post.X, post.hyper, expansion_cutoff(post))
    if basis.n <= EXPANSION_MAX_RATIO * post.m:
        return ExpandedGP(post, basis)
    return WindowedGP(post)
