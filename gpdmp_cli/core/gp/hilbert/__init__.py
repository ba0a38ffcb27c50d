"""Reduced-rank GP for long recordings: the Hilbert-space approximation of the SE kernel.

Solin & Sarkka, "Hilbert space methods for reduced-rank Gaussian process regression",
Statistics and Computing 30, 2020 ([Solin2020]). On the interval [c - L, c + L] the kernel is
expanded in the Laplacian's Dirichlet eigenfunctions, k(x, x') ~ sum_j S(w_j) phi_j(x) phi_j(x')
([Solin2020] eq. (20)), which turns the GP into Bayesian linear regression on M sine features.
Same kernel and hyperparameters as ``core.gp.gp`` (eq. (8) of [Fanger2016]); heteroscedastic noise
Lambda = diag(sigma_n^2 + extra).

Notation
========

================  ======================================================================
X (m,), y (m,)    training inputs [GP-input units] and targets [target units]
c, L              centre and half-width of the basis interval [GP-input units]
theta_i           pi (X_i - c + L) / (2 L), in (0, pi) for inputs inside the interval
phi_j(x)          sin(j theta(x)) / sqrt(L), j = 1..M        ([Solin2020] eq. (56))
w_j               pi j / (2 L), the frequency of phi_j [1 / GP-input units]
S(w)              sigma_f^2 sqrt(2 pi) l exp(-w^2 l^2 / 2), spectral density of eq. (8)
s (M,)            sqrt(S(w_j)); prior of the weights: N(0, diag(s^2))
lam (m,)          noise variances sigma_n^2 + extra; Lambda = diag(lam)
A (M, M), b (M,)  Phi^T Lambda^-1 Phi and Phi^T Lambda^-1 y
Z (M, M)          I + diag(s) A diag(s) (eigenvalues >= 1: always factorisable); L_Z L_Z^T = Z
bt, a (M,)        s * b and Z^-1 bt; the weights' posterior mean is s * a, covariance
                  diag(s) Z^-1 diag(s)
LML               -1/2 (y^T Lambda^-1 y - bt^T a + sum(log lam) + log|Z| + m log 2 pi)
                  (Woodbury and the matrix determinant lemma on Phi diag(s^2) Phi^T + Lambda)
================  ======================================================================

A and b cost O(m M) and depend on no hyperparameter (homoscedastic noise: Lambda = sigma_n^2 I
only scales them), because sin(j t) sin(k t) = (cos((j - k) t) - cos((j + k) t)) / 2: A needs
only the 2M + 1 sums C_n = sum_i cos(n theta_i) / lam_i, made in one compiled pass over the data
(angle-addition recurrence, re-seeded every 32 steps). A log marginal likelihood and its
analytic gradient then cost O(M^3), independent of m. With heteroscedastic noise and a free
sigma_n the sums are redone per evaluation (O(m M)); :func:`fit_hilbert` therefore searches
on the homoscedastic likelihood and refines on the heteroscedastic one.

Choice of the basis (derived from the data, not tuned): the interval holds the data and
``REACH`` length-scales either side (kernel error at the data ~ exp(-2 REACH^2) ~ 2e-22); the
highest frequency reaches w_M l = cutoff, with cutoff chosen so that the neglected spectrum,
summed over all m samples, stays far below the smallest noise variance allowed (see
:func:`spectral_cutoff`). During a fit the basis is fixed per octave of the length-scale
(level k: 2^k <= l < 2^(k+1), basis made for the octave's ends), so the projections are made
once per octave visited, and the approximation is equally good across the octave. The
posterior uses a wider interval that also covers the predictor table's tails.

Pure numpy/scipy/numba; no I/O. Errors are :class:`~gpdmp_cli.errors.FitError`.

Layout
======

One concept per module; this package re-exports the public names: ::

    basis       the interval, frequencies and spectrum; REACH, TAIL_LENGTHSCALES,
                PREDICT_REACH, MAX_BASIS; spectral_cutoff, make_basis, posterior_basis;
                the prior beyond the tails
    sums        compiled (numba) cosine/sine sums over the data and the features
    projection  A, b from the sums; inputs of equal value merged; GramCache
    solve       Z = I + diag(s) A diag(s) factorised (normal equations or streamed QR, chosen by
                a rounding bound), the LML, the mean refined against the data
    likelihood  the LML and its gradient on the octave bases of a fit; hilbert_lml
    posterior   HilbertPosterior, hilbert_posterior
    fit         fit_hilbert (the search of ``core.gp.optimise``), HilbertFitResult
"""

from gpdmp_cli.core.gp.hilbert.basis import (
    PREDICT_REACH,
    REACH,
    TAIL_LENGTHSCALES,
    Basis,
    beyond_tails,
    make_basis,
    posterior_basis,
    prior_beyond_tails,
    spectral_cutoff,
)
from gpdmp_cli.core.gp.hilbert.fit import HilbertFitResult, fit_hilbert
from gpdmp_cli.core.gp.hilbert.likelihood import hilbert_lml
from gpdmp_cli.core.gp.hilbert.posterior import HilbertPosterior, hilbert_posterior
from gpdmp_cli.core.gp.hilbert.projection import GramCache
from gpdmp_cli.core.gp.hilbert.sums import features, trig_sums
from gpdmp_cli.core.gp.limits import MAX_BASIS

__all__ = [
    "MAX_BASIS",
    "PREDICT_REACH",
    "REACH",
    "TAIL_LENGTHSCALES",
    "Basis",
    "GramCache",
    "HilbertFitResult",
    "HilbertPosterior",
    "beyond_tails",
    "features",
    "fit_hilbert",
    "hilbert_lml",
    "hilbert_posterior",
    "make_basis",
    "posterior_basis",
    "prior_beyond_tails",
    "spectral_cutoff",
    "trig_sums",
]
