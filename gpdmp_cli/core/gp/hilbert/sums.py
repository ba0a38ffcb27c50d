"""The compiled sums of the reduced-rank GP: cosine and sine sums over the data, the features.

Notation of ``core.gp.hilbert``. Because sin(j t) sin(k t) = (cos((j - k) t) - cos((j + k) t)) / 2,
the Gram Phi^T W Phi of the sine features needs only the 2M + 1 weighted cosine sums
C_n = sum_i w_i cos(n theta_i) (:func:`gram`), and Phi^T W y the M sine sums; both come from
one pass over the data in :func:`trig_sums`, by the angle-addition recurrence
cos((n + 1) t) = cos(n t) cos t - sin(n t) sin t (and its sine twin), re-seeded with exact
cos/sin every _RESEED steps. :func:`features` evaluates sin(j theta), cos(j theta) at query
points the same way; :func:`sine_series` a sum sum_j w_j sin(j theta) without them, and
:func:`residual_sums` the data's residual y - Phi w projected back onto the sines (the
posterior mean's refinement, ``core.gp.hilbert.solve.refine_mean``), each in one pass. The tests
compare them all with direct numpy evaluation.
"""

from __future__ import annotations

import math

import numpy as np

from gpdmp_cli.core.gp.hilbert.basis import Basis
from gpdmp_cli.native.jit import njit

_RESEED = 32  # recurrence steps between exact cos/sin evaluations
_BLOCK = 16  # samples per block of the compensated sums (a multiple of _LANES)
_LANES = 8  # samples whose recurrences trig_sums advances together


@njit(cache=True, nogil=True)
def _kahan_flush(
    total: np.ndarray, comp: np.ndarray, block: np.ndarray
) -> None:  # pragma: no cover - compiled
    """total += block elementwise with the Kahan compensations comp, all (k, p); block := 0."""
    for n in range(total.shape[0]):
        for a in range(total.shape[1]):
            yv = block[n, a] - comp[n, a]
            tv = total[n, a] + yv
            comp[n, a] = (tv - total[n, a]) - yv
            total[n, a] = tv
            block[n, a] = 0.0


@njit(cache=True, nogil=True)
def trig_sums(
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
            _kahan_flush(C, Cc, Cb)
            _kahan_flush(S, Sc, Sb)
    return C, S


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True)
def _sine_series_compiled(theta: np.ndarray, w: np.ndarray) -> np.ndarray:
    """sum_j w[j - 1] sin(j theta_q), j = 1..n, for angles theta (q,): (q,). _LANES queries
    advance their recurrences together (as in trig_sums)."""
    q = theta.shape[0]
    n = w.shape[0]
    out = np.empty(q)
    K = _LANES
    c1 = np.empty(K)
    s1 = np.empty(K)
    c = np.empty(K)
    s = np.empty(K)
    t = np.empty(K)
    acc = np.empty(K)
    for i0 in range(0, q, K):
        g = min(K, q - i0)
        for k in range(K):
            t[k] = theta[i0 + k] if k < g else 0.0
            c1[k] = math.cos(t[k])
            s1[k] = math.sin(t[k])
            c[k] = c1[k]
            s[k] = s1[k]
            acc[k] = 0.0
        for j in range(1, n + 1):
            if j % _RESEED == 0:
                for k in range(K):
                    c[k] = math.cos(j * t[k])
                    s[k] = math.sin(j * t[k])
            wj = w[j - 1]
            for k in range(K):
                acc[k] += wj * s[k]
                cn = c[k] * c1[k] - s[k] * s1[k]
                s[k] = s[k] * c1[k] + c[k] * s1[k]
                c[k] = cn
        for k in range(g):
            out[i0 + k] = acc[k]
    return out


@njit(cache=True, nogil=True)
def residual_sums(
    theta: np.ndarray, w: np.ndarray, ysum: np.ndarray, count: np.ndarray, lam: np.ndarray
) -> np.ndarray:  # pragma: no cover - compiled
    """(n,): sum_i r_i sin(j theta_i), j = 1..n, with r_i = (ysum_i - count_i f_i) / lam_i and
    f_i = sum_j w[j - 1] sin(j theta_i): the data's residual projected back onto the sines,
    in one pass (each _LANES-sample block's sines made once, kept for both sums). theta,
    ysum, count, lam (m,); w (n,). The block sums are added with Kahan compensation (as in
    trig_sums)."""
    m = theta.shape[0]
    n = w.shape[0]
    K = _LANES
    sk = np.empty((K, n))
    r = np.empty(K)
    total = np.zeros((n, 1))
    comp = np.zeros((n, 1))
    block = np.zeros((n, 1))
    for i0 in range(0, m, K):
        g = min(K, m - i0)
        for k in range(K):
            if k >= g:
                r[k] = 0.0
                for j in range(n):
                    sk[k, j] = 0.0
                continue
            t = theta[i0 + k]
            c1 = math.cos(t)
            s1 = math.sin(t)
            c = c1
            sv = s1
            f = 0.0
            for j in range(1, n + 1):
                if j % _RESEED == 0:
                    c = math.cos(j * t)
                    sv = math.sin(j * t)
                sk[k, j - 1] = sv
                f += w[j - 1] * sv
                c, sv = c * c1 - sv * s1, sv * c1 + c * s1
            r[k] = (ysum[i0 + k] - count[i0 + k] * f) / lam[i0 + k]
        for j in range(n):
            acc = 0.0
            for k in range(K):
                acc += r[k] * sk[k, j]
            block[j, 0] += acc
        if (i0 + K) % _BLOCK == 0 or i0 + K >= m:
            _kahan_flush(total, comp, block)
    return total[:, 0]


def sine_series(theta: np.ndarray, w: np.ndarray) -> np.ndarray:
    """sum_j w_j sin(j theta_q), j = 1..n, at angles theta (q,) for coefficients w (n,): (q,),
    in O(q n) without the (q, n) features (the recurrence of :func:`features`)."""
    return _sine_series_compiled(
        np.ascontiguousarray(theta, dtype=float), np.ascontiguousarray(w, dtype=float)
    )


def features(theta: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """sin(j theta_q), cos(j theta_q) for j = 1..n and angles theta (q,): two (q, n) arrays
    (angle-addition recurrence, re-seeded every 32 steps: error ~1e-15)."""
    return _features_compiled(np.ascontiguousarray(theta, dtype=float), int(n))


def gram(C: np.ndarray, M: int, L: float) -> np.ndarray:
    """A (M, M) from the cosine sums C (2M + 1,): A_jk = (C_|j-k| - C_(j+k)) / (2 L)."""
    j = np.arange(1, M + 1)
    return (C[np.abs(j[:, None] - j[None, :])] - C[j[:, None] + j[None, :]]) / (2.0 * L)


def sin_sums(basis: Basis, theta: np.ndarray, ws: np.ndarray) -> np.ndarray:
    """(M, r): Phi^T ws^T for angles theta (m,) and weight rows ws (r, m)."""
    _, S = trig_sums(theta, np.zeros((0, theta.shape[0])), ws, 0, basis.n)
    return S / math.sqrt(basis.half_width)
