"""A two-agent team that no bundled config holds: a lift-and-swing in 3-D (minimum-jerk
progress, x forward 0.25 m, y sideways 0.15 m and back, z up 0.2 m and back, 80 s), the agents
side by side along y (offset 0.35 m), the first taught in [0, 48] s, the second in [36, 80] s,
10 Hz Cartesian samples with analytic derivatives. gpdmp's defaults carry the object; the
paper's model does not (docs/model.md, "Carrying an object")."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from gpdmp_cli.config import config_from_text
from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.core.team.replay import replay
from gpdmp_cli.pipeline.train import train_team

pytestmark = pytest.mark.slow  # a two-agent team trained and replayed (about 12 s)

DURATION = 80.0  # [s]
OFFSET = np.array([0.0, 0.35, 0.0])  # [m] second minus first

CONFIG = """
[gp]  # fixed: 0.2 s length-scale (at gamma = 0.05), sigma_f ~ the targets' scale alpha |x'|
lengthscale = 0.01
signal_std = 0.001
noise_std = 1e-6
optimize = false
[[agent]]
name = "a"
[[agent]]
name = "b"
[[link]]
between = ["a", "b"]
"""


def _path(t: np.ndarray) -> np.ndarray:
    u = np.clip(t / DURATION, 0.0, 1.0)
    s = 10 * u**3 - 15 * u**4 + 6 * u**5
    return np.stack([0.25 * s, 0.15 * np.sin(np.pi * s) ** 2, 0.2 * np.sin(np.pi * s)], axis=1)


def _demos() -> dict[str, list[Demonstration]]:
    t = np.arange(0.0, DURATION + 1e-9, 0.1)
    h = 1e-4  # central differences of the analytic path: error ~h^2 |x'''| ~ 1e-12
    x = _path(t)
    xd = (_path(t + h) - _path(t - h)) / (2 * h)
    xdd = (_path(t + h) - 2 * x + _path(t - h)) / h**2
    return {
        "a": [Demonstration(t=t, x=x, xd=xd, xdd=xdd, mask=t <= 48.0, source="a")],
        "b": [Demonstration(t=t, x=x + OFFSET, xd=xd, xdd=xdd, mask=t >= 36.0, source="b")],
    }


@pytest.fixture(scope="module")
def team():  # type: ignore[no-untyped-def]
    return train_team(config_from_text(CONFIG, Path(".")), _demos())


def _metrics(team, **coop) -> dict:  # type: ignore[no-untyped-def]
    scheme = coop.pop("scheme", None)
    c = dataclasses.replace(team.cooperation, **coop)
    return replay(team, cooperation=c, scheme=scheme, dt=0.01).metrics


def test_defaults_carry_the_object_and_both_agents_track(team) -> None:  # type: ignore[no-untyped-def]
    assert team.cooperation.kinds == ("displacement",)
    # the default offset: the demonstrations' first samples
    assert np.allclose(team.cooperation.offset[0], OFFSET, atol=1e-12)
    dyn = _metrics(team)
    const = _metrics(team, scheme="constant")
    for name in ("a", "b"):
        # measured 0.07 / 0.08 mm (dynamic), 0.58 / 0.50 mm (constant)
        assert dyn["agents"][name]["tracking_rmse"] <= 1e-3
        assert dyn["agents"][name]["tracking_rmse"] < const["agents"][name]["tracking_rmse"]
        assert dyn["agents"][name]["goal_error"] <= 1e-3
    assert dyn["tilt_max_deg"] <= 0.1
    # within 10x of what was measured on 2026-12-24 (the targets above allow 15-90x)
    assert dyn["agents"]["a"]["tracking_rmse"] <= 6.8e-4  # measured 6.75e-5 m; 10x
    assert dyn["agents"]["b"]["tracking_rmse"] <= 7.6e-4  # measured 7.59e-5 m; 10x
    for name in ("a", "b"):
        assert dyn["agents"][name]["goal_error"] <= 1.1e-4  # measured 1.06e-5 m; 10x
    assert dyn["tilt_max_deg"] <= 0.012  # measured 0.00112 deg; 10x
    assert dyn["links"][0]["distance_error_max"] <= 7.8e-5  # measured 7.78e-6 m; 10x
    assert dyn["links"][0]["displacement_error_max"] <= 1.0e-4  # measured 9.96e-6 m; 10x


def test_the_papers_model_drops_the_second_agent(team) -> None:  # type: ignore[no-untyped-def]
    paper = _metrics(team, formation=("distance",), handover_rate=0.0, certainty_floor=0.0)
    # measured: 4.4 / 208 mm, tilt 44 deg, while the distance stays within 0.5 mm
    assert paper["agents"]["b"]["tracking_rmse"] >= 0.05
    assert paper["tilt_max_deg"] >= 20.0
    assert paper["links"][0]["distance_error_max"] <= 1e-3
