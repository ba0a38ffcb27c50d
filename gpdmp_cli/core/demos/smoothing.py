"""Noise-aware differentiation: positions, velocities and accelerations of a noisy recording by
a Kalman (Rauch-Tung-Striebel) smoother whose smoothness is fitted to the recording itself.

Model (one position dimension; a Gaussian process in state-space form, Sarkka & Solin 2019,
Ch. 12): the state s = (x, x', x'') follows a white-jerk prior, the integrated Wiener process
of order 2,

    d s = F s dt + L dW,   F = [[0, 1, 0], [0, 0, 1], [0, 0, 0]],   L = (0, 0, 1),
    E[dW^2] = q dt                                       (q: jerk spectral density)

observed as y_k = x(t_k) + e_k, e_k ~ N(0, r). Its posterior mean is the smoothing spline of
penalty (1/q) int (x''')^2 (a quintic spline: x'' is twice continuously differentiable), here
evaluated at the samples together with x' and x'' in O(T). Between samples k and k + 1
(step D = t_{k+1} - t_k, any spacing):

    A = [[1, D, D^2/2], [0, 1, D], [0, 0, 1]],
    Q = q [[D^5/20, D^4/8, D^3/6], [D^4/8, D^3/3, D^2/2], [D^3/6, D^2/2, D]].

Smoothing chosen from the data: with r = s^2 and q = lambda s^2, the likelihood is maximised
over s^2 in closed form (the innovations' mean square) and over the signal-to-noise ratio
lambda by a bounded 1-D search (log-scale), per dimension. The noise estimate is s; no rate,
window or cut-off frequency is set by hand, so one movement recorded at 10 Hz and at 1 kHz gives
the same derivatives up to the noise each rate leaves.

The recording is normalised to unit time span and unit range before filtering (the numbers of
Q otherwise span ~40 decades); results are in the input's units. The prior at the first
sample is diffuse (variance DIFFUSE in normalised units); the first three innovations, which
only fix the state, are left out of the likelihood.

The compiled filter has a numpy twin (``smooth_reference``) that the tests compare it with,
and an exact GP regression with the same kernel as an independent reference.
Shapes: T samples, n dims.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gpdmp_cli.errors import RecordingError
from gpdmp_cli.native.jit import njit

#: Prior variance of the state at the first sample, normalised units (x in [0, 1] over t in
#: [0, 1]: velocities and accelerations are O(1)-O(10)); 1e6 is diffuse for all three.
DIFFUSE = 1e6
#: The search range of log10(lambda) = log10(q / r), normalised units: from a straight line
#: (1e-4) to following every sample (1e24 at 1 MHz-like spacings).
LOG10_LAMBDA = (-4.0, 24.0)
#: Innovations left out of the likelihood (the diffuse prior's transient: three states).
N_BURN = 3
#: The shortest time step, as a fraction of the span, that the smoother resolves (time is
#: normalised to [0, 1]: 1e-10 of the span is ~1e6 ulps; a 10 h log at 1 kHz has 3e-8).
MIN_RELATIVE_STEP = 1e-10


@dataclass(frozen=True)
class Smoothed:
    """x, xd, xdd: (T, n) [unit, unit/s, unit/s^2]; std: (T, n, 3) their posterior std;
    noise_std (n,) [unit]: the fitted noise level s; log10_snr (n,): the fitted log10(lambda)
    (normalised units); time_scale (n,) [s]: the smoother's resolution, the half-power period
    (r / q)^(1/6) in seconds, which grows with the noise and shrinks with the rate;
    residual_rms (n,) [unit]: RMS of x - y."""

    x: np.ndarray
    xd: np.ndarray
    xdd: np.ndarray
    std: np.ndarray
    noise_std: np.ndarray
    log10_snr: np.ndarray
    time_scale: np.ndarray
    residual_rms: np.ndarray


@njit(cache=True, nogil=True)
def _solve3(a, b):  # pragma: no cover - compiled
    """b (3, 3) <- a^-1 b for a (3, 3), by Gaussian elimination with partial pivoting (the LU
    of LAPACK's dgesv, written out; a is overwritten with its U). Written out rather than
    ``np.linalg.solve`` because that call alone took ~9 s of numba compiling on a cold start,
    for a branch that rounding rarely takes. A zero pivot (a singular) raises
    ZeroDivisionError."""
    for c in range(3):
        p = c
        for r in range(c + 1, 3):
            if abs(a[r, c]) > abs(a[p, c]):
                p = r
        if p != c:
            for j in range(3):
                a[c, j], a[p, j] = a[p, j], a[c, j]
                b[c, j], b[p, j] = b[p, j], b[c, j]
        for r in range(c + 1, 3):
            f = a[r, c] / a[c, c]
            for j in range(c + 1, 3):
                a[r, j] -= f * a[c, j]
            for j in range(3):
                b[r, j] -= f * b[c, j]
    for r in range(2, -1, -1):  # back substitution: U x = b
        for j in range(3):
            s = b[r, j]
            for k in range(r + 1, 3):
                s -= a[r, k] * b[k, j]
            b[r, j] = s / a[r, r]


@njit(cache=True, nogil=True)
def _rts(t, mf, mp, Pf, Pp, out, out_var):  # pragma: no cover - compiled
    """The Rauch-Tung-Striebel backward pass over the filter's means mf, predictions mp (T, 3)
    and covariances Pf, Pp (T, 6: entries 00 01 02 11 12 22): smoothed means to out (T, 3),
    variances to out_var (T, 3). Per step, G = Pf_k A^T Pp_{k+1}^-1 from the Cholesky factor
    of Pp_{k+1} (3 x 3, written out: no allocation per sample; a pivoted LU, ``_solve3``, when
    rounding breaks the Cholesky down),
    m_k = mf_k + G (m_{k+1} - mp_{k+1}) and P_k = Pf_k + G (P_{k+1} - Pp_{k+1}) G^T."""
    T = t.shape[0]
    s0, s1, s2 = mf[T - 1, 0], mf[T - 1, 1], mf[T - 1, 2]
    c00, c01, c02 = Pf[T - 1, 0], Pf[T - 1, 1], Pf[T - 1, 2]
    c11, c12, c22 = Pf[T - 1, 3], Pf[T - 1, 4], Pf[T - 1, 5]
    out[T - 1, 0], out[T - 1, 1], out[T - 1, 2] = s0, s1, s2
    out_var[T - 1, 0], out_var[T - 1, 1], out_var[T - 1, 2] = c00, c11, c22
    g = np.empty((3, 3))  # g[i, j] = G^T[i, j] = G[j, i]
    hm = np.empty((3, 3))  # E G^T
    lu = np.empty((3, 3))  # the fallback's LU factors
    for k in range(T - 2, -1, -1):
        D = t[k + 1] - t[k]
        h = 0.5 * D * D
        f00, f01, f02 = Pf[k, 0], Pf[k, 1], Pf[k, 2]
        f11, f12, f22 = Pf[k, 3], Pf[k, 4], Pf[k, 5]
        n00, n01, n02 = Pp[k + 1, 0], Pp[k + 1, 1], Pp[k + 1, 2]
        n11, n12, n22 = Pp[k + 1, 3], Pp[k + 1, 4], Pp[k + 1, 5]
        # B = A Pf_k (rows of A = [[1, D, h], [0, 1, D], [0, 0, 1]]); G^T = Pn^-1 B
        b00 = f00 + D * f01 + h * f02
        b01 = f01 + D * f11 + h * f12
        b02 = f02 + D * f12 + h * f22
        b10 = f01 + D * f02
        b11 = f11 + D * f12
        b12 = f12 + D * f22
        b20, b21, b22 = f02, f12, f22
        # Pn = L L^T
        l00 = math.sqrt(n00) if n00 > 0.0 else 0.0
        l10 = n01 / l00 if l00 > 0.0 else 0.0
        l20 = n02 / l00 if l00 > 0.0 else 0.0
        p11 = n11 - l10 * l10
        l11 = math.sqrt(p11) if p11 > 0.0 else 0.0
        l21 = (n12 - l20 * l10) / l11 if l11 > 0.0 else 0.0
        p22 = n22 - l20 * l20 - l21 * l21
        l22 = math.sqrt(p22) if p22 > 0.0 else 0.0
        if l00 > 0.0 and l11 > 0.0 and l22 > 0.0:
            # column j of G^T: solve L L^T g = B[:, j]
            for j in range(3):
                if j == 0:
                    r0, r1, r2 = b00, b10, b20
                elif j == 1:
                    r0, r1, r2 = b01, b11, b21
                else:
                    r0, r1, r2 = b02, b12, b22
                z0 = r0 / l00
                z1 = (r1 - l10 * z0) / l11
                z2 = (r2 - l20 * z0 - l21 * z1) / l22
                x2 = z2 / l22
                x1 = (z1 - l21 * x2) / l11
                x0 = (z0 - l10 * x1 - l20 * x2) / l00
                g[0, j], g[1, j], g[2, j] = x0, x1, x2
        else:  # rounding left Pn numerically singular: LU with pivoting (rare)
            lu[0, 0], lu[0, 1], lu[0, 2] = n00, n01, n02
            lu[1, 0], lu[1, 1], lu[1, 2] = n01, n11, n12
            lu[2, 0], lu[2, 1], lu[2, 2] = n02, n12, n22
            g[0, 0], g[0, 1], g[0, 2] = b00, b01, b02
            g[1, 0], g[1, 1], g[1, 2] = b10, b11, b12
            g[2, 0], g[2, 1], g[2, 2] = b20, b21, b22
            _solve3(lu, g)
        d0 = s0 - mp[k + 1, 0]
        d1 = s1 - mp[k + 1, 1]
        d2 = s2 - mp[k + 1, 2]
        # m_k = mf_k + G d, G[i, j] = g[j, i]
        s0 = mf[k, 0] + g[0, 0] * d0 + g[1, 0] * d1 + g[2, 0] * d2
        s1 = mf[k, 1] + g[0, 1] * d0 + g[1, 1] * d1 + g[2, 1] * d2
        s2 = mf[k, 2] + g[0, 2] * d0 + g[1, 2] * d1 + g[2, 2] * d2
        # E = P_{k+1} - Pn (symmetric); P_k = Pf_k + G E G^T
        e00, e01, e02 = c00 - n00, c01 - n01, c02 - n02
        e11, e12, e22 = c11 - n11, c12 - n12, c22 - n22
        # H = E G^T: H[a, j] = sum_b E[a, b] g[b, j]
        for j in range(3):
            hm[0, j] = e00 * g[0, j] + e01 * g[1, j] + e02 * g[2, j]
            hm[1, j] = e01 * g[0, j] + e11 * g[1, j] + e12 * g[2, j]
            hm[2, j] = e02 * g[0, j] + e12 * g[1, j] + e22 * g[2, j]
        # P_k[i, j] = Pf_k[i, j] + sum_a G[i, a] H[a, j] = ... + sum_a g[a, i] H[a, j]
        c00 = f00 + g[0, 0] * hm[0, 0] + g[1, 0] * hm[1, 0] + g[2, 0] * hm[2, 0]
        c01 = f01 + g[0, 0] * hm[0, 1] + g[1, 0] * hm[1, 1] + g[2, 0] * hm[2, 1]
        c02 = f02 + g[0, 0] * hm[0, 2] + g[1, 0] * hm[1, 2] + g[2, 0] * hm[2, 2]
        c11 = f11 + g[0, 1] * hm[0, 1] + g[1, 1] * hm[1, 1] + g[2, 1] * hm[2, 1]
        c12 = f12 + g[0, 1] * hm[0, 2] + g[1, 1] * hm[1, 2] + g[2, 1] * hm[2, 2]
        c22 = f22 + g[0, 2] * hm[0, 2] + g[1, 2] * hm[1, 2] + g[2, 2] * hm[2, 2]
        out[k, 0], out[k, 1], out[k, 2] = s0, s1, s2
        out_var[k, 0], out_var[k, 1], out_var[k, 2] = c00, c11, c22


@njit(cache=True)
def _kalman(t, y, lam, want_smooth, out, out_var):  # pragma: no cover - compiled
    """White-jerk Kalman filter (r = 1, q = lam) over normalised t, y (T,); returns
    (sum of v^2 / S, sum of ln S) over the innovations after N_BURN; with want_smooth, the RTS
    smoothed state means go to out (T, 3) and their variances (in units of r) to out_var
    (T, 3). The covariance is kept as its six entries (symmetric), the prediction written out
    for the upper-triangular A: no allocation per sample."""
    T = t.shape[0]
    m0, m1, m2 = y[0], 0.0, 0.0
    p00 = p11 = p22 = DIFFUSE
    p01 = p02 = p12 = 0.0
    if want_smooth:
        mf = np.empty((T, 3))
        mp = np.empty((T, 3))
        Pf = np.empty((T, 6))
        Pp = np.empty((T, 6))
    ssq = 0.0
    slog = 0.0
    for k in range(T):
        if k > 0:
            D = t[k] - t[k - 1]
            h = 0.5 * D * D
            # m <- A m
            m0 = m0 + D * m1 + h * m2
            m1 = m1 + D * m2
            # P <- A P A^T + Q
            r00 = p00 + D * p01 + h * p02
            r01 = p01 + D * p11 + h * p12
            r02 = p02 + D * p12 + h * p22
            r11 = p11 + D * p12
            r12 = p12 + D * p22
            D2 = D * D
            D3 = D2 * D
            n00 = r00 + D * r01 + h * r02 + lam * D3 * D2 / 20.0
            n01 = r01 + D * r02 + lam * D2 * D2 / 8.0
            n02 = r02 + lam * D3 / 6.0
            n11 = r11 + D * r12 + lam * D3 / 3.0
            n12 = r12 + lam * D2 / 2.0
            n22 = p22 + lam * D
            p00, p01, p02, p11, p12, p22 = n00, n01, n02, n11, n12, n22
        if want_smooth:
            mp[k, 0], mp[k, 1], mp[k, 2] = m0, m1, m2
            Pp[k, 0], Pp[k, 1], Pp[k, 2] = p00, p01, p02
            Pp[k, 3], Pp[k, 4], Pp[k, 5] = p11, p12, p22
        S = p00 + 1.0
        v = y[k] - m0
        if k >= N_BURN:
            ssq += v * v / S
            slog += math.log(S)
        k0, k1, k2 = p00 / S, p01 / S, p02 / S
        m0, m1, m2 = m0 + k0 * v, m1 + k1 * v, m2 + k2 * v
        # P <- P - K P[0, :]
        q00, q01, q02 = p00, p01, p02
        p00 = p00 - k0 * q00
        p01 = p01 - k0 * q01
        p02 = p02 - k0 * q02
        p11 = p11 - k1 * q01
        p12 = p12 - k1 * q02
        p22 = p22 - k2 * q02
        if want_smooth:
            mf[k, 0], mf[k, 1], mf[k, 2] = m0, m1, m2
            Pf[k, 0], Pf[k, 1], Pf[k, 2] = p00, p01, p02
            Pf[k, 3], Pf[k, 4], Pf[k, 5] = p11, p12, p22
    if want_smooth:
        _rts(t, mf, mp, Pf, Pp, out, out_var)
    return ssq, slog


def _objective(t: np.ndarray, y: np.ndarray, log10_lam: float) -> float:
    """The negative concentrated log-likelihood (up to a constant) at lambda = 10**log10_lam."""
    ssq, slog = _kalman(t, y, 10.0**log10_lam, False, np.empty((1, 3)), np.empty((1, 3)))
    n = t.shape[0] - N_BURN
    return 0.5 * (n * math.log(max(ssq / n, 1e-300)) + slog)


def _normalised(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
    """t, y (T,) -> (t on [0, 1], y - y[0] over its range, the time span [s], the range)."""
    span = float(t[-1] - t[0])
    scale = float(np.ptp(y)) or 1.0
    return (t - t[0]) / span, (y - float(y[0])) / scale, span, scale


def _fit_log10_lambda(tn: np.ndarray, yn: np.ndarray) -> float:
    """The maximum-likelihood log10(lambda) of normalised tn, yn (T,)."""
    from scipy.optimize import minimize_scalar

    # coarse grid first (the likelihood is not unimodal everywhere), then Brent around the best
    grid = np.linspace(*LOG10_LAMBDA, 15)  # every 2 decades
    vals = [_objective(tn, yn, g) for g in grid]
    b = int(np.argmin(vals))
    lo, hi = grid[max(b - 1, 0)], grid[min(b + 1, grid.size - 1)]
    best = minimize_scalar(
        lambda g: _objective(tn, yn, g), bounds=(lo, hi), method="bounded",
        options={"xatol": 1e-3},
    )  # fmt: skip
    return float(best.x) if best.fun <= vals[b] else float(grid[b])


def noise_levels(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(n,) the fitted noise std s [unit] of each dimension of x (T, n) at times t (T,) [s]:
    the likelihood search of :func:`smooth_derivatives` without its smoothing pass."""
    out = np.empty(x.shape[1])
    scratch = np.empty((1, 3))
    for d in range(x.shape[1]):
        tn, yn, _, scale = _normalised(t, x[:, d])
        ssq, _ = _kalman(tn, yn, 10.0 ** _fit_log10_lambda(tn, yn), False, scratch, scratch)
        out[d] = scale * math.sqrt(ssq / (t.shape[0] - N_BURN))
    return out


def smooth_dimension(
    t: np.ndarray, y: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float, float, float]:
    """Smoothed (T, 3) state (x, x', x'') of one dimension y (T,) at times t (T,) [s], its
    posterior std (T, 3), the noise std s [unit], log10(lambda) and the resolution time
    scale [s]."""
    tn, yn, span, scale = _normalised(t, y)
    y0 = float(y[0])
    log10_lam = _fit_log10_lambda(tn, yn)
    out = np.empty((t.shape[0], 3))
    var = np.empty((t.shape[0], 3))
    ssq, _ = _kalman(tn, yn, 10.0**log10_lam, True, out, var)
    s2 = ssq / (t.shape[0] - N_BURN)
    units = np.array([scale, scale / span, scale / span**2])
    state = out * units
    state[:, 0] += y0
    std = np.sqrt(np.maximum(var, 0.0) * s2) * units
    # the half-power period of the spline filter: q/r = lambda in normalised time
    time_scale = span * 10.0 ** (-log10_lam / 6.0)
    return state, std, scale * math.sqrt(s2), log10_lam, time_scale


def smooth_derivatives(t: np.ndarray, x: np.ndarray, source: str = "") -> Smoothed:
    """Smooth and differentiate x (T, n) sampled at strictly increasing t (T,) [s], each
    dimension with its own fitted noise level and smoothness (module docstring)."""
    T, n = x.shape
    if T < 8:
        raise RecordingError(
            f"{source}: {T} samples are too few to estimate the noise and smooth; record "
            'longer, or use [record] derivative = "central"'
        )
    span, step = float(t[-1] - t[0]), float(np.min(np.diff(t)))
    if not step > MIN_RELATIVE_STEP * span:
        raise RecordingError(
            f"{source}: the times span {span:.4g} s but the shortest step is {step:.3g} s "
            "(a gap or a wrong time stamp in the time column?); fix the times"
        )
    cols = [smooth_dimension(t, x[:, d]) for d in range(n)]
    xs = np.stack([c[0][:, 0] for c in cols], axis=1)
    return Smoothed(
        x=xs,
        xd=np.stack([c[0][:, 1] for c in cols], axis=1),
        xdd=np.stack([c[0][:, 2] for c in cols], axis=1),
        std=np.stack([c[1] for c in cols], axis=1),
        noise_std=np.array([c[2] for c in cols]),
        log10_snr=np.array([c[3] for c in cols]),
        time_scale=np.array([c[4] for c in cols]),
        residual_rms=np.sqrt(np.mean((xs - x) ** 2, axis=0)),
    )


def smooth_reference(t: np.ndarray, y: np.ndarray, lam: float) -> tuple[np.ndarray, float, float]:
    """The numpy twin of the compiled filter and smoother on normalised t, y (T,): (state
    (T, 3), sum of v^2 / S, sum of ln S). For tests."""
    T = t.shape[0]
    m = np.array([y[0], 0.0, 0.0])
    P = DIFFUSE * np.eye(3)
    mf, Pf, mp, Pp, As = [], [], [], [], []
    ssq = slog = 0.0
    for k in range(T):
        A = np.eye(3)
        if k > 0:
            D = t[k] - t[k - 1]
            A = np.array([[1.0, D, D * D / 2], [0.0, 1.0, D], [0.0, 0.0, 1.0]])
            Q = lam * np.array(
                [[D**5 / 20, D**4 / 8, D**3 / 6], [D**4 / 8, D**3 / 3, D**2 / 2],
                 [D**3 / 6, D**2 / 2, D]]
            )  # fmt: skip
            m, P = A @ m, A @ P @ A.T + Q
        As.append(A)
        mp.append(m)
        Pp.append(P)
        S = P[0, 0] + 1.0
        v = y[k] - m[0]
        if k >= N_BURN:
            ssq += v * v / S
            slog += math.log(S)
        K = P[:, 0] / S
        m, P = m + K * v, P - np.outer(K, P[0])
        mf.append(m)
        Pf.append(P)
    out = np.empty((T, 3))
    out[-1] = ms = mf[-1]
    for k in range(T - 2, -1, -1):
        G = Pf[k] @ As[k + 1].T @ np.linalg.inv(Pp[k + 1])
        ms = mf[k] + G @ (ms - mp[k + 1])
        out[k] = ms
    return out, ssq, slog
