"""Which samples are training data: the force filter with hysteresis, training segments and
short ones dropped, and the idle start and end (where the tool does not move).
Shapes: T samples. Arrays in, arrays out.
"""

from __future__ import annotations

import numpy as np

IDLE_FRACTION = 0.02
"""Default idle speed as a fraction of the peak tool speed (``[record] idle_speed`` unset)."""

TRIM_MARGIN = 5
"""Samples kept before the first and after the last non-idle sample by the idle trim."""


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
