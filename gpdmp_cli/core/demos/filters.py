"""Resampling, smoothing and differentiation of sampled positions: the classic steps
(moving average + central differences, Savitzky-Golay) of the preprocessing; the
noise-aware default is ``core.demos.smoothing``. Shapes: T samples, k columns. Arrays in,
arrays out.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from gpdmp_cli.errors import RecordingError

MAX_RESAMPLED = 5_000_000
"""Most samples :func:`resample_uniform` produces (83 min at 1 kHz); more means a wrong unit."""


_GRID_RTOL = 1e-9  # a span of 9.999999999 s at 10 Hz still gets its sample at t = 10 s

SAVGOL_WINDOW = 0.2
"""Default Savitzky-Golay window [s] (``[record] savgol_window`` unset)."""

UNIFORM_RTOL = 1e-3
"""Largest relative deviation of a sample interval from the mean for which stamps count as
uniform (the Savitzky-Golay filter needs a uniform grid; otherwise the data are resampled)."""


def mean_rate(t: np.ndarray) -> float:
    """Mean sampling rate [Hz] of sample times ``t`` (T,) [s]: (T - 1) / (t[-1] - t[0])."""
    span = float(t[-1] - t[0])
    return (t.shape[0] - 1) / span if span > 0 else math.inf


def resample_uniform(
    t: np.ndarray, values: np.ndarray, rate: float
) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation onto the uniform grid t0 + j / rate that covers [t0, t_end].

    t: (T,) strictly increasing sample times [s].
    values: (T, k) (or (T,)) samples at ``t``.
    rate: target sampling rate [Hz].

    Returns ``(t_new (M,), values_new (M, k))`` with M = floor((t_end - t0) * rate) + 1, so the
    grid never extends past t_end (but for a rounding tolerance of 1e-9 relative, where the last
    value is held). Raises RecordingError if M < 2 or M > MAX_RESAMPLED.
    """
    t = np.asarray(t, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    if not (rate > 0 and math.isfinite(rate)):
        raise RecordingError(f"the resampling rate must be a finite number > 0 Hz, got {rate!r}")
    span = float(t[-1] - t[0])
    steps = span * rate * (1.0 + _GRID_RTOL)
    if not math.isfinite(steps) or steps + 1 > MAX_RESAMPLED:
        raise RecordingError(
            f"resampling a recording of {span:.6g} s at {rate:g} Hz would give more than "
            f"{MAX_RESAMPLED} samples; is the time column in seconds?"
        )
    m = math.floor(steps) + 1
    if m < 2:
        raise RecordingError(
            f"the recording lasts only {span:.6g} s: at rate = {rate:g} Hz that leaves fewer than "
            "2 samples; raise [record] rate or leave it unset to keep the recorded rate"
        )
    t_new = t[0] + np.arange(m) / rate
    if v.ndim == 1:
        return t_new, np.interp(t_new, t, v)
    out = np.empty((m, *v.shape[1:]), dtype=np.float64)
    flat_in = v.reshape(v.shape[0], -1)
    flat_out = out.reshape(m, -1)
    for j in range(flat_in.shape[1]):
        flat_out[:, j] = np.interp(t_new, t, flat_in[:, j])
    return t_new, out


def moving_average(x: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average along axis 0, with no phase shift.

    x: (T, k) (or (T,)) samples, uniformly spaced for the average to be one in time.
    window: odd width [samples]; 1 returns a copy. Half-width h = window // 2.

    Sample i is the mean of x[i - w_i : i + w_i + 1] with w_i = min(h, i, T - 1 - i): the window
    shrinks symmetrically at the edges, so the first and last samples (start and goal) are kept
    exactly and a linear ramp passes through unchanged everywhere. O(T) with a cumulative sum.
    Raises ValueError for an even or non-positive window (a programming error).
    """
    if isinstance(window, bool) or int(window) != window or window < 1 or window % 2 == 0:
        raise ValueError(
            f"moving_average window must be an odd number of samples >= 1, got {window}"
        )
    x = np.asarray(x, dtype=np.float64)
    T = x.shape[0]
    h = int(window) // 2
    if h == 0 or T < 3:
        return x.copy()
    i = np.arange(T)
    w = np.minimum(np.minimum(i, T - 1 - i), h)
    x0 = x[0]
    # cumulative sum of x - x0: smaller partial sums, so less round-off in the differences
    c = np.concatenate([np.zeros((1, *x.shape[1:])), np.cumsum(x - x0, axis=0)])
    count = (2 * w + 1).reshape((T,) + (1,) * (x.ndim - 1))
    out = (c[i + w + 1] - c[i - w]) / count + x0
    out[0] = x[0]
    out[-1] = x[-1]
    return out


def differentiate(t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First and second time derivatives by finite differences.

    t: (T,) strictly increasing sample times [s], uniform or not.
    x: (T, n) positions [unit].

    Returns ``(xd [unit/s], xdd [unit/s^2])``, both (T, n): ``np.gradient`` (second-order central
    differences, second-order one-sided at the edges), applied to x and then to xd. It is exact
    for a quadratic on any grid. With T = 2 the edges fall back to first order (xdd = 0).
    """
    t = np.asarray(t, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    order: Literal[1, 2] = 2 if t.shape[0] >= 3 else 1
    xd: np.ndarray = np.gradient(x, t, axis=0, edge_order=order)
    xdd: np.ndarray = np.gradient(xd, t, axis=0, edge_order=order)
    return xd, xdd


def is_uniform(t: np.ndarray, rtol: float = UNIFORM_RTOL) -> bool:
    """True if every interval of t (T,) [s] is within rtol of the mean interval."""
    dt = np.diff(t)
    mean = (t[-1] - t[0]) / max(t.shape[0] - 1, 1)
    return bool(np.all(np.abs(dt - mean) <= rtol * mean))


def savgol_samples(window: float, rate: float) -> int:
    """Savitzky-Golay window [samples] for ``window`` [s] at ``rate`` [Hz]: rounded (half up),
    made odd (even + 1)."""
    k = max(math.floor(window * rate + 0.5), 1)
    return k if k % 2 == 1 else k + 1


def savgol_derivatives(
    t: np.ndarray, x: np.ndarray, window: float, order: int, source: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Smoothed position, velocity and acceleration by a Savitzky-Golay filter.

    t: (T,) uniformly spaced sample times [s]. x: (T, n) positions [unit]. window [s]: the
    filter window, :func:`savgol_samples` at the mean rate; order: polynomial order (2..7).

    Returns ``(x_s, xd [unit/s], xdd [unit/s^2], window [samples])``, each array (T, n):
    ``scipy.signal.savgol_filter`` with deriv = 0, 1, 2 and delta = the sample interval
    (mode "interp": the edge windows are fitted by one polynomial each). Raises
    RecordingError if the window is not longer than the order, or longer than the recording.
    """
    from scipy.signal import savgol_filter  # lazily: importing scipy.signal takes ~0.5 s

    T = t.shape[0]
    dt = float(t[-1] - t[0]) / (T - 1)
    w = savgol_samples(window, 1.0 / dt)
    if w <= order:
        need = order + 1 if (order + 1) % 2 == 1 else order + 2
        raise RecordingError(
            f"{source}: savgol_window = {window:g} s is {w} sample(s) at {1.0 / dt:.4g} Hz, but "
            f"a Savitzky-Golay filter of order {order} needs at least {need}: raise [record] "
            f"savgol_window to {need * dt:.3g} s or more, or lower savgol_order"
        )
    if w > T:
        raise RecordingError(
            f"{source}: the recording is too short for the Savitzky-Golay filter: {T} samples "
            f"({(T - 1) * dt:.4g} s), but savgol_window = {window:g} s needs {w}; lower "
            '[record] savgol_window or use derivative = "central"'
        )
    out = [savgol_filter(x, w, order, deriv=d, delta=dt, axis=0, mode="interp") for d in (0, 1, 2)]
    return out[0], out[1], out[2], w


def smoothing_window(smooth_window: float, rate: float, n_samples: int) -> int:
    """Moving-average width [samples] for ``smooth_window`` [s] at ``rate`` [Hz]: the duration
    rounded (half up) to whole samples, made odd; 1 means no smoothing. Capped at 2T + 1, beyond
    which every sample's window is already the widest the edges allow."""
    if smooth_window <= 0:
        return 1
    w = min(smooth_window * rate, 2.0 * n_samples + 1)
    k = max(math.floor(w + 0.5), 1)
    return k if k % 2 == 1 else k + 1
