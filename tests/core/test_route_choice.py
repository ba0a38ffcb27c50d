"""``derivative = "auto"`` takes the route whose x'' agree better between the even and the odd
samples (``core.demos.route_choice``): central differences on clean recordings, the fitted smoother
on noisy ones; and the processed demonstration is what that route gives."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from gpdmp_cli.core.demos.filters import differentiate
from gpdmp_cli.core.demos.preprocess import RecordSettings, process_recording_report
from gpdmp_cli.core.demos.route_choice import MIN_SAMPLES, choose_route
from gpdmp_cli.testing.motion import reach_path


def _abrupt(t: np.ndarray) -> np.ndarray:
    """(T, 2) a movement with acceleration steps, as a hand that sets off and stops at once:
    at rest, then x = (1 - cos(pi u)) / 2 over u = (t - 0.5 s) / 2 s in [0, 1] (x'' jumps by
    pi^2 / 8 at both ends, x' is continuous and 0 there), then at rest again."""
    u = np.clip((t - 0.5) / 2.0, 0.0, 1.0)
    s = 0.5 * (1.0 - np.cos(np.pi * u))
    return np.stack([s, 0.3 * s**2], axis=1)


def test_a_quadratic_gives_central_differences_no_disagreement() -> None:
    t = np.linspace(0.0, 2.0, 101)
    x = np.stack([t**2, 3.0 - t**2], axis=1)
    choice = choose_route(t, x)
    assert choice.disagreement is not None
    # np.gradient is exact for a quadratic, on each half as on the whole: x'' = +-2 everywhere
    assert choice.disagreement[1] == pytest.approx(0.0, abs=1e-9)
    assert choice.route == "central"


def test_a_clean_abrupt_start_takes_central_differences() -> None:
    t = np.arange(0.0, 3.0, 1.0 / 200.0)
    choice = choose_route(t, _abrupt(t))
    assert choice.route == "central"
    s, c = choice.disagreement or (0.0, 0.0)
    assert c < s  # the smoother rings at the step, in each half at another phase


@pytest.mark.parametrize(("rate", "margin"), [(10.0, 1.0), (100.0, 0.1), (1000.0, 0.01)])
def test_a_noisy_reach_takes_the_smoother(rate: float, margin: float) -> None:
    t = np.arange(0.0, 20.0, 1.0 / rate)
    x = reach_path(t - 2.0, 16.0) + 2e-5 * np.random.default_rng(1).normal(size=(t.size, 3))
    choice = choose_route(t, x)
    assert choice.route == "smoother"
    s, c = choice.disagreement or (0.0, 0.0)
    # np.gradient twice is the stencil (1, 0, -2, 0, 1) / (4 h^2): the noise's x'' std is
    # sqrt(6) / 4 sigma / h^2 on each half (h = 2 / rate); two independent halves disagree by
    # at least that; the smoother's halves less, by far at the higher rates (measured
    # s / c = 0.97, 0.0076, 6.6e-5 at 10 Hz, 100 Hz, 1 kHz)
    amplified = np.sqrt(6.0) / 4.0 * 2e-5 / (2.0 / rate) ** 2
    assert c > amplified and s < margin * c


def test_too_short_a_recording_keeps_the_smoother_and_says_so() -> None:
    t = np.linspace(0.0, 1.0, MIN_SAMPLES - 1)
    choice = choose_route(t, np.stack([t**3], axis=1))
    assert choice.route == "smoother" and choice.disagreement is None
    assert "no split test" in choice.describe()


def test_auto_on_a_clean_recording_keeps_the_recorded_positions() -> None:
    t = np.arange(0.0, 3.0, 1.0 / 200.0)
    x = _abrupt(t)
    demo, rep = process_recording_report(t, x, None, RecordSettings(), "clean")
    assert rep.derivative == "auto" and rep.route == "central"
    assert rep.route_detail is not None and "central differences, chosen by auto" in (
        rep.route_detail
    )
    assert_allclose(demo.x, x, rtol=0, atol=0)  # no smoothing on this route
    xd, xdd = differentiate(t, x)
    assert_allclose(demo.xd, xd, rtol=0, atol=0)
    assert_allclose(demo.xdd, xdd, rtol=0, atol=0)
    assert demo.deriv_std is None and demo.time_scale is None  # no smoother floors in train


def test_auto_on_a_noisy_recording_smooths() -> None:
    t = np.arange(0.0, 20.0, 1.0 / 100.0)
    x = reach_path(t - 2.0, 16.0) + 2e-5 * np.random.default_rng(2).normal(size=(t.size, 3))
    demo, rep = process_recording_report(t, x, None, RecordSettings(), "noisy")
    assert rep.route == "smoother" and rep.noise_std is not None
    assert demo.deriv_std is not None
    assert_allclose(rep.noise_std, 2e-5, rtol=0.15)  # the fitted noise level: 3 x 2000 samples
