"""The paper's Exp 1 / Exp 2 claims (Figs. 7-9), in joint space through IK on two KUKA LWR 4+.

Each bundled experiment is recorded from its raw robot logs (configs/exp1.toml: joint CSV.gz
with external torques; exp2.toml: a ROS 2 bag with joint states and wrenches; noise, bias,
dropped and duplicated samples, see data/generate_robot.py) and trained once, replayed with no,
constant and dynamic cooperation at the configs' 1 kHz, and every arm is solved by IK; tracking
and formation are measured on p_tool, the forward kinematics of the joint trajectories.

The left arm is taught first ([0, 55] s), the right arm second ([45, 100] s). With gpdmp's
defaults (displacement formation, velocity hand-over, certainty floor) both arms reproduce the
part each was taught while the object stays level: the paper's claim for Exp 2 (Fig. 9). The
paper's model (distance formation, eq. (7); no hand-over), replayed from the same model, does
not: the arm taught second neither follows across the link nor enters its part with the right
velocity, and the object tilts. Both are measured here.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from gpdmp_cli.config import load_config
from gpdmp_cli.core.team.model import MIN_DISTANCE
from gpdmp_cli.core.team.replay import replay
from gpdmp_cli.pipeline.record import ingest
from gpdmp_cli.pipeline.replay import joint_metrics
from gpdmp_cli.pipeline.train import train_team
from gpdmp_cli.robot import tool_positions
from gpdmp_cli.robot.arms import solve_arms
from gpdmp_cli.robot.clearance import check_collisions

pytestmark = pytest.mark.slow  # the bundled robot experiments through IK (about 75 s)

REPO = Path(__file__).resolve().parents[1]
SCHEMES = ("none", "constant", "dynamic")
NAMES = ("left", "right")


def run_experiment(name: str) -> dict:
    cfg = load_config(REPO / "configs" / f"{name}.toml")
    demos = {agent: [item.demo for item in items] for agent, items in ingest(cfg).items()}
    team = train_team(cfg, demos)
    out = {}
    for scheme in SCHEMES:
        result = replay(team, scheme=scheme)
        arms = solve_arms(team, result)
        out[scheme] = (joint_metrics(team, result, arms), arms)
    paper = dataclasses.replace(
        team.cooperation, formation=("distance",), handover_rate=0.0, certainty_floor=0.0
    )
    result = replay(team, cooperation=paper)
    arms = solve_arms(team, result)
    out["paper"] = (joint_metrics(team, result, arms), arms)
    out["team"] = team
    return out


def result_team(exp: dict):  # type: ignore[no-untyped-def]
    """The trained team of an experiment."""
    return exp["team"]


@pytest.fixture(scope="module", params=["exp1", "exp2"])
def experiment(request: pytest.FixtureRequest) -> dict:
    return run_experiment(request.param)


#: The dynamic scheme's numbers measured on 2026-12-24 (1 kHz, on p_tool): tracking RMSE [m]
#: per arm, the tilt's max [deg], the link's distance and own-kind (displacement) error max
#: [m]. The tests allow 10x of each, where the issue's targets (5 mm, 1 deg, 1 mm) let 10-1000x
#: regressions pass.
MEASURED = {
    "exp1": {"left": 3.56e-4, "right": 1.07e-4, "tilt": 1.15e-3, "distance": 4.24e-7,
             "formation": 8.04e-6},
    "exp2": {"left": 4.19e-4, "right": 3.64e-4, "tilt": 1.87e-3, "distance": 1.48e-7,
             "formation": 1.31e-5},
}  # fmt: skip


def metric(exp: dict, scheme: str, key: str, agent: str | None = None) -> float:
    m = exp[scheme][0].metrics
    return m["agents"][agent][key] if agent else m[key]


def test_ik_reproduces_the_reproduced_path(experiment: dict) -> None:
    for scheme in (*SCHEMES, "paper"):
        result, arms = experiment[scheme]
        for i, arm in enumerate(arms):
            # fk(ik(p)) = p to 0.1 mm (the bound; the solver's tolerance is 10 um)
            fk = tool_positions(arm.robot, arm.q)
            assert np.abs(fk - result.rollout.x[:, i]).max() <= 1e-4
            assert np.all(arm.q >= arm.robot.lower) and np.all(arm.q <= arm.robot.upper)
            assert arm.report is None and arm.converged.all()
            assert not arm.velocity_exceeded.any()


def test_dynamic_carries_the_object_and_both_arms_reproduce_their_parts(
    experiment: dict, request: pytest.FixtureRequest
) -> None:
    """Fig. 9's claim, with the issue's numbers (measured: tracking 0.1-0.5 mm, tilt < 0.01 deg,
    distance error ~1e-5 m, one leader switch, goal errors 0.3 mm)."""
    result = experiment["dynamic"][0]
    m = result.metrics
    for name in NAMES:
        assert m["agents"][name]["tracking_rmse"] <= 5e-3, name  # [m] on the IK tool path
        assert m["agents"][name]["goal_error"] <= 2e-3, name
    link = m["links"][0]
    assert link["formation"] == "displacement"
    assert m["tilt_max_deg"] <= 1.0
    assert link["distance_error_max"] <= 1e-3
    t = result.rollout.t
    leader = result.rollout.leader[(t >= 45.0) & (t <= 55.0)]
    assert np.count_nonzero(np.diff(leader)) <= 1  # both taught: no chatter
    measured = MEASURED[request.node.callspec.params["experiment"]]
    for name in NAMES:
        assert m["agents"][name]["tracking_rmse"] <= 10 * measured[name], name  # 10x
    assert m["tilt_max_deg"] <= 10 * measured["tilt"]  # 10x
    assert link["distance_error_max"] <= 10 * measured["distance"]  # 10x
    assert m["formation_error_max"] <= 10 * measured["formation"]  # 10x


def test_dynamic_tracks_better_than_constant_on_each_arm(experiment: dict) -> None:
    for name in NAMES:
        dyn = metric(experiment, "dynamic", "tracking_rmse", name)
        const = metric(experiment, "constant", "tracking_rmse", name)
        assert dyn < const, (name, dyn, const)


def test_dynamic_keeps_the_formation_of_constant(experiment: dict) -> None:
    for key in ("formation_error_max", "formation_error_rms"):
        dyn, const = metric(experiment, "dynamic", key), metric(experiment, "constant", key)
        # within 1 % or 0.2 mm: the formation depends on kappa1 + kappa2, equal in both
        assert abs(dyn - const) <= max(0.01 * const, 2e-4), (key, dyn, const)


def test_no_cooperation_tracks_the_first_arm_but_breaks_the_formation(experiment: dict) -> None:
    none = metric(experiment, "none", "tracking_rmse", "left")
    for scheme in ("constant", "dynamic"):
        assert none < metric(experiment, scheme, "tracking_rmse", "left")
    fe_none = metric(experiment, "none", "links")[0]["distance_error_max"]  # type: ignore[index]
    fe_dyn = metric(experiment, "dynamic", "links")[0]["distance_error_max"]  # type: ignore[index]
    assert fe_none >= 5.0 * fe_dyn, (fe_none, fe_dyn)


def test_the_papers_model_loses_the_second_arm_and_tilts_the_object(experiment: dict) -> None:
    """The limit that made gpdmp go beyond the paper, measured on the same model: with the
    distance formation and no hand-over the distance is kept (<= 1 mm) while the object tilts
    by tens of degrees and the arm taught second misses its part by centimetres (measured:
    Exp 1 24.7 deg, 50 mm; Exp 2 33 deg, 178 mm)."""
    m = experiment["paper"][0].metrics
    dyn = experiment["dynamic"][0].metrics
    assert m["links"][0]["distance_error_max"] <= 1e-3
    assert m["tilt_max_deg"] >= 10.0
    right = m["agents"]["right"]["tracking_rmse"]
    assert right >= 0.02 and right >= 20 * dyn["agents"]["right"]["tracking_rmse"]


def test_the_arms_keep_clear_of_each_other_the_object_and_themselves(experiment: dict) -> None:
    """Exps 1 and 2 are collision-free with the default margin ([ik] min_distance, 3 cm) in
    every scheme: arm-arm, arm-object (the 0.4 m object between the tools) and self pairs
    (``robot.clearance``). Measured 2026-12-24, dynamic: Exp 2 arm-arm 240 mm, arm-object
    76 mm, self 36 mm."""
    for scheme in (*SCHEMES, "paper"):
        result, arms = experiment[scheme]
        check = check_collisions(result_team(experiment), arms, result.rollout.t)
        assert set(check.closest) == {"arm-arm", "arm-object", "self"}
        for kind, c in check.closest.items():
            assert c.distance >= MIN_DISTANCE, (scheme, kind, c)
        assert not check.contacts
