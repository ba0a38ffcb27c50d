"""The arms of a replay solved in threads (``robot.arms.solve_arms``, issue 23) are the arms
solved one after the other, bit for bit: every arm has its own model and data, and only when
its arithmetic runs differs."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from gpdmp_cli.core.dmp.model import RobotSpec
from gpdmp_cli.core.team.replay import replay
from gpdmp_cli.io.model import read_model
from gpdmp_cli.robot import arms as arms_module
from gpdmp_cli.robot.arms import solve_arms
from gpdmp_cli.robot.models import load_robot, tool_position

#: Two arms side by side, as in Exp 2 (bases [m, rad]), each tracing a bent 10 cm path.
BASES = ((0.0, 0.4, 0.0, 0.0, 0.0, 0.0), (0.0, -0.4, 0.0, 0.0, 0.0, 0.0))
DT = 1e-3  # [s]: the control rate


@pytest.fixture(scope="module")
def two_arms(
    tmp_path_factory: pytest.TempPathFactory, plot_scenario: Callable[..., dict[str, Path]]
) -> tuple:
    """The trained Sim 2 team (two agents) given a KUKA arm each, and a replay whose paths are
    reachable 3-D curves in front of each arm (the IK sees only the rollout's t and x)."""
    files = plot_scenario(tmp_path_factory.getbasetemp(), "sim2", ("constant", "dynamic"))
    team = read_model(files["model"])
    assert len(team.agents) == 2
    agents = tuple(
        dataclasses.replace(a, robot=RobotSpec("kuka_lwr4", base=b))
        for a, b in zip(team.agents, BASES, strict=True)
    )
    team = dataclasses.replace(team, agents=agents)
    result = replay(team, scheme="dynamic", dt=DT, duration=2.0)
    T = result.rollout.t.shape[0]
    s = np.linspace(0.0, 1.0, T)[:, None]
    x = np.empty((T, 2, 3))
    for i, b in enumerate(BASES):
        robot = load_robot("kuka_lwr4", base=b)
        p0 = tool_position(robot, robot.q_neutral)
        x[:, i] = p0 + np.hstack([0.10 * s, 0.03 * np.sin(np.pi * s), -0.05 * s])
    rollout = dataclasses.replace(result.rollout, x=x)
    return team, dataclasses.replace(result, rollout=rollout)


def test_arms_in_threads_are_the_sequential_arms_bit_for_bit(
    two_arms: tuple, monkeypatch: pytest.MonkeyPatch
) -> None:
    team, result = two_arms
    monkeypatch.setattr(arms_module, "_cores", lambda: 2)  # threads even on a 1-core machine
    seen: list[str] = []
    threaded = solve_arms(team, result, progress=seen.append, parallel=True)
    sequential = solve_arms(team, result, parallel=False)
    assert seen == [a.name for a in team.agents]  # progress in agent order
    for a, b in zip(threaded, sequential, strict=True):
        assert a is not None and b is not None and a.name == b.name
        for field in ("q", "residual", "converged", "at_limit", "velocity_exceeded", "p_tool"):
            assert np.array_equal(getattr(a, field), getattr(b, field)), (a.name, field)
        assert a.report == b.report
        assert a.converged.all()  # control: a real trajectory was tracked, not a failure


def test_the_arms_points_are_the_collision_checks_scene(two_arms: tuple) -> None:
    """The IK of the two arms writes their collision points into one array laid out as the
    check's scene: the check sweeps that very array (no copy, no FK of its own), the points
    are those of the check's own sweep of q, and its result is the one on recomputed points."""
    from gpdmp_cli.robot import clearance
    from gpdmp_cli.robot.collision import arm_capsules, arm_points

    team, result = two_arms
    arms = solve_arms(team, result)
    assert all(a is not None and a.points is not None for a in arms)
    shared = arms[0].points.base
    assert shared is arms[1].points.base and shared.shape[1] == 2 * (7 + 2)
    for a in arms:
        assert np.array_equal(a.points, arm_points(arm_capsules(a.robot, a.name), a.q))
    t = result.rollout.t
    P, _ = clearance._scene_pairs(team, arms, t)
    assert P.X is shared
    alone = [dataclasses.replace(a, points=None) for a in arms]
    P2, _ = clearance._scene_pairs(team, alone, t)
    assert P2.X is not shared and np.array_equal(P2.X, shared)
    a, b = clearance.check_collisions(team, arms, t), clearance.check_collisions(team, alone, t)
    assert a.closest == b.closest and a.contacts == b.contacts
