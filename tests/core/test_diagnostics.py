"""Diagnoses of recordings and fits (gpdmp_cli.core.dmp.diagnostics): each kind is raised as a
GpdmpWarning with its fix, kept in the model file, shown by inspect, and refused by
train --strict; recordings that end at rest and move well above their noise raise none."""

from __future__ import annotations

import warnings
from pathlib import Path

import h5py
import numpy as np
from typer.testing import CliRunner

from gpdmp_cli.cli.app import app
from gpdmp_cli.config import RecordConfig, config_from_text
from gpdmp_cli.core.demos.preprocess import process_recording
from gpdmp_cli.core.dmp.diagnostics import CODES, diagnose_fit, diagnose_overshoot
from gpdmp_cli.core.dmp.forcing import DimFit
from gpdmp_cli.core.gp.gp import Hyper
from gpdmp_cli.core.gp.phase_table import PhaseTable
from gpdmp_cli.errors import GpdmpWarning
from gpdmp_cli.pipeline.record import ingest
from gpdmp_cli.pipeline.train import train_team

runner = CliRunner()


def _reach(t: np.ndarray, T: float) -> np.ndarray:
    u = np.clip(t / T, 0.0, 1.0)
    s = 10 * u**3 - 15 * u**4 + 6 * u**5
    return np.stack([0.3 * s, 0.15 * np.sin(np.pi * s)], axis=1)


def _csv(path: Path, t: np.ndarray, x: np.ndarray) -> Path:
    header = "t," + ",".join("xyz"[: x.shape[1]])
    np.savetxt(path, np.column_stack([t, x]), delimiter=",", header=header, comments="",
               fmt="%.9f")  # fmt: skip
    return path


