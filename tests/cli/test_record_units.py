"""``gpdmp record`` checks units and names before anything is written: tool positions of an
arm far beyond its reach (a recording in millimetres: the replay reported "worst miss 649 m")
and an unknown robot name in any format (Cartesian CSV too) are one line on stderr that names
the agent, exit code 1, and no output file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner, Result

from gpdmp_cli.cli import app as app_module
from gpdmp_cli.errors import RecordingError
from gpdmp_cli.io.demos import read_demos
from gpdmp_cli.pipeline.record import REACH_MARGIN, check_in_reach
from gpdmp_cli.robot.models import load_robot
from gpdmp_cli.robot.reach import tool_reach

runner = CliRunner()
CONFIG = """
[record]
force_threshold = 1.0

[[agent]]
name = "left"
recording = "left.csv"
robot = "kuka_lwr4"
base = [-0.75, 0.0, 0.0, 0.0, 0.0, 0.0]

[[agent]]
name = "right"
recording = "right.csv"
robot = "kuka_lwr4"
base = [0.75, 0.0, 0.0, 0.0, 0.0, 3.141592653589793]
"""
#: The kuka_lwr4's reach bound (``robot.reach``: the sum of its link lengths) [m].
LWR4_REACH = 1.1785


def _csv(path: Path, start: tuple[float, float, float], scale: float = 1.0) -> None:
    """A 4 s Cartesian recording at 100 Hz of a 0.4 m reach in front of an arm (minimum
    jerk, rest to rest) from ``start`` [m], pushed with 3 N over [1, 3] s; positions
    multiplied by ``scale`` (1000: written in millimetres)."""
    t = np.arange(401) / 100.0
    u = t / t[-1]
    s = 10 * u**3 - 15 * u**4 + 6 * u**5
    x = np.asarray(start) + np.outer(s, [0.0, 0.4, 0.1])
    f = np.zeros((t.size, 3))
    f[(t >= 1.0) & (t < 3.0), 2] = 3.0
    table = np.column_stack([t, scale * x, f])
    np.savetxt(path, table, delimiter=",", header="t,x,y,z,fx,fy,fz", comments="", fmt="%.10g")


@pytest.fixture
def setup(tmp_path: Path) -> Path:
    (tmp_path / "cfg.toml").write_text(CONFIG)
    _csv(tmp_path / "left.csv", (-0.25, -0.2, 0.4))
    _csv(tmp_path / "right.csv", (0.25, -0.2, 0.4))
    return tmp_path


def _run(d: Path) -> Result:
    return runner.invoke(app_module.app, ["record", str(d / "cfg.toml"), "-o", str(d / "out.h5")])


def _one_line_error(d: Path, res: Result) -> str:
    assert res.exit_code == 1, res.output
    assert "Traceback" not in res.output and res.stdout == ""
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), lines
    assert not (d / "out.h5").exists()
    return lines[0]


def test_metres_within_reach_pass(setup: Path) -> None:
    res = _run(setup)
    assert res.exit_code == 0, res.output
    assert read_demos(setup / "out.h5").demos["right"][0].n_dims == 3


def test_millimetres_are_refused_with_the_agent_the_file_and_the_fix(setup: Path) -> None:
    _csv(setup / "right.csv", (0.25, -0.2, 0.4), scale=1000.0)
    err = _one_line_error(setup, _run(setup))
    # the extent is the 400 mm along y
    assert err == (
        f"error: agent 'right': {setup / 'right.csv'}: positions look like millimetres "
        "(extent 400 > 2.357 m, 2 x the kuka_lwr4's reach of 1.179 m); convert them to metres"
    )


def test_metres_out_of_reach_point_at_the_base(setup: Path) -> None:
    _csv(setup / "left.csv", (-0.25, 3.0, 0.4))  # the base would have to be 3 m off
    err = _one_line_error(setup, _run(setup))
    # |(-0.25, 3.4, 0.5) - (-0.75, 0, 0)| = 3.473 m at the end
    assert err == (
        f"error: agent 'left': {setup / 'left.csv'}: positions are beyond the arm's reach "
        "(farthest 3.473 m from its base at [-0.75, 0, 0] > 2.357 m, 2 x the kuka_lwr4's "
        "reach of 1.179 m); check the agent's base and that the positions are world coordinates in "
        "metres"
    )


def test_an_unknown_robot_is_refused_for_a_cartesian_recording(setup: Path) -> None:
    text = CONFIG.replace('robot = "kuka_lwr4"\nbase = [0.75', 'robot = "kuka_lwr5"\nbase = [0.75')
    (setup / "cfg.toml").write_text(text)
    err = _one_line_error(setup, _run(setup))
    # the message of a joint-space recording (tests/cli/test_record.py, _unknown_robot)
    assert err == (
        "error: agent 'right': unknown robot 'kuka_lwr5'; choose one of: kuka_lwr4, iiwa14, "
        "panda, ur5, kinova, xarm7"
    )


def test_the_reach_check_at_its_bounds() -> None:
    """Just inside the limits passes, just outside fails: the distance from the base and the
    extent, each at REACH_MARGIN x the reach; a huge extent that does not fit in millimetres
    either is not called millimetres."""
    robot = load_robot("kuka_lwr4", (0.5, 0.0, 0.2, 0.0, 0.0, 0.0))
    reach = tool_reach(robot)
    assert reach == pytest.approx(LWR4_REACH, abs=5e-5)
    base = np.array([0.5, 0.0, 0.2])
    limit = REACH_MARGIN * reach
    up = np.array([[0.0, 0.0, 1.0], [0.0, 0.001, 1.0]])  # far from the base, extent small
    check_in_reach(base + 0.999 * limit * up, robot, "in.csv")
    with pytest.raises(RecordingError, match=r"^out\.csv: positions are beyond the arm's reach"):
        check_in_reach(base + 1.001 * limit * up, robot, "out.csv")
    side = np.array([[-0.5, 0.0, 0.0], [0.5, 0.0, 0.0]])  # extent along x, centred on the base
    check_in_reach(base + 0.999 * limit * side, robot, "in.csv")
    with pytest.raises(RecordingError, match=r"^wide\.csv: positions look like millimetres"):
        check_in_reach(base + 1.001 * limit * side, robot, "wide.csv")
    with pytest.raises(RecordingError, match=r"far beyond the arm's reach \(extent 2\.357e\+06 >"):
        check_in_reach(base + 1e6 * limit * side, robot, "huge.csv")
    check_in_reach(np.full((3, 3), np.nan), robot, "nan.csv")  # refused later, by the processing


def test_train_names_the_agent_of_an_unknown_robot() -> None:
    """train's own check (a config given at train time may name another robot than record's)."""
    from gpdmp_cli.config import config_from_text
    from gpdmp_cli.core.demos.preprocess import process_recording
    from gpdmp_cli.errors import ConfigError
    from gpdmp_cli.pipeline.train import train_team

    cfg = config_from_text('[[agent]]\nname = "right"\nrobot = "kuka_lwr5"\n', Path("."))
    t = np.linspace(0.0, 2.0, 101)
    x = np.stack([0.1 * np.sin(np.pi * t / 4) ** 2, 0 * t, 0.5 + 0 * t], axis=1)  # at rest
    demo = process_recording(t, x, None, cfg.record, "r")
    with pytest.raises(ConfigError, match=r"^agent 'right': unknown robot 'kuka_lwr5'; choose"):
        train_team(cfg, {"right": [demo]})
