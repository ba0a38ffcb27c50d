"""The Dirichlet sine basis of the reduced-rank GP and how far it reaches.

Notation of ``core.gp.hilbert``. Holds the reaches (in length-scales beyond the data) of the fit
and of a posterior, the spectral cutoff w_M l, :class:`Basis` (the interval, the frequencies
w_j and the square root s of the SE spectral density at them) and the bases of a fit
(:func:`make_basis`) and of a posterior (:func:`posterior_basis`); and the rule that beyond
TAIL_LENGTHSCALES a posterior is its prior (:func:`prior_beyond_tails`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gpdmp_cli.core.gp.hyper import Hyper
from gpdmp_cli.core.gp.kernel import LOG_2PI
from gpdmp_cli.errors import FitError

#: Length-scales of basis interval beyond the data (fit) [length-scales]: the kernel error at
#: the data is then ~ exp(-2 REACH^2) ~ 2e-22.
REACH = 5.0
#: How many length-scales beyond the data a posterior is tabulated (the predictor table's
#: reach, ``core.gp.predictor``) and beyond which it is the prior, mean 0 and V = sigma_f^2:
#: exact there to ~exp(-W^2/2) ~ 2e-22 for W = 10.
TAIL_LENGTHSCALES = 10.0
#: Length-scales beyond the data the posterior's interval covers: the table's reach plus REACH,
#: so that the Dirichlet basis, which errs near its ends, is as far from the last table node as
#: it is from the data in a fit.
PREDICT_REACH = TAIL_LENGTHSCALES + REACH


def spectral_cutoff(m: int, signal_hi: float, noise_lo: float, eps: float = 1e-3) -> float:
    """w_M l, the highest basis frequency in units of 1 / l, for m samples.

    The features dropped above w_M carry prior variance S(w) per unit frequency; m samples
    see at most m sqrt(2 pi) sigma_f^2 exp(-c^2 / 2) of it [target units^2], which is kept
    below eps * noise_lo^2 for the largest sigma_f (signal_hi) and the smallest sigma_n
    (noise_lo) the fit may reach: c = sqrt(2 ln(m sqrt(2 pi) (signal_hi / noise_lo)^2 / eps)),
    at least 6 (then the dropped prior variance is < 2e-9 sigma_f^2 anywhere). Callers pass
    signal_hi >= RMS of the targets too: data far larger than sigma_f (a misfit fixed
    sigma_f) stretch the prior and magnify the dropped part.
    """
    if not (m >= 1 and signal_hi > 0 and noise_lo > 0 and eps > 0):
        raise FitError(
            f"spectral_cutoff needs m >= 1 and positive scales, got {m}, "
            f"{signal_hi}, {noise_lo}, {eps}"
        )
    ratio = 2.0 * math.log(signal_hi / noise_lo)
    arg = math.log(m * math.sqrt(2.0 * math.pi) / eps) + ratio
    return max(6.0, math.sqrt(2.0 * max(arg, 0.0)))


@dataclass(frozen=True)
class Basis:
    """M Dirichlet sine features on [centre - half_width, centre + half_width] [GP-input units]."""

    centre: float
    half_width: float
    n: int

    def __post_init__(self) -> None:
        if not (math.isfinite(self.centre) and self.half_width > 0 and self.n >= 1):
            raise FitError(
                f"invalid basis: centre {self.centre}, half-width {self.half_width}, "
                f"{self.n} functions"
            )

    @property
    def omega(self) -> np.ndarray:
        """(M,) frequencies w_j = pi j / (2 L) [1 / GP-input units]."""
        return np.pi * np.arange(1, self.n + 1) / (2.0 * self.half_width)

    def angle(self, x: np.ndarray) -> np.ndarray:
        """theta(x) = pi (x - c + L) / (2 L) for x (q,)."""
        return (np.asarray(x, dtype=float) - self.centre + self.half_width) * (
            np.pi / (2.0 * self.half_width)
        )

    def sqrt_spectrum(self, hyper: Hyper) -> np.ndarray:
        """s (M,) = sqrt(S(w_j)) for the SE kernel with these hyperparameters."""
        l = hyper.lengthscale
        wl = self.omega * l
        log_s = math.log(hyper.signal_std) + 0.25 * LOG_2PI + 0.5 * math.log(l) - 0.25 * wl * wl
        return np.exp(log_s)


def make_basis(x_lo: float, x_hi: float, lengthscale: float, reach: float, cutoff: float) -> Basis:
    """The basis for inputs in [x_lo, x_hi]: reach [GP-input units] of margin either side, and
    frequencies up to cutoff / lengthscale."""
    centre = 0.5 * (x_lo + x_hi)
    half = 0.5 * (x_hi - x_lo) + reach
    n = max(1, math.ceil(2.0 * half * cutoff / (math.pi * lengthscale)))
    return Basis(centre, half, n)


def posterior_basis(X: np.ndarray, hyper: Hyper, cutoff: float) -> Basis:
    """The basis of a posterior: data +- PREDICT_REACH length-scales, frequencies to cutoff/l."""
    l = hyper.lengthscale
    return make_basis(float(np.min(X)), float(np.max(X)), l, PREDICT_REACH * l, cutoff)


def beyond_tails(x: np.ndarray, x_lo: float, x_hi: float, lengthscale: float) -> np.ndarray:
    """(q,) bool: inputs x (q,) more than TAIL_LENGTHSCALES length-scales outside the data
    range [x_lo, x_hi] [GP-input units]."""
    tail = TAIL_LENGTHSCALES * lengthscale
    return (x < x_lo - tail) | (x > x_hi + tail)


def prior_beyond_tails(
    out: list[np.ndarray], x: np.ndarray, x_lo: float, x_hi: float, hyper: Hyper
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Mean, dmean/dx, V, dV/dx (each (q,), ``out`` in that order, changed in place) with the
    prior (0, 0, sigma_f^2, 0) at the inputs x (q,) :func:`beyond_tails` the data, where the
    prior is exact to ~exp(-50) and a basis, closer to its ends, is not; V clipped at >= 0."""
    outside = beyond_tails(x, x_lo, x_hi, hyper.lengthscale)
    if outside.any():
        out[0][outside] = out[1][outside] = out[3][outside] = 0.0
        out[2][outside] = hyper.signal_std**2
    np.maximum(out[2], 0.0, out=out[2])
    return out[0], out[1], out[2], out[3]
