"""A replay that ends off its goal says so and why (``core.team.replay.goal_misses``)."""

from __future__ import annotations

import numpy as np
import pytest
from test_goal_reached import _reach_team

from gpdmp_cli.core.team.replay import (
    GOAL_RANGE_FRACTION,
    SETTLE_WT,
    GoalMiss,
    goal_limit,
    goal_misses,
    replay,
)


def test_settle_constant_is_where_the_critically_damped_error_is_a_thousandth() -> None:
    wt = SETTLE_WT
    assert (1 + wt) * np.exp(-wt) == pytest.approx(1e-3, rel=1e-3)


def test_a_reach_cut_short_misses_for_want_of_time_and_says_how_long() -> None:
    team, goal, T = _reach_team(50.0, 4.0, 0.0)
    a = team.agents[0]
    assert goal_limit(a, 1e-3) == pytest.approx(GOAL_RANGE_FRACTION * 0.3)  # no robot: 1 %
    full = replay(team, duration=1.5 * T)
    assert goal_misses(team, full, None, 1e-3) == []
    short = replay(team, duration=0.5 * T)  # half the movement
    (miss,) = goal_misses(team, short, None, 1e-3)
    assert miss.cause == "duration" and miss.agent == "a"
    # the demonstration's 4 s plus 9.233 / w, w = alpha / 2 = 25 / 4 / 2 (tau = 1)
    assert miss.needed == pytest.approx(4.0 + SETTLE_WT / 3.125, rel=1e-12)
    assert "needs about 6.955 s" in miss.describe()
    assert miss.error == pytest.approx(np.linalg.norm(short.rollout.x[-1, 0] - goal))


def test_a_dmp_at_its_goal_with_a_tool_that_is_not_is_out_of_reach() -> None:
    team, _, T = _reach_team(50.0, 4.0, 0.0)
    r = replay(team, duration=1.5 * T)
    tool = r.rollout.x[-1].copy()
    tool[0] += 0.01  # the arm's tool 1 cm short of where its DMP is: cannot reach
    (miss,) = goal_misses(team, r, tool, 1e-3)
    assert miss.cause == "reach" and "out of reach" in miss.describe()


def test_an_arms_miss_is_said_in_mm() -> None:
    arm = GoalMiss("left", 0.00657, 1e-3, "duration", 284.7, metres=True)
    assert arm.describe().startswith("agent 'left' ends 6.57 mm from its goal (more than 1 mm)")
    plain = GoalMiss("a", 0.5, 0.2, "held")
    assert plain.describe().startswith(
        "agent 'a' ends 0.5 units from its goal (more than 0.2 units)"
    )