def _train(tmp_path: Path, x: np.ndarray, t: np.ndarray, extra: str = "") -> tuple:
    f = _csv(tmp_path / "a.csv", t, x)
    cfg = config_from_text(f'{extra}\n[[agent]]\nname = "a"\nrecording = "{f}"\n', tmp_path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", GpdmpWarning)
        demos = {k: [i.demo for i in v] for k, v in ingest(cfg).items()}
        team = train_team(cfg, demos)
    return team.agents[0], [str(w.message) for w in caught if w.category is GpdmpWarning]


def test_a_reach_from_rest_to_rest_raises_nothing(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 40.0 + 1e-9, 0.05)
    agent, warned = _train(tmp_path, _reach(t, 40.0) + 2e-5 * rng.standard_normal((t.size, 2)), t)
    assert warned == [] and agent.diagnostics == ()


def test_a_demonstration_that_ends_moving_is_diagnosed(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    t = np.arange(0.0, 30.0 + 1e-9, 0.05)
    x = _reach(t, 40.0) + 2e-5 * rng.standard_normal((t.size, 2))  # stopped at 3/4 of the reach
    agent, warned = _train(tmp_path, x, t)
    assert any("ends moving" in w and "record until the arm is at rest" in w for w in warned)
    codes = [d.code for d in agent.diagnostics]
    assert "moving_end" in codes


def test_a_noise_only_recording_warns(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    t = np.arange(0.0, 20.0 + 1e-9, 0.01)
    x = 2e-5 * rng.standard_normal((t.size, 2))  # the arm never moved
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", GpdmpWarning)
        process_recording(t, x, None, RecordConfig(), "still.csv")
    (w,) = caught  # and not also "ends moving": its end speed is noise too
    assert "still.csv: the recording is mostly noise" in str(w.message)


def test_over_smoothing_is_diagnosed(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 40.0 + 1e-9, 0.05)
    x = _reach(t, 40.0) + 2e-5 * rng.standard_normal((t.size, 2))
    agent, warned = _train(tmp_path, x, t, '[record]\nderivative = "central"\nsmooth_window = 8.0')
    over = [d for d in agent.diagnostics if d.code == "over_smoothed"]
    assert over and over[0].value > over[0].limit  # the residual against 3 x the noise std
    assert any("smooth less" in w for w in warned)


def _fit(**hyper: float) -> DimFit:
    h = Hyper(**{"lengthscale": 0.1, "signal_std": 1.0, "noise_std": 0.01, **hyper})
    bounds = {"lengthscale": (1e-3, 10.0), "signal_std": (1e-3, 100.0), "noise_std": (1e-6, 1.0)}
    return DimFit(hyper=h, log_marginal_likelihood=0.0, fit_rmse=0.0, bounds=bounds,
                  optimized=("lengthscale", "signal_std", "noise_std"))  # fmt: skip


def test_degenerate_hyperparameters_are_named() -> None:
    assert diagnose_fit(0, _fit()) == []
    codes = {d.code for d in diagnose_fit(0, _fit(noise_std=1.0))}  # at its upper bound
    assert codes == {"noise_dominates"}
    assert {d.code for d in diagnose_fit(1, _fit(noise_std=0.5, signal_std=0.4))} == {
        "noise_dominates"
    }  # sigma_n >= sigma_f
    (d,) = diagnose_fit(2, _fit(lengthscale=10.0))
    assert d.code == "over_smoothed" and d.dim == 2 and d.limit == 10.0
    (d,) = diagnose_fit(0, _fit(signal_std=100.0))
    assert d.code == "at_bound" and "signal_std_bounds" in d.fix
    assert set(CODES) >= {"noise_dominates", "at_bound", "over_smoothed", "lengthscale_floor",
                          "forcing_overshoot", "moving_end"}  # fmt: skip


def test_a_forcing_term_beyond_its_targets_is_named() -> None:
    G = 5
    mean = np.array([[0.0], [1.0], [4.0], [1.0], [0.0]])
    one, zero = np.ones(1), np.zeros(1)
    tb = PhaseTable(lo=-1.0, h=0.5, mean=mean, dmean=np.zeros((G, 1)), std=None, dstd=None,
                    tail_lo_mean=zero, tail_lo_std=one, tail_hi_mean=zero, tail_hi_std=one,
                    noise_std=one, signal_std=one)  # fmt: skip
    (d,) = diagnose_overshoot(tb, np.array([[2.0], [-2.0]]))  # 4 > 1.5 x 2
    assert d.code == "forcing_overshoot" and d.value == 4.0 and d.limit == 3.0
    assert "rest_after_end = true" in d.fix  # trained without the rest: suggest it
    (d,) = diagnose_overshoot(tb, np.array([[2.0], [-2.0]]), rest=True)
    assert "rest_after_end" not in d.fix  # never the setting in use
    assert diagnose_overshoot(tb, np.array([[3.0]])) == []


def test_a_fix_never_names_the_setting_in_use() -> None:
    """An over-smoothed demonstration: the fitted smoother's fix is central differences, a
    filter window's is a smaller window or the fitted route."""
    from gpdmp_cli.core.demos.demo import Demonstration
    from gpdmp_cli.core.dmp.diagnostics import diagnose_demos

    t = np.linspace(0.0, 1.0, 50)
    x = (t**2)[:, None]
    z = np.zeros_like(x)
    common = dict(t=t, x=x, xd=2 * t[:, None], xdd=z + 2, mask=np.ones(50, bool),
                  noise_std=np.array([1e-3]), smoothing_residual=np.array([1e-2]))  # fmt: skip
    smoothed = Demonstration(**common, time_scale=np.array([0.01]))  # the fitted smoother
    (d,) = [g for g in diagnose_demos([smoothed]) if g.code == "over_smoothed"]
    assert 'derivative = "central"' in d.fix and '"auto"' not in d.fix
    filtered = Demonstration(**common)  # a moving average or Savitzky-Golay window
    (d,) = [g for g in diagnose_demos([filtered]) if g.code == "over_smoothed"]
    assert "smooth_window" in d.fix and 'derivative = "auto"' in d.fix


def test_diagnoses_are_stored_shown_and_refused_by_strict(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    t = np.arange(0.0, 30.0 + 1e-9, 0.05)
    _csv(tmp_path / "a.csv", t, _reach(t, 40.0) + 2e-5 * rng.standard_normal((t.size, 2)))
    (tmp_path / "cfg.toml").write_text('[[agent]]\nname = "a"\nrecording = "a.csv"\n')
    demos, model = tmp_path / "demos.h5", tmp_path / "model.h5"
    res = runner.invoke(app, ["record", str(tmp_path / "cfg.toml"), "-o", str(demos)])
    assert res.exit_code == 0 and "warning: " in res.stderr and "ends moving" in res.stderr
    res = runner.invoke(app, ["train", str(demos), "-o", str(model), "--strict"])
    assert res.exit_code == 1 and not model.exists()
    assert res.stderr.strip().splitlines()[-1].startswith("error: --strict: agent 'a': ")
    res = runner.invoke(app, ["train", str(demos), "-o", str(model)])
    assert res.exit_code == 0 and "diagnostic moving_end" in res.stdout
    with h5py.File(model) as f:
        g = f["agents/a/diagnostics/0"].attrs
        assert g["code"] == "moving_end" and "fix" in g and "limit" in g and "value" in g
    res = runner.invoke(app, ["inspect", str(model)])
    assert res.exit_code == 0 and "diagnostic a: moving_end" in res.stdout
