"""Projections of the data onto a basis: the sufficient statistics A, b of the likelihood.

Notation of ``core.gp.hilbert``: A = Phi^T Lambda^-1 Phi (M, M) and b = Phi^T Lambda^-1 y (M,),
made by the compiled sums of ``core.gp.hilbert.sums`` in O(m M). Training inputs of equal value
are merged first (:class:`Groups`): several demonstrations resampled at one rate share their
inputs, so the sums run over the u distinct inputs with summed weights, exactly. Holds
:class:`Projection` and :func:`project` (weights 1 / lam, heteroscedastic noise) and
:class:`GramCache` (Phi^T Phi per basis, homoscedastic noise, shared between the output
dimensions of an agent).
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, replace
from typing import overload

import numpy as np

from gpdmp_cli.core.gp.hilbert.basis import Basis
from gpdmp_cli.core.gp.hilbert.sums import gram, trig_sums


@dataclass(frozen=True)
class Projection:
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
class Groups:
    """Training inputs grouped by equal value: x (u,) the distinct inputs, count (u,) samples
    at each, inverse (m,) the group of each sample. Several demonstrations resampled at one
    rate share their inputs (the same time since the start), so a projection over u groups
    with summed weights is exact and K times cheaper for K such demonstrations."""

    x: np.ndarray
    count: np.ndarray
    inverse: np.ndarray
    first: np.ndarray  # (u,) a sample of each group

    @staticmethod
    def of(X: np.ndarray) -> Groups:
        x, first, inv, cnt = np.unique(
            X, return_index=True, return_inverse=True, return_counts=True
        )
        return Groups(x, cnt.astype(float), inv.reshape(-1), first)

    @staticmethod
    def identity(X: np.ndarray) -> Groups:
        idx = np.arange(X.shape[0])
        return Groups(X, np.ones(X.shape[0]), idx, idx)

    def sum(self, v: np.ndarray) -> np.ndarray:
        """(u,) per-group sums of the per-sample values v (m,)."""
        return np.bincount(self.inverse, weights=v, minlength=self.x.shape[0])

    def per_group(self, v: np.ndarray) -> np.ndarray | None:
        """(u,) the value of v (m,) in each group if it is the same for all its samples, else
        None (extra noise that is not a function of the input alone cannot be merged)."""
        vu = v[self.first]
        return vu if np.array_equal(vu[self.inverse], v) else None


@overload
def groups_for(X: np.ndarray, extra: np.ndarray) -> tuple[Groups, np.ndarray]: ...
@overload
def groups_for(X: np.ndarray, extra: None) -> tuple[Groups, None]: ...
def groups_for(X: np.ndarray, extra: np.ndarray | None) -> tuple[Groups, np.ndarray | None]:
    """Groups of X (m,) and the extra noise (m,) per group (identity groups if extra is not
    constant within a group)."""
    g = Groups.of(X)
    if extra is None:
        return g, None
    eu = g.per_group(extra)
    if eu is None:
        return Groups.identity(X), extra
    return g, eu


def project(
    basis: Basis,
    g: Groups,
    y: np.ndarray,
    lam: np.ndarray,
    lam_u: np.ndarray,
    second: bool = False,
) -> Projection:
    """Project data onto the basis with weights 1 / lam (and 1 / lam^2 if second); y, lam
    (m,) per sample, lam_u (u,) per group of g."""
    M, L = basis.n, basis.half_width
    theta = basis.angle(g.x)
    w = 1.0 / lam
    wu = 1.0 / lam_u
    ysum = g.sum(y)
    rows = [wu, wu * wu] if second else [wu]  # weights 1 / lam (and 1 / lam^2) per group
    C, S = trig_sums(theta, np.stack([g.count * r for r in rows]),
                     np.stack([ysum * r for r in rows]), 2 * M + 1, M)  # fmt: skip
    first = Projection(
        A=gram(C[:, 0], M, L),
        b=S[:, 0] / math.sqrt(L),
        yWy=float(np.sum(w * y * y)),
        sum_log_lam=float(np.sum(np.log(lam))),
    )
    if not second:
        return first
    return replace(
        first,
        A2=gram(C[:, 1], M, L),
        b2=S[:, 1] / math.sqrt(L),
        yW2y=float(np.sum(w * w * y * y)),
        trW=float(np.sum(w)),
    )


class GramCache:
    """Phi^T Phi of one set of inputs X per basis, shared by the output dimensions of an agent
    (homoscedastic noise: the Gram depends on X and the basis only). Thread-safe: dimensions
    fitted in parallel wait for a Gram another one is making instead of making it again."""

    def __init__(self, X: np.ndarray) -> None:
        self.X = np.asarray(X, dtype=float)
        self.groups = Groups.of(self.X)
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
                C, _ = trig_sums(basis.angle(g.x), g.count[None, :],
                                 np.zeros((0, g.x.shape[0])), 2 * basis.n + 1, 0)  # fmt: skip
                A0 = gram(C[:, 0], basis.n, basis.half_width)
                A0.flags.writeable = False
                with self._lock:
                    self._grams[key] = A0
        return A0
