"""A real-time predictor: the trained forcing term tabulated over the log-phase.

The replay loop needs, once per control step and agent, the forcing term f(s~) (eq. (9)) and the
predictive standard deviation sigma(s~) = sqrt(V(s~) + sigma_n^2) (eq. (10) plus noise) at the
agent's current log-phase s~ = ln s. The input is one-dimensional, so both are tabulated offline
on a uniform grid in s~ with their exact derivatives, and evaluated by cubic Hermite
interpolation: O(1) per query whatever the number m of training points.

Outside the table the tails are constants: for a log-phase GP the prior (mean 0, std
sqrt(sigma_f^2 + sigma_n^2)), exact to ~exp(-W^2/2) because the table reaches W = 10 length-scales
beyond the data — this is what Proposition 1 of [Fanger2016] needs (f -> 0 as s~ -> -inf). For a
raw-phase GP (``input = "phase"``) the low tail is the GP at s = 0, which in general is *not*
zero: that is the paper's argument for the log transform. For the LWR baseline the low tail is 0.

The build checks itself: it compares the interpolant with the exact posterior at the midpoint of
every grid interval (where cubic Hermite error peaks) and halves the spacing until the error is
below ``tol`` times the signal scale. The measured errors are stored in the table.

The table itself (``PhaseTable``, ``hermite``) is ``core.gp.phase_table``: what a replay reads,
without the GP machinery that builds it. The values tabulated come from
``core.gp.posterior_derivatives`` (an exact posterior by its kernel
expanded in a sine basis or windowed, a reduced-rank one from its factor).

Shapes: G grid nodes, n output dimensions, m training points, q queries.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpdmp_cli.core.gp.gp import GPPosterior

# The table reaches as far beyond the data as a posterior is evaluated before it becomes the
# prior; defined in core.gp.hilbert, whose posterior interval (PREDICT_REACH) is derived from it.
from gpdmp_cli.core.gp.hilbert import TAIL_LENGTHSCALES, HilbertPosterior
from gpdmp_cli.core.gp.phase_table import PhaseTable, hermite
from gpdmp_cli.core.gp.posterior_derivatives import grouped_evaluators
from gpdmp_cli.errors import FitError

__all__ = [
    "MAX_NODES",
    "NODES_PER_LENGTHSCALE",
    "TAIL_LENGTHSCALES",
    "table_from_function",
    "table_from_gp",
]

#: Initial grid nodes per length-scale (refined until the error bound holds).
NODES_PER_LENGTHSCALE = 24
#: The largest table the build will make [nodes].
MAX_NODES = 2_000_000


def _uniform_nodes(lo: float, hi: float, h: float) -> np.ndarray:
    """Nodes lo + h k, k = 0..G-1, the last at or beyond hi [log-phase]."""
    G = int(np.ceil((hi - lo) / h)) + 1
    return lo + h * np.arange(G)


@dataclass(frozen=True)
class _Grid:
    """The table's range [lo, hi] and initial spacing h0 [log-phase]; raw_phase: the GP input
    is the phase s = exp(s~) instead of the log-phase s~."""

    lo: float
    hi: float
    h0: float
    raw_phase: bool

    @staticmethod
    def of(input_kind: str, x_lo: float, x_hi: float, ell: np.ndarray) -> _Grid:
        """The grid for GP inputs in [x_lo, x_hi] and length-scales ell (n,) [GP-input units]:
        TAIL_LENGTHSCALES of the longest beyond the data, NODES_PER_LENGTHSCALE nodes per the
        shortest (in log-phase units)."""
        reach = TAIL_LENGTHSCALES * float(np.max(ell))
        if input_kind == "log_phase":
            h0 = float(np.min(ell)) / NODES_PER_LENGTHSCALE
            return _Grid(x_lo - reach, x_hi + reach, h0, raw_phase=False)
        # GP input u = s = exp(s~); the s~-length-scale is ell/u, smallest at the largest u.
        u_hi = x_hi + reach
        u_lo = 1e-9 * float(np.min(ell))  # below this, m(u) = m(0) to ~1e-9 sigma_f
        h0 = float(np.min(ell)) / (NODES_PER_LENGTHSCALE * u_hi)
        return _Grid(float(np.log(u_lo)), float(np.log(u_hi)), h0, raw_phase=True)

    def nodes(self, h: float) -> np.ndarray:
        """(G,) nodes of spacing h [log-phase]."""
        return _uniform_nodes(self.lo, self.hi, h)

    def to_input(self, s_log: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """GP input u (q,) at log-phases s_log (q,) and du/ds~ (q,)."""
        if not self.raw_phase:
            return s_log, np.ones_like(s_log)
        u = np.exp(s_log)
        return u, u


class _PosteriorColumns:
    """f, df/ds~, the predictive std sigma and dsigma/ds~ (each (q, n)) of n posteriors at
    log-phases (q,): what :func:`table_from_gp` tabulates. noise_std (n,): sigma_n; extra_var:
    as in :func:`table_from_gp`."""

    def __init__(
        self,
        posts: Sequence[GPPosterior | HilbertPosterior],
        grid: _Grid,
        noise_std: np.ndarray,
        extra_var: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]] | None,
        rest_gate: tuple[float, float] | None = None,
    ) -> None:
        self.groups = grouped_evaluators(posts)
        self.n = len(posts)
        self.grid = grid
        self.sn = noise_std
        self.extra_var = extra_var
        self.rest_gate = rest_gate

    def __call__(self, s_log: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        u, du = self.grid.to_input(s_log)
        workers = min(len(self.groups), os.cpu_count() or 1)
        if workers > 1:  # the groups on all cores (LAPACK and the sums release the GIL)
            with ThreadPoolExecutor(max_workers=workers) as pool:
                cols = list(pool.map(lambda w: w(u), self.groups))
        else:
            cols = [w(u) for w in self.groups]
        q = u.shape[0]
        mean, dmean, var, dvar = (np.empty((q, self.n)) for _ in range(4))
        for g, (m, dm, v, dv) in zip(self.groups, cols, strict=True):
            idx = list(g.members)
            mean[:, idx] = m
            dmean[:, idx] = dm
            var[:, idx] = v[:, None] * g.rho
            dvar[:, idx] = dv[:, None] * g.rho
        dmean *= du[:, None]
        dvar *= du[:, None]
        if self.extra_var is not None:
            v, dv = self.extra_var(s_log)
            var = var + v
            dvar = dvar + dv
        if self.rest_gate is not None:
            w, dw = rest_gate(s_log, *self.rest_gate)
            mean, dmean = w[:, None] * mean, w[:, None] * dmean + dw[:, None] * mean
        std = np.sqrt(var + self.sn**2)
        dstd = dvar / (2.0 * std)
        return mean, dmean, std, dstd


def rest_gate(s_log: np.ndarray, zero: float, one: float) -> tuple[np.ndarray, np.ndarray]:
    """The rest gate w (q,) and dw/ds~ (q,) at log-phases s_log (q,): 0 at and below ``zero``,
    1 at and above ``one`` (> zero), the quintic smootherstep 6 r^5 - 15 r^4 + 10 r^3 between
    (r = (s~ - zero) / (one - zero); w, w' and w'' continuous).

    Why: a log-phase GP trained on the virtual rest after the data (f = 0 there,
    ``core.dmp.dmp.rest_samples``) is near 0 on the rest, but not beyond it. An SE-kernel mean is
    analytic, so one that is nearly 0 on an interval and large on the movement next to it
    must grow again past the interval's far end: measured on a clean 10 s reach, a bump of 5 %
    of sigma_f one to two length-scales past the rest (f up to 1.9e-3 m/s^2), which pushed the
    replay 29 mm off its goal at three times the demonstration's duration. The gate makes
    f exactly 0 from the middle of the rest on, where the fitted mean is already ~1e-6 sigma_f;
    Proposition 1 of [Fanger2016] (f -> 0 as s~ -> -inf) then holds from there, not in the
    limit only.
    """
    r = np.clip((s_log - zero) / (one - zero), 0.0, 1.0)
    w = r**3 * (10.0 - 15.0 * r + 6.0 * r * r)
    dw = 30.0 * r**2 * (1.0 - r) ** 2 / (one - zero)
    return w, dw


def _data_range(post: GPPosterior | HilbertPosterior) -> tuple[float, float]:
    if isinstance(post, HilbertPosterior):
        return post.x_min, post.x_max
    return float(np.min(post.X)), float(np.max(post.X))


def _interleave(a: Any, b: Any) -> Any:
    """(2G - 1, ...) a[0], b[0], a[1], ... for a (G, ...) and b (G - 1, ...); None if either is."""
    if a is None or b is None:
        return None
    out = np.empty((a.shape[0] + b.shape[0], *a.shape[1:]), dtype=np.result_type(a, b))
    out[0::2] = a
    out[1::2] = b
    return out


def _build(
    grid_for: Callable[[float], np.ndarray],
    exact: Callable[
        [np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]
    ],
    h0: float,
    scale: float,
    tol: float,
    max_refine: int,
) -> tuple[np.ndarray, float, tuple[Any, ...], float, float]:
    """Tabulate ``exact`` on grids of spacing h0, h0/2, ... until midpoint error <= tol*scale.

    Returns the nodes, their spacing h (exact: nodes are lo + h k, and h is *not* recovered
    from nodes[1] - nodes[0], which carries a rounding error of ulp(lo) that node k would see
    k times), the tabulated values and the measured midpoint errors.
    """
    h = h0
    known: tuple[np.ndarray, tuple[Any, ...]] | None = None  # the last round's nodes + mids
    for _ in range(max_refine + 1):
        nodes = grid_for(h)
        if nodes.shape[0] > MAX_NODES:
            raise FitError(
                f"the predictor table would need {nodes.shape[0]} nodes (more than {MAX_NODES}); "
                "the length-scale is too small for the span of the data — raise the lengthscale "
                "lower bound in [gp]"
            )
        G = nodes.shape[0]
        vals: tuple[Any, ...]
        if known is not None and known[0].shape[0] >= G and np.array_equal(known[0][:G], nodes):
            vals = tuple(None if v is None else v[:G] for v in known[1])
        else:
            vals = exact(nodes)
        lo, step = float(nodes[0]), h
        mids = lo + step * (np.arange(nodes.shape[0] - 1) + 0.5)
        mvals = exact(mids)
        # the nodes of spacing h / 2 are these nodes and midpoints, interleaved (bit for bit:
        # lo + (h / 2)(2k + 1) and lo + h (k + 1/2) round the same real number)
        merged = tuple(_interleave(v, w) for v, w in zip(vals, mvals, strict=True))
        known = (_interleave(nodes, mids), merged)
        zero = np.zeros(vals[0].shape[1])
        err_mean = float(
            np.max(np.abs(hermite(lo, step, vals[0], vals[1], zero, zero, mids) - mvals[0]))
        )
        err_std = 0.0
        if vals[2] is not None and vals[3] is not None and mvals[2] is not None:
            err_std = float(
                np.max(np.abs(hermite(lo, step, vals[2], vals[3], zero, zero, mids) - mvals[2]))
            )
        if max(err_mean, err_std) <= tol * scale:
            break
        h /= 2.0
    return nodes, step, vals, err_mean, err_std


def table_from_gp(
    posts: Sequence[GPPosterior | HilbertPosterior],
    input_kind: str = "log_phase",
    *,
    tol: float = 1e-7,
    max_refine: int = 4,
    extra_var: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None,
    rest_gate: tuple[float, float] | None = None,
) -> PhaseTable:
    """Tabulate one GP posterior per output dimension over the log-phase.

    posts: n posteriors (exact :class:`GPPosterior` or reduced-rank :class:`HilbertPosterior`,
    which needs no training data) on the same inputs (GP input: log-phase s~, or phase s for
    "phase").
    tol: interpolation error bound relative to min sigma_f (midpoint check; see module doc).
    extra_var: log-phase (q,) -> (v (q, n), dv/ds~ (q, n)), a phase-dependent noise variance
    added to sigma_n^2 in the predictive std (``core.gp.noise``; it must vanish outside the data,
    as a sum of Gaussian bumps does), or None.
    rest_gate: (zero, one) [log-phase], zero < one: the mean is multiplied by
    :func:`rest_gate` (0 below zero, 1 above one), for a log-phase GP trained on the virtual
    rest after the data; None: no gate.
    """
    if input_kind not in ("log_phase", "phase"):
        raise FitError(f'GP input must be "log_phase" or "phase", got {input_kind!r}')
    ell = np.array([p.hyper.lengthscale for p in posts])
    sf = np.array([p.hyper.signal_std for p in posts])
    sn = np.array([p.hyper.noise_std for p in posts])
    x_lo = min(_data_range(p)[0] for p in posts)
    x_hi = max(_data_range(p)[1] for p in posts)
    grid = _Grid.of(input_kind, x_lo, x_hi, ell)
    if rest_gate is not None and (grid.raw_phase or not rest_gate[0] < rest_gate[1]):
        raise FitError(f"the rest gate needs a log-phase GP and zero < one, got {rest_gate}")
    exact = _PosteriorColumns(posts, grid, sn, extra_var, rest_gate)
    nodes, step, vals, e_mean, e_std = _build(
        grid.nodes, exact, grid.h0, float(np.min(sf)), tol, max_refine
    )
    mean, dmean, std, dstd = vals
    prior_std = np.sqrt(sf**2 + sn**2)
    if not grid.raw_phase:
        tail_lo_mean = np.zeros_like(sf)
        tail_lo_std = prior_std
    else:
        m0, _, s0, _ = exact(np.array([-np.inf]))  # exp(-inf) = 0: the GP at s = 0
        tail_lo_mean, tail_lo_std = m0[0], s0[0]
    return PhaseTable(
        lo=float(nodes[0]),
        h=step,
        mean=mean,
        dmean=dmean,
        std=std,
        dstd=dstd,
        tail_lo_mean=tail_lo_mean,
        tail_lo_std=tail_lo_std,
        tail_hi_mean=np.zeros_like(sf),
        tail_hi_std=prior_std,
        noise_std=sn,
        signal_std=sf,
        error_mean=e_mean,
        error_std=e_std,
    )


def table_from_function(
    fn: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    lo: float,
    hi: float,
    h0: float,
    scale: float,
    *,
    tol: float = 1e-7,
    max_refine: int = 4,
) -> PhaseTable:
    """Tabulate a variance-free forcing term (the LWR baseline) on [lo, hi].

    fn: log-phase (q,) -> (f (q, n), df/ds~ (q, n)). Tails: 0 below lo (f must vanish as
    s~ -> -inf), f(hi) above hi. scale: the signal scale the error bound is relative to.
    """

    def grid_for(h: float) -> np.ndarray:
        return _uniform_nodes(lo, hi, h)

    def exact(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, None, None]:
        f, df = fn(u)
        return f, df, None, None

    nodes, step, vals, e_mean, _ = _build(grid_for, exact, h0, scale, tol, max_refine)
    n = vals[0].shape[1]
    nan = np.full(n, np.nan)
    return PhaseTable(
        lo=float(nodes[0]),
        h=step,
        mean=vals[0],
        dmean=vals[1],
        std=None,
        dstd=None,
        tail_lo_mean=np.zeros(n),
        tail_lo_std=nan,
        tail_hi_mean=vals[0][-1].copy(),
        tail_hi_std=nan,
        noise_std=nan,
        signal_std=nan,
        error_mean=e_mean,
    )
