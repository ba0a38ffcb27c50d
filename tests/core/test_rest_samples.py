"""The virtual rest after each demonstration's end (gpdmp_cli.core.dmp.dmp.rest_samples,
training_set; core.dmp.train.train_agent): its span, count and grid, its place in the training set,
the extension to REST_LENGTHSCALES fitted length-scales, and ``rest_after_end = false``.

The numbers are worked out from the rules of ``rest_samples``: at the median spacing dt, for
REST_FRACTION = 1/4 of the duration (or a longer span), K = ceil(span / dt) samples, k = int(
duration / 8000 / dt) consecutive ones sharing a time (at least 1)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from gpdmp_cli.config import config_from_text
from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.core.dmp.dmp import DmpParams, forcing_targets, rest_samples, training_set
from gpdmp_cli.core.dmp.train import train_agent
from gpdmp_cli.core.dmp.train_settings import TrainSettings

TABLE_I = DmpParams()  # alpha 0.1, beta 0.025, gamma 0.05, tau 1, s0 1: ln s = -0.05 t
#: Fixed hyperparameters on the targets' scale (~1e-3 here): the rest is what is tested, not
#: the fit, and the diagnostics of a fixed fit are tested in tests/core/test_diagnostics.py.
NOT_DIAGNOSED = pytest.mark.filterwarnings("ignore::gpdmp_cli.errors.GpdmpWarning")


def _reach(duration: float, rate: float, mask: np.ndarray | None = None) -> Demonstration:
    """A minimum-jerk reach of 0.3 m over ``duration`` [s] at ``rate`` [Hz], analytic
    derivatives: it starts and ends at rest."""
    t = np.arange(round(duration * rate) + 1) / rate
    u = t / duration
    x = 0.3 * (10 * u**3 - 15 * u**4 + 6 * u**5)
    xd = 0.3 * (30 * u**2 - 60 * u**3 + 30 * u**4) / duration
    xdd = 0.3 * (60 * u - 180 * u**2 + 120 * u**3) / duration**2
    m = np.ones(t.size, dtype=bool) if mask is None else mask
    return Demonstration(t=t, x=x[:, None], xd=xd[:, None], xdd=xdd[:, None], mask=m,
                         source="reach")  # fmt: skip


def _times(X: np.ndarray, p: DmpParams = TABLE_I) -> np.ndarray:
    """Times [s] of log-phases X (ln s = ln s0 - gamma t / tau)."""
    return (np.log(p.s0) - X) * p.tau / p.gamma


def test_the_rest_lasts_a_quarter_of_the_demo_at_its_own_spacing() -> None:
    """100 s at 4 Hz: dt = 0.25 s, k = int(100 / 8000 / 0.25) = 0 -> 1 (no grid), so
    K = ceil(25 / 0.25) = 100 samples at 100.25, 100.5, ..., 125 s. (The rates of these tests
    are powers of two: their spacings and the ratios span / dt are exact in binary.)"""
    d = _reach(100.0, 4.0)
    X = rest_samples(d, TABLE_I)
    assert X.shape == (100,)
    # exact times; ln s = -0.05 t and back: a few ulp of ~100 s
    assert_allclose(_times(X), 100.0 + 0.25 * np.arange(1, 101), rtol=0, atol=1e-12)
    # a longer span is taken as asked: 40 s -> 160 samples to 140 s
    X40 = rest_samples(d, TABLE_I, span=40.0)
    assert X40.shape == (160,)
    assert_allclose(_times(X40)[-1], 140.0, rtol=0, atol=1e-12)  # as above
    # a shorter one is raised to the quarter of the duration
    assert rest_samples(d, TABLE_I, span=10.0).shape == (100,)
    # the phase's own time scale: ln s = ln s0 - gamma t / tau
    p = DmpParams(gamma=0.2, tau=2.0, s0=0.5)
    assert_allclose(rest_samples(d, p)[0], np.log(0.5) - 0.1 * 100.25, rtol=1e-14)  # ulps


def test_a_long_fast_recording_shares_rest_times_on_a_grid() -> None:
    """100 s at 1024 Hz: dt = 1/1024 s, k = int(100 / 8000 x 1024) = int(12.8) = 12,
    K = 25 x 1024 = 25 600 samples (the same weight of the rest), in groups of 12 equal
    times: ceil(25 600 / 12) = 2 134 distinct times 12/1024 s apart (the last group of 4),
    from 100 + 12/1024 s to 100 + 2 134 x 12/1024 = 125.0078125 s."""
    d = _reach(100.0, 1024.0)
    X = rest_samples(d, TABLE_I)
    assert X.shape == (25_600,)
    times, counts = np.unique(_times(X).round(9), return_counts=True)
    assert times.size == 2_134
    assert np.all(counts[:-1] == 12) and counts[-1] == 4
    # exact binary fractions; ln s = -0.05 t and back: a few ulp of ~100 s
    assert_allclose(times, 100.0 + 12 / 1024 * np.arange(1, 2_135), rtol=0, atol=1e-12)


def test_the_rest_uses_the_median_spacing() -> None:
    """10 s at 8 Hz with its samples between 4 and 6 s dropped (one 2.125 s gap): the median
    spacing is still 0.125 s, so K = 2.5 / 0.125 = 20, the last at 12.5 s."""
    d = _reach(10.0, 8.0)
    keep = (d.t < 4.0) | (d.t > 6.0)
    gappy = Demonstration(t=d.t[keep], x=d.x[keep], xd=d.xd[keep], xdd=d.xdd[keep],
                          mask=d.mask[keep], source="gap")  # fmt: skip
    X = rest_samples(gappy, TABLE_I)
    assert X.shape == (20,)
    assert_allclose(_times(X)[[0, -1]], [10.125, 12.5], rtol=0, atol=1e-13)  # ulps of ~10 s


def test_the_training_set_holds_each_demos_rest_after_its_samples() -> None:
    """Two demos at 4 Hz: 100 s with 200 of its 401 samples taught, 40 s all taught (K = 10 /
    0.25 = 40). Layout: demo 1's taught samples, its 100 rest samples, demo 2's 161, its 40;
    the rest's targets are 0 and flagged virtual; its target variance (from the smoother's std)
    is that of the demo's last sample."""
    mask = np.zeros(401, dtype=bool)
    mask[100:300] = True
    a = _reach(100.0, 4.0, mask)
    std = np.zeros((401, 1, 3))
    std[:, 0, 2] = np.linspace(1e-3, 2e-3, 401)  # the acceleration's std [m/s^2]
    a = Demonstration(t=a.t, x=a.x, xd=a.xd, xdd=a.xdd, mask=mask, deriv_std=std, source="a")
    b = _reach(40.0, 4.0)
    std_b = np.zeros((161, 1, 3))
    std_b[:, 0, 2] = 1e-3
    b = Demonstration(t=b.t, x=b.x, xd=b.xd, xdd=b.xdd, mask=b.mask, deriv_std=std_b, source="b")
    ts = training_set([a, b], TABLE_I, rest=True)
    sizes = [200, 100, 161, 40]
    assert ts.X.shape == (sum(sizes),) and ts.Y.shape == (sum(sizes), 1)
    edges = np.cumsum([0, *sizes])
    virtual = np.zeros(sum(sizes), dtype=bool)
    virtual[edges[1] : edges[2]] = virtual[edges[3] : edges[4]] = True
    assert np.array_equal(ts.virtual, virtual)
    assert np.all(ts.Y[virtual] == 0.0)
    f_a = forcing_targets(a.x, a.xd, a.xdd, a.x[-1], TABLE_I)
    assert np.array_equal(ts.Y[: edges[1]], f_a[mask])  # the same arithmetic, the same bits
    # exact times; ln s = -0.05 t and back: a few ulp of ~100 s
    assert_allclose(_times(ts.X[edges[1] : edges[2]])[[0, -1]], [100.25, 125.0], rtol=0,
                    atol=1e-12)  # fmt: skip
    assert_allclose(_times(ts.X[edges[3] : edges[4]])[[0, -1]], [40.25, 50.0], rtol=0, atol=1e-12)
    # tau^2 s_a with tau = 1: the rest of a repeats a's last variance (2e-3)^2, b's (1e-3)^2
    assert_allclose(ts.target_var[edges[1] : edges[2]], 4e-6, rtol=1e-12)  # a square's rounding
    assert_allclose(ts.target_var[edges[3] : edges[4]], 1e-6, rtol=1e-12)
    # without the rest: only the taught samples, none virtual
    plain = training_set([a, b], TABLE_I)
    assert plain.X.shape == (361,) and not plain.virtual.any()
    assert np.array_equal(plain.X, np.concatenate([ts.X[: edges[1]], ts.X[edges[2] : edges[3]]]))


