"""Factorising Z = I + diag(s) A diag(s) and evaluating the reduced-rank LML on one basis.

Notation of ``core.hilbert``. Two ways to the same :class:`Solved`: :func:`solve` from the
projections A, b (O(M^3); the likelihood of a fit, where A is cached), and :func:`solve_qr`
from the features by a streamed QR factorisation, without forming A (O(m M^2)), for a
posterior whose Z is so ill-conditioned that the normal equations would cost accuracy
(:func:`solve_posterior` chooses by a bound on that cost). Both give

    LML = -1/2 (y^T Lambda^-1 y - bt^T a + sum(log lam) + log|Z| + m log 2 pi)

(Woodbury and the matrix determinant lemma on Phi diag(s^2) Phi^T + Lambda), or None where it
is not finite.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import cho_solve, cholesky, lapack

from gpdmp_cli.core.hilbert.basis import Basis
from gpdmp_cli.core.hilbert.projection import groups_for, project
from gpdmp_cli.core.hilbert.sums import features
from gpdmp_cli.core.kernel import LOG_2PI

_QR_CHUNK = 4_096  # rows per block of the streamed QR (2 048: 3 % slower, 8 192: 20 %)
_TP_BLOCK = 32  # dtpqrt's block size nb (measured at M = 458: 32 1.5 s, 64 2.0 s, 128 2.3 s)
#: The largest bound on the normal equations' rounding error of a posterior mean [signal_std]
#: that :func:`solve_posterior` accepts; above it, the streamed QR. The predictor table's
#: tolerance (``core.fit_notes.TABLE_TOL``); the bound is 6-20x the measured error, so the
#: rounding stays below a sixth of it.
NORMAL_EQUATIONS_TOL = 1e-7
_EPS = float(np.finfo(float).eps)
SOLVERS = ("normal equations", "streamed QR")


@dataclass(frozen=True)
class Solved:
    """Z factorised on one basis: L_Z (M, M) lower, L_Z L_Z^T = Z (+ lift I); a (M,) = Z^-1 bt;
    bt (M,) = s * b; lml [nats]; lift: the diagonal added when rounding made Z indefinite."""

    L_Z: np.ndarray
    a: np.ndarray
    bt: np.ndarray
    lml: float
    lift: float


def solve(
    A: np.ndarray, b: np.ndarray, s: np.ndarray, yWy: float, sum_log_lam: float, m: int
) -> Solved | None:
    """Factor Z = I + diag(s) A diag(s) and evaluate the LML (None if not finite).

    A (M, M), b (M,): the projections; s (M,); yWy = y^T Lambda^-1 y; sum_log_lam = sum(log
    lam); m: number of samples.
    """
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
        + m * LOG_2PI
    )
    if not math.isfinite(lml):
        return None
    return Solved(L_Z, a, bt, lml, lift)


def solve_qr(basis: Basis, X: np.ndarray, y: np.ndarray, lam: np.ndarray,
             s: np.ndarray) -> Solved | None:  # fmt: skip
    """The posterior's factorisation without forming A: Z = R^T R from a QR factorisation of
    [I; Lambda^-1/2 Phi diag(s)], streamed over blocks of samples (O(m M^2), O(M * block)
    memory). Forming A squares the condition number of the features: at sigma_f / sigma_n
    ~ 2e4 with 500 samples per length-scale the mean 3 length-scales beyond the data moved by
    5e-3 sigma_f that way, by 3e-4 sigma_f (the exact GP's own rounding) this way.

    X, y, lam (m,): inputs, targets, noise variances; s (M,). lift is always 0.
    """
    M = basis.n
    R = np.eye(M, order="F")
    bt = np.zeros(M)
    sq = 1.0 / math.sqrt(basis.half_width)
    g, lam_u = groups_for(X, lam)  # equal inputs: one row of weight count / lam (exact)
    row_w = np.sqrt(g.count / lam_u)
    ywt = g.sum(y) / lam_u
    xu = g.x
    for i0 in range(0, xu.shape[0], _QR_CHUNK):
        sl = slice(i0, min(xu.shape[0], i0 + _QR_CHUNK))
        sn, _ = features(basis.angle(xu[sl]), M)
        Bc = np.multiply(sn, s * sq, order="F")  # column-major, as dtpqrt takes it
        bt += Bc.T @ ywt[sl]
        Bc *= row_w[sl, None]
        # QR of [R; Bc] with R upper triangular (LAPACK's triangular-pentagonal QR, which
        # skips R's zeros): 3x faster than dgeqrf of the stacked block at M ~ 500
        nb = min(_TP_BLOCK, M)
        R, _, _, info = lapack.dtpqrt(0, nb, R, Bc, overwrite_a=1,
                                      overwrite_b=1)  # fmt: skip
        if info != 0:
            return None
    R = np.triu(R)
    d = np.diagonal(R)
    if not np.all(np.isfinite(R)) or np.any(d == 0):
        return None
    L_Z = (R * np.sign(d)[:, None]).T  # lower, positive diagonal: L_Z L_Z^T = R^T R = Z
    a = cho_solve((L_Z, True), bt, check_finite=False)
    lml = -0.5 * (
        float(np.sum(y * y / lam)) - float(bt @ a) + float(np.sum(np.log(lam)))
        + 2.0 * float(np.sum(np.log(np.abs(d)))) + X.shape[0] * LOG_2PI
    )  # fmt: skip
    if not math.isfinite(lml):
        return None
    return Solved(np.ascontiguousarray(L_Z), a, bt, lml, 0.0)


def rounding_bound(sol: Solved, s: np.ndarray, A: np.ndarray) -> float:
    """A bound on the rounding error of the posterior mean from the normal equations,
    relative to sigma_f: cond_1(Z) eps |a| (the mean at x is phi(x)^T diag(s) a, and
    |diag(s) phi(x)| <= sigma_f). Z = I + diag(s) A diag(s); cond_1 from LAPACK's estimate
    (dpocon) on the factor. Measured at m = 20 000 and 62 000, M = 186..458, sigma_f / sigma_n
    = 16..3e4: the mean's difference from the streamed QR was 0.05..0.16 of this bound, the
    std's 0.002..0.03 (``tests/core/test_hilbert.py``)."""
    Z = s[:, None] * A
    Z *= s[None, :]
    Z.flat[:: Z.shape[0] + 1] += 1.0
    anorm = float(np.max(np.sum(np.abs(Z), axis=0)))
    rcond, info = lapack.dpocon(sol.L_Z, anorm, uplo="L")
    if info != 0 or not rcond > 0:
        return math.inf
    return _EPS / float(rcond) * float(np.linalg.norm(sol.a))


def solve_posterior(basis: Basis, X: np.ndarray, y: np.ndarray, lam: np.ndarray,
                    s: np.ndarray) -> tuple[Solved | None, str, float]:  # fmt: skip
    """A posterior's factorisation, by the cheaper of two ways that is accurate enough: the
    normal equations (A from the compiled sums, O(m M) + O(M^3)) when their
    :func:`rounding_bound` is at most NORMAL_EQUATIONS_TOL and rounding needed no lift, else
    :func:`solve_qr` (O(m M^2), ~10x slower at m = 60 000). Arguments of :func:`solve_qr`.
    Returns (the factorisation or None, the solver used (one of SOLVERS), the normal
    equations' rounding bound [signal_std], inf where they failed)."""
    g, lam_u = groups_for(X, lam)
    P = project(basis, g, y, lam, lam_u)
    sol = solve(P.A, P.b, s, P.yWy, P.sum_log_lam, X.shape[0])
    bound = math.inf if sol is None or sol.lift > 0 else rounding_bound(sol, s, P.A)
    if sol is not None and bound <= NORMAL_EQUATIONS_TOL:
        return sol, SOLVERS[0], bound
    return solve_qr(basis, X, y, lam, s), SOLVERS[1], bound
