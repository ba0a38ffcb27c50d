"""Tests of gpdmp_cli.core.demos.preprocess: resampling, smoothing, differentiation, force
filter."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from examples import examples
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from gpdmp_cli.config import RecordConfig
from gpdmp_cli.core.demos.preprocess import (
    TRIM_MARGIN,
    differentiate,
    drop_short_segments,
    force_mask,
    hysteresis_mask,
    idle_bounds,
    mask_segments,
    mean_rate,
    moving_average,
    process_recording,
    process_recording_report,
    resample_uniform,
    savgol_derivatives,
    savgol_samples,
    smoothing_window,
)
from gpdmp_cli.errors import RecordingError


def _brute_moving_average(x: np.ndarray, window: int) -> np.ndarray:
    """The definition, one sample at a time: half-width min(h, i, T - 1 - i)."""
    T, h = x.shape[0], window // 2
    out = np.empty_like(x)
    for i in range(T):
        w = min(h, i, T - 1 - i)
        out[i] = x[i - w : i + w + 1].mean(axis=0)
    return out


# --- moving_average -------------------------------------------------------------------------


@pytest.mark.parametrize("centre", [37, 60, 90])
def test_moving_average_keeps_the_peak_of_a_symmetric_bump(centre: int) -> None:
    i = np.arange(150)
    bump = np.exp(-0.5 * ((i - centre) / 6.0) ** 2)[:, None]
    smoothed = moving_average(bump, 21)
    # no phase shift: a causal (trailing) average would move the peak by 10 samples
    assert int(np.argmax(smoothed[:, 0])) == centre
    assert smoothed[centre, 0] < bump[centre, 0]  # it did smooth


def test_moving_average_passes_a_linear_ramp_unchanged() -> None:
    t = np.linspace(0.0, 3.0, 301)
    ramp = np.column_stack([2.0 + 5.0 * t, -1.0 - 0.3 * t, 1000.0 + 0.01 * t])
    out = moving_average(ramp, 31)
    # a symmetric mean of a linear function is its centre value, in the interior and (with the
    # symmetrically shrinking window) at the edges too; 1e-12 relative covers the cumsum
    # round-off on values up to 1e3
    assert_allclose(out, ramp, rtol=1e-12, atol=1e-10)


def test_moving_average_keeps_the_endpoints_exactly() -> None:
    rng = np.random.default_rng(1)
    x = rng.normal(size=(200, 3)) * 100 + 500
    out = moving_average(x, 15)
    assert_array_equal(out[0], x[0])
    assert_array_equal(out[-1], x[-1])
    assert not np.allclose(out[1:-1], x[1:-1])


@pytest.mark.parametrize("window", [1, 3, 9, 51, 401])
@pytest.mark.parametrize("T", [1, 2, 3, 10, 100])
def test_moving_average_matches_its_definition(window: int, T: int) -> None:
    rng = np.random.default_rng(T + window)
    x = rng.normal(size=(T, 2))
    # the same sums in another order: agreement to 1e-12 on unit-scale data
    assert_allclose(moving_average(x, window), _brute_moving_average(x, window), atol=1e-12)


def test_moving_average_accepts_one_dimensional_input() -> None:
    x = np.array([0.0, 3.0, 0.0, 3.0, 0.0])
    assert_allclose(moving_average(x, 3), [0.0, 1.0, 2.0, 1.0, 0.0])


@pytest.mark.parametrize("window", [0, 2, -3, 4])
def test_moving_average_rejects_an_even_or_empty_window(window: int) -> None:
    with pytest.raises(ValueError, match="odd"):
        moving_average(np.zeros((5, 1)), window)


@pytest.mark.parametrize(
    ("seconds", "rate", "expected"),
    [(0.0, 100.0, 1), (0.5, 10.0, 5), (0.4, 10.0, 5), (0.05, 1000.0, 51), (0.01, 10.0, 1)],
)
def test_smoothing_window_is_round_seconds_times_rate_made_odd(
    seconds: float, rate: float, expected: int
) -> None:
    assert smoothing_window(seconds, rate, 1000) == expected


# --- differentiate --------------------------------------------------------------------------


def test_differentiate_is_exact_for_a_quadratic_on_a_non_uniform_grid() -> None:
    rng = np.random.default_rng(2)
    t = np.cumsum(rng.uniform(0.005, 0.02, size=200))
    x = np.column_stack([3.0 * t**2 - 2.0 * t + 1.0, -0.5 * t**2 + 4.0])
    xd, xdd = differentiate(t, x)
    # second-order differences are exact for quadratics on any grid (also at the one-sided
    # edges); 1e-8 leaves room for round-off divided by steps of ~1e-2 s, twice
    assert_allclose(xd, np.column_stack([6.0 * t - 2.0, -1.0 * t]), atol=1e-8)
    assert_allclose(xdd, np.column_stack([np.full_like(t, 6.0), np.full_like(t, -1.0)]), atol=1e-6)


def test_differentiate_a_sine_to_second_order() -> None:
    dt, w = 1e-3, 2.0 * np.pi  # 1 kHz, 1 Hz
    t = np.arange(0.0, 2.0, dt)
    x = np.sin(w * t)[:, None]
    xd, xdd = differentiate(t, x)
    # truncation error of central differences: w^3 dt^2 / 6 = 4e-5 in the interior, twice that
    # with the one-sided edge stencil (velocity amplitude w = 6.3)
    assert_allclose(xd[:, 0], w * np.cos(w * t), atol=1e-4)
    # the second derivative applies the stencil twice: a 5-point central stencil inside, error
    # w^4 (2 dt)^2 / 12 = 5.2e-4 (amplitude w^2 = 39.5)
    assert_allclose(xdd[2:-2, 0], -(w**2) * np.sin(w * t[2:-2]), atol=1e-3)
    # on the first and last two samples the edge error of xd (8e-5) meets a one-sided stencil
    # with weights ~ 1.5 / dt: ~0.2, 0.5 % of w^2
    assert_allclose(xdd[:, 0], -(w**2) * np.sin(w * t), atol=0.25)


def test_differentiate_two_samples_gives_constant_velocity() -> None:
    xd, xdd = differentiate(np.array([0.0, 0.5]), np.array([[1.0], [2.0]]))
    assert_allclose(xd, [[2.0], [2.0]])
    assert_allclose(xdd, [[0.0], [0.0]])


# --- resample_uniform -----------------------------------------------------------------------


def test_resample_is_exact_on_linear_data() -> None:
    rng = np.random.default_rng(3)
    t = 1.5 + np.cumsum(rng.uniform(0.001, 0.003, size=3000))
    values = np.column_stack([4.0 * t - 1.0, 0.25 * t])
    t_new, v_new = resample_uniform(t, values, 100.0)
    assert t_new[0] == t[0]
    assert_allclose(np.diff(t_new), 0.01, rtol=1e-9)  # uniform at 1 / rate
    assert t_new[-1] <= t[-1] and t[-1] - t_new[-1] < 0.01  # covers [t0, t_end]
    assert v_new.shape == (t_new.shape[0], 2)
    # linear interpolation reproduces a linear function up to round-off (values ~ 30)
    assert_allclose(v_new, np.column_stack([4.0 * t_new - 1.0, 0.25 * t_new]), atol=1e-11)


def test_resample_keeps_the_sample_at_an_exact_multiple_of_the_step() -> None:
    t = np.linspace(0.0, 10.0, 1001)  # 10 s, its last sample on the 10 Hz grid
    t_new, v_new = resample_uniform(t, t[:, None] ** 2, 10.0)
    assert t_new.shape == (101,)
    assert_allclose(v_new[-1], [100.0], rtol=1e-12)


def test_resample_to_fewer_than_two_samples_is_an_error() -> None:
    t = np.array([0.0, 0.05, 0.09])
    with pytest.raises(RecordingError, match="fewer than 2 samples"):
        resample_uniform(t, np.zeros((3, 1)), 10.0)


def test_resample_of_an_absurd_span_is_an_error_not_a_memory_blowup() -> None:
    t = np.array([0.0, 1e12])  # e.g. nanoseconds taken for seconds
    with pytest.raises(RecordingError, match="in seconds"):
        resample_uniform(t, np.zeros((2, 1)), 100.0)


# --- force_mask -----------------------------------------------------------------------------


def test_force_mask_is_norm_strictly_above_threshold() -> None:
    force = np.array([[0.6, 0.8, 0.0], [0.6, 0.8, 0.1], [0.0, 0.0, -2.0], [0.0, 0.0, 0.0]])
    assert_array_equal(force_mask(force, 1.0), [False, True, True, False])
    assert_array_equal(force_mask(force, 0.0), [True, True, True, False])
    assert force_mask(force, 1.0).dtype == np.bool_


def test_force_mask_without_force_keeps_everything() -> None:
    mask = force_mask(None, 5.0, n_samples=4)
    assert mask.dtype == np.bool_ and mask.shape == (4,) and mask.all()


def test_force_mask_one_dimensional_force_uses_its_magnitude() -> None:
    assert_array_equal(force_mask(np.array([-3.0, 0.5, 2.0]), 1.0), [True, False, True])


# --- process_recording ----------------------------------------------------------------------


#: The synthetic recordings here keep moving at their end; the warning about it is not what
#: these tests are about.
MOVING_END = pytest.mark.filterwarnings("ignore:.*ends moving:gpdmp_cli.errors.GpdmpWarning")


def _recording(T: int = 501, rate: float = 100.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = 7.0 + np.arange(T) / rate  # does not start at 0
    x = np.column_stack([np.sin(t), np.cos(t), 0.1 * t])
    force = np.zeros((T, 3))
    force[100:300, 1] = 4.0
    return t, x, force


@MOVING_END
def test_process_recording_resamples_smooths_differentiates_and_masks() -> None:
    t, x, force = _recording()
    cfg = RecordConfig(force_threshold=1.0, rate=10.0, smooth_window=0.5, derivative="central")
    demo = process_recording(t, x, force, cfg, source="left.csv")
    assert demo.t[0] == 0.0
    assert demo.t.shape == (51,)  # 5 s at 10 Hz
    assert_allclose(mean_rate(demo.t), 10.0, rtol=1e-9)
    t_res, x_res = resample_uniform(t - t[0], x, 10.0)
    assert_allclose(demo.x, moving_average(x_res, 5), atol=1e-12)  # 0.5 s * 10 Hz = 5 samples
    assert_array_equal(demo.x[-1], x_res[-1])  # the goal is kept
    xd, xdd = differentiate(t_res, demo.x)
    assert_allclose(demo.xd, xd)
    assert_allclose(demo.xdd, xdd)
    # force from 1.0 s to 2.99 s after the start: 10 Hz samples 10..29 are above 1 N
    assert demo.force is not None and demo.force.shape == (51, 3)
    assert_array_equal(np.flatnonzero(demo.mask), np.arange(10, 30))
    assert demo.source == "left.csv"


@MOVING_END
def test_process_recording_without_rate_keeps_the_samples() -> None:
    t, x, _ = _recording(T=200)
    demo = process_recording(t, x, None, RecordConfig(derivative="central"), source="a.csv")
    assert_allclose(demo.t, t - t[0])
    assert_allclose(demo.x, x)  # smooth_window = 0: no smoothing
    assert demo.mask.all() and demo.force is None


def test_process_recording_with_nothing_left_names_source_threshold_and_max_force() -> None:
    t, x, force = _recording()
    force *= 0.1  # at most 0.4 N
    with pytest.raises(RecordingError, match=r"left\.csv.*nothing is left.*2\.5 N.*0\.4 N"):
        process_recording(t, x, force, RecordConfig(force_threshold=2.5), source="left.csv")


def test_process_recording_rejects_non_increasing_time() -> None:
    t, x, force = _recording(T=10)
    t[5] = t[4]
    with pytest.raises(RecordingError, match="strictly increasing"):
        process_recording(t, x, force, RecordConfig(), source="a.csv")


@MOVING_END
@pytest.mark.parametrize("value", [1e300, -2e13])
def test_process_recording_refuses_positions_no_workspace_has(value: float) -> None:
    """1e300 used to pass record and fail train with "bounds ... (inf, inf)"; a recording whose
    largest magnitude is the limit, 1e12 in any unit of length, still records."""
    t, x, force = _recording()
    x[7, 0] = value
    with pytest.raises(RecordingError, match=r"a\.csv: a position of .* beyond any workspace"):
        process_recording(t, x, force, RecordConfig(), source="a.csv")
    x[7, 0] = x[6, 0]
    process_recording(t, x * (1e12 / np.abs(x).max()), force, RecordConfig(), source="a.csv")


# --- hysteresis, segments ---------------------------------------------------------------------


def test_hysteresis_switches_on_above_threshold_and_off_below_threshold_minus_hysteresis() -> None:
    f = np.array([0.0, 2.9, 3.1, 2.5, 2.1, 2.0, 1.9, 2.5, 3.0, 3.2, 0.0])
    #              off  off  ON   on   on   OFF  off  off  off  ON   OFF   (3 N, 1 N)
    expected = [False, False, True, True, True, False, False, False, False, True, False]
    assert_array_equal(hysteresis_mask(f, 3.0, 1.0), expected)
    assert_array_equal(hysteresis_mask(f, 3.0, 0.0), force_mask(f, 3.0))  # no hysteresis


@settings(max_examples=examples(80), deadline=None)
@given(
    st.lists(st.floats(0.0, 10.0), min_size=1, max_size=60),
    st.floats(0.5, 6.0),
    st.floats(0.0, 0.99),
)
def test_hysteresis_mask_properties(values: list[float], thr: float, frac: float) -> None:
    f, h = np.array(values), frac * thr
    m = hysteresis_mask(f, thr, h)
    assert np.all(m[f > thr])  # above the threshold: always on
    assert not np.any(m[f <= thr - h])  # at or below threshold - hysteresis: always off
    on = np.flatnonzero(m & ~np.concatenate([[False], m[:-1]]))
    assert np.all(f[on] > thr)  # it switches on only above the threshold
    assert np.all(m[1:][(f[1:] > thr - h) & m[:-1]])  # once on, it stays on above thr - h


def test_noise_near_the_threshold_chops_segments_unless_there_is_hysteresis() -> None:
    rng = np.random.default_rng(3)
    t = np.arange(0, 10, 0.001)
    truth = np.where((t > 2) & (t < 8), 3.3, 0.0)  # a push just above the 3 N threshold
    f = np.abs(truth + 0.2 * rng.standard_normal(t.size))  # 0.2 N sensor noise
    plain = mask_segments(hysteresis_mask(f, 3.0, 0.0)).shape[0]
    robust = mask_segments(hysteresis_mask(f, 3.0, 1.5)).shape[0]  # 1.5 N > 7 sigma below
    assert plain > 50 and robust == 1


def test_mask_segments_and_dropping_short_ones() -> None:
    t = np.arange(12) * 0.1
    m = np.array([0, 1, 1, 0, 1, 1, 1, 1, 0, 0, 1, 1], dtype=bool)
    assert_array_equal(mask_segments(m), [[1, 2], [4, 7], [10, 11]])
    assert mask_segments(np.zeros(4, dtype=bool)).shape == (0, 2)
    kept, n = drop_short_segments(t, m, 0.25)  # lasts 0.1, 0.3, 0.1 s (first to last sample)
    assert n == 2
    assert_array_equal(kept, np.array([0, 0, 0, 0, 1, 1, 1, 1, 0, 0, 0, 0], dtype=bool))
    kept, n = drop_short_segments(t, m, 0.0)
    assert n == 0
    assert_array_equal(kept, m)


# --- Savitzky-Golay, idle trim ------------------------------------------------------------------


def test_savgol_differentiates_a_cubic_exactly() -> None:
    t = np.arange(0, 2.0001, 0.01)
    x = np.column_stack([t**3 - 2 * t, 0.5 * t**2])
    xs, xd, xdd, w = savgol_derivatives(t, x, 0.2, 3, "a")
    assert w == 21  # 0.2 s at 100 Hz, made odd
    # a polynomial of the filter's order is reproduced by every window (also the edge fits):
    # exact up to the round-off of the least-squares coefficients
    assert_allclose(xs, x, atol=1e-11)
    assert_allclose(xd, np.column_stack([3 * t**2 - 2, t]), atol=1e-9)
    assert_allclose(xdd, np.column_stack([6 * t, np.ones_like(t)]), atol=1e-7)


def test_savgol_is_more_robust_to_noise_than_central_differences() -> None:
    rng = np.random.default_rng(4)
    t = np.arange(0, 4, 0.001)
    x = np.sin(t)[:, None] + 1e-5 * rng.standard_normal((t.size, 1))  # 10 um noise at 1 kHz
    _, xd_s, _, _ = savgol_derivatives(t, x, 0.2, 3, "a")
    xd_c, _ = differentiate(t, x)
    err_s = np.abs(xd_s[:, 0] - np.cos(t)).max()
    err_c = np.abs(xd_c[:, 0] - np.cos(t)).max()
    assert err_s < 0.1 * err_c


def test_savgol_window_samples_and_errors() -> None:
    assert savgol_samples(0.2, 100.0) == 21 and savgol_samples(0.2, 1000.0) == 201
    assert savgol_samples(0.05, 10.0) == 1
    t = np.arange(0, 1.0, 0.1)  # 10 Hz
    with pytest.raises(RecordingError, match=r"a\.csv: savgol_window = 0\.2 s is 3 sample\(s\) "
                       r"at 10 Hz, but a Savitzky-Golay filter of order 3 needs at least 5: raise "
                       r"\[record\] savgol_window to 0\.5 s"):  # fmt: skip
        savgol_derivatives(t, t[:, None], 0.2, 3, "a.csv")
    with pytest.raises(RecordingError, match=r"too short for the Savitzky-Golay filter: 10 "
                       r"samples \(0\.9 s\), but savgol_window = 2 s needs 21"):  # fmt: skip
        savgol_derivatives(t, t[:, None], 2.0, 3, "a.csv")


def test_idle_bounds_keep_a_margin_and_never_trim_everything() -> None:
    speed = np.zeros(100)
    speed[30:60] = 1.0
    assert idle_bounds(speed, 0.1) == (30 - TRIM_MARGIN, 59 + TRIM_MARGIN)
    assert idle_bounds(speed, 0.1, margin=40) == (0, 99)
    assert idle_bounds(speed, 2.0) is None


def _idle_recording() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """10 s at 100 Hz; the tool rests until 2 s and after 8 s; pushed (5 N) from 3 s to 7 s."""
    t = np.arange(1001) / 100.0
    s = np.clip((t - 2.0) / 6.0, 0, 1)
    x = np.column_stack([s**3 * (10 - 15 * s + 6 * s**2), np.zeros_like(t), np.zeros_like(t)])
    force = np.zeros((1001, 3))
    force[(t >= 3) & (t < 7), 2] = 5.0
    return t, x, force


def test_process_report_trims_the_idle_start_and_end() -> None:
    t, x, force = _idle_recording()
    cfg = RecordConfig(trim_idle=True, force_threshold=1.0)
    demo, rep = process_recording_report(t, x, force, cfg, "a.csv")
    # the minimum-jerk speed exceeds 2 % of its peak from ~2.16 s to ~7.84 s; 5 samples margin
    assert rep.trimmed is not None
    start, end = rep.trimmed
    assert 2.0 < start < 2.3 and 2.0 < end < 2.3
    assert demo.t[0] == 0.0 and rep.t_offset == pytest.approx(start)
    assert_allclose(demo.duration, 10.0 - start - end, atol=1e-9)
    assert rep.segments == ((3.0, 6.99),)  # recording time, first to last sample
    assert rep.n_training == 400 and rep.n_out == demo.t.shape[0]


def test_process_report_trim_with_no_motion_keeps_everything_and_says_so() -> None:
    t = np.arange(100) / 100.0
    demo, rep = process_recording_report(
        t, np.zeros((100, 2)), None, RecordConfig(trim_idle=True), "a"
    )
    assert demo.t.shape == (100,) and rep.trimmed == (0.0, 0.0)
    assert any("idle not trimmed" in n for n in rep.notes)


@MOVING_END
def test_process_report_savgol_resamples_jittery_stamps_and_notes_it() -> None:
    rng = np.random.default_rng(5)
    t = np.cumsum(0.01 + 0.002 * rng.uniform(-1, 1, 500))  # 100 Hz with 20 % jitter
    x = np.column_stack([np.sin(t), np.cos(t)])
    demo, rep = process_recording_report(t, x, None, RecordConfig(derivative="savgol"), "a")
    assert rep.rate == pytest.approx(mean_rate(t)) and rep.window == 21
    assert any("Savitzky-Golay filter needs uniform stamps" in n for n in rep.notes)
    assert_allclose(demo.xd, np.column_stack([np.cos(demo.t + t[0]), -np.sin(demo.t + t[0])]),
                    atol=2e-3)  # fmt: skip


def test_process_report_min_segment_drops_slivers_and_says_when_nothing_is_left() -> None:
    t, x, force = _idle_recording()
    force[100:103, 2] = 5.0  # a 20 ms sliver at 1 s
    cfg = RecordConfig(force_threshold=1.0, min_segment=0.5)
    _, rep = process_recording_report(t, x, force, cfg, "a.csv")
    assert rep.n_short == 1 and rep.segments == ((3.0, 6.99),)
    with pytest.raises(RecordingError, match=r"a\.csv: nothing is left after filtering: all 2 "
                       r"training segment\(s\) are shorter than min_segment = 5 s \(the longest "
                       r"lasts 3\.99 s\); lower \[record\] min_segment"):  # fmt: skip
        process_recording_report(t, x, force, RecordConfig(min_segment=5.0), "a.csv")


def test_process_report_says_when_the_trim_removed_all_training_data() -> None:
    t, x, _ = _idle_recording()
    force = np.zeros((1001, 3))
    force[50:100, 0] = 4.0  # pushed only while idle
    with pytest.raises(RecordingError, match=r"only in the idle start or end that trim_idle "):
        process_recording_report(t, x, force, RecordConfig(trim_idle=True), "a.csv")


def test_core_preprocess_imports_no_io_or_cli_library() -> None:
    code = (
        "import sys, gpdmp_cli.core.demos.preprocess\n"
        "bad = {'h5py', 'typer', 'rerun', 'pinocchio', 'matplotlib'} & set(sys.modules)\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
