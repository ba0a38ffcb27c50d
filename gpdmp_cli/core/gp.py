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
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np
import scipy.optimize
from scipy.linalg import lapack, solve_triangular

from gpdmp_cli.errors import FitError

HYPER_NAMES = ("lengthscale", "signal_std", "noise_std")
"""Order of the hyperparameters in every length-3 vector of this module."""

_LOG_2PI = math.log(2.0 * math.pi)
_JITTERS = (0.0, 1e-10, 1e-9, 1e-8, 1e-7, 1e-6)  # relative to sigma_f^2
_PREDICT_CHUNK = 1 << 22  # elements of one k* block in predict (32 MB of float64)
_EXP_FLOOR = 300.0  # kernel entries below exp(-300) ~ 5e-131 (relative to sigma_f^2) become 0
_EXP_FLOOR_VALUE = math.exp(-_EXP_FLOOR)


def _exp_neg_inplace(arg: np.ndarray) -> np.ndarray:
    """exp(arg) in place for arg <= 0, with entries below exp(-300) set to exactly 0.

    Clamping keeps exp off its slow underflow path and the factorisations free of denormals
    (2-3x faster at short length-scales); the change, <= 5e-131 per entry, is far below the
    rounding of entries near 1.
    """
    np.maximum(arg, -_EXP_FLOOR, out=arg)
    np.exp(arg, out=arg)
    arg -= _EXP_FLOOR_VALUE
    return arg


@dataclass(frozen=True)
class Hyper:
    """SE-kernel hyperparameters, eq. (8) of [Fanger2016].

    lengthscale: l [GP-input units]; signal_std: sigma_f [target units];
    noise_std: sigma_n [target units]. All finite and > 0.
    """

    lengthscale: float
    signal_std: float
    noise_std: float

    def __post_init__(self) -> None:
        for name in HYPER_NAMES:
            value = getattr(self, name)
            try:
                if isinstance(value, str | bytes | bool):
                    raise TypeError
                v = float(value)
            except (TypeError, ValueError):
                raise FitError(f"{name} must be a number, got {value!r}") from None
            if not (math.isfinite(v) and v > 0):
                raise FitError(f"{name} must be finite and > 0, got {value!r}")
            object.__setattr__(self, name, v)

    def as_log(self) -> np.ndarray:
        """theta (3,): log([l, sigma_f, sigma_n])."""
        return np.log([self.lengthscale, self.signal_std, self.noise_std])

    @classmethod
    def from_log(cls, theta: np.ndarray) -> Hyper:
        """Inverse of :meth:`as_log`; theta (3,)."""
        l, sf, sn = np.exp(np.asarray(theta, dtype=float))
        return cls(float(l), float(sf), float(sn))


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
        _exp_neg_inplace(out)
        out *= _sq(signal_std)
    return out


def _sq(v: float) -> float:
    """v^2 in float64, inf on overflow (Python's ``**`` would raise OverflowError)."""
    with np.errstate(over="ignore"):
        return float(np.square(np.float64(v)))