def _train(lengthscale: float, params: DmpParams = TABLE_I, **changes) -> object:
    hyper = {"lengthscale": (lengthscale,), "signal_std": (1e-3,), "noise_std": (1e-6,)}
    return train_agent("a", [_reach(100.0, 4.0)], params, TrainSettings(rest_after_end=True),
                       hyper=hyper, optimize=frozenset(), **changes)  # fmt: skip


@NOT_DIAGNOSED
@pytest.mark.parametrize(
    ("lengthscale", "tau", "input_kind", "rest_end"),
    [
        # 4 l tau / gamma = 8 s < 25 s: the quarter of the duration stands, 100 samples
        (0.1, 1.0, "log_phase", 125.0),
        # 4 x 0.5 / 0.05 = 40 s > 25 s: refitted with 160 samples to 140 s
        (0.5, 1.0, "log_phase", 140.0),
        # 4 x 0.3 / 0.05 = 24 s < 25 s at tau = 1, but 48 s at tau = 2 (192 samples)
        (0.3, 1.0, "log_phase", 125.0),
        (0.3, 2.0, "log_phase", 148.0),
        # a length-scale over the raw phase s is no time: no extension
        (0.5, 1.0, "phase", 125.0),
    ],
)
def test_the_rest_reaches_four_fitted_lengthscales_past_the_end(
    lengthscale: float, tau: float, input_kind: str, rest_end: float
) -> None:
    p = DmpParams(tau=tau)
    agent = _train(lengthscale, p, input_kind=input_kind)
    assert agent.virtual is not None
    assert int(agent.virtual.sum()) == round((rest_end - 100.0) / 0.25)
    assert int((~agent.virtual).sum()) == 401
    # the last rest sample's time: exact, then ln s = -gamma t / tau and back (ulps of ~150 s)
    assert_allclose(_times(agent.X[agent.virtual], p).max(), rest_end, rtol=0, atol=1e-12)
    assert_allclose(agent.lengthscale, [lengthscale], rtol=0)  # fixed: the refit keeps it


@NOT_DIAGNOSED
def test_rest_after_end_is_on_by_default_and_false_trains_on_the_recording_only() -> None:
    """The config's default (what `gpdmp train` uses) is the rest; ``rest_after_end = false``
    trains on the recorded samples only."""
    agents = '[[agent]]\nname = "a"\n'
    on = config_from_text(agents, Path(".")).train_settings()
    off = config_from_text(f"[gp]\nrest_after_end = false\n{agents}", Path(".")).train_settings()
    assert on.rest_after_end is True and off.rest_after_end is False
    hyper = {"lengthscale": (0.1,), "signal_std": (1e-3,), "noise_std": (1e-6,)}
    demo = _reach(100.0, 4.0)
    with_rest = train_agent("a", [demo], TABLE_I, on, hyper=hyper, optimize=frozenset())
    without = train_agent("a", [demo], TABLE_I, off, hyper=hyper, optimize=frozenset())
    assert int(with_rest.virtual.sum()) == 100 and with_rest.X.shape == (501,)
    assert without.X.shape == (401,) and not without.virtual.any()
    assert _times(without.X).max() == pytest.approx(100.0, abs=1e-12)  # the demo's last sample
