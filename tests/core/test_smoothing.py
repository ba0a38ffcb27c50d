"""Tests of gpdmp_cli.core.demos.smoothing: the compiled smoother against its numpy twin and against
an exact GP regression with the same (white-jerk, diffuse-start) prior; the fitted noise level;
derivatives of a known movement at three rates; irregular stamps."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from gpdmp_cli.core.demos.smoothing import (
    DIFFUSE,
    _kalman,
    _rts,
    _solve3,
    noise_levels,
    smooth_derivatives,
    smooth_reference,
)
from gpdmp_cli.core.dmp.dmp import DmpParams, forcing_targets, log_phase
from gpdmp_cli.errors import RecordingError

DURATION = 60.0  # [s]


def _path(t: np.ndarray) -> np.ndarray:
    """A 3-D minimum-jerk movement from rest to rest, 0.3 m along x (as a taught reach)."""
    u = np.clip(t / DURATION, 0.0, 1.0)
    s = 10 * u**3 - 15 * u**4 + 6 * u**5
    return np.stack([0.3 * s, 0.1 * np.sin(np.pi * s) ** 2, 0.15 * np.sin(np.pi * s)], axis=1)


def _derivs(t: np.ndarray, h: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and acceleration of _path by central differences of the analytic path (error
    ~h^2 |x''''| ~ 1e-12 m/s^2, far below what is compared)."""
    v = (_path(t + h) - _path(t - h)) / (2 * h)
    a = (_path(t + h) - 2 * _path(t) + _path(t - h)) / h**2
    return v, a


def test_compiled_filter_and_smoother_match_the_numpy_twin() -> None:
    rng = np.random.default_rng(3)
    t = np.sort(rng.uniform(0.0, 1.0, 60))
    y = np.sin(6 * t) + 0.01 * rng.standard_normal(60)
    for lam in (1e2, 1e6, 1e10):
        out, var = np.empty((60, 3)), np.empty((60, 3))
        ssq, slog = _kalman(t, y, lam, True, out, var)
        ref, ssq_ref, slog_ref = smooth_reference(t, y, lam)
        # the same recursions in a different arithmetic order: ~1e-12 relative
        assert_allclose(out, ref, rtol=1e-8, atol=1e-9 * np.abs(ref).max())
        assert ssq == pytest.approx(ssq_ref, rel=1e-9)
        assert slog == pytest.approx(slog_ref, rel=1e-9)


def _sym6(P: np.ndarray) -> np.ndarray:
    return np.array([P[0, 0], P[0, 1], P[0, 2], P[1, 1], P[1, 2], P[2, 2]])


@pytest.mark.parametrize("singular_lead", [False, True])
def test_one_rts_step_is_the_textbook_formula(singular_lead: bool) -> None:
    """One backward step of the written-out RTS pass against G = Pf A^T Pp^-1 in numpy; with
    a predicted covariance whose Cholesky breaks down (leading 2 x 2 block singular, which
    rounding could cause), the pivoted-LU fallback gives the same formula."""
    rng = np.random.default_rng(9)
    D = 0.3
    A = np.array([[1.0, D, D * D / 2], [0.0, 1.0, D], [0.0, 0.0, 1.0]])
    R = rng.standard_normal((3, 3))
    Pf0 = R @ R.T + np.eye(3)
    Pf1 = Pf0 + 0.5 * np.eye(3)
    Pp1 = (
        np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 1.0], [0.0, 1.0, 1.0]])
        if singular_lead
        else (A @ Pf0 @ A.T + 0.1 * np.eye(3))
    )
    mf = rng.standard_normal((2, 3))
    mp = rng.standard_normal((2, 3))
    out, var = np.empty((2, 3)), np.empty((2, 3))
    _rts(np.array([0.0, D]), mf, mp, np.stack([_sym6(Pf0), _sym6(Pf1)]),
         np.stack([_sym6(Pf0), _sym6(Pp1)]), out, var)  # fmt: skip
    G = Pf0 @ A.T @ np.linalg.inv(Pp1)
    assert_allclose(out[0], mf[0] + G @ (mf[1] - mp[1]), rtol=1e-12, atol=1e-12)
    assert_allclose(var[0], np.diag(Pf0 + G @ (Pf1 - Pp1) @ G.T), rtol=1e-12, atol=1e-12)


