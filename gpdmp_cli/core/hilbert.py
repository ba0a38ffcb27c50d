"""Reduced-rank GP for long recordings: the Hilbert-space approximation of the SE kernel.

Solin & Sarkka, "Hilbert space methods for reduced-rank Gaussian process regression",
Statistics and Computing 30, 2020 ([Solin2020]). On the interval [c - L, c + L] the kernel is
expanded in the Laplacian's Dirichlet eigenfunctions, k(x, x') ~ sum_j S(w_j) phi_j(x) phi_j(x')
([Solin2020] eq. (20)), which turns the GP into Bayesian linear regression on M sine features.
Same kernel and hyperparameters as ``core.gp`` (eq. (8) of [Fanger2016]); heteroscedastic noise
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
"""

from __future__ import annotations

import math
import threading
from collections.abc import Mapping
from dataclasses import dataclass

import numba
import numpy as np
import scipy.optimize
from scipy.linalg import cho_solve, cholesky, lapack, solve_triangular

from gpdmp_cli.core.gp import (
    HYPER_NAMES,
    Hyper,
    _check_bounds,
    _check_data,
    _check_extra,
    check_fit_args,
)
from gpdmp_cli.errors import FitError

_LOG_2PI = math.log(2.0 * math.pi)
#: Length-scales of basis interval beyond the data (fit) [length-scales].
REACH = 5.0
#: Length-scales beyond the data the posterior's interval covers: the predictor table's tails
#: (``core.predictor.TAIL_LENGTHSCALES`` = 10) plus REACH.
PREDICT_REACH = 15.0
#: Default of ``[gp] max_basis``: the most basis functions of one approximation.
MAX_BASIS = 1_024
_RESEED = 32  # recurrence steps between exact cos/sin evaluations
_BLOCK = 16  # samples per block of the compensated sums (a multiple of _LANES)
_LANES = 8  # samples whose recurrences _trig_sums advances together


def spectral_cutoff(m: int, signal_hi: float, noise_lo: float, eps: float = 1e-3) -> float:
    """w_M l, the highest basis frequency in units of 1 / l, for m samples.

    The features dropped above w_M carry prior variance S(w) per unit frequency; m samples
    see at most m sqrt(2 pi) sigma_f^2 exp(-c^2 / 2) of it [target units^2], which is kept
    below eps * noise_lo^2 for the largest sigma_f (signal_hi) and the smallest sigma_n
    (noise_lo) the fit may reach: c = sqrt(2 ln(m sqrt(2 pi) (signal_hi / noise_lo)^2 / eps)),
    at least 6 (then the dropped prior variance is < 2e-9 sigma_f^2 anywhere). Callers pass
    signal_hi >= RMS of the targets too: data far larger than sigma_f (a misfit fixed
    sigma_f) stretch the prior and magnify the dropped part.
    """
    if not (m >= 1 and signal_hi > 0 and noise_lo > 0 and eps > 0):
        raise FitError(
            f"spectral_cutoff needs m >= 1 and positive scales, got {m}, "
            f"{signal_hi}, {noise_lo}, {eps}"
        )
    ratio = 2.0 * math.log(signal_hi / noise_lo)
    arg = math.log(m * math.sqrt(2.0 * math.pi) / eps) + ratio
    return max(6.0, math.sqrt(2.0 * max(arg, 0.0)))


def _rms(y: np.ndarray) -> float:
    return float(np.sqrt(np.mean(y * y)))


@dataclass(frozen=True)
class Basis:
    """M Dirichlet sine features on [centre - half_width, centre + half_width] [GP-input units]."""

    centre: float
    half_width: float
    n: int

    def __post_init__(self) -> None:
        if not (math.isfinite(self.centre) and self.half_width > 0 and self.n >= 1):
            raise FitError(
                f"invalid basis: centre {self.centre}, half-width {self.half_width}, "
                f"{self.n} functions"
            )

    @property
    def omega(self) -> np.ndarray:
        """(M,) frequencies w_j = pi j / (2 L) [1 / GP-input units]."""
        return np.pi * np.arange(1, self.n + 1) / (2.0 * self.half_width)

    def angle(self, x: np.ndarray) -> np.ndarray:
        """theta(x) = pi (x - c + L) / (2 L) for x (q,)."""
        return (np.asarray(x, dtype=float) - self.centre + self.half_width) * (
            np.pi / (2.0 * self.half_width)
        )

    def sqrt_spectrum(self, hyper: Hyper) -> np.ndarray:
        """s (M,) = sqrt(S(w_j)) for the SE kernel with these hyperparameters."""
        l = hyper.lengthscale
        wl = self.omega * l
        log_s = math.log(hyper.signal_std) + 0.25 * _LOG_2PI + 0.5 * math.log(l) - 0.25 * wl * wl
        return np.exp(log_s)


