"""What training derives from the recording when the config gives nothing (core.dmp.train): the
noise floor from the smoother's target variance (core.dmp.dmp.target_variance) and the length-scale
floor from the smoother's time scale; and the ``lengthscale_floor`` diagnostic of a fit at the
smallest length-scale the reduced-rank basis resolves (core.dmp.diagnostics).

Rules (core.dmp.train ``_train_gp`` / ``_fit_dim``): the noise_std search starts at
sqrt(mean of the target variance over the recorded samples) per dimension (the virtual rest
excluded), the lengthscale search at RESOLUTION = 0.5 x gamma / tau x the sharpest demo's
time scale, each only when above the data-derived lower bound and held at half the upper one;
bounds given in the config replace them."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.core.dmp.diagnostics import SHARP_RATIO, diagnose_fit
from gpdmp_cli.core.dmp.dmp import DmpParams, forcing_targets, target_variance
from gpdmp_cli.core.dmp.forcing import DimFit
from gpdmp_cli.core.dmp.train import train_agent
from gpdmp_cli.core.gp.gp import Hyper

TABLE_I = DmpParams()  # alpha 0.1, beta 0.025, gamma 0.05, tau 1
#: The fits here are one-parameter searches on a synthetic reach; their diagnoses are not what
#: is tested (tests/core/test_diagnostics.py).
NOT_DIAGNOSED = pytest.mark.filterwarnings("ignore::gpdmp_cli.errors.GpdmpWarning")


def _reach(duration: float, rate: float, **fields) -> Demonstration:
    """A minimum-jerk reach of 0.3 m over ``duration`` [s] at ``rate`` [Hz], analytic
    derivatives; ``fields`` set mask, deriv_std, time_scale."""
    t = np.arange(round(duration * rate) + 1) / rate
    u = t / duration
    x = 0.3 * (10 * u**3 - 15 * u**4 + 6 * u**5)
    xd = 0.3 * (30 * u**2 - 60 * u**3 + 30 * u**4) / duration
    xdd = 0.3 * (60 * u - 180 * u**2 + 120 * u**3) / duration**2
    fields.setdefault("mask", np.ones(t.size, dtype=bool))
    return Demonstration(t=t, x=x[:, None], xd=xd[:, None], xdd=xdd[:, None], source="reach",
                         **fields)  # fmt: skip


def _fit_one(demos: list[Demonstration], name: str, params: DmpParams = TABLE_I, **changes):
    """Train with only ``name`` searched (exact GP, no restarts), the others fixed; the fit
    record of the one dimension."""
    fixed = {"lengthscale": (0.05,), "signal_std": (1e-3,), "noise_std": (1e-5,)}
    fixed.pop(name)
    agent = train_agent("a", demos, params, hyper=fixed, optimize=frozenset({name}),
                        method="exact", restarts=0, **changes)  # fmt: skip
    (fit,) = agent.forcing.dims
    return agent, fit


def _rms(y: np.ndarray) -> float:
    return float(np.sqrt(np.mean(y**2)))


# --- the noise floor ---------------------------------------------------------------------------


def test_target_variance_by_hand() -> None:
    """(alpha beta s_x)^2 + (alpha tau s_v)^2 + (tau^2 s_a)^2 with alpha 0.4, beta 0.1, tau 2:
    the weights 0.04, 0.8, 4."""
    p = DmpParams(alpha=0.4, beta=0.1, tau=2.0)
    std = np.array([[[25.0, 5.0, 0.75], [0.0, 0.0, 0.0]],  # 1 + 16 + 9, 0
                    [[0.0, 1.25, 0.0], [50.0, 0.0, 0.25]]])  # 1, 4 + 1  # fmt: skip
    assert_allclose(target_variance(std, p), [[26.0, 0.0], [1.0, 5.0]], rtol=1e-14)  # ulps


def _smoothed(mask: np.ndarray) -> Demonstration:
    """100 s at 4 Hz whose smoother's acceleration std is 2e-5 m/s^2 before 50 s and 4e-5
    after (position and velocity std 0): target variance 4e-10, then 16e-10 (tau = 1)."""
    t = np.arange(401) / 4.0
    std = np.zeros((401, 1, 3))
    std[:, 0, 2] = np.where(t < 50.0, 2e-5, 4e-5)
    return _reach(100.0, 4.0, mask=mask, deriv_std=std)


@NOT_DIAGNOSED
@pytest.mark.parametrize("rest", [False, True])
def test_the_noise_floor_is_the_rms_target_std_of_the_recorded_samples(rest: bool) -> None:
    """Taught from 25 s on: 100 samples with variance 4e-10 (25..49.75 s) and 201 with 16e-10,
    so the floor is sqrt((100 x 4 + 201 x 16) / 301 x 1e-10) = 3.47e-5, with or without the
    rest (100 virtual samples that repeat the last variance, 16e-10, and do not count)."""
    t = np.arange(401) / 4.0
    demo = _smoothed(t >= 25.0)
    agent, fit = _fit_one([demo], "noise_std", rest_after_end=rest)
    floor = math.sqrt((100 * 4e-10 + 201 * 16e-10) / 301)
    lo, hi = fit.bounds["noise_std"]
    assert_allclose(lo, floor, rtol=1e-12)  # a mean of 301 squares and a square root
    assert fit.smoother_floors == ("noise_std",)
    # the upper bound is the targets' RMS (the rest's zeros included), and the floor below half
    # of it: the rule's clamp is not what set it
    f = forcing_targets(demo.x, demo.xd, demo.xdd, demo.x[-1], TABLE_I)[demo.mask, 0]
    y = np.concatenate([f, np.zeros(100)]) if rest else f
    assert_allclose(hi, _rms(y), rtol=1e-12)  # the same mean of squares, summed in another order
    assert lo < 0.5 * hi
    assert int(agent.virtual.sum()) == (100 if rest else 0)


@NOT_DIAGNOSED
def test_given_noise_bounds_replace_the_floor_and_no_smoother_std_means_no_floor() -> None:
    demo = _smoothed(np.ones(401, dtype=bool))
    _, fit = _fit_one([demo], "noise_std", bounds={"noise_std": (1e-9, 1e-3)})
    assert fit.bounds["noise_std"] == (1e-9, 1e-3) and fit.smoother_floors == ()
    # without the smoother's std: the data-derived bounds, 1e-6 to 1 x the targets' RMS
    _, fit = _fit_one([_reach(100.0, 4.0)], "noise_std")
    lo, hi = fit.bounds["noise_std"]
    f = forcing_targets(demo.x, demo.xd, demo.xdd, demo.x[-1], TABLE_I)[:, 0]
    assert_allclose([lo, hi], [1e-6 * _rms(f), _rms(f)], rtol=1e-12)  # as above
    assert fit.smoother_floors == ()


@NOT_DIAGNOSED
def test_a_noise_floor_above_half_the_targets_rms_is_held_at_half() -> None:
    """An acceleration std of 1 m/s^2 (far above the ~1e-4 targets): the floor would be 1, it
    is held at half the upper bound so that the search keeps a range."""
    std = np.zeros((401, 1, 3))
    std[:, 0, 2] = 1.0
    _, fit = _fit_one([_reach(100.0, 4.0, deriv_std=std)], "noise_std")
    lo, hi = fit.bounds["noise_std"]
    assert lo == 0.5 * hi and hi < 1e-3
    assert fit.smoother_floors == ("noise_std",)


# --- the lengthscale floor ---------------------------------------------------------------------


@NOT_DIAGNOSED
@pytest.mark.parametrize(("tau", "floor"), [(1.0, 0.05), (2.0, 0.025)])
def test_the_lengthscale_floor_is_half_the_sharpest_smoother_time_scale(
    tau: float, floor: float
) -> None:
    """Two demos whose smoother resolved 2 s and 3 s: the floor is 0.5 x gamma / tau x 2 s in
    log-phase, 0.05 at tau = 1 and 0.025 at tau = 2 (above the data-derived lower bound, half
    the log-phase spacing 0.25 s x gamma / tau: 0.00625 and 0.003125)."""
    demos = [_reach(50.0, 4.0, time_scale=np.array([2.0])),
             _reach(50.0, 4.0, time_scale=np.array([3.0]))]  # fmt: skip
    _, fit = _fit_one(demos, "lengthscale", DmpParams(tau=tau))
    assert_allclose(fit.bounds["lengthscale"][0], floor, rtol=1e-14)  # a product of 4 numbers
    assert fit.smoother_floors == ("lengthscale",)


@NOT_DIAGNOSED
def test_no_lengthscale_floor_without_every_time_scale_or_on_the_raw_phase() -> None:
    one_unknown = [_reach(50.0, 4.0, time_scale=np.array([2.0])), _reach(50.0, 4.0)]
    _, fit = _fit_one(one_unknown, "lengthscale")
    # the data-derived bound: half the median spacing of the distinct inputs, 0.25 s x 0.05 / 2
    assert_allclose(fit.bounds["lengthscale"][0], 0.00625, rtol=1e-9)  # spacing of ln s values
    assert fit.smoother_floors == ()
    timed = [_reach(50.0, 4.0, time_scale=np.array([2.0]))]
    _, fit = _fit_one(timed, "lengthscale", input_kind="phase")
    assert fit.smoother_floors == () and fit.bounds["lengthscale"][0] < 0.05


# --- the lengthscale_floor diagnostic ----------------------------------------------------------


def _fit(lengthscale: float, noise_std: float, basis_floor: float | None) -> DimFit:
    h = Hyper(lengthscale=lengthscale, signal_std=1.0, noise_std=noise_std)
    bounds = {"lengthscale": (1e-3, 10.0), "signal_std": (1e-3, 100.0), "noise_std": (1e-7, 1.0)}
    return DimFit(hyper=h, log_marginal_likelihood=0.0, fit_rmse=0.0, bounds=bounds,
                  optimized=("lengthscale", "signal_std", "noise_std"),
                  lengthscale_floor=basis_floor)  # fmt: skip


def test_a_sharp_fit_at_the_basis_floor_is_diagnosed() -> None:
    """sigma_f / sigma_n = 1e5 > SHARP_RATIO = 1e4 at the smallest length-scale the basis
    resolves (0.02): the fit would be sharper still."""
    assert SHARP_RATIO == 1e4
    (d,) = diagnose_fit(1, _fit(0.02, 1e-5, 0.02))
    assert (d.code, d.dim, d.value, d.limit) == ("lengthscale_floor", 1, 0.02, 0.02)
    assert "max_basis" in d.fix and "signal_std / noise_std = 1e+05 > 10000" in d.message
    # within BOUND_RTOL (1e-6) of the floor counts as at it
    assert [x.code for x in diagnose_fit(0, _fit(0.02 * (1 + 5e-7), 1e-5, 0.02))] == [
        "lengthscale_floor"
    ]


def test_no_lengthscale_floor_diagnosis_off_the_floor_or_for_a_noisy_fit() -> None:
    assert diagnose_fit(0, _fit(0.0201, 1e-5, 0.02)) == []  # 0.5 % above the floor
    assert diagnose_fit(0, _fit(0.02, 2e-4, 0.02)) == []  # sigma_f / sigma_n = 5 000
    assert diagnose_fit(0, _fit(0.02, 1e-5, None)) == []  # the basis resolved the lower bound
