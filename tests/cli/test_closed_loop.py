"""gpdmp replay --plant / --hold / --goal-at (issue 21): the online team against simulated
arms on Sim 2; its metrics and replay file, and its option errors."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner, Result

from gpdmp_cli.cli import app as app_module

runner = CliRunner()
REPO = Path(__file__).resolve().parents[2]


def run(*args: str | Path) -> Result:
    return runner.invoke(app_module.app, [str(a) for a in args])


@pytest.fixture(scope="module")
def sim2(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("cl")
    assert run("record", REPO / "configs" / "sim2.toml", "-o", d / "demos.h5").exit_code == 0
    assert run("train", d / "demos.h5", "-o", d / "model.h5").exit_code == 0
    return d


def test_a_lagging_held_arm_delays_the_team(sim2: Path) -> None:
    res = run("replay", sim2 / "model.h5", "-o", sim2 / "cl.h5", "--metrics", sim2 / "cl.json",
              "--plant", "lag:0.05,noise:0.01", "--hold", "agent2@40-45",
              "--goal-at", "agent1@60=310", "--goal-at", "agent2@60=410")  # fmt: skip
    assert res.exit_code == 0, res.output
    m = json.loads((sim2 / "cl.json").read_text())
    cl = m["closed_loop"]
    assert cl["plant"] == "lag:0.05,noise:0.01"
    assert 4.0 <= cl["phase_delay"] <= 5.0  # held 5 s: the team waited most of it
    assert cl["holds"] == [{"agent": "agent2", "start": 40.0, "end": 45.0}]
    assert [g["pose"] for g in cl["goal_changes"]] == [[310.0], [410.0]]
    with h5py.File(sim2 / "cl.h5") as f:
        end = {name: float(f[f"agents/{name}/x"][-1, 0]) for name in ("agent1", "agent2")}
    for name, goal in (("agent1", 310.0), ("agent2", 410.0)):
        # measured to the moved goal; Table I's slow spring (alpha beta = 0.0025) has moved the
        # agent only part of the 10 units on by the end, past the old goal (~300 / ~400)
        assert m["agents"][name]["goal_error"] == pytest.approx(abs(end[name] - goal))
        assert goal - 10.0 + 0.5 < end[name] < goal, name
    with h5py.File(sim2 / "cl.h5") as f:
        y = f["agents/agent2/x_measured"][()]
        t = f["agents/agent2/t"][()]
    held = (t >= 40.0) & (t < 45.0)
    assert np.ptp(y[held]) == 0.0  # the arm did not move while held


def test_without_hold_or_noise_the_closed_loop_is_the_replay(sim2: Path) -> None:
    assert run("replay", sim2 / "model.h5", "-o", sim2 / "open.h5").exit_code == 0
    assert (
        run("replay", sim2 / "model.h5", "-o", sim2 / "lag.h5", "--plant", "delay:0").exit_code == 0
    )
    with h5py.File(sim2 / "open.h5") as a, h5py.File(sim2 / "lag.h5") as b:
        for name in ("agent1", "agent2"):
            assert np.array_equal(a[f"agents/{name}/x"][()], b[f"agents/{name}/x"][()])


@pytest.mark.parametrize(
    "args, match",
    [
        (["--plant", "spring:1"], "expected lag:T or delay:T"),
        (["--plant", "lag:-1"], "T must be > 0"),
        (["--plant", "lag:0.1,gain:2"], "unknown part"),
        (["--hold", "agent2@45-40"], "0 <= T0 < T1"),
        (["--hold", "agent2"], "expected NAME@T0-T1"),
        (["--hold", "nobody@1-2"], "unknown agent 'nobody'"),
        (["--goal-at", "agent1=3"], "expected NAME@T=X"),
        (["--plant", "lag:0.1", "--goal-at", "agent1@60=1,2"], "agent1@60: needs 1 numbers"),
        (["--plant", "lag:0.1", "--push", "agent1@10=1"], "--push is for the open-loop"),
    ],
)
def test_closed_loop_option_errors(sim2: Path, args: list[str], match: str) -> None:
    res = run("replay", sim2 / "model.h5", "-o", sim2 / "bad.h5", *args)
    assert res.exit_code == 1 and match in res.stderr, res.output
    assert not (sim2 / "bad.h5").exists()
