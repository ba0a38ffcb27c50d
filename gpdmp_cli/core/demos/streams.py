"""Time stamps of real-robot logs: repairing them and merging streams of different rates.

A robot log is rarely the clean, strictly increasing time series :mod:`.preprocess` needs:
loggers write a sample twice, a bag interleaves messages that were stamped out of order, and
a force/torque sensor publishes at another rate than the joint states. The rules here:

- :func:`repair_stamps`: sort stably by time and drop repeated stamps, keeping the first (in
  file order) of each; the counts go into the report. More than ``max_bad`` (5 %) of bad
  samples means a broken log or a wrong time column, and is refused.
- :func:`merge_onto`: a secondary stream (the wrench) is linearly interpolated onto the stamps
  of the primary one (the joint states); primary samples outside the secondary stream's time
  span are dropped rather than extrapolated.

Shapes: T samples of the primary stream, M of the secondary, k components. Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gpdmp_cli.errors import RecordingError

MAX_BAD_FRACTION = 0.05
"""Largest fraction of duplicate or out-of-order stamps :func:`repair_stamps` repairs."""


@dataclass(frozen=True)
class StampRepair:
    """What :func:`repair_stamps` did to one stream.

    n_in: samples read; n_duplicates: samples dropped because their stamp repeats an earlier
    one; n_reordered: samples that arrived after a later stamp (t_i < max(t_0..t_{i-1})) and
    were moved into place by the sort.
    """

    n_in: int
    n_duplicates: int = 0
    n_reordered: int = 0

    @property
    def n_out(self) -> int:
        return self.n_in - self.n_duplicates

    @property
    def repaired(self) -> bool:
        return bool(self.n_duplicates or self.n_reordered)

    def describe(self) -> str:
        """E.g. "3 duplicate stamps dropped (first kept), 2 out-of-order samples reordered"."""
        parts = []
        if self.n_duplicates:
            s = "s" if self.n_duplicates != 1 else ""
            parts.append(f"{self.n_duplicates} duplicate stamp{s} dropped (first kept)")
        if self.n_reordered:
            s = "s" if self.n_reordered != 1 else ""
            parts.append(f"{self.n_reordered} out-of-order sample{s} reordered")
        return ", ".join(parts) if parts else "none"


def repair_stamps(
    t: np.ndarray, source: str, *, max_bad: float = MAX_BAD_FRACTION
) -> tuple[np.ndarray, StampRepair]:
    """Indices that make ``t`` strictly increasing, and what was repaired.

    t: (T,) finite sample times [s], in file order. source: the stream's name, for messages.
    max_bad: the largest fraction of bad samples (duplicates or out of order) that is repaired.

    Returns ``(keep, repair)``: keep (T',) int indices into t such that t[keep] is strictly
    increasing — a stable sort by time with every repeated stamp but the first (in file
    order) removed. Raises RecordingError if more than ``max_bad`` of the samples are bad, or
    fewer than 2 remain.
    """
    t = np.asarray(t, dtype=np.float64)
    T = t.shape[0]
    if T < 2:
        raise RecordingError(f"{source}: {T} sample(s); a recording needs at least 2")
    late = np.zeros(T, dtype=np.bool_)
    late[1:] = t[1:] < np.maximum.accumulate(t)[:-1]
    if not late.any() and np.all(np.diff(t) > 0):
        return np.arange(T), StampRepair(T)
    order = np.argsort(t, kind="stable")  # equal stamps keep their file order
    ts = t[order]
    dup_sorted = np.zeros(T, dtype=np.bool_)
    dup_sorted[1:] = ts[1:] == ts[:-1]
    bad = late.copy()
    bad[order[dup_sorted]] = True
    n_bad = int(bad.sum())
    if n_bad > max_bad * T:
        first = int(np.argmax(bad))
        raise RecordingError(
            f"{source}: {n_bad} of {T} samples ({100.0 * n_bad / T:.1f}%) have a repeated or "
            f"out-of-order time stamp (the first at sample {first + 1}, t = {t[first]:.9g} s); "
            f"more than {100.0 * max_bad:g}% is not repaired: check the time column (or "
            "message stamps) and that the file holds one recording"
        )
    keep = order[~dup_sorted]
    if keep.shape[0] < 2:
        raise RecordingError(f"{source}: all samples have the same time stamp {t[0]:.9g} s")
    return keep, StampRepair(T, int(dup_sorted.sum()), int(late.sum()))


def merge_onto(
    t: np.ndarray, t_other: np.ndarray, values: np.ndarray, source: str
) -> tuple[np.ndarray, np.ndarray]:
    """Interpolate a secondary stream onto the primary stamps ``t``.

    t: (T,) strictly increasing primary stamps [s]. t_other: (M,) strictly increasing stamps of
    the secondary stream [s] (same clock). values: (M, k) its samples.

    Returns ``(inside, merged)``: inside (T,) bool, the primary samples within
    [t_other[0], t_other[-1]] (the others would need extrapolation and are to be dropped);
    merged (inside.sum(), k), the linear interpolation at t[inside]. Raises RecordingError if
    the spans do not overlap in at least 2 primary samples.
    """
    v = np.asarray(values, dtype=np.float64).reshape(t_other.shape[0], -1)
    inside = (t >= t_other[0]) & (t <= t_other[-1])
    n = int(inside.sum())
    if n < 2:
        raise RecordingError(
            f"{source}: the streams do not overlap in time (primary {t[0]:.6g}..{t[-1]:.6g} s, "
            f"secondary {t_other[0]:.6g}..{t_other[-1]:.6g} s); were they recorded together?"
        )
    ti = t[inside]
    merged = np.empty((n, v.shape[1]))
    for j in range(v.shape[1]):
        merged[:, j] = np.interp(ti, t_other, v[:, j])
    return inside, merged


def largest_gap(t: np.ndarray) -> float:
    """Longest interval between consecutive stamps of t (T,) [s] (0 for T < 2)."""
    return float(np.max(np.diff(t))) if t.shape[0] >= 2 else 0.0
