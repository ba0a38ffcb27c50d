"""A small two-arm team for tests that replay with robots (tests/robot/test_precompile.py,
tests/native): recorded and trained through the CLI in a temp folder."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from taught_files import record_and_train, write_reach_csv


def two_arm_model(folder: Path) -> Path:
    """Two LWR 4 facing each other, each taught a 2 s reach (100 Hz), a displacement link
    between them (the default for positions), trained with fixed hyperparameters."""
    from gpdmp_cli.robot.models import load_robot, tool_position

    t = np.arange(0.0, 2.0 + 1e-9, 0.01)
    s = t / 2.0
    shape = 10 * s**3 - 15 * s**4 + 6 * s**5
    agents = []
    for name, bx, yaw in (("left", -0.75, 0.0), ("right", 0.75, np.pi)):
        base = f"[{bx}, 0, 0, 0, 0, {yaw!r}]"
        robot = load_robot("kuka_lwr4", (bx, 0, 0, 0, 0, yaw))
        x = tool_position(robot, robot.q_neutral) + shape[:, None] * np.array([0.0, 0.08, -0.05])
        write_reach_csv(folder / f"{name}.csv", t, x)
        agents.append(f'[[agent]]\nname = "{name}"\nrecording = "{name}.csv"\n'
                      f'robot = "kuka_lwr4"\nbase = {base}\n')  # fmt: skip
    (folder / "team.toml").write_text(
        '[gp]\noptimize = false\n\n[replay]\nrerun = "none"\n\n' + "\n".join(agents)
        + '\n[[link]]\nbetween = ["left", "right"]\n'
    )  # fmt: skip
    return record_and_train(folder / "team.toml", folder / "d.h5", folder / "model.h5")
