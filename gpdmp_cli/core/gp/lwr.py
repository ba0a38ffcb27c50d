"""The classic DMP forcing-term regressor: locally weighted regression (LWR) on normalised
Gaussian basis functions (Schaal et al.; Ijspeert et al. 2013), the baseline of Sim 1.

    f(s) = s * sum_i psi_i(s) w_i / sum_i psi_i(s),    psi_i(s) = exp(-h_i (s - c_i)^2)

The factor s makes f vanish as s -> 0, so the DMP converges to its goal (the role the log-phase
and the zero prior mean play for the GP). Centres c_i are evenly spaced in log-phase (i.e. in
time) over the training inputs; widths h_i = 1 / (2 (c_{i+1} - c_i)^2). Each weight is the
locally weighted least-squares fit w_i = sum_k psi_i(s_k) s_k f_k / sum_k psi_i(s_k) s_k^2.

LWR has no variance: it cannot drive the dynamic or leader cooperation schemes.
Shapes: m training samples, n output dimensions, B basis functions, q queries.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gpdmp_cli.errors import FitError


@dataclass(frozen=True, eq=False)
class LwrModel:
    """centres (B,) and widths (B,) in phase s; weights (B, n) [target units]."""

    centres: np.ndarray
    widths: np.ndarray
    weights: np.ndarray

    def evaluate(self, log_phase: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """f (q, n) and df/ds~ (q, n) at log-phases s~ (q,)."""
        s = np.exp(np.asarray(log_phase, dtype=float))[:, None]  # (q, 1)
        d = s - self.centres[None, :]
        logits = -self.widths[None, :] * d * d
        logits -= logits.max(axis=1, keepdims=True)  # normalised basis, safe far from centres
        p = np.exp(logits)
        p /= p.sum(axis=1, keepdims=True)  # (q, B)
        phi = p @ self.weights  # (q, n)
        g = -2.0 * self.widths[None, :] * d  # d ln psi_i / ds
        dphi = (p * g) @ self.weights - phi * (p * g).sum(axis=1, keepdims=True)
        f = s * phi
        df_dlog = s * (phi + s * dphi)  # chain rule: d/ds~ = s d/ds
        return f, df_dlog


def default_n_basis(m: int) -> int:
    """A data-derived basis count: one per five training samples, between 10 and 100."""
    return int(np.clip(m // 5, 10, 100))


def fit_lwr(X: np.ndarray, Y: np.ndarray, n_basis: int | None = None) -> LwrModel:
    """Fit LWR weights. X: (m,) training log-phases s~; Y: (m, n) forcing targets."""
    X = np.asarray(X, dtype=float)
    Y = np.asarray(Y, dtype=float)
    if X.ndim != 1 or Y.ndim != 2 or Y.shape[0] != X.shape[0] or X.shape[0] < 2:
        raise FitError(f"LWR needs X (m,) and Y (m, n) with m >= 2, got {X.shape} and {Y.shape}")
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(Y))):
        raise FitError("LWR training data contain NaN or inf")
    B = default_n_basis(X.shape[0]) if n_basis is None else int(n_basis)
    if B < 2:
        raise FitError(f"LWR needs at least 2 basis functions, got {B}")
    lo, hi = float(X.min()), float(X.max())
    if hi - lo <= 0:
        raise FitError("LWR training inputs span no phase range (all samples at one instant)")
    centres = np.exp(np.linspace(hi, lo, B))  # descending in s, evenly spaced in time
    spacing = np.abs(np.diff(centres))
    spacing = np.append(spacing, spacing[-1])
    widths = 1.0 / (2.0 * spacing**2)
    s = np.exp(X)
    psi = np.exp(-widths[None, :] * (s[:, None] - centres[None, :]) ** 2)  # (m, B)
    num = psi.T @ (s[:, None] * Y)  # (B, n)
    den = psi.T @ (s * s)  # (B,)
    reg = 1e-12 * max(float(den.max()), 1e-300)
    weights = num / (den + reg)[:, None]
    return LwrModel(centres=centres, widths=widths, weights=weights)
