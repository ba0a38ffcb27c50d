"""Offline preprocessing of a raw recording into a :class:`Demonstration`.

Sec. V-B of [Fanger2016]: after kinesthetic teaching the data "is processed offline [...]
This processing includes down sampling, smoothing using a moving average and the numerical
computation of the derivatives needed in (3)", and "data is only added to the training set if
at the time of its recording an external force is measured". The steps, in this order:

1. shift time to start at 0;
2. resample onto a uniform grid, t_j = j / rate (:func:`resample_uniform`), if a rate is given
   (or, for the Savitzky-Golay filter, at the mean recorded rate if the stamps are not
   uniform);
3. smooth and differentiate for x, x_dot, x_ddot of eq. (3): a centred moving average
   (:func:`moving_average`) and central differences (:func:`differentiate`), or a
   Savitzky-Golay filter (:func:`savgol_derivatives`, noise-robust);
4. mark as training samples those with an external force above a threshold, with hysteresis
   (:func:`hysteresis_mask`; without hysteresis :func:`force_mask`);
5. trim the idle start and end, where the tool does not move (:func:`idle_bounds`), if asked;
6. drop training segments shorter than ``min_segment`` (:func:`drop_short_segments`).

Samples outside the mask stay in the demonstration (the trajectory and its goal are still
needed); only the mask says which ones the regressor learns from.
:func:`process_recording_report` also returns what each step did (:class:`ProcessReport`).

Shapes: T samples, n position dimensions, k force components. Pure numpy and scipy; arrays in,
arrays out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np

from gpdmp_cli.core.demo import Demonstration
from gpdmp_cli.errors import RecordingError

MAX_RESAMPLED = 5_000_000
"""Most samples :func:`resample_uniform` produces (83 min at 1 kHz); more means a wrong unit."""

_GRID_RTOL = 1e-9  # a span of 9.999999999 s at 10 Hz still gets its sample at t = 10 s

SAVGOL_WINDOW = 0.2
"""Default Savitzky-Golay window [s] (``[record] savgol_window`` unset)."""

UNIFORM_RTOL = 1e-3
"""Largest relative deviation of a sample interval from the mean for which stamps count as
uniform (the Savitzky-Golay filter needs a uniform grid; otherwise the data are resampled)."""

IDLE_FRACTION = 0.02
"""Default idle speed as a fraction of the peak tool speed (``[record] idle_speed`` unset)."""

TRIM_MARGIN = 5
"""Samples kept before the first and after the last non-idle sample by the idle trim."""


DERIVATIVES = ("central", "savgol")
"""How positions are differentiated: moving average + central differences, or Savitzky-Golay."""


class RecordSettings(Protocol):
    """What the preprocessing reads (``config.RecordConfig`` is one): rate [Hz] (None: keep
    the recorded samples); smooth_window [s]; derivative (one of DERIVATIVES); savgol_window
    [s] (None: SAVGOL_WINDOW) and savgol_order; force_threshold, hysteresis [N]; min_segment
    [s]; trim_idle and idle_speed [unit/s] (None: IDLE_FRACTION of the peak speed)."""

    @property
    def rate(self) -> float | None: ...
    @property
    def smooth_window(self) -> float: ...
    @property
    def derivative(self) -> str: ...
    @property
    def savgol_window(self) -> float | None: ...
    @property
    def savgol_order(self) -> int: ...
    @property
    def force_threshold(self) -> float: ...
    @property
    def hysteresis(self) -> float: ...
    @property
    def min_segment(self) -> float: ...
    @property
    def trim_idle(self) -> bool: ...
    @property
    def idle_speed(self) -> float | None: ...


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


def force_mask(
    force: np.ndarray | None, threshold: float, n_samples: int | None = None
) -> np.ndarray:
    """Training-sample mask: True where the external force norm exceeds ``threshold``.

    force: (T, k) (or (T,)) external force [N], or None when the recording has none.
    threshold: [N]; the comparison is strict, ||f|| > threshold.
    n_samples: T, needed only when ``force`` is None (the mask is then all True).

    Returns (T,) bool.
    """
    if force is None:
        if n_samples is None:
            raise ValueError("force_mask needs n_samples when force is None")
        return np.ones(int(n_samples), dtype=np.bool_)
    f = np.asarray(force, dtype=np.float64)
    f = f.reshape(f.shape[0], -1)
    return np.asarray(np.linalg.norm(f, axis=1) > threshold, dtype=np.bool_)


def hysteresis_mask(force_norm: np.ndarray, threshold: float, hysteresis: float) -> np.ndarray:
    """Force filter with hysteresis (a Schmitt trigger) on the force norm.

    force_norm: (T,) external force norm [N]. threshold [N]: a sample switches the filter on
    when ||f|| > threshold. hysteresis [N] (>= 0): once on, it stays on while
    ||f|| > threshold - hysteresis and switches off at the first sample with
    ||f|| <= threshold - hysteresis. It starts off. With hysteresis = 0 this is
    :func:`force_mask`, ||f|| > threshold.

    Returns (T,) bool. O(T): the last switching event before each sample, by a running maximum.
    """
    f = np.asarray(force_norm, dtype=np.float64).reshape(-1)
    on = f > threshold
    if hysteresis <= 0:
        return on
    off = f <= threshold - hysteresis
    event = on | off  # samples that set the state; in between the state is held
    idx = np.where(event, np.arange(f.shape[0]), -1)
    last = np.maximum.accumulate(idx)
    state = np.zeros(f.shape[0], dtype=np.bool_)
    seen = last >= 0
    state[seen] = on[last[seen]]
    return state


def mask_segments(mask: np.ndarray) -> np.ndarray:
    """Runs of True in mask (T,) -> (S, 2) int array of [first, last] indices (inclusive)."""
    m = np.asarray(mask, dtype=np.bool_).astype(np.int8)
    d = np.diff(np.concatenate([[0], m, [0]]))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return np.column_stack([starts, ends]).astype(np.int64).reshape(-1, 2)


def drop_short_segments(
    t: np.ndarray, mask: np.ndarray, min_segment: float
) -> tuple[np.ndarray, int]:
    """Remove training segments that last less than ``min_segment``.

    t: (T,) sample times [s]. mask: (T,) bool. min_segment [s]: a segment [i, j] (a run of
    True) lasts t[j] - t[i], from its first to its last sample; it is kept if that is
    >= min_segment. Returns ``(mask (T,) bool, number of segments dropped)``.
    """
    mask = np.asarray(mask, dtype=np.bool_).copy()
    if min_segment <= 0:
        return mask, 0
    seg = mask_segments(mask)
    short = (t[seg[:, 1]] - t[seg[:, 0]]) < min_segment
    for i, j in seg[short]:
        mask[i : j + 1] = False
    return mask, int(short.sum())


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


def idle_bounds(
    speed: np.ndarray, idle_speed: float, margin: int = TRIM_MARGIN
) -> tuple[int, int] | None:
    """First and last sample (inclusive) to keep when trimming the idle start and end.

    speed: (T,) tool speed [unit/s]. idle_speed [unit/s]: a sample is idle when its speed is
    <= idle_speed. margin: idle samples kept on each side of the moving part.

    Returns ``(first, last)``, or None when no sample moves faster than idle_speed (then
    nothing is trimmed: the trim never removes everything).
    """
    moving = np.flatnonzero(speed > idle_speed)
    if moving.size == 0:
        return None
    T = speed.shape[0]
    return max(int(moving[0]) - margin, 0), min(int(moving[-1]) + margin, T - 1)


def smoothing_window(smooth_window: float, rate: float, n_samples: int) -> int:
    """Moving-average width [samples] for ``smooth_window`` [s] at ``rate`` [Hz]: the duration
    rounded (half up) to whole samples, made odd; 1 means no smoothing. Capped at 2T + 1, beyond
    which every sample's window is already the widest the edges allow."""
    if smooth_window <= 0:
        return 1
    w = min(smooth_window * rate, 2.0 * n_samples + 1)
    k = max(math.floor(w + 0.5), 1)
    return k if k % 2 == 1 else k + 1


