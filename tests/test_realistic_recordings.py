"""Raw recordings train right with every [record] and [gp] setting at its default.

A point-to-point movement of 60 s in 3-D (minimum jerk, 0.3 m forward, a 0.1 m swing sideways
and a 0.15 m lift, at rest at both ends) recorded with encoder-level noise (2e-5 m) at 10 Hz,
100 Hz and 1 kHz as a Cartesian CSV, and once through a KUKA arm's joint angles (1e-5 rad
encoder noise, forward kinematics in ``gpdmp record``), is recorded, trained (hyperparameters
optimised) and replayed at Table I's gains. The issue's targets: tracking RMSE <= 1 mm, goal
error <= 1 mm, |f| within 1.5 x the largest forcing target of the noise-free movement over the
whole replay range, the replay never more than 5 % of the box's diagonal outside the
demonstration's bounding box, and no diagnosis.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from gpdmp_cli.config import config_from_text
from gpdmp_cli.core.dmp.dmp import DmpParams, forcing_targets
from gpdmp_cli.core.team.replay import replay
from gpdmp_cli.errors import GpdmpWarning
from gpdmp_cli.pipeline.record import ingest
from gpdmp_cli.pipeline.train import train_team
from gpdmp_cli.testing.motion import reach_path

pytestmark = pytest.mark.slow  # trains 60 000 samples and more (about 10 s)

DURATION = 60.0  # [s]
NOISE = 2e-5  # [m]


def _path(t: np.ndarray) -> np.ndarray:
    return reach_path(t, DURATION)


def _largest_target(params: DmpParams) -> np.ndarray:
    """(3,) max |f| of the noise-free movement at the model's gains ``params`` (derived from
    the recording's duration by default)."""
    t = np.linspace(0.0, DURATION, 60_001)
    h = 1e-3
    x = _path(t)
    v = (_path(t + h) - _path(t - h)) / (2 * h)
    a = (_path(t + h) - 2 * x + _path(t - h)) / h**2
    return np.abs(forcing_targets(x, v, a, x[-1], params)).max(axis=0)


def _run(tmp_path: Path, recording: Path, agent_extra: str = "") -> dict:
    cfg = config_from_text(
        f'[[agent]]\nname = "a"\nrecording = "{recording}"\n{agent_extra}', tmp_path
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", GpdmpWarning)
        demos = {k: [i.demo for i in v] for k, v in ingest(cfg).items()}
        team = train_team(cfg, demos)
        result = replay(team, dt=0.01)
    agent = team.agents[0]
    demo = demos["a"][0]
    lo, hi = demo.x.min(axis=0), demo.x.max(axis=0)
    x = result.rollout.x[:, 0]
    outside = np.linalg.norm(np.maximum(lo - x, 0) + np.maximum(x - hi, 0), axis=1)
    f = np.abs(np.vstack([agent.table.mean, agent.table.tail_lo_mean, agent.table.tail_hi_mean]))
    t = result.rollout.t
    at_samples = np.stack([np.interp(demo.t - demo.t[0], t, x[:, k]) for k in range(3)], axis=1)
    return {
        "demo": demo,
        "at_samples": at_samples,
        "metrics": result.metrics["agents"]["a"],
        "f_ratio": f.max(axis=0)[: agent.n_dims] / _largest_target(agent.params),
        "outside": float(outside.max() / np.linalg.norm(hi - lo)),
        "warnings": [str(w.message) for w in caught if w.category is GpdmpWarning],
        "diagnostics": agent.diagnostics,
        "n_samples": demo.t.shape[0],
    }


@pytest.fixture(scope="module")
def cartesian(tmp_path_factory: pytest.TempPathFactory) -> dict[float, dict]:
    d = tmp_path_factory.mktemp("realistic")
    rng = np.random.default_rng(11)
    out = {}
    for rate in (10.0, 100.0, 1000.0):
        t = np.arange(0.0, DURATION + 1e-9, 1.0 / rate)
        x = _path(t) + NOISE * rng.standard_normal((t.size, 3))
        f = d / f"reach_{rate:g}hz.csv"
        np.savetxt(f, np.column_stack([t, x]), delimiter=",", header="t,x,y,z", comments="",
                   fmt="%.9f")  # fmt: skip
        out[rate] = _run(d, f)
    return out


#: Per rate [Hz]: (tracking RMSE [m], outside the box [fraction of its diagonal]) measured on
#: 2026-12-24; the tests allow 10x of each, so that a 10x regression fails where the issue's
#: targets (1 mm, 5 %) would let a 100x one pass.
MEASURED = {10.0: (2.09e-5, 1.79e-4), 100.0: (2.81e-6, 7.52e-6), 1000.0: (1.87e-7, 6.31e-8)}


@pytest.mark.parametrize("rate", [10.0, 100.0, 1000.0])
def test_defaults_reproduce_the_movement_at_any_rate(cartesian: dict, rate: float) -> None:
    r = cartesian[rate]
    assert r["n_samples"] == round(DURATION * rate) + 1  # nothing downsampled
    # measured (2026-12-24, gains derived from the duration): tracking 0.017 / 0.003 /
    # 0.00004 mm, goal 0.0024 / 0.0021 / 0.0017 mm (0.27 / 0.24 / 0.19 mm with Table I's
    # gains), |f| / max target <= 1.01, outside the box <= 0.02 %
    assert r["metrics"]["tracking_rmse"] <= 1e-3
    assert r["metrics"]["goal_error"] <= 1e-3
    assert np.all(r["f_ratio"] <= 1.5), r["f_ratio"]
    assert r["outside"] <= 0.05
    assert r["warnings"] == [] and r["diagnostics"] == ()
    tracking, outside = MEASURED[rate]
    assert r["metrics"]["tracking_rmse"] <= 10 * tracking  # measured (MEASURED); 10x
    assert r["outside"] <= 10 * outside  # measured (MEASURED); 10x


def _rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(e**2, axis=1))))


