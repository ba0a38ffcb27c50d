"""The paper's claims on the bundled scenarios (configs/sim*.toml, data/*.csv), through the
Python API: config -> recordings -> train_team -> replay, at the configs' dt = 1 ms.

Each scenario is trained once per module (fixtures); each replay of 150 s at 1 kHz takes ~1 s.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from gpdmp_cli.config import Config, load_config
from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.core.demos.preprocess import process_recording
from gpdmp_cli.core.team.model import TeamModel
from gpdmp_cli.core.team.replay import ReplayResult, replay
from gpdmp_cli.io.recording import read_cartesian_csv
from gpdmp_cli.pipeline.train import train_team

pytestmark = pytest.mark.slow  # the bundled Sims, trained and replayed at 1 kHz

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"


def _load(name: str) -> tuple[Config, dict[str, list[Demonstration]]]:
    cfg = load_config(CONFIGS / f"{name}.toml")
    demos: dict[str, list[Demonstration]] = {}
    for agent in cfg.agents:
        demos[agent.name] = []
        for path in agent.recording:
            rec = read_cartesian_csv(path)
            demos[agent.name].append(
                process_recording(rec.t, rec.x, rec.force, cfg.record, str(path))
            )
    return cfg, demos


def _demo_range(team: TeamModel, i: int) -> float:
    """Largest per-dimension range of agent i's demonstrations [position units]."""
    x = np.concatenate([d.x for d in team.agents[i].demos])
    return float(np.max(np.ptp(x, axis=0)))


def _tracking(r: ReplayResult, name: str) -> float:
    return float(r.metrics["agents"][name]["tracking_rmse"])


@dataclasses.dataclass(frozen=True)
class Trained:
    config: Config
    team: TeamModel
    runs: dict[str, ReplayResult]
    variants: dict[str, TeamModel] = dataclasses.field(default_factory=dict)


# --- Sim 1: one agent; log-phase vs raw phase (Fig. 1) ------------------------------------------


@pytest.fixture(scope="module")
def sim1() -> Trained:
    cfg, demos = _load("sim1")
    assert cfg.replay.dt == 1e-3 and cfg.gp.input == "log_phase"
    team = train_team(cfg, demos)
    # the same config and optimisation (lengthscale and signal_std, noise fixed at 0.01) on the
    # raw phase s
    phase_cfg = dataclasses.replace(cfg, gp=dataclasses.replace(cfg.gp, input="phase"))
    phase_team = train_team(phase_cfg, demos)
    return Trained(
        cfg,
        team,
        {"log_phase": replay(team), "phase": replay(phase_team)},
        {"phase": phase_team},
    )


def test_sim1_log_phase_gp_reproduces_the_demonstration(sim1: Trained) -> None:
    r = sim1.runs["log_phase"]
    rng = _demo_range(sim1.team, 0)
    m = r.metrics["agents"]["agent1"]
    # the claim: tracking RMSE <= 1 % of the demonstration's range (measured ~3e-5)
    assert m["tracking_rmse"] <= 0.01 * rng
    # and it converges to the goal within the 1.5 x replay (Proposition 1; measured ~3e-5)
    assert m["goal_error"] <= 1e-3 * rng
    # within 10x of today's values (the claims above allow 300x and 36x): measured on
    # 2026-12-24 tracking 3.38e-5 and goal error 2.79e-5 of the range (207.9)
    assert m["tracking_rmse"] <= 3.4e-4 * rng  # 10x
    assert m["goal_error"] <= 2.8e-4 * rng  # 10x


def test_sim1_log_phase_fits_the_targets_better_than_the_raw_phase(sim1: Trained) -> None:
    """Fig. 1: on the raw phase s the data crowds near s = 0 (exponentially), so one length-scale
    cannot suit both ends and the fit suffers; on ln s it is evenly spread."""
    log_agent = sim1.team.agents[0]
    phase_agent = sim1.variants["phase"].agents[0]
    assert (log_agent.input_kind, phase_agent.input_kind) == ("log_phase", "phase")
    assert np.array_equal(log_agent.Y, phase_agent.Y)  # the same forcing targets
    # fit_rmse: RMSE of the posterior mean against the forcing targets. Measured ratio ~0.4;
    # 0.7 asks for a clear win, not a tie within optimiser noise.
    assert float(log_agent.fit_rmse[0]) <= 0.7 * float(phase_agent.fit_rmse[0])


