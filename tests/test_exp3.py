"""Exp 3 (issue 20, beyond the paper): two KUKA LWR 4+ carry a tray that turns 30° and tilts 15°
while it moves, each arm taught in part of it (configs/exp3.toml; joint CSVs with noise and
external torques, testing.pose_scenes). Recorded and trained with the defaults (orientation
learnt, a pose link, the taught orientation tracked by a 6-D IK), replayed with dynamic, none
and constant cooperation and with a world-fixed displacement link; every number is measured on
the forward kinematics of the joint trajectories (p_tool, quat_tool)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from gpdmp_cli.config import load_config
from gpdmp_cli.core.demos.quaternion import rotation_angle
from gpdmp_cli.core.team.replay import replay
from gpdmp_cli.errors import GpdmpWarning
from gpdmp_cli.pipeline.record import ingest
from gpdmp_cli.pipeline.replay import joint_metrics
from gpdmp_cli.pipeline.train import train_team
from gpdmp_cli.robot.arms import solve_arms

pytestmark = pytest.mark.slow  # a bundled robot experiment through IK (about 30 s)

REPO = Path(__file__).resolve().parents[1]
NAMES = ("left", "right")
#: Measured on 2026-12-24 (dynamic, 1 kHz, on the FK of q): tracking RMSE on the taught parts
#: [m] and orientation RMSE [deg] per arm, the pose link's relative position [m] and rotation
#: [deg] error max over the whole replay. The tests allow 10x of each; the issue's targets
#: (5 mm, 1 deg; 1 mm, 0.5 deg) are checked as well.
MEASURED = {"left": (2.37e-5, 3.5e-3), "right": (4.84e-5, 5.2e-3), "link": (8.05e-5, 4.6e-3)}


@pytest.fixture(scope="module")
def exp3() -> dict:
    cfg = load_config(REPO / "configs" / "exp3.toml")
    demos = {agent: [item.demo for item in items] for agent, items in ingest(cfg).items()}
    team = train_team(cfg, demos)
    out: dict = {"team": team}
    for scheme in ("dynamic", "none", "constant"):
        result = replay(team, scheme=scheme)
        arms = solve_arms(team, result)
        out[scheme] = (joint_metrics(team, result, arms), arms)
    c = team.cooperation
    world = dataclasses.replace(c, formation=("displacement",) * c.links.shape[0])
    with pytest.warns(GpdmpWarning, match="goals differ from the link's offset"):
        result = replay(team, cooperation=world)  # the turn moved the goals' offset
    out["displacement"] = (joint_metrics(team, result, solve_arms(team, result)), None)
    return out


def test_the_defaults_learn_the_pose(exp3: dict) -> None:
    team = exp3["team"]
    assert all(a.orientation is not None and a.n_state == 6 for a in team.agents)
    assert team.cooperation.kinds == ("pose",) and team.ik.orientation == "taught"


def test_dynamic_carries_the_turning_tray_and_both_arms_reproduce_their_parts(exp3: dict) -> None:
    m = exp3["dynamic"][0].metrics
    for name in NAMES:
        a = m["agents"][name]
        assert a["tracking_rmse"] <= 5e-3 and a["orientation_tracking_rmse_deg"] <= 1.0, name
        assert a["tracking_rmse"] <= 10 * MEASURED[name][0], name
        assert a["orientation_tracking_rmse_deg"] <= 10 * MEASURED[name][1], name
        assert a["goal_error"] <= 1e-3 and a["orientation_goal_error_deg"] <= 0.1, name
    link = m["links"][0]
    assert link["formation"] == "pose"
    assert link["relative_position_error_max"] <= 1e-3
    assert link["relative_rotation_error_max_deg"] <= 0.5
    assert link["relative_position_error_max"] <= 10 * MEASURED["link"][0]
    assert link["relative_rotation_error_max_deg"] <= 10 * MEASURED["link"][1]


def test_the_arms_reach_the_taught_orientation(exp3: dict) -> None:
    """The IK's tool frames (FK of q) turn with the reproduced orientation: within 1e-4 rad
    (the IK's angle tolerance) at every step, while the tray turns by 30° or more."""
    result, arms = exp3["dynamic"]
    q = result.rollout.quat
    for i, arm in enumerate(arms):
        assert arm.converged.all() and not arm.velocity_exceeded.any()
        assert rotation_angle(arm.quat_tool, q[:, i]).max() <= 1e-4
        assert np.degrees(rotation_angle(q[0, i], q[-1, i])) >= 29.0


def test_without_cooperation_or_with_a_world_fixed_offset_the_grasp_breaks(exp3: dict) -> None:
    dyn = exp3["dynamic"][0].metrics["links"][0]
    for kind in ("none", "displacement"):
        other = exp3[kind][0].metrics
        if kind == "displacement":
            rel_pos, rel_rot = _relative_errors(exp3, kind)
        else:
            rel_pos = other["links"][0]["relative_position_error_max"]
            rel_rot = other["links"][0]["relative_rotation_error_max_deg"]
        assert rel_pos >= 5 * dyn["relative_position_error_max"], kind
        assert rel_rot >= 5 * dyn["relative_rotation_error_max_deg"], kind
    # the world-fixed offset cannot follow the turn: the arm taught second misses its part
    right = exp3["displacement"][0].metrics["agents"]["right"]["tracking_rmse"]
    assert right >= 100 * exp3["dynamic"][0].metrics["agents"]["right"]["tracking_rmse"]


def _relative_errors(exp3: dict, kind: str) -> tuple[float, float]:
    """The pose link's errors of a replay whose link was not a pose link (from the model's
    grasp, on the FK of q)."""
    from gpdmp_cli.core.team.team_metrics import pose_errors

    result = exp3[kind][0]
    team = exp3["team"]
    arms = solve_arms(team, result)
    x = np.stack([a.p_tool for a in arms], axis=1)
    q = np.stack([a.quat_tool for a in arms], axis=1)
    pos, rot = pose_errors(x, q, team.cooperation)
    return float(pos.max()), float(rot.max())


def test_dynamic_tracks_better_than_constant(exp3: dict) -> None:
    for name in NAMES:
        dyn = exp3["dynamic"][0].metrics["agents"][name]
        const = exp3["constant"][0].metrics["agents"][name]
        assert dyn["tracking_rmse"] < const["tracking_rmse"], name
