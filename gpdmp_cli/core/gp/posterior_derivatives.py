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

Each is a callable x (q,) -> (mean, dmean/dx, V, dV/dx), each (q,). :func:`grouped_evaluators`
gives exact posteriors whose kernels agree up to sigma_f^2 (``core.gp.gp.posteriors``
factorised them once) one evaluator: their variance once, their means as columns.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_triangular

from gpdmp_cli.core.gp.gp import GPPosterior, kernel_ratio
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

    def __init__(self, post: GPPosterior, alphas: Sequence[np.ndarray] | None = None) -> None:
        order = np.argsort(post.X, kind="stable")
        self.X = post.X[order]
        self.columns = alphas is not None  # mean, dmean (q, g) instead of (q,)
        self.alphas = [a[order] for a in ([post.alpha] if alphas is None else alphas)]
        self.Kinv = post.inverse()[np.ix_(order, order)]
        self.ell = post.hyper.lengthscale
        self.sf2 = post.hyper.signal_std**2
        self.sn2 = post.hyper.noise_std**2

    def __call__(self, u: np.ndarray, chunk: int = 128) -> tuple[np.ndarray, ...]:
        """u (q,) sorted ascending -> mean, dmean/du, var, dvar/du, each (q,) (mean and
        dmean (q, g) for g alphas)."""
        q = u.shape[0]
        cols = self.alphas
        mean = np.empty((q, len(cols)))
        dmean = np.empty_like(mean)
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
            for j, alpha in enumerate(cols):  # a column at a time: each as when alone
                mean[a:b, j] = ks @ alpha[j0:j1]  # eq. (9)
                dmean[a:b, j] = dks @ alpha[j0:j1]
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
        if not self.columns:
            return mean[:, 0], dmean[:, 0], var, dvar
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
    alphas: g weight columns (m,) in place of post.alpha (``grouped_evaluators``), or None.
    """

    def __init__(
        self, post: GPPosterior, basis: Basis, alphas: Sequence[np.ndarray] | None = None
    ) -> None:
        h = post.hyper
        self.basis = basis
        self.hyper = h
        self.sf2 = h.signal_std**2
        self.x_lo, self.x_hi = float(np.min(post.X)), float(np.max(post.X))
        s2 = self.basis.sqrt_spectrum(h) ** 2
        sn, _ = features(self.basis.angle(post.X), self.basis.n)
        KX = sn * (s2 / np.sqrt(self.basis.half_width))  # (m, M): k(X_i, x) = KX[i] . sin(j t)
        # phi_j(x) = sin(j t(x)) / sqrt(L): the 1 / sqrt(L) of phi(x) goes into u and W.
        self.columns = alphas is not None  # mean, dmean (q, g) instead of (q,)
        self.us = [(KX.T @ a) / np.sqrt(basis.half_width)
                   for a in ([post.alpha] if alphas is None else alphas)]  # fmt: skip
        B = solve_triangular(post.L, KX, lower=True, check_finite=False, overwrite_b=True)
        self.W = (B.T @ B) / self.basis.half_width

    def __call__(self, x: np.ndarray, chunk: int = 8192) -> tuple[np.ndarray, ...]:
        """x (q,) -> mean, dmean/dx, var, dvar/dx, each (q,) (mean and dmean (q, g) for
        g alphas); the prior beyond TAIL_LENGTHSCALES from the data (as exact there as
        the table's tails)."""
        q = x.shape[0]
        us = self.us
        out = [np.empty((q, len(us))) for _ in range(2)] + [np.empty(q) for _ in range(2)]
        bs = self.basis
        om = bs.omega
        for i0 in range(0, q, chunk):
            sl = slice(i0, min(q, i0 + chunk))
            sn, cs = features(bs.angle(x[sl]), bs.n)
            dcs = cs * om
            for j, u in enumerate(us):  # a column at a time: each as when alone
                out[0][sl, j] = sn @ u
                out[1][sl, j] = dcs @ u
            Ws = sn @ self.W
            out[2][sl] = self.sf2 - np.einsum("ij,ij->i", Ws, sn)
            out[3][sl] = -2.0 * np.einsum("ij,ij->i", Ws, dcs)
        if not self.columns:
            out[0], out[1] = out[0][:, 0], out[1][:, 0]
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
    alphas: Sequence[np.ndarray] | None = None,
    cutoff: float | None = None,
) -> WindowedGP | ExpandedGP | HilbertGP:
    """The evaluator of ``post``: :class:`HilbertGP` for a reduced-rank posterior; for an exact
    one :class:`ExpandedGP` while its basis has at most EXPANSION_MAX_RATIO functions per
    training sample, else :class:`WindowedGP`. alphas: g weight columns (m,) in place of
    post.alpha (exact only); cutoff: the expansion's w_M l (default :func:`expansion_cutoff`)."""
    if isinstance(post, HilbertPosterior):
        if alphas is not None:
            raise ValueError("a reduced-rank posterior takes no weight columns")
        return HilbertGP(post)
    basis = posterior_basis(post.X, post.hyper, cutoff or expansion_cutoff(post))
    if basis.n <= EXPANSION_MAX_RATIO * post.m:
        return ExpandedGP(post, basis, alphas)
    return WindowedGP(post, alphas)


@dataclass(frozen=True)
class EvaluatorGroup:
    """One evaluator for the posteriors ``members`` (indices into the caller's list), whose
    K_y are rho times the first one's (``core.gp.gp.kernel_ratio``). Called with x (q,), it
    returns mean, dmean (q, g) of each member, and the first one's var, dvar (q,): member j's
    are rho[j] times them."""

    evaluator: WindowedGP | ExpandedGP | HilbertGP
    members: tuple[int, ...]
    rho: np.ndarray

    def __call__(self, x: np.ndarray) -> tuple[np.ndarray, ...]:
        mean, dmean, var, dvar = self.evaluator(x)
        if len(self.members) == 1:
            return mean[:, None], dmean[:, None], var, dvar
        return mean, dmean, var, dvar


def grouped_evaluators(posts: Sequence[GPPosterior | HilbertPosterior]) -> list[EvaluatorGroup]:
    """The evaluators of ``posts`` (every index in one group): exact posteriors with the same
    kernel up to sigma_f^2 (as ``core.gp.gp.posteriors`` factorises them) share one, which
    computes the latent variance once and the means of all of them from its kernel rows
    (mean_j = k_0(x, X) rho_j alpha_j), at the largest expansion cutoff of the members. A
    group of one is :func:`derivative_evaluator` of its posterior, bit for bit."""
    heads: list[list[int]] = []
    rhos: list[list[float]] = []
    for i, p in enumerate(posts):
        for g, rho in zip(heads, rhos, strict=True):
            a = posts[g[0]]
            ratio = (kernel_ratio(a, p) if isinstance(a, GPPosterior)
                     and isinstance(p, GPPosterior) else None)  # fmt: skip
            if ratio is not None:
                g.append(i)
                rho.append(ratio)
                break
        else:
            heads.append([i])
            rhos.append([1.0])
    out = []
    for g, rho in zip(heads, rhos, strict=True):
        head = posts[g[0]]
        if len(g) == 1:
            ev = derivative_evaluator(head)
        else:  # kernel_ratio groups exact posteriors only
            exact = [p for i in g if isinstance(p := posts[i], GPPosterior)]
            alphas = [r * p.alpha for p, r in zip(exact, rho, strict=True)]
            ev = derivative_evaluator(exact[0], alphas, max(expansion_cutoff(p) for p in exact))
        out.append(EvaluatorGroup(ev, tuple(g), np.array(rho)))
    return out
