"""Offline preprocessing of a raw recording into a :class:`Demonstration`.

Sec. V-B of [Fanger2016]: after kinesthetic teaching the data "is processed offline [...]
This processing includes down sampling, smoothing using a moving average and the numerical
computation of the derivatives needed in (3)", and "data is only added to the training set if
at the time of its recording an external force is measured". The steps, in this order:

1. shift time to start at 0;
2. resample onto a uniform grid, t_j = j / rate (:func:`resample_uniform`), if a rate is given
   (or, for the Savitzky-Golay filter, at the mean recorded rate if the stamps are not
   uniform); by default every recorded sample is kept;
3. smooth and differentiate for x, x_dot, x_ddot of eq. (3): by default ("auto") a Kalman
   smoother whose noise level and smoothness are fitted to the recording itself
   (``core.demos.smoothing``: the same movement at 10 Hz or 1 kHz gives the same derivatives) or
   central differences on the samples as recorded, whichever gives x'' that agree better
   between the recording's even and odd samples (``core.demos.route_choice``); or a
   centred moving average (:func:`moving_average`) and central differences
   (:func:`differentiate`), or a Savitzky-Golay filter (:func:`savgol_derivatives`);
4. mark as training samples those with an external force above a threshold, with hysteresis
   (:func:`hysteresis_mask`; without hysteresis :func:`force_mask`);
5. trim the idle start and end, where the tool does not move (:func:`idle_bounds`), if asked;
6. drop training segments shorter than ``min_segment`` (:func:`drop_short_segments`).

An orientation (unit quaternions, ``core.demos.quaternion``), when the recording has one, is
made sign-continuous, resampled with the positions in step 2 (normalised linear interpolation
between the same two neighbours with the same weights as the positions: the sign continuity
keeps the neighbours within 180° of each other in 4-D, so the chord never passes near 0) and
sliced with them in step 5; it is not smoothed (it does not train yet).

Samples outside the mask stay in the demonstration (the trajectory and its goal are still
needed); only the mask says which ones the regressor learns from.
:func:`process_recording_report` also returns what each step did (:class:`ProcessReport`).

Shapes: T samples, n position dimensions, k force components. Pure numpy and scipy; arrays in,
arrays out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.core.demos.filters import (
    MAX_RESAMPLED,
    SAVGOL_WINDOW,
    UNIFORM_RTOL,
    differentiate,
    is_uniform,
    mean_rate,
    moving_average,
    resample_uniform,
    savgol_derivatives,
    savgol_samples,
    smoothing_window,
)
from gpdmp_cli.core.demos.quality import (
    END_SPEED_FRACTION,
    END_WINDOW_FRACTION,
    END_WINDOW_SAMPLES,
    NOISE_ONLY_RANGE,
    ends_moving,
    quality_warnings,
)
from gpdmp_cli.core.demos.quaternion import normalised, sign_continuous
from gpdmp_cli.core.demos.route_choice import RouteChoice, choose_route
from gpdmp_cli.core.demos.segments import (
    IDLE_FRACTION,
    TRIM_MARGIN,
    drop_short_segments,
    force_mask,
    hysteresis_mask,
    idle_bounds,
    mask_segments,
)
from gpdmp_cli.core.demos.smoothing import noise_levels, smooth_derivatives
from gpdmp_cli.errors import RecordingError

__all__ = [  # the steps, re-exported where the module docstring names them; the quality checks
    "DERIVATIVES",
    "END_SPEED_FRACTION",
    "END_WINDOW_FRACTION",
    "END_WINDOW_SAMPLES",
    "IDLE_FRACTION",
    "MAX_RESAMPLED",
    "NOISE_ONLY_RANGE",
    "SAVGOL_WINDOW",
    "TRIM_MARGIN",
    "UNIFORM_RTOL",
    "ProcessReport",
    "RecordSettings",
    "differentiate",
    "drop_short_segments",
    "ends_moving",
    "force_mask",
    "hysteresis_mask",
    "idle_bounds",
    "is_uniform",
    "mask_segments",
    "mean_rate",
    "moving_average",
    "process_recording",
    "process_recording_report",
    "resample_uniform",
    "savgol_derivatives",
    "savgol_samples",
    "smoothing_window",
]

DERIVATIVES = ("auto", "central", "savgol")
"""How positions are differentiated: the fitted Kalman smoother (``core.demos.smoothing``), moving
average + central differences, or Savitzky-Golay."""


@dataclass(frozen=True)
class RecordSettings:
    """What the preprocessing reads, with its defaults (``config.RecordConfig`` adds the checks
    of the [record] table): force_threshold, hysteresis [N]; min_segment [s]; rate [Hz] (None:
    keep the recorded samples); smooth_window [s]; derivative (one of DERIVATIVES);
    savgol_window [s] (None: SAVGOL_WINDOW) and savgol_order; trim_idle and idle_speed
    [unit/s] (None: IDLE_FRACTION of the peak speed)."""

    force_threshold: float = 1.0
    hysteresis: float = 0.0
    min_segment: float = 0.0
    rate: float | None = None
    smooth_window: float = 0.0
    derivative: str = "auto"
    savgol_window: float | None = None
    savgol_order: int = 3
    trim_idle: bool = False
    idle_speed: float | None = None


#: Positions beyond this magnitude [any unit of length] are refused (squares overflow later).
MAX_POSITION = 1e12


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
    big = float(np.max(np.abs(x)))
    if big > MAX_POSITION:
        raise RecordingError(
            f"{source}: a position of {big:.3g} position units is beyond any workspace (the "
            f"limit is {MAX_POSITION:.0e} in any unit of length; its squares and derivatives "
            "would overflow); check the position columns and their unit"
        )
    if not np.all(np.diff(t) > 0):
        raise RecordingError(f"{source}: time must be strictly increasing")
    return t, x, force


def _check_quat(quat: np.ndarray | None, T: int, source: str) -> np.ndarray | None:
    """quat (T, 4) (w, x, y, z), any sign and norm -> unit and sign-continuous (None: none)."""
    if quat is None:
        return None
    quat = np.asarray(quat, dtype=np.float64)
    if quat.shape != (T, 4):
        raise RecordingError(
            f"{source}: orientation must be ({T}, 4) quaternions (w, x, y, z), got {quat.shape}"
        )
    return sign_continuous(normalised(quat, source))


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
    noise_std: tuple[float, ...] | None = None
    time_scale: tuple[float, ...] | None = None
    residual_rms: tuple[float, ...] | None = None
    end_speed: float = 0.0
    peak_speed: float = 0.0
    route: str | None = None
    route_detail: str | None = None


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


def _resample_quat(t: np.ndarray, quat: np.ndarray | None, rate: float) -> np.ndarray | None:
    """Sign-continuous unit quaternions (T, 4) at t -> on the grid of ``_resample`` (same
    rate): normalised linear interpolation (module docstring); None stays None."""
    if quat is None:
        return None
    return normalised(resample_uniform(t, quat, rate)[1])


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


@dataclass(frozen=True)
class _Derivatives:
    """What the differentiation step gives: the (possibly resampled) samples t, x_raw (before
    smoothing), x, xd, xdd, the rate of a resampling (None: none), the filter window [samples]
    (0 for "auto"), the smoother's noise and time scale (None unless "auto"), and notes."""

    t: np.ndarray
    x_raw: np.ndarray
    x: np.ndarray
    force: np.ndarray | None
    xd: np.ndarray
    xdd: np.ndarray
    rate: float | None
    window: int
    noise_std: np.ndarray | None
    time_scale: np.ndarray | None
    notes: tuple[str, ...]
    std: np.ndarray | None = None
    route: RouteChoice | None = None
    quat: np.ndarray | None = None