def make_basis(x_lo: float, x_hi: float, lengthscale: float, reach: float, cutoff: float) -> Basis:
    """The basis for inputs in [x_lo, x_hi]: reach [GP-input units] of margin either side, and
    frequencies up to cutoff / lengthscale."""
    centre = 0.5 * (x_lo + x_hi)
    half = 0.5 * (x_hi - x_lo) + reach
    n = max(1, math.ceil(2.0 * half * cutoff / (math.pi * lengthscale)))
    return Basis(centre, half, n)


@numba.njit(cache=True, nogil=True)
def _trig_sums(
    theta: np.ndarray, wc: np.ndarray, ws: np.ndarray, n_cos: int, n_sin: int
) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """C (n_cos, p): C[n, a] = sum_i wc[a, i] cos(n theta_i), n = 0..n_cos-1;
    S (n_sin, r): S[j, b] = sum_i ws[b, i] sin((j + 1) theta_i). theta (m,), wc (p, m), ws (r, m).

    _LANES samples advance their recurrences together: one sample's recurrence is a chain of
    dependent multiplications (latency-bound); independent lanes run ~2x faster. Summed in
    blocks of _BLOCK samples, the block sums compensated (Kahan): a plain running sum over
    m = 60 000 samples erred by ~m eps relative, which made A indefinite by more than the
    identity in Z can absorb at sigma_f / sigma_n ~ 1e4.
    """
    m = theta.shape[0]
    p = wc.shape[0]
    r = ws.shape[0]
    C = np.zeros((n_cos, p))
    S = np.zeros((n_sin, r))
    Cc = np.zeros((n_cos, p))  # Kahan compensations
    Sc = np.zeros((n_sin, r))
    Cb = np.zeros((n_cos, p))  # block sums
    Sb = np.zeros((n_sin, r))
    top = max(n_cos - 1, n_sin)
    K = _LANES
    t = np.zeros(K)
    c1 = np.zeros(K)
    s1 = np.zeros(K)
    c = np.zeros(K)
    s = np.zeros(K)
    wcl = np.zeros((p, K))  # the lanes' weights; 0 for lanes past the end
    wsl = np.zeros((r, K))
    for i0 in range(0, m, K):
        g = min(K, m - i0)
        for k in range(K):
            t[k] = theta[i0 + k] if k < g else 0.0
            for a in range(p):
                wcl[a, k] = wc[a, i0 + k] if k < g else 0.0
            for b in range(r):
                wsl[b, k] = ws[b, i0 + k] if k < g else 0.0
            c1[k] = math.cos(t[k])
            s1[k] = math.sin(t[k])
            c[k] = 1.0
            s[k] = 0.0
        for n in range(top + 1):
            if n > 0 and n % _RESEED == 0:
                for k in range(K):
                    c[k] = math.cos(n * t[k])
                    s[k] = math.sin(n * t[k])
            if n < n_cos:
                for a in range(p):
                    acc = 0.0
                    for k in range(K):
                        acc += wcl[a, k] * c[k]
                    Cb[n, a] += acc
            if 1 <= n <= n_sin:
                for b in range(r):
                    acc = 0.0
                    for k in range(K):
                        acc += wsl[b, k] * s[k]
                    Sb[n - 1, b] += acc
            for k in range(K):
                cn = c[k] * c1[k] - s[k] * s1[k]
                s[k] = s[k] * c1[k] + c[k] * s1[k]
                c[k] = cn
        if (i0 + K) % _BLOCK == 0 or i0 + K >= m:
            for n in range(n_cos):
                for a in range(p):
                    yv = Cb[n, a] - Cc[n, a]
                    tv = C[n, a] + yv
                    Cc[n, a] = (tv - C[n, a]) - yv
                    C[n, a] = tv
                    Cb[n, a] = 0.0
            for n in range(n_sin):
                for b in range(r):
                    yv = Sb[n, b] - Sc[n, b]
                    tv = S[n, b] + yv
                    Sc[n, b] = (tv - S[n, b]) - yv
                    S[n, b] = tv
                    Sb[n, b] = 0.0
    return C, S