def test_the_written_out_3x3_solve_is_numpys() -> None:
    """The RTS fallback's pivoted LU against LAPACK (np.linalg.solve) on random matrices, one
    that needs a row swap (zero leading entry) and the singular-lead case above; a singular
    matrix raises instead of returning inf."""
    rng = np.random.default_rng(4)
    cases = [rng.standard_normal((3, 3)) for _ in range(20)]
    cases += [np.array([[0.0, 1.0, 2.0], [1.0, 0.0, 3.0], [4.0, 5.0, 0.0]])]
    cases += [np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 1.0], [0.0, 1.0, 1.0]])]
    for a in cases:
        b = rng.standard_normal((3, 3))
        x = b.copy()
        _solve3(a.copy(), x)
        # both are pivoted LU; they differ only in rounding order: ~cond(a) * eps
        assert_allclose(x, np.linalg.solve(a, b), rtol=1e-10, atol=1e-10 * np.abs(x).max())
    with pytest.raises(ZeroDivisionError):
        _solve3(np.ones((3, 3)), np.eye(3))


def test_noise_levels_are_those_of_the_smoother() -> None:
    """The noise estimate alone (the savgol route's over-smoothing check) is the full
    smoother's."""
    rng = np.random.default_rng(8)
    t = np.arange(0.0, DURATION + 1e-9, 0.01)
    x = _path(t) + 3e-5 * rng.standard_normal((t.size, 3))
    assert_allclose(noise_levels(t, x), smooth_derivatives(t, x).noise_std, rtol=1e-12)


