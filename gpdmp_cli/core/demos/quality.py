"""Data-quality checks of a processed recording: a demonstration that ends moving, and a
recording that is mostly noise. ``core.demos.preprocess`` warns of both (``gpdmp record``);
``core.dmp.diagnostics`` also diagnoses a moving end in a trained model."""

from __future__ import annotations

import warnings

import numpy as np

from gpdmp_cli.errors import GpdmpWarning

#: A demonstration "ends moving" when its mean speed over the last END_WINDOW_FRACTION of its
#: duration (at least END_WINDOW_SAMPLES samples) is above END_SPEED_FRACTION of its peak speed.
END_WINDOW_FRACTION = 0.01
END_WINDOW_SAMPLES = 3
END_SPEED_FRACTION = 0.05
#: A recording whose movement (largest range over dimensions) is below this many noise std is
#: mostly noise.
NOISE_ONLY_RANGE = 10.0


def ends_moving(t: np.ndarray, xd: np.ndarray) -> tuple[bool, float, float]:
    """(ends moving, mean speed over the end, peak speed) of a demonstration: t (T,) [s],
    xd (T, n) [unit/s]; the end is its last END_WINDOW_FRACTION of the duration, at least
    END_WINDOW_SAMPLES samples."""
    speed = np.linalg.norm(xd, axis=1)
    span = float(t[-1] - t[0])
    k = max(END_WINDOW_SAMPLES, int(np.count_nonzero(t >= t[-1] - END_WINDOW_FRACTION * span)))
    end, peak = float(speed[-k:].mean()), float(speed.max())
    return end > END_SPEED_FRACTION * peak, end, peak


def quality_warnings(
    source: str, noise_std: np.ndarray | None, raw: np.ndarray, end: tuple[bool, float, float]
) -> None:
    """GpdmpWarnings for a recording that is mostly noise, or else ends moving. noise_std:
    (n,) the smoother's noise std [unit] (None: unknown); raw: (T, n) the positions before
    smoothing [unit]; end: :func:`ends_moving` of the demonstration. Called by
    ``core.demos.preprocess.process_recording_report``: the stacklevel counts on it."""
    if noise_std is not None:
        motion = float(np.max(np.ptp(raw, axis=0)))
        noise = float(np.max(noise_std))
        if motion < NOISE_ONLY_RANGE * noise:
            warnings.warn(
                f"{source}: the recording is mostly noise: it moves {motion:.3g} unit, "
                f"{motion / max(noise, 1e-300):.2g} x its noise std {noise:.3g}; check that the "
                "arm moved and the position columns",
                GpdmpWarning,
                stacklevel=4,
            )
            return  # its end speed is noise too
    moving, end_speed, peak = end
    if moving:
        warnings.warn(
            f"{source}: the demonstration ends moving (mean speed {end_speed:.3g} unit/s over "
            f"its end, {100 * end_speed / peak:.0f} % of its peak {peak:.3g} unit/s); a DMP "
            "learns a movement that comes to rest at its goal: record until the arm is at rest, "
            "or use [record] trim_idle only if the end is idle",
            GpdmpWarning,
            stacklevel=4,
        )
