"""Issue 24, item 7: a --goal or --start that no recording could hold (1e300, inf, NaN) is one
line and exit 1 before anything runs, and metrics.json never fails on a non-finite value."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from gpdmp_cli.cli.app import app
from gpdmp_cli.io.replay_file import metrics_json


@pytest.mark.parametrize(
    "item", ["--goal=arm=1e300,0,0", "--start=arm=1e300,0,0", "--goal=arm=inf,0,0",
             "--start=arm=nan,0,0", "--goal=arm=0,-1e13,0"],
)  # fmt: skip
def test_a_position_out_of_range_is_one_line(item: str, robot_model: Path, tmp_path: Path) -> None:
    for robots in ([], ["--no-robots"]):
        res = CliRunner().invoke(app, ["replay", str(robot_model), "--dt", "0.01", item,
                                       "-o", str(tmp_path / "r.h5"), *robots])  # fmt: skip
        assert res.exit_code == 1, res.output
        assert "Traceback" not in res.output
        assert res.stderr.strip().splitlines() == [res.stderr.strip()]
        assert "must be a finite number within +-1e+12" in res.stderr
    assert list(tmp_path.iterdir()) == []


def test_metrics_json_writes_non_finite_values_as_null() -> None:
    text = metrics_json({"a": [1.0, float("inf")], "b": np.float64("nan"), "c": (np.inf,)})
    assert json.loads(text) == {"a": [1.0, None], "b": None, "c": [None]}