def _derivatives(
    t: np.ndarray,
    x: np.ndarray,
    force: np.ndarray | None,
    cfg: RecordSettings,
    source: str,
    quat: np.ndarray | None = None,
) -> _Derivatives:
    """Steps 2-3 of the module docstring (quat (T, 4) or None: resampled, not smoothed)."""
    notes: list[str] = []
    rate: float | None = None
    rate_in = mean_rate(t)
    if cfg.rate is not None:
        quat = _resample_quat(t, quat, cfg.rate)
        t, x, force = _resample(t, x, force, cfg.rate, source)
        rate = float(cfg.rate)
    elif cfg.derivative == "savgol" and not is_uniform(t):
        quat = _resample_quat(t, quat, rate_in)
        t, x, force = _resample(t, x, force, rate_in, source)
        rate = rate_in
        notes.append(
            f"resampled to the mean rate {rate_in:.6g} Hz: the Savitzky-Golay filter needs "
            "uniform stamps"
        )
    noise = scale = std = None
    route: RouteChoice | None = None
    with np.errstate(all="ignore"):  # checked by the caller
        if cfg.derivative == "auto":
            if cfg.smooth_window > 0:
                notes.append("smooth_window is not used with derivative = auto")
            route = choose_route(t, x, source)
        if route is not None and route.route == "smoother":
            sm = smooth_derivatives(t, x, source)
            xs, xd, xdd, window = sm.x, sm.xd, sm.xdd, 0
            noise, scale, std = sm.noise_std, sm.time_scale, sm.std
        elif route is not None:  # central differences on the samples as recorded
            xs, window = x, 1
            xd, xdd = differentiate(t, xs)
        elif cfg.derivative == "savgol":
            if cfg.smooth_window > 0:
                notes.append("smooth_window is not used with derivative = savgol")
            window_s = SAVGOL_WINDOW if cfg.savgol_window is None else cfg.savgol_window
            xs, xd, xdd, window = savgol_derivatives(t, x, window_s, cfg.savgol_order, source)
        else:
            window = smoothing_window(cfg.smooth_window, rate if rate else rate_in, t.shape[0])
            xs = moving_average(x, window)
            xd, xdd = differentiate(t, xs)
        if noise is None and t.shape[0] >= 8:  # the noise level, for the over-smoothing check
            noise = noise_levels(t, x)
    return _Derivatives(
        t, x, xs, force, xd, xdd, rate, window, noise, scale, tuple(notes), std, route, quat
    )


