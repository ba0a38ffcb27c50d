"""Stamp repair and stream merging (gpdmp_cli.core.demos.streams)."""

from __future__ import annotations

import numpy as np
import pytest
from examples import examples
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from gpdmp_cli.core.demos.streams import StampRepair, largest_gap, merge_onto, repair_stamps
from gpdmp_cli.errors import RecordingError


def test_clean_stamps_are_kept_as_they_are() -> None:
    t = np.arange(10) * 0.1
    keep, rep = repair_stamps(t, "a")
    assert_array_equal(keep, np.arange(10))
    assert rep == StampRepair(10) and not rep.repaired and rep.describe() == "none"


def test_duplicates_dropped_keeping_the_first_and_late_samples_moved() -> None:
    #             0    1    2    3    4    5    6    7    8    9   10 ... 99
    t = np.array([0.0, 0.1, 0.1, 0.2, 0.4, 0.3, 0.5, 0.5, 0.6, 0.7, *np.arange(8, 98) / 10])
    keep, rep = repair_stamps(t, "a")
    assert np.all(np.diff(t[keep]) > 0)
    assert 2 not in keep and 1 in keep and 7 not in keep and 6 in keep  # the first is kept
    assert list(keep[:7]) == [0, 1, 3, 5, 4, 6, 8]  # 0.3 (index 5) moved before 0.4
    assert rep == StampRepair(n_in=100, n_duplicates=2, n_reordered=1)
    assert rep.describe() == (
        "2 duplicate stamps dropped (first kept), 1 out-of-order sample reordered"
    )


def test_more_than_five_percent_bad_is_refused() -> None:
    t = np.arange(100) * 0.01
    t[10:16] = t[9]  # 6 repeated stamps of 100
    msg = (
        r"arm\.csv: 6 of 100 samples \(6\.0%\) have a repeated or out-of-order time stamp "
        r"\(the first at sample 11"
    )
    with pytest.raises(RecordingError, match=msg):
        repair_stamps(t, "arm.csv")
    t[15] = t[15] + 0.0001  # 5 of 100: repaired
    assert repair_stamps(t, "arm.csv")[1].n_duplicates == 5


def test_a_single_stamp_is_refused() -> None:
    with pytest.raises(RecordingError, match="same time stamp"):
        repair_stamps(np.zeros(3), "a", max_bad=1.0)
    with pytest.raises(RecordingError, match="at least 2"):
        repair_stamps(np.zeros(1), "a")


@settings(max_examples=examples(60), deadline=None)
@given(st.lists(st.integers(0, 50), min_size=2, max_size=80))
def test_repair_gives_increasing_stamps_each_first_occurrence(ticks: list[int]) -> None:
    t = np.array(ticks, dtype=float) * 0.01
    try:
        keep, rep = repair_stamps(t, "a", max_bad=1.0)
    except RecordingError:
        assert len(set(ticks)) < 2
        return
    assert np.all(np.diff(t[keep]) > 0)
    assert sorted(set(t[keep].tolist())) == sorted(set(t.tolist()))  # every stamp survives
    first = {v: ticks.index(v) for v in ticks}
    assert sorted(keep.tolist()) == sorted(first.values())  # as its first occurrence
    assert rep.n_out == keep.size


def test_merge_interpolates_a_slower_stream_and_drops_what_is_outside() -> None:
    t = np.arange(0, 1.0001, 0.001)  # 1 kHz primary
    tw = np.arange(0.0105, 0.99, 0.004)  # 250 Hz secondary, starts later, ends earlier
    w = np.column_stack([3.0 * tw + 1.0, -2.0 * tw])  # linear: interpolation is exact
    inside, merged = merge_onto(t, tw, w, "bag")
    assert inside.sum() == merged.shape[0]
    ti = t[inside]
    assert ti[0] >= tw[0] and ti[-1] <= tw[-1]
    assert not inside[:11].any() and inside[11]  # 0.010 < 0.0105 <= 0.011
    assert_allclose(merged, np.column_stack([3.0 * ti + 1.0, -2.0 * ti]), atol=1e-12)


def test_merge_of_disjoint_streams_is_an_error() -> None:
    with pytest.raises(RecordingError, match=r"bag: the streams do not overlap in time"):
        merge_onto(np.arange(10.0), np.arange(20.0, 30.0), np.zeros(10), "bag")


def test_largest_gap() -> None:
    assert largest_gap(np.array([0.0, 0.1, 0.5, 0.6])) == pytest.approx(0.4)
    assert largest_gap(np.array([1.0])) == 0.0
