"""Diagnoses of a trained forcing term that a user must see: fits that are degenerate and
recordings that cannot train the movement they show. Each is a ``Diagnostic`` (a record of
``core.dmp.forcing``) with a code from CODES (the fixed list), the dimension it concerns (-1:
all), the value found, the limit it crossed and the fix; ``core.dmp.train`` warns with each
(GpdmpWarning) and stores them in the fit record, the model file keeps them, ``gpdmp train
--strict`` refuses a model that has any.

Rules (n dims; Y the forcing targets of the recorded samples, virtual rest excluded):
    noise_dominates    sigma_n at the upper bound of its search, or sigma_n >= sigma_f
    at_bound           another optimised hyperparameter at a bound of its search (not at a lower
                       bound that is what the recording resolves, ``DimFit.smoother_floors``,
                       and not sigma_n at its lower bound: a clean recording's targets fitted
                       as closely as the search allows)
    over_smoothed      the lengthscale at its upper bound, or a demonstration's smoothed
                       positions off the recorded ones by more than OVER_SMOOTHED x its noise std
    lengthscale_floor  the lengthscale at the smallest the reduced-rank basis resolves while
                       sigma_f / sigma_n > SHARP_RATIO (a fit that would be sharper still)
    forcing_overshoot  |f| anywhere over the replay range (the predictor table and its tails)
                       above OVERSHOOT x max |Y| of that dimension (at least QUIET_DIM x the
                       largest target of any dimension: a dimension that barely moves has
                       targets of the noise's size, and f there is no overshoot)
    moving_end         a demonstration that ends moving (``core.demos.preprocess.ends_moving``)
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.core.demos.preprocess import END_SPEED_FRACTION, ends_moving
from gpdmp_cli.core.dmp.forcing import BOUND_RTOL, Diagnostic, DimFit
from gpdmp_cli.core.gp.phase_table import PhaseTable

CODES = {
    "noise_dominates": "the forcing targets are mostly noise",
    "at_bound": "a hyperparameter ended at a bound of its search",
    "over_smoothed": "the data were smoothed more than their noise asks",
    "lengthscale_floor": "the fit wants a shorter length-scale than the basis resolves",
    "forcing_overshoot": "the forcing term leaves the range of its targets",
    "moving_end": "a demonstration ends moving",
}
#: Smoothed positions further than this many noise std (RMS) from the recorded ones.
OVER_SMOOTHED = 3.0
#: sigma_f / sigma_n above which a fit at the basis floor is degenerate.
SHARP_RATIO = 1e4
#: |f| beyond this many times the largest target.
OVERSHOOT = 1.5
#: The smallest target scale of a dimension, as a fraction of the largest over dimensions.
QUIET_DIM = 0.05


def diagnose_fit(d: int, fit: DimFit) -> list[Diagnostic]:
    """The diagnoses of dimension d's hyperparameters."""
    out = []
    h = fit.hyper
    for k in fit.bound_hits:
        lo, hi = fit.bounds[k]
        v = getattr(h, k)
        at_hi = v >= hi * (1 - BOUND_RTOL)
        if not at_hi and k in fit.smoother_floors:
            continue  # the floor is what the recording resolves: no degeneracy
        if k == "noise_std":
            # at the upper bound: noise_dominates, below; at the lower bound the targets are
            # fitted as closely as the search allows (a clean recording), which is no fault
            continue
        if k == "lengthscale" and at_hi:
            out.append(Diagnostic(
                "over_smoothed", d, v, hi,
                "smooth less or check the recording: the fit cannot follow any detail",
                f"dim {d}: lengthscale {v:.3g} is at its upper bound: the forcing term is "
                "flatter than the movement",
            ))  # fmt: skip
            continue
        out.append(Diagnostic(
            "at_bound", d, v, hi if at_hi else lo, f"widen [gp] {k}_bounds or fix {k}",
            f"dim {d}: {k} {v:.3g} ended at a bound of its search [{lo:.3g}, {hi:.3g}]",
        ))  # fmt: skip
    noise_hi = "noise_std" in fit.bound_hits and h.noise_std >= fit.bounds["noise_std"][1] * (
        1 - BOUND_RTOL
    )
    if noise_hi or h.noise_std >= h.signal_std:
        limit = fit.bounds["noise_std"][1] if noise_hi else h.signal_std
        out.append(Diagnostic(
            "noise_dominates", d, h.noise_std, limit,
            "smooth more or record slower: the noise of the forcing targets hides the movement",
            f"dim {d}: noise_std {h.noise_std:.3g} is at its upper bound or not below "
            f"signal_std {h.signal_std:.3g}: the forcing targets are mostly noise",
        ))  # fmt: skip
    ratio = h.signal_std / h.noise_std
    if fit.at_lengthscale_floor and ratio > SHARP_RATIO:
        out.append(Diagnostic(
            "lengthscale_floor", d, h.lengthscale, float(fit.lengthscale_floor or 0.0),
            "raise [gp] max_basis, or smooth more if the sharpness is noise",
            f"dim {d}: lengthscale {h.lengthscale:.3g} is at the smallest the basis resolves "
            f"while signal_std / noise_std = {ratio:.3g} > {SHARP_RATIO:g}",
        ))  # fmt: skip
    return out


