"""What the robot scenes of the tests share (tests/two_arms.py, tests/reliability/robot_scene.py):
a Cartesian teaching CSV (force 5 N while guided) and its recording and training through the
CLI."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from gpdmp_cli.cli.app import app


def write_reach_csv(path: Path, t: np.ndarray, x: np.ndarray) -> None:
    """t (T,) [s], x (T, 3) [m] as a recording: t, x, y, z and a guiding force of 5 N."""
    rows = ["t,x,y,z,f"] + [f"{ti:.4f},{a:.6f},{b:.6f},{c:.6f},5.0" for ti, (a, b, c) in
                            zip(t, x, strict=True)]  # fmt: skip
    path.write_text("\n".join(rows) + "\n")


def record_and_train(config: Path, demos: Path, model: Path) -> Path:
    """``gpdmp record config -o demos`` then ``gpdmp train demos -o model``; the model."""
    runner = CliRunner()
    res = runner.invoke(app, ["record", str(config), "-o", str(demos)])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["train", str(demos), "-o", str(model)])
    assert res.exit_code == 0, res.output
    return model
