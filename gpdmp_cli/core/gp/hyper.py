"""SE-kernel hyperparameters and their search space, shared by the exact and reduced-rank GP.

The hyperparameters of eq. (8) of [Fanger2016] (notation of ``core.gp.gp``): the length-scale l
[GP-input units], the signal std sigma_f and the noise std sigma_n [target units]; in a fit
they are searched as theta = log([l, sigma_f, sigma_n]) (natural logs of the stds, not of the
variances) within a box derived from the data (:func:`default_bounds`). Holds the container
:class:`Hyper`, the validators of the fit arguments, the data-derived bounds and start, and
:class:`SearchSpace`, the free parameters of one fit with their box. Errors are
:class:`~gpdmp_cli.errors.FitError`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace

import numpy as np

from gpdmp_cli.core.gp.gp_data import check_data, rms
from gpdmp_cli.errors import FitError

HYPER_NAMES = ("lengthscale", "signal_std", "noise_std")
"""Order of the hyperparameters in every length-3 vector of the GP modules."""


@dataclass(frozen=True)
class Hyper:
    """SE-kernel hyperparameters, eq. (8) of [Fanger2016].

    lengthscale: l [GP-input units]; signal_std: sigma_f [target units];
    noise_std: sigma_n [target units]. All finite and > 0.
    """

    lengthscale: float
    signal_std: float
    noise_std: float

    def __post_init__(self) -> None:
        for name in HYPER_NAMES:
            value = getattr(self, name)
            try:
                if isinstance(value, str | bytes | bool):
                    raise TypeError
                v = float(value)
            except (TypeError, ValueError):
                raise FitError(f"{name} must be a number, got {value!r}") from None
            if not (math.isfinite(v) and v > 0):
                raise FitError(f"{name} must be finite and > 0, got {value!r}")
            object.__setattr__(self, name, v)

    def as_log(self) -> np.ndarray:
        """theta (3,): log([l, sigma_f, sigma_n])."""
        return np.log([self.lengthscale, self.signal_std, self.noise_std])

    @classmethod
    def from_log(cls, theta: np.ndarray) -> Hyper:
        """Inverse of :meth:`as_log`; theta (3,)."""
        l, sf, sn = np.exp(np.asarray(theta, dtype=float))
        return cls(float(l), float(sf), float(sn))


def check_free(free: Iterable[bool] | np.ndarray | None) -> np.ndarray:
    """The (3,) bool mask over HYPER_NAMES of the free parameters; None means all free."""
    if free is None:
        return np.ones(3, dtype=bool)
    mask = np.asarray(free)
    if mask.shape != (3,) or mask.dtype != np.bool_:
        raise FitError(
            f"free must be a boolean mask of shape (3,) over {HYPER_NAMES}, got {free!r}"
        )
    return mask


def check_bounds(
    bounds: Mapping[str, tuple[float, float]], names: Iterable[str]
) -> dict[str, tuple[float, float]]:
    """{name: (low, high)} as floats for each of names, 0 < low <= high < inf."""
    out = {}
    for name in names:
        if name not in bounds:
            raise FitError(f"no bounds given for the free hyperparameter {name!r}")
        try:
            lo, hi = (float(v) for v in bounds[name])
        except (TypeError, ValueError):
            raise FitError(f"bounds of {name} must be (low, high), got {bounds[name]!r}") from None
        if not (0 < lo <= hi and math.isfinite(hi)):
            raise FitError(f"bounds of {name} must satisfy 0 < low <= high < inf, got {(lo, hi)}")
        out[name] = (lo, hi)
    return out


def check_fit_args(optimize: Iterable[str], restarts: object) -> np.ndarray:
    """Validate ``optimize`` and ``restarts`` of a fit; the (3,) bool mask of free parameters."""
    names = set(optimize)
    unknown = names - set(HYPER_NAMES)
    if unknown:
        raise FitError(
            f"cannot optimise unknown hyperparameter(s) {sorted(unknown)}; "
            f"choose from {list(HYPER_NAMES)}"
        )
    if isinstance(restarts, bool) or not isinstance(restarts, int | np.integer) or restarts < 0:
        raise FitError(f"restarts must be a whole number >= 0, got {restarts!r}")
    return np.array([name in names for name in HYPER_NAMES])


def _rms_scale(y: np.ndarray) -> float:
    """RMS(y) [target units], 1.0 if y is all zero."""
    scale = rms(y)
    return scale if scale > 0 else 1.0


def default_bounds(X: np.ndarray, y: np.ndarray) -> dict[str, tuple[float, float]]:
    """Data-derived hyperparameter bounds {name: (low, high)}, not tuned to any data set.

    X: (m,) inputs; y: (m,) targets. With scale = RMS(y) (1.0 if y is all zero) [target units]:

    - lengthscale [GP-input units] in [0.5 * median spacing of the sorted unique X,
      2 * (max X - min X)]: below about half the sample spacing neighbouring samples are
      uncorrelated and the GP explains everything as noise; beyond twice the data range the
      data see only the flat top of the kernel, and l trades off against sigma_f along a ridge.
      With fewer than two distinct inputs l is not identifiable: (1e-3, 1e3).
    - signal_std in [1e-3, 1e2] * scale: from a negligible signal to one far larger than the
      data (a long l with a large sigma_f mimics a low-order polynomial).
    - noise_std in [1e-6, 1] * scale: from near-interpolation (the jitter of
      :func:`~gpdmp_cli.core.gp.gp.posterior` takes over below that) to all-noise.

    The RMS, not the std, is the scale because the prior mean is zero (targets are only ever
    multiplied, never centred; see PAPER_NOTES).
    """
    X, y = check_data(X, y)
    scale = _rms_scale(y)
    u = np.unique(X)
    if u.size >= 2:
        ls = (0.5 * float(np.median(np.diff(u))), 2.0 * float(u[-1] - u[0]))
    else:
        ls = (1e-3, 1e3)
    return {
        "lengthscale": ls,
        "signal_std": (1e-3 * scale, 1e2 * scale),
        "noise_std": (1e-6 * scale, 1.0 * scale),
    }


def default_start(X: np.ndarray, y: np.ndarray, bounds: Mapping[str, tuple[float, float]]) -> Hyper:
    """Data-derived starting point, each value clipped into ``bounds`` (all three names needed).

    X: (m,) inputs; y: (m,) targets. l = (max X - min X) / 10 (geometric mean of its bounds if
    the range is zero), sigma_f = RMS(y), sigma_n = 1e-2 RMS(y) (RMS 1.0 if y is all zero).
    """
    X, y = check_data(X, y)
    b = check_bounds(bounds, HYPER_NAMES)
    scale = _rms_scale(y)
    rng = float(np.ptp(X))
    lo, hi = b["lengthscale"]
    l = rng / 10.0 if rng > 0 else math.sqrt(lo * hi)
    values = {"lengthscale": l, "signal_std": scale, "noise_std": 1e-2 * scale}
    return Hyper(**{k: min(max(v, b[k][0]), b[k][1]) for k, v in values.items()})


@dataclass(frozen=True)
class SearchSpace:
    """The free hyperparameters of one fit, their bounds and the start.

    start: the initial and, for the parameters not searched, final hyperparameters;
    names: the free ones, in HYPER_NAMES order; bounds: {name: (low, high)} for each of names,
    validated by :func:`check_bounds` [units of the parameter]. Built by :meth:`of`.
    """

    start: Hyper
    names: tuple[str, ...]
    bounds: Mapping[str, tuple[float, float]]

    @classmethod
    def of(
        cls, start: Hyper, optimize: Iterable[str], bounds: Mapping[str, tuple[float, float]]
    ) -> SearchSpace:
        """The space of ``optimize`` (checked by :func:`check_fit_args`) within ``bounds``."""
        names = tuple(n for n in HYPER_NAMES if n in optimize)
        return cls(start, names, check_bounds(bounds, names))

    @property
    def free(self) -> np.ndarray:
        """(3,) bool mask over HYPER_NAMES of the searched parameters."""
        return np.array([name in self.names for name in HYPER_NAMES])

    def with_bounds(self, name: str, low: float, high: float) -> SearchSpace:
        """The same space with the bounds of ``name`` replaced by (low, high)."""
        return replace(self, bounds={**self.bounds, name: (low, high)})

    def log_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(k,) log(low), (k,) log(high) of the free parameters, k = len(names)."""
        b = self.bounds
        return np.log([b[n][0] for n in self.names]), np.log([b[n][1] for n in self.names])

    def theta0(self) -> np.ndarray:
        """theta (3,) = log of start, its free entries clipped into the log bounds."""
        theta = self.start.as_log()
        theta[self.free] = np.clip(theta[self.free], *self.log_bounds())
        return theta

    def hyper_at(self, x: np.ndarray) -> Hyper:
        """Hyper with the free parameters exp(x) for x (k,), clipped into the bounds (exp of a
        log bound may miss the bound by an ulp), and the fixed ones taken from start as given,
        not through a log/exp round trip."""
        b = self.bounds
        fitted = {
            n: min(max(math.exp(v), b[n][0]), b[n][1]) for n, v in zip(self.names, x, strict=True)
        }
        return Hyper(**{n: fitted.get(n, getattr(self.start, n)) for n in HYPER_NAMES})