def process_recording_report(
    t: np.ndarray,
    x: np.ndarray,
    force: np.ndarray | None,
    cfg: RecordSettings,
    source: str,
    quat: np.ndarray | None = None,
) -> tuple[Demonstration, ProcessReport]:
    """Raw recording -> (:class:`Demonstration`, :class:`ProcessReport`), the pipeline of the
    module docstring.

    t: (T,) strictly increasing sample times [s]. x: (T, n) positions [unit].
    force: (T, k) external force [N] or None (then every sample is a training sample).
    cfg: ``rate`` [Hz] (None: keep the samples as recorded); ``derivative`` "auto" (fitted
        smoother), "central" with ``smooth_window`` [s] (0: none; round(smooth_window * rate)
        samples, made odd, with the mean recorded rate when ``rate`` is None) or "savgol" with
        ``savgol_window`` [s] (None: 0.2 s) and ``savgol_order``; ``force_threshold`` [N],
        ``hysteresis`` [N], ``min_segment`` [s]; ``trim_idle`` and ``idle_speed`` [unit/s]
        (None: 2 % of the peak tool speed).
    source: the recording's name, for messages and provenance.
    quat: (T, 4) the tool's orientation, quaternions (w, x, y, z) of any sign and norm, or
        None (a position-only recording: the demonstration's quat is None).

    The demonstration's time starts at 0 at its first sample (after the idle trim). Raises
    RecordingError when nothing is left for training, or the data cannot be processed; warns
    (GpdmpWarning, ``core.demos.quality``) when it ends moving or is mostly noise.
    """
    t, x, force = _check_arrays(t, x, force, source)
    quat = _check_quat(quat, t.shape[0], source)
    t = t - t[0]
    n_in, span, rate_in = t.shape[0], float(t[-1]), mean_rate(t)
    dv = _derivatives(t, x, force, cfg, source, quat)
    t, xs, force, xd, xdd = dv.t, dv.x, dv.force, dv.xd, dv.xdd
    if not (np.all(np.isfinite(xd)) and np.all(np.isfinite(xdd))):
        raise RecordingError(
            f"{source}: the derivatives overflow; check the time column (seconds, "
            "no nearly equal time stamps) and the position values"
        )
    residual = np.sqrt(np.mean((xs - dv.x_raw) ** 2, axis=0))
    notes = list(dv.notes)
    mask, trimmed, t_offset, sl = _filter_and_trim(t, xs, xd, xdd, force, cfg, source, notes)
    t, xs, xd, xdd = t[sl] - t[sl][0], xs[sl], xd[sl], xdd[sl]
    force = None if force is None else force[sl]
    std = None if dv.std is None else dv.std[sl]
    quat = None if dv.quat is None else dv.quat[sl]
    n_short = 0
    if force is not None:  # without force every sample is training data: no segments to drop
        seg = mask_segments(mask)
        mask, n_short = drop_short_segments(t, mask, cfg.min_segment)
        if not mask.any():
            longest = float(np.max(t[seg[:, 1]] - t[seg[:, 0]]))
            raise _nothing_left(source, cfg, force, "min_segment", seg.shape[0], longest)
    end = ends_moving(t, xd)
    quality_warnings(source, dv.noise_std, dv.x_raw, end)
    seg = mask_segments(mask)
    report = ProcessReport(
        n_in=n_in, span=span, rate_in=rate_in, rate=dv.rate, derivative=cfg.derivative,
        window=dv.window, trimmed=trimmed, t_offset=t_offset,
        segments=tuple((float(t[i]) + t_offset, float(t[j]) + t_offset) for i, j in seg),
        n_short=n_short, n_training=int(mask.sum()), n_out=int(t.shape[0]), notes=tuple(notes),
        noise_std=None if dv.noise_std is None else tuple(map(float, dv.noise_std)),
        time_scale=None if dv.time_scale is None else tuple(map(float, dv.time_scale)),
        residual_rms=tuple(map(float, residual)),
        end_speed=end[1], peak_speed=end[2],
        route=None if dv.route is None else dv.route.route,
        route_detail=None if dv.route is None else dv.route.describe(),
    )  # fmt: skip
    demo = Demonstration(
        t=t, x=xs, xd=xd, xdd=xdd, mask=mask, force=force, source=source,
        noise_std=dv.noise_std, smoothing_residual=residual, deriv_std=std,
        time_scale=dv.time_scale, x_recorded=dv.x_raw[sl], quat=quat, quat_recorded=quat,
    )  # fmt: skip
    return demo, report


