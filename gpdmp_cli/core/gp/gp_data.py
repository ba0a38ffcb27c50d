"""Validators of GP training data, shared by the exact (``core.gp.gp``) and the reduced-rank
(``core.gp.hilbert``) GP.

X (m,) inputs [GP-input units], y (m,) targets [target units], extra (m,) per-sample noise
variances beyond sigma_n^2 [target units^2]. Each validator returns float64 copies and raises
:class:`~gpdmp_cli.errors.FitError` with a message that says how to fix the input; and
:func:`rms`, the targets' scale that bounds, starts and spectral cutoffs are derived from.
"""

from __future__ import annotations

import numpy as np

from gpdmp_cli.errors import FitError


def check_data(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Validate and copy training data: X (m,), y (m,), m >= 1, finite."""
    try:
        X = np.array(X, dtype=float)
        y = np.array(y, dtype=float)
    except (TypeError, ValueError) as e:
        raise FitError(f"GP inputs and targets must be real numbers: {e}") from None
    if X.ndim != 1:
        raise FitError(
            f"GP inputs X must be 1-D (m,), got shape {X.shape}; pass X.ravel() for one column"
        )
    if y.ndim != 1:
        raise FitError(f"GP targets y must be 1-D (m,), got shape {y.shape}; fit one GP per column")
    if X.shape != y.shape:
        raise FitError(
            f"GP inputs and targets differ in length: X has {X.shape[0]}, y has {y.shape[0]}"
        )
    if X.shape[0] == 0:
        raise FitError("GP needs at least one training sample, got m = 0")
    for name, v in (("X", X), ("y", y)):
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise FitError(
                f"GP {'inputs' if name == 'X' else 'targets'} {name} contain {bad.size} "
                f"non-finite value(s) (NaN or inf), first at index {bad[0]}; "
                "drop or interpolate those samples"
            )
    return X, y


def rms(y: np.ndarray) -> float:
    """Root mean square of the targets y (m,) [target units]; 0 for all-zero y. The scale of
    data under a zero-mean prior (targets are multiplied, never centred)."""
    return float(np.sqrt(np.mean(y * y)))


def check_extra(extra: np.ndarray | None, m: int) -> np.ndarray | None:
    """Validate and copy per-sample extra noise variances: None, or (m,) finite values >= 0."""
    if extra is None:
        return None
    e = np.array(extra, dtype=float).reshape(-1)
    if e.shape != (m,) or not np.all(np.isfinite(e)) or np.any(e < 0):
        raise FitError(f"extra noise variances must be (m,) = ({m},) finite values >= 0")
    return e
