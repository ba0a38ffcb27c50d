"""The exact GP's log marginal likelihood and its analytic gradient in log space.

[RW2006] Alg. 2.1 l.7 and eq. (5.9), notation of ``core.gp.gp``: with K_y = K + (sigma_n^2 +
jitter) I + diag(extra), alpha = K_y^-1 y and theta = log([l, sigma_f, sigma_n]),

    LML = -1/2 y^T alpha - sum(log diag L) - m/2 log 2 pi
    dLML/dtheta_j = 1/2 (alpha^T dK_j alpha - tr(K_y^-1 dK_j)).

:class:`LmlEvaluator` evaluates both for fixed data many times (the hyperparameter search of
``core.gp.gp.fit_gp``) reusing its (m, m) buffers; :func:`log_marginal_likelihood` is the one-off
public form. Pure numpy/scipy; no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
from scipy.linalg import lapack

from gpdmp_cli.core.gp.gp_data import check_data, check_extra
from gpdmp_cli.core.gp.hyper import HYPER_NAMES, check_free
from gpdmp_cli.core.gp.kernel import LOG_2PI, cholesky_with_jitter, exp_neg_inplace
from gpdmp_cli.errors import FitError


def _sq_dist(X: np.ndarray) -> np.ndarray:
    """D2 (m, m): (X_i - X_j)^2."""
    D2 = np.subtract.outer(X, X)
    np.square(D2, out=D2)
    return D2


class LmlEvaluator:
    """LML and gradient for fixed data, reusing D2 and two (m, m) work buffers across calls.

    X (m,), y (m,) validated data; extra (m,) per-sample noise variances or None.
    Memory: three (m, m) float64 matrices (D2, E, K), i.e. 24 m^2 bytes (600 MB at m = 5 000).
    """

    def __init__(self, X: np.ndarray, y: np.ndarray, extra: np.ndarray | None = None) -> None:
        self.y = y
        self.m = X.shape[0]
        self.extra = extra
        self.D2 = _sq_dist(X)
        self.E = np.empty_like(self.D2)
        self.K = np.empty_like(self.D2)

    def __call__(self, theta: np.ndarray, free: np.ndarray) -> tuple[float, np.ndarray]:
        """theta (3,) full log-parameters; free (3,) bool. Returns (LML, dLML/dtheta[free])."""
        m, y, D2, E = self.m, self.y, self.D2, self.E
        failed = -math.inf, np.zeros(int(np.count_nonzero(free)))
        with np.errstate(over="ignore", under="ignore", invalid="ignore", divide="ignore"):
            l, sf, sn = np.exp(theta)
            l2, sf2, sn2 = l * l, sf * sf, sn * sn
            np.multiply(D2, -0.5 / l2, out=E)
            exp_neg_inplace(E)  # E = exp(-D2 / (2 l^2)), eq. (8) without sigma_f^2
            L, jitter = cholesky_with_jitter(E, self.K, sf2, sn2, self.extra)  # Alg. 2.1 l.2
            if L is None:
                return failed
            alpha, _ = lapack.dpotrs(L, y, lower=1)  # [RW2006] Alg. 2.1 l.3
            ya = float(y @ alpha)
            lml = -0.5 * ya - float(np.sum(np.log(np.diagonal(L)))) - 0.5 * m * LOG_2PI
            if not math.isfinite(lml):
                return failed
            if not free.any():
                return lml, np.zeros(0)
            grad = self._gradient(L, alpha, ya, l2, sf2, sn2, sn2 + jitter, bool(free[0]))
        if not np.all(np.isfinite(grad)):
            return failed
        return lml, grad[free]

    def _gradient(
        self,
        L: np.ndarray,
        alpha: np.ndarray,
        ya: float,
        l2: float,
        sf2: float,
        sn2: float,
        s: float,
        lengthscale_free: bool,
    ) -> np.ndarray:
        """dLML/dtheta (3,), [RW2006] eq. (5.9); L: the factor of K_y (overwritten); ya =
        y^T alpha; l2, sf2, sn2: l^2, sigma_f^2, sigma_n^2; s = sigma_n^2 + jitter. Entry 0 is
        left 0 unless lengthscale_free (it needs all of K_y^-1, the others only its diagonal)."""
        m, E = self.m, self.E
        aa = float(alpha @ alpha)
        grad = np.zeros(3)
        if lengthscale_free:
            # K_y^-1 in the lower triangle; the upper is zero (dpotrf clean=1).
            Kinv, _ = lapack.dpotri(L, lower=1, overwrite_c=1)
            diag_inv = np.diagonal(Kinv).copy()
            tr_inv = float(diag_inv.sum())
            # dK/dlog l = sigma_f^2 E o D2 / l^2 (o: elementwise); its diagonal is zero, so
            # tr(K_y^-1 dK) = 2 sum(tril(K_y^-1) o dK). Kinv.T is C-ordered like E.
            np.multiply(E, self.D2, out=E)
            c = sf2 / l2
            tr_dl = 2.0 * c * float(np.dot(Kinv.T.reshape(-1), E.reshape(-1)))
            grad[0] = 0.5 * (c * float(alpha @ (E @ alpha)) - tr_dl)
        else:
            Linv, _ = lapack.dtrtri(L, lower=1, overwrite_c=1)
            diag_inv = np.einsum("ij,ij->j", Linv, Linv)  # diag(K_y^-1) = col norms of L^-1
            tr_inv = float(diag_inv.sum())  # tr(K_y^-1) = |L^-1|_F^2
        # dK/dlog sigma_f = 2 sigma_f^2 E = 2 (K_y - s I): alpha^T dK alpha / 2 =
        # y^T alpha - s alpha^T alpha and tr(K_y^-1 dK) / 2 = m - s tr(K_y^-1).
        grad[1] = (ya - s * aa) - (m - s * tr_inv)
        if self.extra is not None:  # K_y - s I also holds diag(extra), which sigma_f leaves
            grad[1] -= float(self.extra @ (alpha * alpha)) - float(self.extra @ diag_inv)
        # dK/dlog sigma_n = 2 sigma_n^2 I.
        grad[2] = sn2 * (aa - tr_inv)
        return grad


def log_marginal_likelihood(
    X: np.ndarray,
    y: np.ndarray,
    log_params: np.ndarray,
    free: Iterable[bool] | np.ndarray | None = None,
    extra: np.ndarray | None = None,
) -> tuple[float, np.ndarray]:
    """Log marginal likelihood [nats] and its analytic gradient in log space.

    X: (m,) inputs; y: (m,) targets; log_params: (3,) theta = log([l, sigma_f, sigma_n]), the
    natural logs of the length-scale and of the two stds (not of variances), all three always
    given. free: (3,) bool mask over (lengthscale, signal_std, noise_std), default all True;
    parameters where it is False are held at their value in log_params. extra: (m,)
    per-sample noise variances added to sigma_n^2 (heteroscedastic noise) or None.

    Returns (lml, grad) with grad (k,) = dLML/dtheta[free], k = free.sum(), in the order of
    HYPER_NAMES. K_y is factorised with the same jitter escalation as
    :func:`~gpdmp_cli.core.gp.gp.posterior`; if that fails, returns (-inf, zeros(k)) instead of
    raising, so that an optimiser can step back. Cost O(m^3): one dpotrf and one dpotri
    (dtrtri if the length-scale is fixed).
    """
    X, y = check_data(X, y)
    theta = np.asarray(log_params, dtype=float)
    if theta.shape != (3,) or not np.all(np.isfinite(theta)):
        raise FitError(f"log_params must be 3 finite numbers log({HYPER_NAMES}), got {theta!r}")
    return LmlEvaluator(X, y, check_extra(extra, X.shape[0]))(theta, check_free(free))