def _gp_reference(t: np.ndarray, y: np.ndarray, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """Posterior mean of x and x'' of the same prior as an exact GP (independent of the
    recursions): x = x0 + v0 t + a0 t^2/2 + lam^(1/2) (triple integral of white noise), the
    initial state ~ N(0, DIFFUSE I) at t = 0 (the first sample; y[0] removed as the filter's
    initial mean), noise variance 1. Kernels by 3-point Gauss-Legendre quadrature, exact for
    their degree-4 integrands:
        k(t, t')    = D (1 + t t' + t^2 t'^2 / 4) + lam int_0^min (t-u)^2 (t'-u)^2 / 4 du
        k_a(t, t')  = d^2 k / dt^2 = D t'^2 / 2 + lam int_0^min (t'-u)^2 / 2 du
    """
    t = t - t[0]
    y0 = y - y[0]
    g, w = np.polynomial.legendre.leggauss(3)

    def integral(f, t1, t2):
        m = np.minimum(t1[:, None], t2[None, :])
        u = 0.5 * m[..., None] * (g + 1.0)
        return 0.5 * m * np.sum(w * f(u, t1[:, None, None], t2[None, :, None]), axis=-1)

    tt = t
    K = DIFFUSE * (1 + np.outer(tt, tt) + np.outer(tt**2, tt**2) / 4) + lam * integral(
        lambda u, a, b: (a - u) ** 2 * (b - u) ** 2 / 4, tt, tt
    )
    Ka = DIFFUSE * np.tile(tt**2 / 2, (tt.size, 1)) + lam * integral(
        lambda u, a, b: (b - u) ** 2 / 2 + 0 * a, tt, tt
    )
    alpha = np.linalg.solve(K + np.eye(tt.size), y0)
    return y[0] + K @ alpha, Ka @ alpha


def test_the_smoother_is_the_exact_gp_of_its_prior() -> None:
    rng = np.random.default_rng(5)
    t = np.linspace(0.0, 1.0, 40)
    y = 0.3 * t**2 + 0.05 * np.sin(9 * t) + 0.002 * rng.standard_normal(40)
    lam = 1e7
    out, var = np.empty((40, 3)), np.empty((40, 3))
    _kalman(t, y, lam, True, out, var)
    x_gp, a_gp = _gp_reference(t, y, lam)
    # the Kalman smoother is the exact posterior of this prior; the GP solve of a K with
    # entries up to 1e6 costs ~1e-10 relative of rounding, times the condition of the step
    assert_allclose(out[:, 0], x_gp, rtol=0, atol=1e-7)
    assert_allclose(out[:, 2], a_gp, rtol=0, atol=1e-4 * np.abs(a_gp).max())


@pytest.mark.parametrize("rate", [10.0, 100.0, 1000.0])
def test_noise_and_derivatives_of_a_taught_reach(rate: float) -> None:
    """Encoder-level noise (2e-5 m) on a 60 s reach: the fitted noise std is the true one
    within 4 standard errors of a std estimate from T samples (1 / sqrt(2 T): 11 % at 10 Hz,
    1.2 % at 1 kHz), the acceleration within 3 % of its peak (RMS), whatever the rate."""
    rng = np.random.default_rng(int(rate))
    t = np.arange(0.0, DURATION + 1e-9, 1.0 / rate)
    x = _path(t) + 2e-5 * rng.standard_normal((t.size, 3))
    sm = smooth_derivatives(t, x)
    v, a = _derivs(t)
    assert_allclose(sm.noise_std, 2e-5, rtol=4 / np.sqrt(2 * t.size))
    err_a = np.sqrt(np.mean((sm.xdd - a) ** 2, axis=0)) / np.abs(a).max(axis=0)
    assert np.all(err_a < 0.03), err_a  # measured 0.6-1.7 %
    err_v = np.sqrt(np.mean((sm.xd - v) ** 2, axis=0)) / np.abs(v).max(axis=0)
    assert np.all(err_v < 0.003), err_v
    # the posterior std says how good the acceleration is, to a factor of ~2
    ratio = np.sqrt(np.mean(sm.std[:, :, 2] ** 2, axis=0)) / np.sqrt(np.mean((sm.xdd - a) ** 2,
                                                                             axis=0))  # fmt: skip
    assert np.all((ratio > 0.3) & (ratio < 3.0)), ratio


def test_forcing_targets_agree_across_rates() -> None:
    """The issue's bound: the same movement at 10 Hz, 100 Hz and 1 kHz gives forcing targets
    whose RMS difference on a common phase grid is <= 5 % of their peak."""
    p = DmpParams()
    grid = log_phase(np.linspace(1.0, DURATION - 1.0, 500), p)
    targets = {}
    rng = np.random.default_rng(0)
    for rate in (10.0, 100.0, 1000.0):
        t = np.arange(0.0, DURATION + 1e-9, 1.0 / rate)
        sm = smooth_derivatives(t, _path(t) + 2e-5 * rng.standard_normal((t.size, 3)))
        f = forcing_targets(sm.x, sm.xd, sm.xdd, sm.x[-1], p)
        u = log_phase(t, p)[::-1]  # increasing for np.interp
        targets[rate] = np.stack([np.interp(grid, u, f[::-1, d]) for d in range(3)], axis=1)
    peak = np.abs(targets[1000.0]).max(axis=0)
    for a, b in ((10.0, 100.0), (100.0, 1000.0), (10.0, 1000.0)):
        diff = np.sqrt(np.mean((targets[a] - targets[b]) ** 2, axis=0)) / peak
        assert np.all(diff <= 0.05), (a, b, diff)  # measured <= 2 %


def test_irregular_stamps_and_errors() -> None:
    rng = np.random.default_rng(2)
    t = np.cumsum(rng.uniform(0.005, 0.015, 2000))  # 100 Hz with +-50 % jitter
    x = _path(t) + 2e-5 * rng.standard_normal((t.size, 3))
    sm = smooth_derivatives(t, x)
    _, a = _derivs(t)
    assert np.all(np.sqrt(np.mean((sm.xdd - a) ** 2, axis=0)) < 0.05 * np.abs(a).max(axis=0))
    with pytest.raises(RecordingError, match="too few to estimate the noise"):
        smooth_derivatives(t[:5], x[:5], "short.csv")


def test_a_time_gap_beyond_the_smoothers_resolution_is_one_line() -> None:
    """A time stamp 4e5 years before the rest (a fuzzed joint CSV found it): normalised to
    [0, 1] the other steps round to nothing (the filter divided by zero); refused instead."""
    t = np.concatenate([[-1.26e13], 0.002 * np.arange(19)])
    x = np.sin(t)[:, None]
    with pytest.raises(RecordingError, match=r"rec\.csv: the times span 1\.26e\+13 s but the "
                       r"shortest step is 0\.002 s"):  # fmt: skip
        smooth_derivatives(t, x, "rec.csv")
    smooth_derivatives(t[1:], x[1:], "rec.csv")  # without it: fine