@numba.njit(cache=True, nogil=True)
def _features_compiled(theta: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """sin(j theta_q), cos(j theta_q) for j = 1..n: two (q, n) arrays."""
    q = theta.shape[0]
    sn = np.empty((q, n))
    cs = np.empty((q, n))
    for i in range(q):
        t = theta[i]
        c1 = math.cos(t)
        s1 = math.sin(t)
        c = c1
        s = s1
        for j in range(1, n + 1):
            if j % _RESEED == 0:
                c = math.cos(j * t)
                s = math.sin(j * t)
            sn[i, j - 1] = s
            cs[i, j - 1] = c
            c, s = c * c1 - s * s1, s * c1 + c * s1
    return sn, cs


def features(theta: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """sin(j theta_q), cos(j theta_q) for j = 1..n and angles theta (q,): two (q, n) arrays
    (angle-addition recurrence, re-seeded every 32 steps: error ~1e-15)."""
    return _features_compiled(np.ascontiguousarray(theta, dtype=float), int(n))


def _gram(C: np.ndarray, M: int, L: float) -> np.ndarray:
    """A (M, M) from the cosine sums C (2M + 1,): A_jk = (C_|j-k| - C_(j+k)) / (2 L)."""
    j = np.arange(1, M + 1)
    return (C[np.abs(j[:, None] - j[None, :])] - C[j[:, None] + j[None, :]]) / (2.0 * L)


@dataclass(frozen=True)
class _Projection:
    """Sufficient statistics of the data on one basis, for given per-sample weights 1 / lam."""

    A: np.ndarray  # (M, M) Phi^T Lambda^-1 Phi
    b: np.ndarray  # (M,) Phi^T Lambda^-1 y
    yWy: float
    sum_log_lam: float
    A2: np.ndarray | None = None  # Phi^T Lambda^-2 Phi (for d/dsigma_n with extra noise)
    b2: np.ndarray | None = None
    yW2y: float = 0.0
    trW: float = 0.0


@dataclass(frozen=True, eq=False)
class _Groups:
    """Training inputs grouped by equal value: x (u,) the distinct inputs, count (u,) samples
    at each, inverse (m,) the group of each sample. Several demonstrations resampled at one
    rate share their inputs (the same time since the start), so a projection over u groups
    with summed weights is exact and K times cheaper for K such demonstrations."""

    x: np.ndarray
    count: np.ndarray
    inverse: np.ndarray
    first: np.ndarray  # (u,) a sample of each group

    @staticmethod
    def of(X: np.ndarray) -> _Groups:
        x, first, inv, cnt = np.unique(
            X, return_index=True, return_inverse=True, return_counts=True
        )
        return _Groups(x, cnt.astype(float), inv.reshape(-1), first)

    @staticmethod
    def identity(X: np.ndarray) -> _Groups:
        idx = np.arange(X.shape[0])
        return _Groups(X, np.ones(X.shape[0]), idx, idx)

    def sum(self, v: np.ndarray) -> np.ndarray:
        """(u,) per-group sums of the per-sample values v (m,)."""
        return np.bincount(self.inverse, weights=v, minlength=self.x.shape[0])

    def per_group(self, v: np.ndarray) -> np.ndarray | None:
        """(u,) the value of v (m,) in each group if it is the same for all its samples, else
        None (extra noise that is not a function of the input alone cannot be merged)."""
        vu = v[self.first]
        return vu if np.array_equal(vu[self.inverse], v) else None


def _groups_for(X: np.ndarray, extra: np.ndarray | None) -> tuple[_Groups, np.ndarray | None]:
    """Groups of X and the extra noise per group (identity groups if extra is not constant
    within a group)."""
    g = _Groups.of(X)
    if extra is None:
        return g, None
    eu = g.per_group(extra)
    if eu is None:
        return _Groups.identity(X), extra
    return g, eu


def _sin_sums(basis: Basis, theta: np.ndarray, ws: np.ndarray) -> np.ndarray:
    """(M, r): Phi^T ws^T for weight rows ws (r, m)."""
    _, S = _trig_sums(theta, np.zeros((0, theta.shape[0])), ws, 0, basis.n)
    return S / math.sqrt(basis.half_width)


def _project(
    basis: Basis,
    g: _Groups,
    y: np.ndarray,
    lam: np.ndarray,
    lam_u: np.ndarray,
    second: bool = False,
) -> _Projection:
    """Project data onto the basis with weights 1 / lam (and 1 / lam^2 if second); y, lam
    (m,) per sample, lam_u (u,) per group of g."""
    M, L = basis.n, basis.half_width
    theta = basis.angle(g.x)
    w = 1.0 / lam
    wu = 1.0 / lam_u
    ysum = g.sum(y)
    if second:
        w2u = wu * wu
        C, S = _trig_sums(
            theta, np.stack([g.count * wu, g.count * w2u]), np.stack([ysum * wu, ysum * w2u]),
            2 * M + 1, M,
        )  # fmt: skip
        return _Projection(
            A=_gram(C[:, 0], M, L),
            b=S[:, 0] / math.sqrt(L),
            yWy=float(np.sum(w * y * y)),
            sum_log_lam=float(np.sum(np.log(lam))),
            A2=_gram(C[:, 1], M, L),
            b2=S[:, 1] / math.sqrt(L),
            yW2y=float(np.sum(w * w * y * y)),
            trW=float(np.sum(w)),
        )
    C, S = _trig_sums(theta, (g.count * wu)[None, :], (ysum * wu)[None, :], 2 * M + 1, M)
    return _Projection(
        A=_gram(C[:, 0], M, L),
        b=S[:, 0] / math.sqrt(L),
        yWy=float(np.sum(w * y * y)),
        sum_log_lam=float(np.sum(np.log(lam))),
    )


class GramCache:
    """Phi^T Phi of one set of inputs X per basis, shared by the output dimensions of an agent
    (homoscedastic noise: the Gram depends on X and the basis only). Thread-safe: dimensions
    fitted in parallel wait for a Gram another one is making instead of making it again."""

    def __init__(self, X: np.ndarray) -> None:
        self.X = np.asarray(X, dtype=float)
        self.groups = _Groups.of(self.X)
        self._grams: dict[tuple[int, float, float], np.ndarray] = {}
        self._lock = threading.Lock()
        self._making: dict[tuple[int, float, float], threading.Lock] = {}

    def gram(self, basis: Basis) -> np.ndarray:
        """A0 (M, M) = Phi^T Phi on this basis; read-only."""
        key = (basis.n, basis.half_width, basis.centre)
        with self._lock:
            A0 = self._grams.get(key)
            if A0 is not None:
                return A0
            making = self._making.setdefault(key, threading.Lock())
        with making:
            A0 = self._grams.get(key)
            if A0 is None:
                g = self.groups
                C, _ = _trig_sums(basis.angle(g.x), g.count[None, :],
                                  np.zeros((0, g.x.shape[0])), 2 * basis.n + 1, 0)  # fmt: skip
                A0 = _gram(C[:, 0], basis.n, basis.half_width)
                A0.flags.writeable = False
                with self._lock:
                    self._grams[key] = A0
        return A0


@dataclass(frozen=True)
class _Solved:
    L_Z: np.ndarray
    a: np.ndarray
    bt: np.ndarray
    lml: float
    lift: float


def _solve(
    A: np.ndarray, b: np.ndarray, s: np.ndarray, yWy: float, sum_log_lam: float, m: int
) -> _Solved | None:
    """Factor Z = I + diag(s) A diag(s) and evaluate the LML (None if not finite)."""
    Z = s[:, None] * A
    Z *= s[None, :]
    Z.flat[:: Z.shape[0] + 1] += 1.0
    lift = 0.0
    try:
        L_Z = cholesky(Z, lower=True, check_finite=False, overwrite_a=True)
    except np.linalg.LinAlgError:
        # Z >= I in exact arithmetic; rounding of A (~eps |A|, amplified by s^2) can push an
        # eigenvalue below 0. Lift the spectrum back to >= 1 (a change of the order of that
        # rounding in the directions the data do not determine).
        Z = s[:, None] * A * s[None, :]
        Z.flat[:: Z.shape[0] + 1] += 1.0
        if not np.all(np.isfinite(Z)):
            return None
        lift = 1.0 - float(np.linalg.eigvalsh(Z)[0])
        Z.flat[:: Z.shape[0] + 1] += lift
        try:
            L_Z = cholesky(Z, lower=True, check_finite=False)
        except np.linalg.LinAlgError:
            return None
    bt = s * b
    a = cho_solve((L_Z, True), bt, check_finite=False)
    lml = -0.5 * (
        yWy
        - float(bt @ a)
        + sum_log_lam
        + 2.0 * float(np.sum(np.log(np.diagonal(L_Z))))
        + m * _LOG_2PI
    )
    if not math.isfinite(lml):
        return None
    return _Solved(L_Z, a, bt, lml, lift)


_QR_CHUNK = 4_096  # rows per block of the streamed QR


def _solve_qr(basis: Basis, X: np.ndarray, y: np.ndarray, lam: np.ndarray,
              s: np.ndarray) -> _Solved | None:  # fmt: skip
    """The posterior's factorisation without forming A: Z = R^T R from a QR factorisation of
    [I; Lambda^-1/2 Phi diag(s)], streamed over blocks of samples (O(m M^2), O(M * block)
    memory). Forming A squares the condition number of the features: at sigma_f / sigma_n
    ~ 2e4 with 500 samples per length-scale the mean 3 length-scales beyond the data moved by
    5e-3 sigma_f that way, by 3e-4 sigma_f (the exact GP's own rounding) this way."""
    M = basis.n
    R = np.eye(M)
    bt = np.zeros(M)
    sq = 1.0 / math.sqrt(basis.half_width)
    g, lam_u = _groups_for(X, lam)  # equal inputs: one row of weight count / lam (exact)
    assert lam_u is not None
    row_w = np.sqrt(g.count / lam_u)
    ywt = g.sum(y) / lam_u
    xu = g.x
    for i0 in range(0, xu.shape[0], _QR_CHUNK):
        sl = slice(i0, min(xu.shape[0], i0 + _QR_CHUNK))
        sn, _ = features(basis.angle(xu[sl]), M)
        Bc = sn * (s * sq)
        bt += Bc.T @ ywt[sl]
        Bc *= row_w[sl, None]
        qr, _, _, info = lapack.dgeqrf(np.vstack([R, Bc]), overwrite_a=1)
        if info != 0:
            return None
        R = np.triu(qr[:M])
    d = np.diagonal(R)
    if not np.all(np.isfinite(R)) or np.any(d == 0):
        return None
    L_Z = (R * np.sign(d)[:, None]).T  # lower, positive diagonal: L_Z L_Z^T = R^T R = Z
    a = cho_solve((L_Z, True), bt, check_finite=False)
    lml = -0.5 * (
        float(np.sum(y * y / lam)) - float(bt @ a) + float(np.sum(np.log(lam)))
        + 2.0 * float(np.sum(np.log(np.abs(d)))) + X.shape[0] * _LOG_2PI
    )  # fmt: skip
    if not math.isfinite(lml):
        return None
    return _Solved(np.ascontiguousarray(L_Z), a, bt, lml, 0.0)


class _Evaluator:
    """Approximate LML and gradient for fixed data; projections cached per length-scale octave."""

    def __init__(
        self,
        X: np.ndarray,
        y: np.ndarray,
        extra: np.ndarray | None,
        cutoff: float,
        max_basis: int,
        grams: GramCache | None = None,
    ) -> None:
        self.X, self.y, self.extra = X, y, extra
        self.m = X.shape[0]
        self.yy = float(y @ y)
        self.x_lo, self.x_hi = float(np.min(X)), float(np.max(X))
        self.cutoff, self.max_basis = cutoff, max_basis
        if grams is not None and grams.X.shape != X.shape:
            raise FitError("GramCache was made for other inputs")
        self.grams = grams if grams is not None else GramCache(X)
        self.ysum = self.grams.groups.sum(y)  # (u,) targets summed per group of equal inputs
        self.hetero_groups, self.extra_u = self.grams.groups, np.zeros(0)
        if extra is not None:
            groups, extra_u = _groups_for(X, extra)
            assert extra_u is not None
            self.hetero_groups, self.extra_u = groups, extra_u
        self._b: dict[tuple[int, float], np.ndarray] = {}
        self._last: tuple[tuple[int, float, float, bool], _Projection] | None = None

    def basis_for(self, l: float) -> Basis:
        """The octave basis of length-scale l (fit interval, REACH of the octave's top)."""
        k = math.floor(math.log2(l))
        lo = 2.0**k
        return make_basis(self.x_lo, self.x_hi, lo, REACH * 2.0 * lo, self.cutoff)

    def smallest_lengthscale(self) -> float:
        """The smallest octave floor whose basis has at most max_basis functions."""
        span = self.x_hi - self.x_lo
        # n ~ (span + 4 REACH 2^k) cutoff / (pi 2^k): solve n = max_basis for 2^k, round up.
        denom = math.pi * self.max_basis / self.cutoff - 4.0 * REACH
        if denom <= 0:
            raise FitError(f"max_basis = {self.max_basis} is too small for this data; raise it")
        k = math.ceil(math.log2(max(span, 1e-300) / denom)) if span > 0 else -1074
        while self.basis_for(2.0**k).n > self.max_basis:
            k += 1
        return 2.0**k

    def __call__(self, theta: np.ndarray, free: np.ndarray) -> tuple[float, np.ndarray]:
        """theta (3,) log-parameters, free (3,) bool -> (LML, dLML/dtheta[free])."""
        k = int(np.count_nonzero(free))
        with np.errstate(over="ignore", under="ignore", invalid="ignore", divide="ignore"):
            try:
                hyper = Hyper.from_log(theta)
            except FitError:
                return -math.inf, np.zeros(k)
            l, sn = hyper.lengthscale, hyper.noise_std
            sn2 = sn * sn
            basis = self.basis_for(l)
            s = basis.sqrt_spectrum(hyper)
            extra = self.extra
            homo = extra is None
            P: _Projection | None = None
            if extra is None:
                # Lambda = sigma_n^2 I: A = A0 / sigma_n^2, b = b0 / sigma_n^2; the scale goes
                # into s (s A s = (s / sigma_n) A0 (s / sigma_n)), so A0 is never copied.
                A0 = self.grams.gram(basis)
                key = (basis.n, basis.half_width)
                b0 = self._b.get(key)
                if b0 is None:
                    g = self.grams.groups
                    b0 = _sin_sums(basis, basis.angle(g.x), self.ysum[None, :])[:, 0]
                    self._b[key] = b0
                sol = _solve(A0, b0 / sn, s / sn, self.yy / sn2, self.m * math.log(sn2), self.m)
            else:
                pkey = (basis.n, basis.half_width, sn2, bool(free[2]))
                if self._last is not None and self._last[0] == pkey:
                    P = self._last[1]  # sigma_n fixed (or unchanged): the same weights
                else:
                    P = _project(basis, self.hetero_groups, self.y, sn2 + extra,
                                 sn2 + self.extra_u, second=bool(free[2]))  # fmt: skip
                    self._last = (pkey, P)
                sol = _solve(P.A, P.b, s, P.yWy, P.sum_log_lam, self.m)
            if sol is None:
                return -math.inf, np.zeros(k)
            if k == 0:
                return sol.lml, np.zeros(0)
            a = sol.a
            need_full = bool(free[2]) and not homo
            if need_full:
                Zinv, _ = lapack.dpotri(sol.L_Z, lower=1)
                Zinv = np.tril(Zinv) + np.tril(Zinv, -1).T
                dZ = np.diagonal(Zinv).copy()
            else:
                Linv, _ = lapack.dtrtri(sol.L_Z, lower=1)
                dZ = np.einsum("ij,ij->j", Linv, Linv)  # diag(Z^-1): column norms of L^-1
            # d LML / d log s_j = a_j^2 - 1 + (Z^-1)_jj (derivation in tests/core/test_hilbert).
            g_s = a * a - 1.0 + dZ
            grad = np.zeros(3)
            wl2 = (basis.omega * l) ** 2
            grad[0] = float(g_s @ (0.5 * (1.0 - wl2)))  # d log s_j / d log l
            grad[1] = float(np.sum(g_s))  # d log s_j / d log sigma_f = 1
            if free[2]:
                if homo:  # t = log sigma_n^2; d/d log sigma_n = 2 d/dt
                    dt = -0.5 * (
                        -self.yy / sn2
                        + float(a @ sol.bt)
                        + float(a @ a)
                        + self.m
                        - basis.n
                        + float(np.sum(dZ))
                    )
                else:
                    assert P is not None and P.A2 is not None and P.b2 is not None
                    P2 = s[:, None] * P.A2 * s[None, :]
                    bt2 = s * P.b2
                    dt = (
                        -0.5
                        * sn2
                        * (
                            -P.yW2y
                            + 2.0 * float(a @ bt2)
                            - float(a @ (P2 @ a))
                            + P.trW
                            - float(np.sum(Zinv * P2))
                        )
                    )
                grad[2] = 2.0 * dt
        if not np.all(np.isfinite(grad)):
            return -math.inf, np.zeros(k)
        return sol.lml, grad[free]


@dataclass(frozen=True, eq=False)
class HilbertPosterior:
    """A reduced-rank GP conditioned on data, ready to predict; built by :func:`hilbert_posterior`.

    basis: the M features; hyper: kernel hyperparameters; s (M,): sqrt of the spectral density
    at the basis frequencies; L_Z (M, M): lower Cholesky factor of Z; weights (M,): the
    posterior mean of the feature weights s * a [target units sqrt(GP-input units)];
    x_min, x_max: range of the training inputs; m: number of training samples;
    log_marginal_likelihood: the approximate LML on this basis [nats]; lift: the diagonal
    added to Z when rounding had made it indefinite (0: the posterior's QR factorisation
    cannot; kept for the record). Stores no (m,) array.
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

    @property
    def M(self) -> int:
        """Number of basis functions."""
        return self.basis.n

    def predict_with_derivatives(
        self, Xs: np.ndarray, chunk: int = 8192
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Xs (q,) -> mean, dmean/dx, latent variance V, dV/dx, each (q,). O(M^2) per query.

        Inputs more than PREDICT_REACH - REACH (10) length-scales from the data get the prior
        (mean 0, V = sigma_f^2), as exact there as the table's tails (``core.predictor``).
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
        # Beyond TAIL_REACH length-scales from the data the prior is exact to ~exp(-50) and the
        # Dirichlet basis, REACH closer to its ends, is not: give the prior there.
        tail = (PREDICT_REACH - REACH) * self.hyper.lengthscale
        outside = (xs < self.x_min - tail) | (xs > self.x_max + tail)
        if outside.any():
            out[0][outside] = out[1][outside] = out[3][outside] = 0.0
            out[2][outside] = self.hyper.signal_std**2
        np.maximum(out[2], 0.0, out=out[2])
        return out[0], out[1], out[2], out[3]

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

    def _mean(self, xs: np.ndarray, chunk: int = 8192) -> np.ndarray:
        """The mean alone, O(M) per query (the prior's 0 where predict_with_derivatives has it)."""
        out = np.empty(xs.shape[0])
        bs = self.basis
        w = self.weights / math.sqrt(bs.half_width)
        for i0 in range(0, xs.shape[0], chunk):
            sl = slice(i0, min(xs.shape[0], i0 + chunk))
            out[sl] = features(bs.angle(xs[sl]), bs.n)[0] @ w
        tail = (PREDICT_REACH - REACH) * self.hyper.lengthscale
        out[(xs < self.x_min - tail) | (xs > self.x_max + tail)] = 0.0
        return out


def posterior_basis(X: np.ndarray, hyper: Hyper, cutoff: float) -> Basis:
    """The basis of a posterior: data +- PREDICT_REACH length-scales, frequencies to cutoff/l."""
    l = hyper.lengthscale
    return make_basis(float(np.min(X)), float(np.max(X)), l, PREDICT_REACH * l, cutoff)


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
    X, y = _check_data(X, y)
    extra = _check_extra(extra, X.shape[0])
    if basis is None:
        c = (
            cutoff
            if cutoff is not None
            else spectral_cutoff(X.shape[0], max(hyper.signal_std, _rms(y)), hyper.noise_std)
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
    sol = _solve_qr(basis, X, y, lam, s)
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
    )


def hilbert_lml(
    X: np.ndarray,
    y: np.ndarray,
    theta: np.ndarray,
    free: np.ndarray | None = None,
    extra: np.ndarray | None = None,
    *,
    cutoff: float | None = None,
    max_basis: int = MAX_BASIS,
) -> tuple[float, np.ndarray]:
    """Approximate LML [nats] at theta (3,) = log([l, sigma_f, sigma_n]) and its analytic
    gradient dLML/dtheta[free], on the octave basis of the fit (module doc)."""
    X, y = _check_data(X, y)
    extra = _check_extra(extra, X.shape[0])
    theta = np.asarray(theta, dtype=float)
    if theta.shape != (3,) or not np.all(np.isfinite(theta)):
        raise FitError(f"theta must be 3 finite numbers log({HYPER_NAMES}), got {theta!r}")
    mask = np.ones(3, dtype=bool) if free is None else np.asarray(free, dtype=bool)
    sf, sn = math.exp(theta[1]), math.exp(theta[2])
    c = cutoff if cutoff is not None else spectral_cutoff(X.shape[0], max(sf, _rms(y)), sn)
    ev = _Evaluator(X, y, extra, c, max_basis)
    return ev(theta, mask)


@dataclass(frozen=True)
class HilbertFitResult:
    """Outcome of :func:`fit_hilbert`, like :class:`~gpdmp_cli.core.gp.FitResult`.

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


def fit_hilbert(
    X: np.ndarray,
    y: np.ndarray,
    start: Hyper,
    optimize: frozenset[str] | set[str],
    bounds: Mapping[str, tuple[float, float]],
    restarts: int = 2,
    extra: np.ndarray | None = None,
    *,
    max_basis: int = MAX_BASIS,
    grams: GramCache | None = None,
) -> HilbertFitResult:
    """Maximise the approximate LML over the hyperparameters in optimize; semantics of
    :func:`~gpdmp_cli.core.gp.fit_gp` (L-BFGS-B in log space, restarts from
    np.random.default_rng(0)). The lengthscale lower bound is raised to the smallest
    length-scale max_basis functions resolve (reported as lengthscale_floor). grams: a
    :class:`GramCache` of X shared with the agent's other dimensions.

    With extra noise the start and the restarts are optimised on the homoscedastic
    likelihood (extra = 0; its projections are cached, O(M^3) per evaluation), and the best of
    them is the start of one L-BFGS-B run on the heteroscedastic likelihood (O(m M) per
    evaluation): at m = 120 000 this is seconds instead of minutes. The result is a local
    optimum of the heteroscedastic likelihood; converged/message are that run's.
    """
    X, y = _check_data(X, y)
    extra = _check_extra(extra, X.shape[0])
    free = check_fit_args(optimize, restarts)
    names = [n for n in HYPER_NAMES if n in optimize]
    b = _check_bounds(bounds, names)
    sf_hi = b["signal_std"][1] if "signal_std" in b else start.signal_std
    sn_lo = b["noise_std"][0] if "noise_std" in b else start.noise_std
    cutoff = spectral_cutoff(
        X.shape[0], max(sf_hi, start.signal_std, _rms(y)), min(sn_lo, start.noise_std)
    )
    ev = _Evaluator(X, y, extra, cutoff, max_basis, grams)
    # With extra noise the search's restarts run on the homoscedastic likelihood (projections
    # cached per octave, O(M^3) per evaluation); one local run on the heteroscedastic one
    # (O(m M) per evaluation) then starts from its optimum.
    ev_search = ev if extra is None else _Evaluator(X, y, None, cutoff, max_basis, grams)
    floor = ev.smallest_lengthscale() if free[0] else start.lengthscale
    if not free.any():
        post = hilbert_posterior(X, y, start, extra, cutoff=cutoff, max_basis=max_basis)
        return HilbertFitResult(
            post, post.log_marginal_likelihood, 0, 0, True, "no optimisation", cutoff, floor
        )
    if "lengthscale" in b:
        lo, hi = b["lengthscale"]
        if floor > hi:
            raise FitError(
                f"the reduced-rank GP resolves length-scales down to {floor:.3g} with max_basis = "
                f"{max_basis}, above the lengthscale upper bound {hi:.3g}; raise [gp] max_basis"
            )
        b["lengthscale"] = (max(lo, floor), hi)
    log_lo = np.log([b[n][0] for n in names])
    log_hi = np.log([b[n][1] for n in names])
    theta = start.as_log()
    theta[free] = np.clip(theta[free], log_lo, log_hi)
    rng = np.random.default_rng(0)
    starts = [theta[free].copy(), *rng.uniform(log_lo, log_hi, size=(restarts, len(names)))]

    def run(evaluator: _Evaluator, x0: np.ndarray) -> scipy.optimize.OptimizeResult:
        def objective(x: np.ndarray) -> tuple[float, np.ndarray]:
            theta[free] = x
            f, g = evaluator(theta, free)
            if not math.isfinite(f):
                return math.inf, np.zeros_like(x)
            return -f, -g

        return scipy.optimize.minimize(
            objective,
            x0,
            jac=True,
            method="L-BFGS-B",
            bounds=list(zip(log_lo, log_hi, strict=True)),
        )

    best: scipy.optimize.OptimizeResult | None = None
    n_eval = 0
    for x0 in starts:
        res = run(ev_search, x0)
        n_eval += int(res.nfev)
        if math.isfinite(res.fun) and (best is None or res.fun < best.fun):
            best = res
    if ev_search is not ev:
        x0 = best.x if best is not None else starts[0]
        res = run(ev, x0)
        n_eval += int(res.nfev)
        best = res if math.isfinite(res.fun) else None
    if best is None:
        raise FitError(
            f"reduced-rank GP hyperparameter optimisation failed from all {len(starts)} start(s) "
            f"(m = {X.size}); check the data for non-finite values or narrow the bounds"
        )
    fitted = {
        n: min(max(math.exp(v), b[n][0]), b[n][1]) for n, v in zip(names, best.x, strict=True)
    }
    hyper = Hyper(**{n: fitted.get(n, getattr(start, n)) for n in HYPER_NAMES})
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
        n_evaluations=n_eval,
        starts=len(starts),
        converged=bool(best.success),
        message=str(best.message),
        cutoff=cutoff,
        lengthscale_floor=floor,
    )
