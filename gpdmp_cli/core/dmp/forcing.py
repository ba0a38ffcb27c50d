"""The trained forcing term of one agent, as a record of how it was fitted: a ``GpForcing``
(one zero-mean GP per output dimension, each with its ``DimFit``) or an ``LwrForcing`` (the
LWR baseline), each with the ``Diagnostic`` records that ``core.dmp.diagnostics`` made.
``core.dmp.train`` makes them, ``core.dmp.fit_notes`` renders them as text, the model file
stores every field. Shapes: n position dims, m training samples, M_d sine features.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gpdmp_cli.core.gp.hyper import HYPER_NAMES, Hyper
from gpdmp_cli.core.gp.lwr import LwrModel

#: A hyperparameter within this relative distance of a bound counts as at the bound.
BOUND_RTOL = 1e-6


@dataclass(frozen=True)
class Diagnostic:
    """One diagnosis of a trained forcing term (the rules are ``core.dmp.diagnostics``): code (a key
    of ``core.dmp.diagnostics.CODES``); dim (-1: not one dimension); value and limit (what was found
    and what it crossed, in the units the message names); fix (what to change); message."""

    code: str
    dim: int
    value: float
    limit: float
    fix: str
    message: str


@dataclass(frozen=True, eq=False)
class DimFit:
    """The GP of one output dimension as trained.

    hyper: the hyperparameters used [GP-input units, target units]; log_marginal_likelihood
    [nats] of the posterior; fit_rmse: RMSE of the posterior mean against the targets.
    method: "exact" or "hilbert" (the posterior). start: the search's start (None: not
    recorded); bounds: {name: (low, high)} of the optimised hyperparameters; optimized: their
    names; given: the hyperparameters whose value or start came from the config; bounds_given:
    those whose bounds did. converged, message: the optimiser's report ("" when nothing was
    optimised); jitter: added to the kernel diagonal (exact posterior).
    Reduced-rank only: basis (centre, half-width [GP-input units], M); basis_weights (M,)
    posterior mean weights; cutoff: frequencies up to cutoff / lengthscale; error_mean,
    error_std: the posterior's error estimate against a second basis [signal_std]; lift:
    rounding lift of the spectrum; solver: how the posterior's Z was factorised
    (``core.gp.hilbert.solve.SOLVERS``, "" in files written before the choice) and
    rounding_bound: the normal equations' bound on their rounding error of the std
    [signal_std] (``core.gp.hilbert.solve.rounding_bounds``); refinement: the last correction of
    the mean's iterative refinement [signal_std] (``core.gp.hilbert.solve.refine_mean``).
    lengthscale_floor: the smallest length-scale the search could reach within max_basis sine
    features, where that is above the asked lower bound (else None).
    search_lml, search_basis_size: the reduced-rank likelihood at the fitted hyperparameters
    when the posterior is exact but the search ran on the reduced-rank likelihood.
    smoother_floors: the hyperparameters whose lower bound is what the recording resolves
    (noise_std: the smoother's uncertainty of the targets; lengthscale: its time scale), so
    that ending there is no degeneracy.
    still_range: for a dimension that does not move (``core.dmp.train.still_dims``), the range of
    its positions [unit]: it was not fitted, f = 0 (its hyperparameters are another
    dimension's); None for a fitted dimension.
    """

    hyper: Hyper
    log_marginal_likelihood: float
    fit_rmse: float
    method: str = "exact"
    start: Hyper | None = None
    bounds: dict[str, tuple[float, float]] = field(default_factory=dict)
    optimized: tuple[str, ...] = ()
    given: tuple[str, ...] = ()
    bounds_given: tuple[str, ...] = ()
    converged: bool = True
    message: str = ""
    jitter: float = 0.0
    basis: tuple[float, float, int] | None = None
    basis_weights: np.ndarray | None = None
    cutoff: float | None = None
    error_mean: float = 0.0
    error_std: float = 0.0
    lift: float = 0.0
    solver: str = ""
    rounding_bound: float | None = None
    refinement: float | None = None
    lengthscale_floor: float | None = None
    max_basis: int | None = None
    search_lml: float | None = None
    search_basis_size: int | None = None
    smoother_floors: tuple[str, ...] = ()
    still_range: float | None = None

    @property
    def bound_hits(self) -> tuple[str, ...]:
        """The optimised hyperparameters that ended at (within BOUND_RTOL of) a bound."""
        hits = []
        for k in self.optimized:
            v = getattr(self.hyper, k)
            lo, hi = self.bounds[k]
            if v <= lo * (1 + BOUND_RTOL) or v >= hi * (1 - BOUND_RTOL):
                hits.append(k)
        return tuple(hits)

    @property
    def at_lengthscale_floor(self) -> bool:
        floor = self.lengthscale_floor
        return floor is not None and self.hyper.lengthscale <= floor * (1 + BOUND_RTOL)


@dataclass(frozen=True, eq=False)
class GpForcing:
    """One zero-mean GP per dimension over the log-phase (or the phase, ``input_kind``).

    dims: (n,) per-dimension fits; method: the posterior, "exact" or "hilbert"; why: the
    reason ("auto: m <= exact_max = 2000", "method = exact"); searched_reduced_rank: the
    hyperparameters were searched on the reduced-rank likelihood (exact posterior). extra_noise:
    (m, n) per-sample noise variances beyond noise_std^2 from the spread of several
    demonstrations (``core.gp.noise``), or None; spread_rho: that smoothing [log-phase] (None: one
    demonstration). table_tol: the predictor table's bound [signal_std]. stored_notes: the notes
    of a model file written before the fit records existed (else empty). diagnostics: what
    ``core.dmp.diagnostics`` found."""

    input_kind: str
    dims: tuple[DimFit, ...]
    method: str = "exact"
    why: str = ""
    searched_reduced_rank: bool = False
    extra_noise: np.ndarray | None = None
    spread_rho: float | None = None
    table_tol: float = 1e-7
    stored_notes: tuple[str, ...] = ()
    diagnostics: tuple[Diagnostic, ...] = ()

    def per_dim(self, name: str) -> np.ndarray:
        """(n,) of a hyperparameter name, or of log_marginal_likelihood / fit_rmse."""
        if name in HYPER_NAMES:
            return np.array([getattr(d.hyper, name) for d in self.dims])
        return np.array([getattr(d, name) for d in self.dims])


@dataclass(frozen=True, eq=False)
class LwrForcing:
    """The LWR baseline: its weights, fit RMSE per dimension (n,), whether the number of
    basis functions was derived from the data, and what ``core.dmp.diagnostics`` found."""

    lwr: LwrModel
    fit_rmse: np.ndarray
    n_basis_derived: bool = True
    diagnostics: tuple[Diagnostic, ...] = ()