def diagnose_overshoot(table: PhaseTable, Y: np.ndarray, rest: bool = False) -> list[Diagnostic]:
    """|f| over the whole replay range against OVERSHOOT x max |Y| per dimension; Y (m, n);
    rest: the model was trained with the virtual rest (its fix does not suggest it again)."""
    out = []
    fix = (
        "record until the arm rests at its goal, or fix the lengthscale"
        if rest
        else "record until the arm rests at its goal, set [gp] rest_after_end = true, or fix "
        "the lengthscale"
    )
    peak = np.maximum(np.max(np.abs(Y), axis=0), QUIET_DIM * float(np.max(np.abs(Y))))
    f = np.max(np.abs(np.vstack([table.mean, table.tail_lo_mean, table.tail_hi_mean])), axis=0)
    for d in range(Y.shape[1]):
        if f[d] > OVERSHOOT * peak[d]:
            out.append(Diagnostic(
                "forcing_overshoot", d, float(f[d]), float(OVERSHOOT * peak[d]), fix,
                f"dim {d}: the forcing term reaches {f[d]:.3g}, {f[d] / max(peak[d], 1e-300):.2g} "
                f"x its largest target {peak[d]:.3g}",
            ))  # fmt: skip
    return out


def _smooth_less(demo: Demonstration) -> str:
    """The fix of an over-smoothed demonstration, for the route that smoothed it (never the
    setting in use): the fitted smoother (it left its time scale) or a filter window."""
    if demo.time_scale is not None:
        return 'smooth less: use [record] derivative = "central" (the fitted smoother was used)'
    return 'smooth less: lower [record] smooth_window or savgol_window, or use derivative = "auto"'


def diagnose_demos(demos: Sequence[Demonstration]) -> list[Diagnostic]:
    """Moving ends and over-smoothed recordings."""
    out = []
    for k, demo in enumerate(demos):
        moving, end, peak = ends_moving(demo.t, demo.xd)
        if moving:
            out.append(Diagnostic(
                "moving_end", -1, end, END_SPEED_FRACTION * peak,
                "record until the arm is at rest at its goal",
                f"demonstration {k + 1} ({demo.source}) ends moving at {end:.3g} unit/s, "
                f"{100 * end / max(peak, 1e-300):.0f} % of its peak speed",
            ))  # fmt: skip
        if demo.noise_std is not None and demo.smoothing_residual is not None:
            for d, (res, sd) in enumerate(zip(demo.smoothing_residual, demo.noise_std,
                                              strict=True)):  # fmt: skip
                if res > OVER_SMOOTHED * sd:
                    out.append(Diagnostic(
                        "over_smoothed", d, float(res), float(OVER_SMOOTHED * sd),
                        _smooth_less(demo),
                        f"demonstration {k + 1} ({demo.source}), dim {d}: the smoothed "
                        f"positions are {res:.3g} from the recorded ones (RMS), "
                        f"{res / max(sd, 1e-300):.2g} x the noise std {sd:.3g}",
                    ))  # fmt: skip
    return out
