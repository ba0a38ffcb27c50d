"""The squared-exponential kernel and the jittered Cholesky factorisation of K_y.

Eq. (8) of [Fanger2016] and [RW2006] Alg. 2.1 l.2, notation of ``core.gp.gp``; the lowest layer of
the exact GP, used by its posterior (``core.gp.gp``) and its likelihood (``core.gp.gp_lml``). Kernel
entries below exp(-300) sigma_f^2 are set to exactly 0 (:func:`exp_neg_inplace`); the
Cholesky factorisation escalates an extra diagonal ``jitter`` from 0 through 1e-10 sigma_f^2
by factors of 10 up to 1e-6 sigma_f^2 (:func:`cholesky_with_jitter`). Pure numpy/scipy.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import lapack

from gpdmp_cli.errors import FitError

#: log(2 pi), the Gaussian normalising constant of every log marginal likelihood [nats].
LOG_2PI = math.log(2.0 * math.pi)
_JITTERS = (0.0, 1e-10, 1e-9, 1e-8, 1e-7, 1e-6)  # relative to sigma_f^2
_EXP_FLOOR = 300.0  # kernel entries below exp(-300) ~ 5e-131 (relative to sigma_f^2) become 0
_EXP_FLOOR_VALUE = math.exp(-_EXP_FLOOR)


def exp_neg_inplace(arg: np.ndarray) -> np.ndarray:
    """exp(arg) in place for arg <= 0, with entries below exp(-300) set to exactly 0.

    Clamping keeps exp off its slow underflow path and the factorisations free of denormals
    (2-3x faster at short length-scales); the change, <= 5e-131 per entry, is far below the
    rounding of entries near 1.
    """
    np.maximum(arg, -_EXP_FLOOR, out=arg)
    np.exp(arg, out=arg)
    arg -= _EXP_FLOOR_VALUE
    return arg


def sq(v: float) -> float:
    """v^2 in float64, inf on overflow (Python's ``**`` would raise OverflowError)."""
    with np.errstate(over="ignore"):
        return float(np.square(np.float64(v)))


def se_kernel(a: np.ndarray, b: np.ndarray, lengthscale: float, signal_std: float) -> np.ndarray:
    """Squared-exponential kernel matrix, eq. (8) of [Fanger2016].

    a: (p,), b: (q,) inputs [GP-input units]; lengthscale l [GP-input units];
    signal_std sigma_f [target units]. Returns (p, q): sigma_f^2 exp(-(a_i - b_j)^2 / (2 l^2)),
    with entries below 5e-131 sigma_f^2 (beyond 24.5 length-scales) set to exactly 0.
    """
    a = np.atleast_1d(np.asarray(a, dtype=float))
    b = np.atleast_1d(np.asarray(b, dtype=float))
    if a.ndim != 1 or b.ndim != 1:
        raise FitError(f"se_kernel takes 1-D inputs, got shapes {a.shape} and {b.shape}")
    out = np.subtract.outer(a, b)
    with np.errstate(over="ignore", divide="ignore"):
        out /= lengthscale  # divide first: a tiny l gives inf off the diagonal, never 0 * inf
        np.square(out, out=out)
        out *= -0.5
        exp_neg_inplace(out)
        out *= sq(signal_std)
    return out


def cholesky_with_jitter(
    E: np.ndarray, K: np.ndarray, sf2: float, sn2: float, extra: np.ndarray | None = None
) -> tuple[np.ndarray | None, float]:
    """Cholesky of K_y = sf2 E + (sn2 + jitter) I + diag(extra) with bounded jitter escalation.

    extra (m,): per-sample noise variances on top of sn2 (heteroscedastic noise), or None.

    E (m, m): exp(-D2 / (2 l^2)), left intact; K (m, m): C-contiguous work buffer, overwritten
    by the factor. Returns (L, jitter) with L (m, m) a lower-triangular F-ordered view of K, or
    (None, nan) when every jitter level failed.
    """
    m = E.shape[0]
    for rel in _JITTERS:
        jitter = rel * sf2
        np.multiply(E, sf2, out=K)
        K.flat[:: m + 1] += sn2 + jitter
        if extra is not None:
            K.flat[:: m + 1] += extra
        # K is symmetric, so K.T (F-contiguous) is the same matrix and LAPACK works in place.
        L, info = lapack.dpotrf(K.T, lower=1, clean=1, overwrite_a=1)  # [RW2006] Alg. 2.1 l.2
        if info == 0 and np.all(np.isfinite(np.diagonal(L))):
            return L, jitter
    return None, math.nan