def test_sim1_raw_phase_gp_misses_the_goal(sim1: Trained) -> None:
    """The paper's argument for the transform: the raw-phase GP's f(s = 0) is the value of the
    data near s = 0, not 0, so its replay settles away from the goal; the log-phase one reaches
    it (test above). Measured: 7.5 % of the range."""
    rng = _demo_range(sim1.team, 0)
    phase_agent = sim1.variants["phase"].agents[0]
    f0, _ = phase_agent.table.evaluate(-1e3)  # the low tail: the GP at s = 0
    assert abs(float(f0[0, 0])) > 1e-3  # not the prior mean 0 (a f of 1e-3 shifts x by 0.4)
    assert sim1.runs["phase"].metrics["agents"]["agent1"]["goal_error"] >= 0.01 * rng


# --- Sim 2: two agents, 1-D, sparse data (Fig. 4) -----------------------------------------------


@pytest.fixture(scope="module")
def sim2() -> Trained:
    cfg, demos = _load("sim2")
    team = train_team(cfg, demos)
    assert team.cooperation.scheme == "dynamic" and team.cooperation.kappa_max == 10.0
    return Trained(cfg, team, {s: replay(team, scheme=s) for s in ("constant", "dynamic")})


def test_sim2_dynamic_tracks_the_demonstrations_closer(sim2: Trained) -> None:
    dyn, const = sim2.runs["dynamic"], sim2.runs["constant"]
    for a in sim2.team.agents:
        # the claim: dynamic <= 0.5 x constant for each agent (measured ~0.26 and ~0.42)
        assert _tracking(dyn, a.name) <= 0.5 * _tracking(const, a.name)


def test_sim2_dynamic_kappas_sum_to_kappa_max(sim2: Trained) -> None:
    kappa = sim2.runs["dynamic"].rollout.kappa
    assert kappa.shape[1] == 2
    # eq. (15) at every recorded step: a division and a sum, rounding only
    assert np.max(np.abs(kappa.sum(axis=1) - 10.0)) <= 1e-9 * 10.0
    assert np.ptp(kappa[:, 0]) > 5.0  # and the split really moves between the agents


def test_sim2_formation_error_depends_only_on_the_kappa_sum(sim2: Trained) -> None:
    dyn, const = sim2.runs["dynamic"].metrics, sim2.runs["constant"].metrics
    for key in ("formation_error_max", "formation_error_rms"):
        # the claim: within 1 % of each other (measured: equal to ~1e-13; both have
        # kappa1 + kappa2 = 10, and in 1-D the link's dynamics see only that sum)
        assert dyn[key] == pytest.approx(const[key], rel=0.01)
    assert dyn["formation_error_max"] < 0.01 * 100.0  # and the formation is kept (d = 100)


# --- Sim 3: three agents, 2-D, agent 3 without data (Fig. 5) ------------------------------------


@pytest.fixture(scope="module")
def sim3() -> Trained:
    cfg, demos = _load("sim3")
    team = train_team(cfg, demos)
    return Trained(cfg, team, {s: replay(team, scheme=s) for s in ("constant", "dynamic")})


def test_sim3_dynamic_traces_the_data(sim3: Trained) -> None:
    dyn, const = sim3.runs["dynamic"], sim3.runs["constant"]
    taught = [a.name for a in sim3.team.agents[:2]]  # agents 1 and 2 have data
    mean_dyn = np.mean([_tracking(dyn, n) for n in taught])
    mean_const = np.mean([_tracking(const, n) for n in taught])
    # the claim: dynamic <= 0.7 x constant (measured ~0.04)
    assert mean_dyn <= 0.7 * mean_const
    assert mean_dyn <= 0.43 * mean_const  # measured 0.0432 on 2026-12-24; 10x


def test_sim3_constant_is_too_slow_to_reach_the_goals(sim3: Trained) -> None:
    """At the demonstration's end (t = 100 s) the constant team is farther from its goals."""
    dist = {}
    for s, r in sim3.runs.items():
        k = int(np.argmin(np.abs(r.rollout.t - 100.0)))
        assert r.rollout.t[k] == pytest.approx(100.0)
        dist[s] = float(np.sum(np.linalg.norm(r.rollout.x[k] - r.settings.goal, axis=1)))
    assert dist["constant"] > dist["dynamic"]
