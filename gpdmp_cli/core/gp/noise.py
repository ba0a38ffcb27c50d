"""Phase-dependent noise from the spread between demonstrations (heteroscedastic GP noise).

The posterior variance of a homoscedastic GP depends only on *where* the samples are, not on
whether several demonstrations agree there. With K >= 2 demonstrations of one agent, gpdmp
therefore adds to sigma_n^2 a noise variance that is a smooth function of the log-phase:

    v_g = sample variance (ddof = 1) across the demonstrations that have training data,
          averaged over the bin of width h around grid point u_g of a uniform log-phase grid
          (the variance taken on a sub-grid of about the sample spacing, each demonstration's
          targets linearly interpolated within its own training segments; 0 where fewer than
          2 have data)
    v(s~) = sum_g v_g phi((s~ - u_g) / rho) h / (rho sqrt(2 pi))     (Gaussian smoothing)

with grid spacing h = rho / 4 and rho = the larger of 5 x the median spacing of the pooled
training inputs and 1/200 of their span (derived from the data). The span floor makes rho
independent of the sampling rate: the sample variance of K demonstrations at one point is a
noisy estimate (relative std sqrt(2 / (K - 1))) and is averaged over at least 1/200 of the
movement; at 1 kHz five spacings would be 5 ms, where v(s~) follows the sensor noise.
Every training sample k gets the noise variance sigma_n^2 + v(s~_k) (``core.gp.gp``:
``extra``), and the predictive std of the replay is
sigma(s~) = sqrt(V(s~) + sigma_n^2 + v(s~)): where the demonstrations disagree, sigma and so
sigma_hat = clip((sigma - sigma_n) / (sigma_f - sigma_n), 0, 1) rise; where they agree (v = 0)
nothing changes, and with one demonstration the GP is the homoscedastic one of the paper.

Demonstrations of different durations share one phase axis by their own time from their start
(s~ = ln s0 - gamma t / tau): the same phase means the same time since the start.
Shapes: m_d samples of demonstration d, n output dimensions, G grid points, q queries.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import uniform_filter1d

SMOOTHING_SPACINGS = 5.0  # rho in median input spacings, at least
SMOOTHING_SPAN = 1.0 / 200.0  # rho as a fraction of the pooled training span, at least
GRID_PER_RHO = 4
REACH_RHO = 9.0  # bumps beyond 9 rho are dropped: phi < exp(-40.5) ~ 3e-18 of the peak


@dataclass(frozen=True, eq=False)
class SpreadNoise:
    """v(s~) as a sum of Gaussian bumps: centres (G,) [log-phase] on a uniform grid (spacing
    rho / GRID_PER_RHO), weights (G, n) [target^2], rho [log-phase]."""

    centres: np.ndarray
    weights: np.ndarray
    rho: float

    def evaluate(self, log_phase: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """v (q, n) and dv/ds~ (q, n) at log-phases (q,).

        Only the bumps within REACH_RHO rho of a query count (a window of the uniform grid),
        so the cost is O(q) whatever G: at 1 kHz, 60 s, G ~ 1e5.
        """
        u = np.atleast_1d(np.asarray(log_phase, dtype=float))
        G, n = self.weights.shape
        out = np.zeros((u.shape[0], n))
        dout = np.zeros_like(out)
        c0 = float(self.centres[0])
        h = float(self.centres[1] - self.centres[0]) if G > 1 else self.rho
        half = int(np.ceil(REACH_RHO * self.rho / h))
        offsets = np.arange(-half, half + 1)
        finite = np.flatnonzero(np.isfinite(u))  # s~ = -inf: v = 0, dv = 0
        for a in range(0, finite.size, 4096):
            idx = finite[a : a + 4096]
            near = np.rint((u[idx] - c0) / h).astype(np.int64)[:, None] + offsets  # (c, W)
            valid = (near >= 0) & (near < G)
            near = np.clip(near, 0, G - 1)
            d = (u[idx, None] - self.centres[near]) / self.rho
            phi = np.where(valid, np.exp(-0.5 * d * d), 0.0)
            w = self.weights[near]  # (c, W, n)
            out[idx] = np.einsum("cw,cwn->cn", phi, w)
            dout[idx] = np.einsum("cw,cwn->cn", -d / self.rho * phi, w)
        return out, dout


def _segments(mask_sorted: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index runs of True."""
    edges = np.diff(np.concatenate([[0], mask_sorted.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def spread_noise(
    demos: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]],
) -> SpreadNoise | None:
    """The spread model from K demonstrations, each (log-phase (T_d,), targets (T_d, n),
    training mask (T_d,)) over all its samples; None for fewer than two demonstrations or
    when no two overlap."""
    if len(demos) < 2:
        return None
    pooled = np.sort(np.concatenate([u[m] for u, _, m in demos]))
    steps = np.diff(pooled)
    steps = steps[steps > 0]
    if steps.size == 0:
        return None
    lo, hi = float(pooled[0]), float(pooled[-1])
    step = float(np.median(steps))
    rho = max(SMOOTHING_SPACINGS * step, SMOOTHING_SPAN * (hi - lo))
    h = rho / GRID_PER_RHO
    # The variance is taken on a fine grid of about the sample spacing (every sample counts)
    # and averaged over each bump's bin of width h: at 1 kHz a bin holds tens of samples, and a
    # variance read at the bump centres alone would scatter by ~50 % (two demonstrations).
    sub = max(1, int(np.ceil(h / step)))
    fine = lo + (h / sub) * np.arange(sub * int(np.ceil((hi - lo) / h)) + 1)
    n = demos[0][1].shape[1]
    values = np.full((len(demos), fine.size, n), np.nan)
    for k, (u, f, mask) in enumerate(demos):
        order = np.argsort(u)
        us, fs, ms = u[order], f[order], mask[order]
        for a, b in _segments(ms):
            if b - a < 2:
                continue
            inside = (fine >= us[a]) & (fine <= us[b - 1])
            for d in range(n):
                values[k, inside, d] = np.interp(fine[inside], us[a:b], fs[a:b, d])
    count = np.sum(~np.isnan(values[:, :, 0]), axis=0)
    ok = count >= 2
    if not ok.any():
        return None
    var = np.zeros((fine.size, n))
    var[ok] = np.nanvar(values[:, ok], axis=0, ddof=1)
    if sub > 1:  # the mean of each bin centred on a bump (0 beyond the data)
        var = np.maximum(uniform_filter1d(var, sub, axis=0, mode="constant"), 0.0)
    grid, var = fine[::sub], var[::sub]
    weights = var * h / (rho * np.sqrt(2.0 * np.pi))
    return SpreadNoise(centres=grid, weights=weights, rho=rho)
