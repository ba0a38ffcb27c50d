"""Factorising Z = I + diag(s) A diag(s) and evaluating the reduced-rank LML on one basis.

Notation of ``core.gp.hilbert``. Two ways to the same :class:`Solved`: :func:`solve` from the
projections A, b (O(M^3); the likelihood of a fit, where A is cached), and :func:`solve_qr`
from the features by a streamed QR factorisation, without forming A (O(m M^2)), for a
posterior whose Z is so ill-conditioned that the normal equations would cost accuracy in the
std (:func:`solve_posterior` chooses by a bound on that cost); either factor's mean is then
refined against the data where its rounding would show (:func:`refine_mean`). Both give

    LML = -1/2 (y^T Lambda^-1 y - bt^T a + sum(log lam) + log|Z| + m log 2 pi)

(Woodbury and the matrix determinant lemma on Phi diag(s^2) Phi^T + Lambda), or None where it
is not finite.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import cho_solve, cholesky, lapack

from gpdmp_cli.core.gp.hilbert.basis import Basis
from gpdmp_cli.core.gp.hilbert.projection import Groups, groups_for, project
from gpdmp_cli.core.gp.hilbert.sums import features, residual_sums
from gpdmp_cli.core.gp.kernel import LOG_2PI
from gpdmp_cli.core.gp.limits import NORMAL_EQUATIONS_TOL

_QR_CHUNK = 4_096  # rows per block of the streamed QR (2 048: 3 % slower, 8 192: 20 %)
_TP_BLOCK = 32  # dtpqrt's block size nb (measured at M = 458: 32 1.5 s, 64 2.0 s, 128 2.3 s)
#: The mean is refined (:func:`refine_mean`) where the factor's bound on its rounding,
#: eps cond_1(Z) |a| [signal_std] (25-50x the error), is above this: a tenth of the predictor
#: table's tolerance.
REFINE_ABOVE = 1e-8
#: Most steps of the mean's iterative refinement; 2 reach the rounding floor at
#: sigma_f / sigma_n <= 1e5.
REFINE_STEPS = 4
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


def condition(sol: Solved, s: np.ndarray, A: np.ndarray) -> float:
    """cond_1(Z) of Z = I + diag(s) A diag(s), LAPACK's estimate (dpocon) from the factor of
    ``sol``; inf where it fails."""
    Z = s[:, None] * A
    Z *= s[None, :]
    Z.flat[:: Z.shape[0] + 1] += 1.0
    anorm = float(np.max(np.sum(np.abs(Z), axis=0)))
    rcond, info = lapack.dpocon(sol.L_Z, anorm, uplo="L")
    if info != 0 or not rcond > 0:
        return math.inf
    return 1.0 / float(rcond)


def rounding_bounds(cond: float, a: np.ndarray) -> tuple[float, float]:
    """Bounds on the rounding error of the normal equations, relative to sigma_f, from cond(Z):

    - the predictive std, eps cond(Z) / 2. Rounding perturbs Z by ~eps |Z|; the latent
      variance V = p^T Z^-1 p (p = diag(s) phi(x)) then moves by at most |dZ| V (Z >= I), so
      the std sqrt(V + sigma_n^2) by at most eps cond(Z) sqrt(V) / 2 <= eps cond(Z) sigma_f / 2
      (|Z| ~ cond(Z): Z's smallest eigenvalue is ~1). Against a long-double reference
      (``tests/core/test_hilbert.py``: m = 3 000, sigma_f / sigma_n = 100..1e4) the error
      was 0.06-0.09 of it.
    - the mean phi(x)^T diag(s) a, eps cond(Z) |a| (|diag(s) phi(x)| <= sigma_f); measured at
      0.02-0.04 of it there. The semi-normal equations of the QR route (its factor, a separate bt)
      err like this too, which :func:`refine_mean` removes.
    """
    return 0.5 * _EPS * cond, _EPS * cond * float(np.linalg.norm(a))


def refine_mean(basis: Basis, g: Groups, y: np.ndarray, lam_u: np.ndarray, s: np.ndarray,
                sol: Solved) -> tuple[Solved, float]:  # fmt: skip
    """Iterative refinement of the weights a = Z^-1 bt with the factor of ``sol``:
    a <- a + Z^-1 (bt - Z a), the residual bt - Z a = diag(s) Phi^T Lambda^-1 (y - Phi diag(s)
    a) - a made from the data (compiled sums, O(m M) a step), not from a formed Z. Forming Z
    (the normal equations) or solving with a QR factor and a separate bt (the semi-normal
    equations) leaves a mean error that grows with cond(Z); the refined mean is as exact as
    the least-squares problem itself: against a long-double reference (m = 3 000,
    sigma_f / sigma_n = 1e3..1e4) 8e-11..2e-9 sigma_f, where the factor's own solve erred by
    1.5e-8 (normal equations) and 2.7e-7..2.6e-6 (streamed QR). Stops after REFINE_STEPS or
    once a step no longer lowers the residual.

    g, lam_u: the inputs' groups and each group's noise variance (``groups_for``); y (m,).
    Returns the refined factorisation (its LML with the refined a) and the norm of the last
    correction computed (applied or not: the residual no longer fell), an estimate of what is
    left of the mean's error [signal_std]."""
    theta = basis.angle(g.x)
    ysum = g.sum(y)
    sq = math.sqrt(basis.half_width)

    def residual(w: np.ndarray) -> np.ndarray:  # bt - Z w, from the data, in one pass
        proj = residual_sums(theta, s * w / sq, ysum, g.count, lam_u)
        out: np.ndarray = s * proj / sq - w
        return out

    a = sol.a.copy()
    r = residual(a)
    rn = float(np.linalg.norm(r))
    last = math.inf
    for _ in range(REFINE_STEPS):
        d = cho_solve((sol.L_Z, True), r, check_finite=False)
        last = float(np.linalg.norm(d))
        a_new = a + d
        r_new = residual(a_new)
        rn_new = float(np.linalg.norm(r_new))
        if not rn_new < rn:
            break  # at the rounding floor (or not contracting): keep the last weights
        a, r, rn = a_new, r_new, rn_new
        if last <= 4.0 * _EPS * float(np.linalg.norm(a)):
            break
    lml = sol.lml + 0.5 * float(sol.bt @ (a - sol.a))  # the LML's bt^T a term, refined
    return Solved(sol.L_Z, a, sol.bt, lml, sol.lift), last


def solve_posterior(basis: Basis, X: np.ndarray, y: np.ndarray, lam: np.ndarray,
                    s: np.ndarray) -> tuple[Solved | None, str, float, float | None]:  # fmt: skip
    """A posterior's factorisation, by the cheaper of two ways that is accurate enough, with its
    mean refined where rounding would show (:func:`refine_mean`, above REFINE_ABOVE): the
    normal equations (A from the compiled sums, O(m M) + O(M^3)) when their bound on the
    std's rounding (:func:`rounding_bounds`) is at most NORMAL_EQUATIONS_TOL and rounding
    needed no lift, else :func:`solve_qr` (O(m M^2), ~10x slower at m = 60 000), whose factor
    gives the std to ~eps cond(Z)^(1/2). Arguments of :func:`solve_qr`. Returns (the
    factorisation or None, the solver (one of SOLVERS), the normal equations' std bound
    [signal_std] (inf where they failed), the mean's last refinement correction [signal_std]
    or None where the mean was not refined)."""
    g, lam_u = groups_for(X, lam)
    P = project(basis, g, y, lam, lam_u)
    sol = solve(P.A, P.b, s, P.yWy, P.sum_log_lam, X.shape[0])
    cond = math.inf if sol is None or sol.lift > 0 else condition(sol, s, P.A)
    std_bound, mean_bound = (math.inf, math.inf) if sol is None else rounding_bounds(cond, sol.a)
    solver = SOLVERS[0]
    if sol is None or std_bound > NORMAL_EQUATIONS_TOL:
        sol, solver = solve_qr(basis, X, y, lam, s), SOLVERS[1]
    if sol is None:
        return None, solver, std_bound, None
    if mean_bound <= REFINE_ABOVE:
        return sol, solver, std_bound, None
    refined, step = refine_mean(basis, g, y, lam_u, s, sol)
    return refined, solver, std_bound, step
