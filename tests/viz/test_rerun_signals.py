"""Tests of gpdmp_cli.viz.rerun.signals.minmax_indices against a brute-force per-bin loop, and
of what its result promises: each bin's extremes at their own sample, gaps kept."""

from __future__ import annotations

import math

import numpy as np
from examples import examples
from hypothesis import given, settings
from hypothesis import strategies as st

from gpdmp_cli.viz.rerun.signals import minmax_indices


def _reference(values: list[float], k: int) -> list[int]:
    """minmax_indices written out: per bin of k samples its first minimum, first maximum
    (NaN skipped; an all-NaN bin: its first sample) and first NaN, plus samples 0 and T - 1;
    then the middle of every three consecutive kept samples of one value dropped."""
    n = len(values)
    if k <= 1 or n <= 2:
        return list(range(n))
    keep = {0, n - 1}
    for start in range(0, n, k):
        lo = hi = first_nan = None
        for i in range(start, min(start + k, n)):
            v = values[i]
            if math.isnan(v):
                first_nan = i if first_nan is None else first_nan
                continue
            if lo is None or v < values[lo]:
                lo = i
            if hi is None or v > values[hi]:
                hi = i
        keep |= {start} if lo is None or hi is None else {lo, hi}
        if first_nan is not None:
            keep.add(first_nan)
    idx = sorted(keep)
    out = [idx[0]]
    for j in range(1, len(idx) - 1):
        if not values[idx[j - 1]] == values[idx[j]] == values[idx[j + 1]]:
            out.append(idx[j])
    return [*out, idx[-1]]


#: Samples: a few repeated levels (ties, plateaus), NaN (gaps) and arbitrary finite values.
SAMPLES = st.one_of(
    st.sampled_from([0.0, 1.0, -2.0, math.nan]),
    st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False),
)


@settings(max_examples=examples(400), deadline=None)
@given(values=st.lists(SAMPLES, min_size=1, max_size=120), k=st.integers(1, 15))
def test_minmax_indices_match_a_per_bin_loop(values: list[float], k: int) -> None:
    got = minmax_indices(np.array(values), k)
    assert got.tolist() == _reference(values, k)


@settings(max_examples=examples(200), deadline=None)
@given(values=st.lists(SAMPLES, min_size=3, max_size=120), k=st.integers(2, 15))
def test_every_bin_keeps_its_extremes_and_its_gap(values: list[float], k: int) -> None:
    """The promise, checked without the loop: every kept index is a real sample; in every bin
    its min and max values are kept at a sample of that bin, or (a dropped plateau) the same
    value is kept on both sides of the bin; a bin with NaN keeps a NaN."""
    v = np.array(values)
    idx = minmax_indices(v, k)
    assert np.all(np.diff(idx) > 0) and idx[0] == 0 and idx[-1] == v.size - 1
    for start in range(0, v.size, k):
        window = v[start : start + k]
        mine = v[idx[(idx >= start) & (idx < start + k)]]
        if np.isnan(window).any():
            assert np.isnan(mine).any(), (start, window)
        if np.isnan(window).all():
            continue
        for extreme in (np.nanmin(window), np.nanmax(window)):
            before, after = v[idx[idx < start]], v[idx[idx >= start + k]]
            plateau = before.size and after.size and before[-1] == extreme == after[0]
            assert extreme in mine or plateau, (start, window, extreme)


def test_a_one_sample_spike_is_kept_at_its_step() -> None:
    v = np.sin(np.linspace(0.0, 3.0, 1000))
    v[437] = 9.0
    idx = minmax_indices(v, 10)
    assert 437 in idx and v[idx].max() == 9.0
    assert idx.size <= 2 * 100 + 2  # two per bin at most, plus the ends


def test_constant_runs_keep_their_ends_and_k_1_keeps_all() -> None:
    v = np.r_[np.full(50, 2.0), np.full(50, 3.0)]
    assert minmax_indices(v, 10).tolist() == [0, 40, 50, 99]
    assert minmax_indices(v, 1).tolist() == list(range(100))
    assert minmax_indices(np.array([1.0, np.nan]), 10).tolist() == [0, 1]
