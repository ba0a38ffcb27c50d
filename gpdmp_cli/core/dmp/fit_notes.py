"""The notes ``gpdmp train`` prints for an agent, rendered from its fit record (``core.dmp.model``):
what was chosen (methods, starts, bounds, basis) and what was found (fitted values, error
estimates, convergence). The record is the data; these lines only show it."""

from __future__ import annotations

import numpy as np

from gpdmp_cli.core.demos.quality import NOISE_ONLY_RANGE
from gpdmp_cli.core.dmp.forcing import DimFit, GpForcing
from gpdmp_cli.core.dmp.model import AgentModel
from gpdmp_cli.core.gp.hyper import HYPER_NAMES
from gpdmp_cli.core.gp.limits import NORMAL_EQUATIONS_TOL
from gpdmp_cli.core.gp.optimise import describe_report

#: The predictor table's default bound [signal_std], and the largest it is relaxed to when a
#: reduced-rank posterior's own error estimate is larger (``core.dmp.train``).
TABLE_TOL = 1e-7
TABLE_TOL_MAX = 1e-6


def render_notes(agent: AgentModel) -> tuple[str, ...]:
    """The printable notes of ``agent``."""
    f = agent.forcing
    if not isinstance(f, GpForcing):
        B = f.lwr.centres.shape[0]
        return (f"LWR with {B} basis functions" + (" (derived: m // 5)" if f.n_basis_derived
                                                   else ""),)  # fmt: skip
    if f.stored_notes:
        return f.stored_notes
    notes: list[str] = []
    if agent.orientation is not None:
        n = agent.n_dims
        notes.append(
            f"dims {n}-{n + 2}: the tool's orientation as rotation coordinates e = log(R G^T) "
            "[rad] about x, y, z (world frame, G the goal orientation), learnt as positions are"
        )
    if f.spread_rho is not None and f.extra_noise is not None:
        notes.append(
            f"{len(agent.demos)} demonstrations: phase-dependent noise from their spread "
            f"(smoothing {f.spread_rho:.3g} log-phase; max extra noise std "
            f"{', '.join(f'{v:.3g}' for v in np.sqrt(f.extra_noise.max(axis=0)))})"
        )
    reduced = f.method == "hilbert"
    notes.append(
        f"{'reduced-rank' if reduced else 'exact'} GP posterior for m = {agent.X.shape[0]} "
        f"samples ({f.why})"
        + ("; hyperparameters searched on the reduced-rank likelihood"
           if f.searched_reduced_rank and any(d.optimized for d in f.dims) else "")
    )  # fmt: skip
    for d, fit in enumerate(f.dims):
        notes.extend(_dim_notes(d, fit, f))
    if f.table_tol > TABLE_TOL:
        notes.append(
            f"predictor table to within {f.table_tol:.2g} signal_std (the reduced-rank "
            f"posterior's error estimate, at most {TABLE_TOL_MAX:g}; {TABLE_TOL:g} otherwise)"
        )
    sf_min = float(np.min(f.per_dim("signal_std")))
    tb = agent.table
    if max(tb.error_mean, tb.error_std) > 10.0 * f.table_tol * sf_min:
        notes.append(
            f"warning: the predictor table's interpolation error ({tb.error_mean:.2g} mean, "
            f"{tb.error_std:.2g} std) exceeds {10.0 * f.table_tol:.2g} signal_std even after "
            "refinement"
        )
    return tuple(notes)


def _dim_notes(d: int, fit: DimFit, f: GpForcing) -> list[str]:
    """The notes of dimension ``d``."""
    if fit.still_range is not None:
        return [
            f"dim {d}: does not move (range {fit.still_range:.3g} unit, within "
            f"{NOISE_ONLY_RANGE:g} x its noise std): forcing term 0, no GP fit (its "
            "uncertainty is another dimension's)"
        ]
    dn = []
    if fit.lengthscale_floor is not None and "lengthscale" in fit.optimized:
        asked = fit.bounds["lengthscale"][0]
        dn.append(
            f"dim {d}: lengthscale searched from {fit.lengthscale_floor:.3g} up (asked "
            f"{asked:.3g}): the smallest {fit.max_basis} sine features resolve ([gp] max_basis)"
        )
        if fit.at_lengthscale_floor:
            dn.append(f"warning: dim {d}: fitted lengthscale at that floor; raise [gp] max_basis")
    if fit.method == "hilbert" and fit.basis is not None:
        c, hw, M = fit.basis
        dn.append(
            f"dim {d}: reduced-rank GP (Hilbert-space basis, Solin & Sarkka 2020): "
            f"M = {M} sine features on [{c - hw:.4g}, {c + hw:.4g}], frequencies up to "
            f"{fit.cutoff:.3g} / lengthscale; error estimate (against a second basis): "
            f"mean {fit.error_mean:.2g}, std {fit.error_std:.2g} signal_std"
        )
        if fit.solver:
            refined = (
                ""
                if fit.refinement is None
                else (f"; mean refined against the data, last correction {fit.refinement:.2g}")
            )
            dn.append(
                f"dim {d}: posterior solved by {fit.solver} (the normal equations' rounding "
                f"bound on the std {fit.rounding_bound:.2g} signal_std; they are used up to "
                f"{NORMAL_EQUATIONS_TOL:g}){refined}"
            )
        if fit.lift > 0:
            dn.append(f"dim {d}: rounding lifted Z's spectrum by {fit.lift:.3g}")
    elif fit.search_lml is not None and fit.optimized:
        dn.append(
            f"dim {d}: log marginal likelihood at the fitted hyperparameters: exact "
            f"{fit.log_marginal_likelihood:.8g}, reduced-rank {fit.search_lml:.8g} "
            f"(M = {fit.search_basis_size})"
        )
    for k in HYPER_NAMES:
        val = getattr(fit.hyper, k)
        if k in fit.optimized:
            assert fit.start is not None  # recorded with every search
            src = "config" if k in fit.given else "data-derived"
            bsrc = "config" if k in fit.bounds_given else "data-derived"
            lo, hi = fit.bounds[k]
            dn.append(
                f"dim {d}: {k} fitted = {val:.4g} (start {getattr(fit.start, k):.4g} {src}, "
                f"bounds [{lo:.3g}, {hi:.3g}] {bsrc})"
            )
        elif k not in fit.given:
            dn.append(f"dim {d}: {k} = {val:.4g} (fixed, derived from the data)")
    if not fit.converged:
        dn.append(f"dim {d}: optimiser did not report convergence: "
                  f"{describe_report(fit.message)}")  # fmt: skip
    if fit.jitter > 0:
        dn.append(f"dim {d}: added jitter {fit.jitter:.3g} to the diagonal")
    return dn