def _check_data(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Validate and copy training data: X (m,), y (m,), m >= 1, finite."""
    try:
        X = np.array(X, dtype=float)
        y = np.array(y, dtype=float)
    except (TypeError, ValueError) as e:
        raise FitError(f"GP inputs and targets must be real numbers: {e}") from None
    if X.ndim != 1:
        raise FitError(
            f"GP inputs X must be 1-D (m,), got shape {X.shape}; pass X.ravel() for one column"
        )
    if y.ndim != 1:
        raise FitError(f"GP targets y must be 1-D (m,), got shape {y.shape}; fit one GP per column")
    if X.shape != y.shape:
        raise FitError(
            f"GP inputs and targets differ in length: X has {X.shape[0]}, y has {y.shape[0]}"
        )
    if X.shape[0] == 0:
        raise FitError("GP needs at least one training sample, got m = 0")
    for name, v in (("X", X), ("y", y)):
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise FitError(
                f"GP {'inputs' if name == 'X' else 'targets'} {name} contain {bad.size} "
                f"non-finite value(s) (NaN or inf), first at index {bad[0]}; "
                "drop or interpolate those samples"
            )
    return X, y


def _sq_dist(X: np.ndarray) -> np.ndarray:
    """D2 (m, m): (X_i - X_j)^2."""
    D2 = np.subtract.outer(X, X)
    np.square(D2, out=D2)
    return D2


def _cholesky(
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


def _fail_message(m: int, hyper: Hyper) -> str:
    overflow = not math.isfinite(_sq(hyper.signal_std))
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
        sf2 = _sq(h.signal_std)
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
            -0.5 * (self.y @ self.alpha) - np.sum(np.log(np.diagonal(self.L))) - 0.5 * m * _LOG_2PI
        )


def _check_extra(extra: np.ndarray | None, m: int) -> np.ndarray | None:
    if extra is None:
        return None
    e = np.array(extra, dtype=float).reshape(-1)
    if e.shape != (m,) or not np.all(np.isfinite(e)) or np.any(e < 0):
        raise FitError(f"extra noise variances must be (m,) = ({m},) finite values >= 0")
    return e


def posterior(
    X: np.ndarray, y: np.ndarray, hyper: Hyper, extra: np.ndarray | None = None
) -> GPPosterior:
    """Condition the GP on data, [RW2006] Alg. 2.1 l.1-3.

    X: (m,) inputs [GP-input units]; y: (m,) targets [target units]; extra: (m,) per-sample
    noise variances added to sigma_n^2 (heteroscedastic noise) or None. Returns a
    :class:`GPPosterior`. Raises FitError on bad data or when K + sigma_n^2 I cannot be
    factorised even with jitter up to 1e-6 sigma_f^2.
    """
    X, y = _check_data(X, y)
    m = X.shape[0]
    extra = _check_extra(extra, m)
    E = se_kernel(X, X, hyper.lengthscale, 1.0)
    L, jitter = _cholesky(E, np.empty_like(E), _sq(hyper.signal_std), _sq(hyper.noise_std), extra)
    del E
    if L is None:
        raise FitError(_fail_message(m, hyper))
    alpha, info = lapack.dpotrs(L, y, lower=1)  # [RW2006] Alg. 2.1 l.3: alpha = L^T \ (L \ y)
    if info != 0 or not np.all(np.isfinite(alpha)):
        raise FitError(_fail_message(m, hyper))
    for a in (X, y, L, alpha):
        a.flags.writeable = False
    return GPPosterior(X=X, y=y, hyper=hyper, L=L, alpha=alpha, jitter=float(jitter), extra=extra)


class _Evaluator:
    """LML and gradient for fixed data, reusing D2 and two (m, m) work buffers across calls.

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
        with np.errstate(over="ignore", under="ignore", invalid="ignore", divide="ignore"):
            l, sf, sn = np.exp(theta)
            l2, sf2, sn2 = l * l, sf * sf, sn * sn
            np.multiply(D2, -0.5 / l2, out=E)
            _exp_neg_inplace(E)  # E = exp(-D2 / (2 l^2)), eq. (8) without sigma_f^2
            L, jitter = _cholesky(E, self.K, sf2, sn2, self.extra)  # [RW2006] Alg. 2.1 l.2
            if L is None:
                return -math.inf, np.zeros(int(np.count_nonzero(free)))
            alpha, _ = lapack.dpotrs(L, y, lower=1)  # [RW2006] Alg. 2.1 l.3
            ya = float(y @ alpha)
            lml = -0.5 * ya - float(np.sum(np.log(np.diagonal(L)))) - 0.5 * m * _LOG_2PI
            if not math.isfinite(lml):
                return -math.inf, np.zeros(int(np.count_nonzero(free)))
            if not free.any():
                return lml, np.zeros(0)
            # [RW2006] eq. (5.9): dLML/dtheta_j = 1/2 (alpha^T dK_j alpha - tr(K_y^-1 dK_j)).
            s = sn2 + jitter
            aa = float(alpha @ alpha)
            grad = np.zeros(3)
            if free[0]:
                # K_y^-1 in the lower triangle; the upper is zero (dpotrf clean=1).
                Kinv, _ = lapack.dpotri(L, lower=1, overwrite_c=1)
                diag_inv = np.diagonal(Kinv).copy()
                tr_inv = float(diag_inv.sum())
                # dK/dlog l = sigma_f^2 E o D2 / l^2 (o: elementwise); its diagonal is zero, so
                # tr(K_y^-1 dK) = 2 sum(tril(K_y^-1) o dK). Kinv.T is C-ordered like E.
                np.multiply(E, D2, out=E)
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
        if not np.all(np.isfinite(grad)):
            return -math.inf, np.zeros(int(np.count_nonzero(free)))
        return lml, grad[free]


def _check_free(free: Iterable[bool] | np.ndarray | None) -> np.ndarray:
    if free is None:
        return np.ones(3, dtype=bool)
    mask = np.asarray(free)
    if mask.shape != (3,) or mask.dtype != np.bool_:
        raise FitError(
            f"free must be a boolean mask of shape (3,) over {HYPER_NAMES}, got {free!r}"
        )
    return mask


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
    HYPER_NAMES. K_y is factorised with the same jitter escalation as :func:`posterior`; if
    that fails, returns (-inf, zeros(k)) instead of raising, so that an optimiser can step back.
    Cost O(m^3): one dpotrf and one dpotri (dtrtri if the length-scale is fixed).
    """
    X, y = _check_data(X, y)
    theta = np.asarray(log_params, dtype=float)
    if theta.shape != (3,) or not np.all(np.isfinite(theta)):
        raise FitError(f"log_params must be 3 finite numbers log({HYPER_NAMES}), got {theta!r}")
    return _Evaluator(X, y, _check_extra(extra, X.shape[0]))(theta, _check_free(free))


def default_bounds(X: np.ndarray, y: np.ndarray) -> dict[str, tuple[float, float]]:
    """Data-derived hyperparameter bounds {name: (low, high)}, not tuned to any data set.

    X: (m,) inputs; y: (m,) targets. With scale = RMS(y) (1.0 if y is all zero) [target units]:

    - lengthscale [GP-input units] in [0.5 * median spacing of the sorted unique X,
      2 * (max X - min X)]: below about half the sample spacing neighbouring samples are
      uncorrelated and the GP explains everything as noise; beyond twice the data range the
      data see only the flat top of the kernel, and l trades off against sigma_f along a ridge.
      With fewer than two distinct inputs l is not identifiable: (1e-3, 1e3).
    - signal_std in [1e-3, 1e2] * scale: from a negligible signal to one far larger than the
      data (a long l with a large sigma_f mimics a low-order polynomial).
    - noise_std in [1e-6, 1] * scale: from near-interpolation (the jitter of :func:`posterior`
      takes over below that) to all-noise.

    The RMS, not the std, is the scale because the prior mean is zero (targets are only ever
    multiplied, never centred; see PAPER_NOTES).
    """
    X, y = _check_data(X, y)
    scale = float(np.sqrt(np.mean(y * y)))
    if not scale > 0:
        scale = 1.0
    u = np.unique(X)
    if u.size >= 2:
        ls = (0.5 * float(np.median(np.diff(u))), 2.0 * float(u[-1] - u[0]))
    else:
        ls = (1e-3, 1e3)
    return {
        "lengthscale": ls,
        "signal_std": (1e-3 * scale, 1e2 * scale),
        "noise_std": (1e-6 * scale, 1.0 * scale),
    }


def _check_bounds(
    bounds: Mapping[str, tuple[float, float]], names: Iterable[str]
) -> dict[str, tuple[float, float]]:
    out = {}
    for name in names:
        if name not in bounds:
            raise FitError(f"no bounds given for the free hyperparameter {name!r}")
        try:
            lo, hi = (float(v) for v in bounds[name])
        except (TypeError, ValueError):
            raise FitError(f"bounds of {name} must be (low, high), got {bounds[name]!r}") from None
        if not (0 < lo <= hi and math.isfinite(hi)):
            raise FitError(f"bounds of {name} must satisfy 0 < low <= high < inf, got {(lo, hi)}")
        out[name] = (lo, hi)
    return out


def default_start(X: np.ndarray, y: np.ndarray, bounds: Mapping[str, tuple[float, float]]) -> Hyper:
    """Data-derived starting point, each value clipped into ``bounds`` (all three names needed).

    X: (m,) inputs; y: (m,) targets. l = (max X - min X) / 10 (geometric mean of its bounds if
    the range is zero), sigma_f = RMS(y), sigma_n = 1e-2 RMS(y) (RMS 1.0 if y is all zero).
    """
    X, y = _check_data(X, y)
    b = _check_bounds(bounds, HYPER_NAMES)
    scale = float(np.sqrt(np.mean(y * y)))
    if not scale > 0:
        scale = 1.0
    rng = float(np.ptp(X))
    lo, hi = b["lengthscale"]
    l = rng / 10.0 if rng > 0 else math.sqrt(lo * hi)
    values = {"lengthscale": l, "signal_std": scale, "noise_std": 1e-2 * scale}
    return Hyper(**{k: min(max(v, b[k][0]), b[k][1]) for k, v in values.items()})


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


def _optimise(
    X: np.ndarray,
    y: np.ndarray,
    theta0: np.ndarray,
    free: np.ndarray,
    starts: list[np.ndarray],
    log_lo: np.ndarray,
    log_hi: np.ndarray,
    extra: np.ndarray | None = None,
) -> tuple[scipy.optimize.OptimizeResult | None, int]:
    """Minimise -LML by L-BFGS-B from each start; returns (best result or None, evaluations).

    theta0 (3,): full log-parameters (the fixed ones are used); free (3,) bool; starts: (k,)
    vectors of the free log-parameters; log_lo, log_hi (k,): log bounds. The (m, m) work
    buffers live only as long as this call.
    """
    evaluator = _Evaluator(X, y, extra)
    theta = theta0.copy()

    def objective(x: np.ndarray) -> tuple[float, np.ndarray]:
        theta[free] = x
        lml, grad = evaluator(theta, free)
        if not math.isfinite(lml):
            # L-BFGS-B rejects the step and ends at the last finite point; no exception.
            return math.inf, np.zeros_like(x)
        return -lml, -grad

    best: scipy.optimize.OptimizeResult | None = None
    n_evaluations = 0
    for x0 in starts:
        res = scipy.optimize.minimize(
            objective,
            x0,
            jac=True,
            method="L-BFGS-B",
            bounds=list(zip(log_lo, log_hi, strict=True)),
        )
        n_evaluations += int(res.nfev)
        if math.isfinite(res.fun) and (best is None or res.fun < best.fun):
            best = res
    return best, n_evaluations


def check_fit_args(optimize: Iterable[str], restarts: object) -> np.ndarray:
    """Validate ``optimize`` and ``restarts`` of a fit; the (3,) bool mask of free parameters."""
    names = set(optimize)
    unknown = names - set(HYPER_NAMES)
    if unknown:
        raise FitError(
            f"cannot optimise unknown hyperparameter(s) {sorted(unknown)}; "
            f"choose from {list(HYPER_NAMES)}"
        )
    if isinstance(restarts, bool) or not isinstance(restarts, int | np.integer) or restarts < 0:
        raise FitError(f"restarts must be a whole number >= 0, got {restarts!r}")
    return np.array([name in names for name in HYPER_NAMES])


def fit_gp(
    X: np.ndarray,
    y: np.ndarray,
    start: Hyper,
    optimize: frozenset[str] | set[str],
    bounds: Mapping[str, tuple[float, float]],
    restarts: int = 2,
    extra: np.ndarray | None = None,
) -> FitResult:
    """Type-II maximum likelihood: maximise the LML over the hyperparameters named in optimize.

    X: (m,) inputs [GP-input units]; y: (m,) targets [target units]; start: initial (and, for
    the parameters not optimised, fixed) hyperparameters; optimize: subset of HYPER_NAMES;
    bounds: {name: (low, high)} for every optimised name (e.g. :func:`default_bounds`);
    restarts: extra starting points beyond ``start``, drawn log-uniformly within the bounds of
    the free parameters from np.random.default_rng(0), so fits are reproducible; extra: (m,)
    per-sample noise variances added to sigma_n^2 (heteroscedastic noise) or None.

    L-BFGS-B with the analytic gradient in theta = log([l, sigma_f, sigma_n]) within the log
    bounds; a start outside the bounds is clipped into them. The best start is kept. With an
    empty optimize, returns posterior(X, y, start) with starts = 0.
    """
    X, y = _check_data(X, y)
    extra = _check_extra(extra, X.shape[0])
    free = check_fit_args(optimize, restarts)
    if not free.any():
        post = posterior(X, y, start, extra)
        return FitResult(post, post.log_marginal_likelihood, 0, 0, True, "no optimisation")

    names = [n for n in HYPER_NAMES if n in optimize]
    b = _check_bounds(bounds, names)
    log_lo = np.log([b[n][0] for n in names])
    log_hi = np.log([b[n][1] for n in names])
    theta0 = start.as_log()
    theta0[free] = np.clip(theta0[free], log_lo, log_hi)
    rng = np.random.default_rng(0)
    starts = [theta0[free], *rng.uniform(log_lo, log_hi, size=(restarts, len(names)))]

    best, n_evaluations = _optimise(X, y, theta0, free, starts, log_lo, log_hi, extra)
    if best is None:
        raise FitError(
            f"GP hyperparameter optimisation failed from all {len(starts)} start(s) "
            f"(m = {X.size}): the covariance was never positive definite; raise the noise_std "
            "bounds, lower the lengthscale bounds, or remove duplicate inputs"
        )
    # exp(log(high)) may exceed high by an ulp: clip back into the bounds.
    fitted = {
        n: min(max(math.exp(v), b[n][0]), b[n][1]) for n, v in zip(names, best.x, strict=True)
    }
    # Fixed parameters are taken from start as given, not through a log/exp round trip.
    hyper = Hyper(**{n: fitted.get(n, getattr(start, n)) for n in HYPER_NAMES})
    post = posterior(X, y, hyper, extra)
    return FitResult(
        posterior=post,
        log_marginal_likelihood=post.log_marginal_likelihood,
        n_evaluations=n_evaluations,
        starts=len(starts),
        converged=bool(best.success),
        message=str(best.message),
    )
