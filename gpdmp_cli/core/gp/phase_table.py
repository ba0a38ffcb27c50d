"""The trained forcing term tabulated over the log-phase (``PhaseTable``) and its cubic Hermite
interpolation (``hermite``): what a replay reads of a model, kept apart from the GP machinery
that builds it (``core.gp.predictor``), so that a replay imports neither that nor scipy.

Shapes: G grid nodes, n output dimensions, q queries.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PhaseTable", "hermite"]


@dataclass(frozen=True, eq=False)
class PhaseTable:
    """Forcing term and predictive std tabulated on a uniform log-phase grid.

    lo: first node [log-phase]; h: node spacing [log-phase].
    mean, dmean: (G, n) f and df/ds~ at the nodes [target units].
    std, dstd: (G, n) sigma and dsigma/ds~ (predictive std, noise included), or None (LWR).
    tail_lo_mean, tail_lo_std, tail_hi_mean, tail_hi_std: (n,) values below lo / above the end.
    noise_std, signal_std: (n,) the GP's sigma_n and sigma_f (for normalising sigma, eq. (16)).
    error_mean, error_std: measured max interpolation error at interval midpoints [target units].
    """

    lo: float
    h: float
    mean: np.ndarray
    dmean: np.ndarray
    std: np.ndarray | None
    dstd: np.ndarray | None
    tail_lo_mean: np.ndarray
    tail_lo_std: np.ndarray
    tail_hi_mean: np.ndarray
    tail_hi_std: np.ndarray
    noise_std: np.ndarray
    signal_std: np.ndarray
    error_mean: float = 0.0
    error_std: float = 0.0

    @property
    def n_nodes(self) -> int:
        return int(self.mean.shape[0])

    @property
    def n_dims(self) -> int:
        return int(self.mean.shape[1])

    @property
    def hi(self) -> float:
        """Last node [log-phase]."""
        return self.lo + self.h * (self.n_nodes - 1)

    @property
    def has_variance(self) -> bool:
        return self.std is not None

    def evaluate(self, log_phase: np.ndarray | float) -> tuple[np.ndarray, np.ndarray | None]:
        """Mean (q, n) and predictive std (q, n) (None without variance) at log-phases (q,)."""
        u = np.atleast_1d(np.asarray(log_phase, dtype=float))
        mean = hermite(
            self.lo, self.h, self.mean, self.dmean, self.tail_lo_mean, self.tail_hi_mean, u
        )
        if self.std is None or self.dstd is None:
            return mean, None
        std = hermite(self.lo, self.h, self.std, self.dstd, self.tail_lo_std, self.tail_hi_std, u)
        return mean, std


def hermite(
    lo: float,
    h: float,
    values: np.ndarray,
    derivs: np.ndarray,
    tail_lo: np.ndarray,
    tail_hi: np.ndarray,
    u: np.ndarray,
) -> np.ndarray:
    """Cubic Hermite interpolation on a uniform grid; constant tails outside it.

    values, derivs: (G, n); u: (q,) -> (q, n). The replay uses a compiled twin of this
    (``core.team.rollout``); tests check the two agree.
    """
    G = values.shape[0]
    pos = (u - lo) / h
    below = pos < 0.0
    above = pos > G - 1
    k = np.clip(np.floor(pos).astype(np.int64), 0, G - 2)
    t = np.clip(pos - k, 0.0, 1.0)[:, None]
    t2 = t * t
    t3 = t2 * t
    h00 = 2 * t3 - 3 * t2 + 1
    h10 = t3 - 2 * t2 + t
    h01 = -2 * t3 + 3 * t2
    h11 = t3 - t2
    out = h00 * values[k] + h10 * h * derivs[k] + h01 * values[k + 1] + h11 * h * derivs[k + 1]
    out[below] = tail_lo
    out[above] = tail_hi
    return out
