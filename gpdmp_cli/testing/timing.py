"""Time stamps of a simulated recording, and its defects (dropped, repeated, swapped samples).

Notation: t_k [s] the nominal sample times (k = 0 ... n - 1), stamp_k [s] the recorded ones::

    stamp_k = t_k + clip(n_k, -c, c),  n_k ~ N(0, s^2)   (k >= 1),   stamp_0 = t_0   (jitter)
    ns_k    = epoch + round(1e9 stamp_k)                                 header stamps [ns]
    r'_k    = max(ns_k + latency, r'_(k-1) + g)                          log times [ns]

A bag's log (receive) time is the stamp plus a latency, made strictly increasing by at least
g: a repeated or swapped message still arrives after its predecessor, so the header stamps,
not the log times, show the defects.

Defects: ``dropped`` samples are missing, ``duplicated`` ones written twice in a row (same
stamp and values), each ``swapped`` s written after s + 1 (the stamps go back once). They lie
in [MARGIN, n - MARGIN - 1], so the first and last samples (start and goal) are always there,
and at least SLOT - OFFSETS + 1 = 5 samples apart (one defect per slot of SLOT samples, at an
offset 0 ... OFFSETS - 1 within it), so no two defects touch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MARGIN = 10  # samples kept free of defects at either end
SLOT = 8  # samples per slot: at most one defect in each
OFFSETS = 4  # a defect sits at offset 0 ... OFFSETS - 1 of its slot


def jittered(t: np.ndarray, rng: np.random.Generator, std: float, limit: float) -> np.ndarray:
    """stamp (n,) [s] of t (n,) [s]: jitter of std ``std`` [s] clipped to +-limit [s], none on
    the first sample (the stamps count from it). Draws n normals from ``rng``."""
    jitter = np.clip(rng.normal(0.0, std, t.size), -limit, limit)
    jitter[0] = 0.0
    out: np.ndarray = t + jitter
    return out


def stamps_ns(t: np.ndarray, epoch_ns: int) -> np.ndarray:
    """ns (n,) int64: epoch_ns + round(1e9 t), t (n,) [s] from the epoch."""
    out: np.ndarray = epoch_ns + np.round(t * 1e9).astype(np.int64)
    return out


def log_times_ns(stamp_ns: np.ndarray, latency_ns: int, min_gap_ns: int) -> np.ndarray:
    """r' (n,) int64 [ns] of the module docstring, computed in closed form as
    r'_k = k g + cummax_(i <= k)(ns_i + latency - i g)."""
    k = np.arange(stamp_ns.size, dtype=np.int64) * min_gap_ns
    out: np.ndarray = k + np.maximum.accumulate(stamp_ns + latency_ns - k)
    return out


@dataclass(frozen=True, eq=False)
class Defects:
    """Sorted sample indices of the defects (module docstring): dropped, duplicated,
    swapped (each (m,) int)."""

    dropped: np.ndarray
    duplicated: np.ndarray
    swapped: np.ndarray

    @classmethod
    def draw(
        cls,
        rng: np.random.Generator,
        n: int,
        n_dropped: int,
        n_duplicated: int,
        n_swapped: int,
    ) -> Defects:
        """Distinct defects among n samples, drawn from ``rng`` (slots, then offsets)."""
        total = n_dropped + n_duplicated + n_swapped
        n_slots = (n - 2 * MARGIN - 1) // SLOT
        if total > n_slots:
            raise ValueError(
                f"{total} defects need as many slots of {SLOT} samples, but {n} samples have "
                f"{max(n_slots, 0)}; ask for fewer defects or more samples"
            )
        slots = rng.choice(n_slots, size=total, replace=False)
        idx = MARGIN + SLOT * slots + rng.integers(0, OFFSETS, size=total)
        return cls(
            dropped=np.sort(idx[:n_dropped]),
            duplicated=np.sort(idx[n_dropped : n_dropped + n_duplicated]),
            swapped=np.sort(idx[n_dropped + n_duplicated :]),
        )

    def order(self, n: int) -> np.ndarray:
        """(M,) the sample index of each recorded row, in recording order: 0 ... n - 1 without
        the dropped ones, the duplicated ones twice, each swapped s after s + 1."""
        reps = np.ones(n, dtype=np.int64)
        reps[self.duplicated] = 2
        reps[self.dropped] = 0
        order = np.repeat(np.arange(n), reps)
        pos = np.searchsorted(order, self.swapped)
        order[pos], order[pos + 1] = order[pos + 1].copy(), order[pos].copy()
        return order
