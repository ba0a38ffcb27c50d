"""The reduced-rank GP's log marginal likelihood and its analytic gradient, for the fit.

Notation of ``core.gp.hilbert``. :class:`HilbertEvaluator` evaluates the LML of
``core.gp.hilbert.solve`` and dLML/dtheta, theta = log([l, sigma_f, sigma_n]), many times for
fixed data (the search of ``core.gp.hilbert.fit``); the derivation of the gradient is in the
docstring of ``tests/core/test_hilbert.py``, which checks it against finite differences:

    dLML / dlog s_j = a_j^2 - 1 + (Z^-1)_jj,  with  dlog s_j / dlog l = (1 - (w_j l)^2) / 2
    and  dlog s_j / dlog sigma_f = 1.

The basis is fixed per octave of the length-scale (level k: 2^k <= l < 2^(k+1), REACH of the
octave's top beyond the data), so its projections are made once per octave visited. With
homoscedastic noise they are A0 = Phi^T Phi and b0 = Phi^T y, scaled by 1 / sigma_n^2, and
cost O(M^3) per evaluation; with extra noise and a free sigma_n they are redone per
evaluation, O(m M). :func:`hilbert_lml` is the one-off public form.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import lapack

from gpdmp_cli.core.gp.gp_data import check_data, check_extra, rms
from gpdmp_cli.core.gp.hilbert.basis import REACH, Basis, make_basis, spectral_cutoff
from gpdmp_cli.core.gp.hilbert.projection import GramCache, Projection, groups_for, project
from gpdmp_cli.core.gp.hilbert.solve import Solved, solve
from gpdmp_cli.core.gp.hilbert.sums import sin_sums
from gpdmp_cli.core.gp.hyper import HYPER_NAMES, Hyper
from gpdmp_cli.core.gp.limits import MAX_BASIS
from gpdmp_cli.errors import FitError


class HilbertEvaluator:
    """Approximate LML and gradient for fixed data; projections cached per length-scale octave.

    X, y (m,): validated data; extra (m,) per-sample noise variances or None; cutoff: w_M l of
    every basis; max_basis: the most functions of a basis (:meth:`smallest_lengthscale`);
    grams: a :class:`GramCache` of X shared with other evaluators, or None for a new one.
    """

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
            self.hetero_groups, self.extra_u = groups_for(X, extra)
        self._b: dict[tuple[int, float], np.ndarray] = {}
        self._last: tuple[tuple[int, float, float, bool], Projection] | None = None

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
        failed = -math.inf, np.zeros(int(np.count_nonzero(free)))
        noise_free = bool(free[2])
        with np.errstate(over="ignore", under="ignore", invalid="ignore", divide="ignore"):
            try:
                hyper = Hyper.from_log(theta)
            except FitError:
                return failed
            basis = self.basis_for(hyper.lengthscale)
            s = basis.sqrt_spectrum(hyper)
            P: Projection | None = None
            extra = self.extra
            if extra is None:
                sol = self._solve_homoscedastic(basis, s, hyper.noise_std)
            else:
                P = self._projection(basis, hyper.noise_std, extra, noise_free)
                sol = solve(P.A, P.b, s, P.yWy, P.sum_log_lam, self.m)
            if sol is None:
                return failed
            if not free.any():
                return sol.lml, np.zeros(0)
            grad = self._gradient(basis, hyper, s, sol, P, noise_free)
        if not np.all(np.isfinite(grad)):
            return failed
        return sol.lml, grad[free]

    def _solve_homoscedastic(self, basis: Basis, s: np.ndarray, sn: float) -> Solved | None:
        """Lambda = sigma_n^2 I: A = A0 / sigma_n^2, b = b0 / sigma_n^2; the scale goes into s
        (s A s = (s / sigma_n) A0 (s / sigma_n)), so A0 is never copied."""
        sn2 = sn * sn
        A0 = self.grams.gram(basis)
        key = (basis.n, basis.half_width)
        b0 = self._b.get(key)
        if b0 is None:
            g = self.grams.groups
            b0 = sin_sums(basis, basis.angle(g.x), self.ysum[None, :])[:, 0]
            self._b[key] = b0
        return solve(A0, b0 / sn, s / sn, self.yy / sn2, self.m * math.log(sn2), self.m)

    def _projection(
        self, basis: Basis, sn: float, extra: np.ndarray, noise_free: bool
    ) -> Projection:
        """The projection with weights 1 / lam, lam = sigma_n^2 + extra (m,), and 1 / lam^2 if
        noise_free; the last one is reused while sigma_n is fixed (or unchanged) on one basis."""
        sn2 = sn * sn
        pkey = (basis.n, basis.half_width, sn2, noise_free)
        if self._last is not None and self._last[0] == pkey:
            return self._last[1]
        P = project(basis, self.hetero_groups, self.y, sn2 + extra,
                    sn2 + self.extra_u, second=noise_free)  # fmt: skip
        self._last = (pkey, P)
        return P

    def _gradient(
        self,
        basis: Basis,
        hyper: Hyper,
        s: np.ndarray,
        sol: Solved,
        P: Projection | None,
        noise_free: bool,
    ) -> np.ndarray:
        """dLML/dtheta (3,); entry 2 left 0 unless noise_free. P: the heteroscedastic
        projection, None for homoscedastic noise."""
        a = sol.a
        Zinv: np.ndarray | None = None
        if noise_free and P is not None:
            Zinv, _ = lapack.dpotri(sol.L_Z, lower=1)
            Zinv = np.tril(Zinv) + np.tril(Zinv, -1).T
            dZ = np.diagonal(Zinv).copy()
        else:
            Linv, _ = lapack.dtrtri(sol.L_Z, lower=1)
            dZ = np.einsum("ij,ij->j", Linv, Linv)  # diag(Z^-1): column norms of L^-1
        # d LML / d log s_j = a_j^2 - 1 + (Z^-1)_jj (derivation in tests/core/test_hilbert).
        g_s = a * a - 1.0 + dZ
        grad = np.zeros(3)
        wl2 = (basis.omega * hyper.lengthscale) ** 2
        grad[0] = float(g_s @ (0.5 * (1.0 - wl2)))  # d log s_j / d log l
        grad[1] = float(np.sum(g_s))  # d log s_j / d log sigma_f = 1
        if noise_free:
            sn2 = hyper.noise_std * hyper.noise_std
            if P is None or Zinv is None:
                dt = self._dt_homoscedastic(sol, dZ, sn2, basis.n)
            else:
                dt = _dt_heteroscedastic(P, s, a, Zinv, sn2)
            grad[2] = 2.0 * dt  # t = log sigma_n^2; d/d log sigma_n = 2 d/dt
        return grad

    def _dt_homoscedastic(self, sol: Solved, dZ: np.ndarray, sn2: float, M: int) -> float:
        """dLML/dt, t = log sigma_n^2, Lambda = sigma_n^2 I: P and bt scale as e^-t, so
        dLML/dt = -1/2 (-y^T y / sigma_n^2 + a^T bt + a^T a + m - M + tr Z^-1)."""
        a = sol.a
        return -0.5 * (
            -self.yy / sn2 + float(a @ sol.bt) + float(a @ a) + self.m - M + float(np.sum(dZ))
        )


def _dt_heteroscedastic(
    P: Projection, s: np.ndarray, a: np.ndarray, Zinv: np.ndarray, sn2: float
) -> float:
    """dLML/dt, t = log sigma_n^2, Lambda = diag(sigma_n^2 + extra): dLambda/dt = sigma_n^2 I,
    through the second projections A2 = Phi^T Lambda^-2 Phi, b2, y^T Lambda^-2 y, tr Lambda^-1."""
    assert P.A2 is not None and P.b2 is not None  # project(..., second=True) made them
    P2 = s[:, None] * P.A2 * s[None, :]
    bt2 = s * P.b2
    return (
        -0.5
        * sn2
        * (-P.yW2y + 2.0 * float(a @ bt2) - float(a @ (P2 @ a)) + P.trW - float(np.sum(Zinv * P2)))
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
    gradient dLML/dtheta[free], on the octave basis of the fit (module doc).

    X, y (m,): inputs and targets; free (3,) bool, default all; extra (m,) or None; cutoff:
    w_M l, default :func:`spectral_cutoff` for theta's sigma_f and sigma_n.
    """
    X, y = check_data(X, y)
    extra = check_extra(extra, X.shape[0])
    theta = np.asarray(theta, dtype=float)
    if theta.shape != (3,) or not np.all(np.isfinite(theta)):
        raise FitError(f"theta must be 3 finite numbers log({HYPER_NAMES}), got {theta!r}")
    mask = np.ones(3, dtype=bool) if free is None else np.asarray(free, dtype=bool)
    sf, sn = math.exp(theta[1]), math.exp(theta[2])
    c = cutoff if cutoff is not None else spectral_cutoff(X.shape[0], max(sf, rms(y)), sn)
    ev = HilbertEvaluator(X, y, extra, c, max_basis)
    return ev(theta, mask)
