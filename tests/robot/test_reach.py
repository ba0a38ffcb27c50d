"""The reach bound of ``robot.reach`` against the forward kinematics: no random configuration
within the limits puts the tool farther from the base (for every arm, a turned base and a
tool offset), and for the arms whose links line up when stretched the bound is tight."""

from __future__ import annotations

import numpy as np
import pytest

from gpdmp_cli.robot.models import ROBOT_NAMES, load_robot, tool_positions
from gpdmp_cli.robot.reach import tool_reach

BASE = (0.3, -0.4, 0.1, 0.2, -0.1, 1.0)
TOOL = (0.02, 0.0, 0.1)
#: Arms that stretch out straight within their limits: the sampled maximum comes within 1 %
#: of the bound (measured 0.1 % for 20 000 samples). The others keep offsets at right angles
#: (UR5: 28 % below the bound, Panda 10 %, xArm7 5 %).
TIGHT = ("kuka_lwr4", "iiwa14", "kinova")


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_no_configuration_reaches_beyond_the_bound(name: str) -> None:
    robot = load_robot(name, BASE, TOOL)
    reach = tool_reach(robot)
    rng = np.random.default_rng(1)
    Q = rng.uniform(robot.lower, robot.upper, size=(20_000, robot.nq))
    far = np.linalg.norm(tool_positions(robot, Q) - np.asarray(BASE[:3]), axis=1)
    # the bound is a sum of norms, exact up to rounding (~1e-15 m)
    assert far.max() <= reach + 1e-12
    assert far.max() >= (0.99 if name in TIGHT else 0.7) * reach, (far.max(), reach)


def test_the_tool_offset_adds_at_most_its_length() -> None:
    bare = tool_reach(load_robot("kuka_lwr4"))
    with_tool = tool_reach(load_robot("kuka_lwr4", BASE, TOOL))
    assert bare < with_tool <= bare + np.linalg.norm(TOOL) + 1e-12
