"""A small robot scenario for the reliability tests: one KUKA LWR 4 arm taught a 2 s reach of
~11 cm from its home pose (a Cartesian CSV at 100 Hz, force 5 N while guided), recorded and
trained (fixed hyperparameters) in ~2 s, so that replay with IK, .rrd and bag export can be
exercised quickly."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from taught_files import record_and_train, write_reach_csv

RATE_HZ = 100.0
DURATION_S = 2.0
REACH_M = np.array([0.05, 0.08, -0.05])  # [m] inside the arm's reach from home


def write_scene(folder: Path) -> Path:
    """reach.csv, robot.toml, demos.h5 and model.h5 in ``folder``; the model's path."""
    from gpdmp_cli.robot.models import load_robot, tool_position

    robot = load_robot("kuka_lwr4")
    p0 = tool_position(robot, robot.q_neutral)
    t = np.arange(0.0, DURATION_S + 1e-9, 1.0 / RATE_HZ)
    s = t / DURATION_S
    shape = 10 * s**3 - 15 * s**4 + 6 * s**5  # minimum jerk, 0 -> 1
    x = p0 + shape[:, None] * REACH_M
    write_reach_csv(folder / "reach.csv", t, x)
    (folder / "robot.toml").write_text(
        '[gp]\noptimize = false\n\n[replay]\nrerun = "none"\n\n'
        '[[agent]]\nname = "arm"\nrecording = "reach.csv"\nrobot = "kuka_lwr4"\n'
    )
    return record_and_train(folder / "robot.toml", folder / "demos.h5", folder / "model.h5")