def _check_arrays(
    t: np.ndarray, x: np.ndarray, force: np.ndarray | None, source: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    t = np.asarray(t, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    if t.ndim != 1 or t.shape[0] < 2:
        raise RecordingError(f"{source}: need at least 2 samples, got t of shape {t.shape}")
    if x.ndim != 2 or x.shape[0] != t.shape[0]:
        raise RecordingError(f"{source}: positions must be ({t.shape[0]}, n), got {x.shape}")
    if force is not None:
        force = np.asarray(force, dtype=np.float64)
        if force.ndim == 1:
            force = force[:, None]
        if force.ndim != 2 or force.shape[0] != t.shape[0]:
            raise RecordingError(f"{source}: force must be ({t.shape[0]}, k), got {force.shape}")
    for name, a in (("t", t), ("positions", x), ("force", force)):
        if a is not None and not np.all(np.isfinite(a)):
            raise RecordingError(f"{source}: NaN or infinite values in {name}")
    if not np.all(np.diff(t) > 0):
        raise RecordingError(f"{source}: time must be strictly increasing")
    return t, x, force


@dataclass(frozen=True)
class ProcessReport:
    """What :func:`process_recording_report` did to one recording.

    n_in: samples in; span [s] and rate_in [Hz] (mean) of the input; rate [Hz]: the uniform
    grid the data were resampled onto, or None (kept as recorded); derivative: "central" or
    "savgol"; window [samples]: of the moving average (1: none) or of the Savitzky-Golay filter;
    trimmed: (start, end) [s] of idle time cut off, or None when trim_idle is off; t_offset [s]:
    recording time of the demonstration's first sample (t = 0); segments: training segments
    [first, last sample time] in recording time [s]; n_short: segments dropped as shorter than
    min_segment; n_training, n_out: training samples and samples of the demonstration; notes:
    anything else worth saying (one short sentence each).
    """

    n_in: int
    span: float
    rate_in: float
    rate: float | None
    derivative: str
    window: int
    trimmed: tuple[float, float] | None
    t_offset: float
    segments: tuple[tuple[float, float], ...]
    n_short: int
    n_training: int
    n_out: int
    notes: tuple[str, ...] = ()


def _resample(
    t: np.ndarray, x: np.ndarray, force: np.ndarray | None, rate: float, source: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    try:
        t_new, x = resample_uniform(t, x, rate)
        if force is not None:
            force = resample_uniform(t, force, rate)[1]
    except RecordingError as exc:
        raise RecordingError(f"{source}: {exc}") from None
    return t_new, x, force


def _nothing_left(
    source: str, cfg: RecordSettings, force: np.ndarray, why: str, n_segments: int, longest: float
) -> RecordingError:
    if why == "threshold":
        f_max = float(np.max(np.linalg.norm(force, axis=1)))
        where = f" after resampling to {cfg.rate:g} Hz" if cfg.rate is not None else ""
        return RecordingError(
            f"{source}: nothing is left after filtering: no sample has a force norm above "
            f"force_threshold = {cfg.force_threshold:g} N (the largest{where} is {f_max:.4g} N); "
            f"lower [record] force_threshold below {f_max:.4g} N or check the force columns"
        )
    if why == "trim":
        return RecordingError(
            f"{source}: nothing is left after filtering: the force is above force_threshold "
            f"= {cfg.force_threshold:g} N only in the idle start or end that trim_idle removed; "
            "set [record] trim_idle = false or a lower idle_speed"
        )
    return RecordingError(
        f"{source}: nothing is left after filtering: all {n_segments} training segment(s) are "
        f"shorter than min_segment = {cfg.min_segment:g} s (the longest lasts {longest:.4g} s); "
        f"lower [record] min_segment below {longest:.4g} s"
    )


def process_recording_report(
    t: np.ndarray,
    x: np.ndarray,
    force: np.ndarray | None,
    cfg: RecordSettings,
    source: str,
) -> tuple[Demonstration, ProcessReport]:
    """Raw recording -> (:class:`Demonstration`, :class:`ProcessReport`), the pipeline of the
    module docstring.

    t: (T,) strictly increasing sample times [s]. x: (T, n) positions [unit].
    force: (T, k) external force [N] or None (then every sample is a training sample).
    cfg: ``rate`` [Hz] (None: keep the samples as recorded); ``derivative`` "central" with
        ``smooth_window`` [s] (0: none; round(smooth_window * rate) samples, made odd, with the
        mean recorded rate when ``rate`` is None) or "savgol" with ``savgol_window`` [s] (None:
        0.2 s) and ``savgol_order``; ``force_threshold`` [N], ``hysteresis`` [N],
        ``min_segment`` [s]; ``trim_idle`` and ``idle_speed`` [unit/s] (None: 2 % of the peak
        tool speed).
    source: the recording's name, for messages and provenance.

    The demonstration's time starts at 0 at its first sample (after the idle trim). Raises
    RecordingError when nothing is left for training, or the data cannot be processed.
    """
    t, x, force = _check_arrays(t, x, force, source)
    t = t - t[0]
    n_in, span, rate_in = t.shape[0], float(t[-1]), mean_rate(t)
    notes: list[str] = []
    rate: float | None = None
    if cfg.rate is not None:
        t, x, force = _resample(t, x, force, cfg.rate, source)
        rate = float(cfg.rate)
    elif cfg.derivative == "savgol" and not is_uniform(t):
        t, x, force = _resample(t, x, force, rate_in, source)
        rate = rate_in
        notes.append(
            f"resampled to the mean rate {rate_in:.6g} Hz: the Savitzky-Golay filter needs "
            "uniform stamps"
        )
    grid_rate = rate if rate is not None else rate_in
    with np.errstate(all="ignore"):  # checked just below
        if cfg.derivative == "savgol":
            if cfg.smooth_window > 0:
                notes.append("smooth_window is not used with derivative = savgol")
            window_s = SAVGOL_WINDOW if cfg.savgol_window is None else cfg.savgol_window
            x, xd, xdd, window = savgol_derivatives(t, x, window_s, cfg.savgol_order, source)
        else:
            window = smoothing_window(cfg.smooth_window, grid_rate, t.shape[0])
            x = moving_average(x, window)
            xd, xdd = differentiate(t, x)
    if not (np.all(np.isfinite(xd)) and np.all(np.isfinite(xdd))):
        raise RecordingError(
            f"{source}: the derivatives overflow; check the time column (seconds, "
            "no nearly equal time stamps) and the position values"
        )
    if force is None:
        mask = np.ones(t.shape[0], dtype=np.bool_)
    else:
        mask = hysteresis_mask(np.linalg.norm(force, axis=1), cfg.force_threshold, cfg.hysteresis)
        if not mask.any():
            raise _nothing_left(source, cfg, force, "threshold", 0, 0.0)
    trimmed: tuple[float, float] | None = None
    t_offset = 0.0
    if cfg.trim_idle:
        speed = np.linalg.norm(xd, axis=1)
        idle = cfg.idle_speed if cfg.idle_speed is not None else IDLE_FRACTION * float(speed.max())
        bounds = idle_bounds(speed, idle) if speed.max() > 0 else None
        if bounds is None:
            notes.append(f"idle not trimmed: the tool never moves faster than {idle:.4g} unit/s")
            trimmed = (0.0, 0.0)
        else:
            i0, i1 = bounds
            trimmed = (float(t[i0]), float(t[-1] - t[i1]))
            t_offset = float(t[i0])
            sl = slice(i0, i1 + 1)
            t, x, xd, xdd, mask = t[sl] - t[i0], x[sl], xd[sl], xdd[sl], mask[sl]
            force = None if force is None else force[sl]
            if force is not None and not mask.any():
                raise _nothing_left(source, cfg, force, "trim", 0, 0.0)
    n_short = 0
    if force is not None:  # without force every sample is training data: no segments to drop
        seg = mask_segments(mask)
        mask, n_short = drop_short_segments(t, mask, cfg.min_segment)
        if not mask.any():
            longest = float(np.max(t[seg[:, 1]] - t[seg[:, 0]]))
            raise _nothing_left(source, cfg, force, "min_segment", seg.shape[0], longest)
    seg = mask_segments(mask)
    report = ProcessReport(
        n_in=n_in,
        span=span,
        rate_in=rate_in,
        rate=rate,
        derivative=cfg.derivative,
        window=window,
        trimmed=trimmed,
        t_offset=t_offset,
        segments=tuple((float(t[i]) + t_offset, float(t[j]) + t_offset) for i, j in seg),
        n_short=n_short,
        n_training=int(mask.sum()),
        n_out=int(t.shape[0]),
        notes=tuple(notes),
    )
    demo = Demonstration(t=t, x=x, xd=xd, xdd=xdd, mask=mask, force=force, source=source)
    return demo, report


def process_recording(
    t: np.ndarray,
    x: np.ndarray,
    force: np.ndarray | None,
    cfg: RecordSettings,
    source: str,
) -> Demonstration:
    """Raw recording -> :class:`Demonstration`: :func:`process_recording_report` without the
    report (same arguments, same errors)."""
    return process_recording_report(t, x, force, cfg, source)[0]