def _filter_and_trim(
    t: np.ndarray, x: np.ndarray, xd: np.ndarray, xdd: np.ndarray, force: np.ndarray | None,
    cfg: RecordSettings, source: str, notes: list[str],
) -> tuple[np.ndarray, tuple[float, float] | None, float, slice]:  # fmt: skip
    """Steps 4-5: the force mask and the idle trim; (mask of the kept samples, trimmed,
    t_offset, the slice of the samples kept)."""
    if force is None:
        mask = np.ones(t.shape[0], dtype=np.bool_)
    else:
        mask = hysteresis_mask(np.linalg.norm(force, axis=1), cfg.force_threshold, cfg.hysteresis)
        if not mask.any():
            raise _nothing_left(source, cfg, force, "threshold", 0, 0.0)
    trimmed: tuple[float, float] | None = None
    t_offset = 0.0
    sl = slice(0, t.shape[0])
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
            if force is not None and not mask[sl].any():
                raise _nothing_left(source, cfg, force[sl], "trim", 0, 0.0)
    return mask[sl], trimmed, t_offset, sl


def process_recording(
    t: np.ndarray,
    x: np.ndarray,
    force: np.ndarray | None,
    cfg: RecordSettings,
    source: str,
    quat: np.ndarray | None = None,
) -> Demonstration:
    """Raw recording -> :class:`Demonstration`: :func:`process_recording_report` without the
    report (same arguments, same errors)."""
    return process_recording_report(t, x, force, cfg, source, quat)[0]