def test_the_replay_is_about_as_close_to_the_true_movement_as_the_recording_allows(
    cartesian: dict,
) -> None:
    """Against the noise-free movement, the replay is within 2.5 x of the smoothed recording's
    own error, which falls with the rate as more samples of the same noise allow (measured:
    replay 0.020 / 0.0028 / 0.0013 mm, smoothed recording 0.0095 / 0.0034 / 0.0013 mm, ratios
    2.1 / 0.82 / 1.0). This is why the issue's "tracking within 2 x across rates" cannot
    hold between 10 Hz and 1 kHz without making the high rates worse."""
    for rate in (10.0, 100.0, 1000.0):
        r = cartesian[rate]
        truth = _path(r["demo"].t)
        smoothed = _rms(r["demo"].x - truth)
        assert _rms(r["at_samples"] - truth) <= 2.5 * smoothed, rate
    errors = [_rms(cartesian[r]["demo"].x - _path(cartesian[r]["demo"].t)) for r in (10.0, 1e3)]
    assert errors[0] > 5.0 * errors[1]  # 100 x the samples: ~sqrt(100) x less error


def test_a_higher_rate_never_tracks_worse(cartesian: dict) -> None:
    """More samples of the same movement only help (the issue asked for "within 2 x of each
    other"; the error falls with the rate instead, so that bound is not met at 10 Hz: see
    docs/user-guide.md, 'Raw recordings, as recorded')."""
    track = [cartesian[r]["metrics"]["tracking_rmse"] for r in (10.0, 100.0, 1000.0)]
    assert track[0] >= track[1] >= track[2]


def test_the_joint_space_route_through_forward_kinematics(tmp_path: Path) -> None:
    """The same reach recorded as a KUKA LWR 4+'s joint angles at 100 Hz with 1e-5 rad encoder
    noise; gpdmp record computes the tool positions by forward kinematics."""
    from gpdmp_cli.robot import load_robot
    from gpdmp_cli.testing import follow_tool_path

    robot = load_robot("kuka_lwr4", (-0.75, 0.0, 0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    rate = 100.0
    t = np.arange(0.0, DURATION + 1e-9, 1.0 / rate)
    start = np.array([-0.3, -0.1, 0.45])
    q = follow_tool_path(robot, start + _path(t), 1.0 / rate, "the reach")
    q = q + 1e-5 * np.random.default_rng(12).standard_normal(q.shape)
    header = ",".join(["t", *(f"q{k + 1}" for k in range(q.shape[1]))])
    f = tmp_path / "arm.csv"
    np.savetxt(f, np.column_stack([t, q]), delimiter=",", header=header, comments="",
               fmt="%.10f")  # fmt: skip
    r = _run(tmp_path, f, 'format = "joint_csv"\nrobot = "kuka_lwr4"\n'
             "base = [-0.75, 0.0, 0.0, 0.0, 0.0, 0.0]\n")  # fmt: skip
    assert r["metrics"]["tracking_rmse"] <= 1e-3
    assert r["metrics"]["goal_error"] <= 1e-3
    assert np.all(r["f_ratio"] <= 1.5), r["f_ratio"]
    assert r["outside"] <= 0.05
    assert r["metrics"]["tracking_rmse"] <= 1.7e-5  # measured 1.69e-6 m on 2026-12-24; 10x
    assert r["metrics"]["goal_error"] <= 5.8e-4  # measured 5.81e-5 m on 2026-12-24; 10x
    # measured 0.0 on 2026-12-24 (never outside): the bound of the 100 Hz Cartesian recording
    assert r["outside"] <= 10 * MEASURED[100.0][1]
