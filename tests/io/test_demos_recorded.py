"""Nothing recorded is lost: demos.h5 keeps, per demonstration, the positions as recorded
(``x_recorded``: after the forward kinematics of a joint-space log and any resampling, before
smoothing) beside the smoothed ones that train (``x``), and ``gpdmp inspect`` says how far the
smoother moved them.

The reference for a joint-space log is the arm's forward kinematics of the logged joints,
computed here by Pinocchio sample by sample (``tool_position``) and by the compiled chain
(``tool_positions``), independently of the reader's own call."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from typer.testing import CliRunner

from gpdmp_cli.cli import app as app_module
from gpdmp_cli.config import RecordConfig, config_from_text
from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.core.demos.preprocess import process_recording_report
from gpdmp_cli.errors import RecordingError
from gpdmp_cli.io.demos import read_demos, write_demos
from gpdmp_cli.pipeline.record import record_files
from gpdmp_cli.robot.models import load_robot, tool_position, tool_positions
from gpdmp_cli.testing import sim_logs

BASE = (-0.75, 0.1, 0.0, 0.0, 0.0, 0.3)
TOOL = (0.0, 0.0, 0.05)
CONFIG = """
[record]
derivative = "{derivative}"
trim_idle = {trim}

[[agent]]
name = "arm"
recording = "arm.csv"
format = "joint_csv"
robot = "kuka_lwr4"
base = [-0.75, 0.1, 0.0, 0.0, 0.0, 0.3]
tool = [0.0, 0.0, 0.05]
"""
#: The positions as recorded are the forward kinematics of the logged joints, written with
#: %.17g (exact): the only difference is the rounding of two FK evaluations, ~1e-16 m x the
#: 7 joints; 1e-9 m is the issue's bound, far above it and far below any smoothing (~1e-6 m).
FK_TOL = 1e-9  # [m]


@pytest.fixture(scope="module")
def robot():  # type: ignore[no-untyped-def]
    return load_robot("kuka_lwr4", BASE, TOOL)


@pytest.fixture(scope="module")
def log(robot):  # type: ignore[no-untyped-def]
    """A noise-free joint log: 4 s at 500 Hz, the minimum-jerk sweep of every joint, idle
    before 0.5 s and after 3.5 s, exact torques."""
    return sim_logs.simulate_guiding(robot, np.random.default_rng(3), torque_noise=0.0)


def _record(tmp_path: Path, log, derivative: str, trim: bool):  # type: ignore[no-untyped-def]
    sim_logs.write_joint_csv(tmp_path / "arm.csv", log)
    text = CONFIG.format(derivative=derivative, trim=str(trim).lower())
    (tmp_path / "cfg.toml").write_text(text)
    cfg = config_from_text(text, tmp_path)
    record_files(cfg, tmp_path / "demos.h5")
    return read_demos(tmp_path / "demos.h5").demos["arm"][0]


@pytest.mark.parametrize("derivative", ["auto", "savgol"])
def test_recorded_positions_are_the_forward_kinematics_of_the_logged_joints(
    tmp_path: Path, robot, log, derivative: str
) -> None:  # type: ignore[no-untyped-def]
    demo = _record(tmp_path, log, derivative, trim=False)
    assert demo.x_recorded is not None and demo.x_recorded.shape == (log.t.size, 3)
    fk_pin = np.stack([tool_position(robot, q) for q in log.q])
    assert_allclose(demo.x_recorded, fk_pin, rtol=0, atol=FK_TOL)
    assert_allclose(demo.x_recorded, tool_positions(robot, log.q), rtol=0, atol=FK_TOL)
    if derivative == "savgol":  # the filter moves the samples that train; not the recorded ones
        moved = float(np.max(np.abs(demo.x - demo.x_recorded)))
        assert moved > 100 * FK_TOL, moved


def test_the_idle_trim_slices_the_recorded_positions_like_the_trained_ones(robot, log) -> None:  # type: ignore[no-untyped-def]
    fk = tool_positions(robot, log.q)
    demo, rep = process_recording_report(
        log.t, fk, None, RecordConfig(derivative="savgol", trim_idle=True), source="arm"
    )
    assert rep.trimmed is not None and rep.trimmed[0] > 0.1  # idle for 0.5 s at the start
    i0 = int(np.searchsorted(log.t, rep.t_offset - 1e-12))
    assert demo.x_recorded is not None
    assert_array_equal(demo.x_recorded, fk[i0 : i0 + demo.t.size])
    assert_allclose(demo.t + rep.t_offset, log.t[i0 : i0 + demo.t.size], rtol=0, atol=1e-12)


def test_resampling_is_in_the_recorded_positions(robot, log) -> None:  # type: ignore[no-untyped-def]
    """With [record] rate the recorded positions are the resampled samples, not the smoothed
    ones: at 50 Hz on a 500 Hz log every 10th sample falls on a recorded stamp."""
    fk = tool_positions(robot, log.q)
    demo, _ = process_recording_report(
        log.t, fk, None, RecordConfig(rate=50.0, derivative="savgol", trim_idle=False), "arm"
    )
    assert demo.x_recorded is not None and demo.t.size == 201
    # linear interpolation onto stamps that are recorded stamps up to rounding (~1e-16 s x
    # |x'| < 1 m/s)
    assert_allclose(demo.x_recorded, fk[::10], rtol=0, atol=FK_TOL)


def _demo(x_recorded: np.ndarray | None) -> Demonstration:
    t = np.arange(20) / 10.0
    x = np.column_stack([np.sin(t), np.cos(t)])
    return Demonstration(
        t=t, x=x, xd=np.column_stack([np.cos(t), -np.sin(t)]), xdd=-x,
        mask=np.ones(20, dtype=bool), source="s.csv", x_recorded=x_recorded,
    )  # fmt: skip


def test_round_trip_and_files_without_recorded_positions(tmp_path: Path) -> None:
    cfg = config_from_text('[[agent]]\nname = "a"\nrecording = "s.csv"\n', tmp_path)
    rec = np.random.default_rng(0).normal(size=(20, 2))
    write_demos(tmp_path / "with.h5", {"a": [_demo(rec)]}, cfg)
    got = read_demos(tmp_path / "with.h5").demos["a"][0].x_recorded
    assert got is not None
    assert_array_equal(got, rec)  # float64 stored as is
    write_demos(tmp_path / "without.h5", {"a": [_demo(None)]}, cfg)  # the older layout
    assert read_demos(tmp_path / "without.h5").demos["a"][0].x_recorded is None


def test_recorded_positions_of_another_shape_are_refused() -> None:
    with pytest.raises(RecordingError, match=r"x_recorded has shape \(19, 2\), expected \(20, 2\)"):
        _demo(np.zeros((19, 2)))


def test_inspect_shows_how_far_the_smoother_moved_them(tmp_path: Path, log) -> None:  # type: ignore[no-untyped-def]
    demo = _record(tmp_path, log, "savgol", trim=False)
    res = CliRunner().invoke(app_module.app, ["inspect", str(tmp_path / "demos.h5")])
    assert res.exit_code == 0, res.output
    assert "smoothing |x - x_recorded|" in res.output
    m = re.search(r"arm demo_0: RMS (\S+) m, max (\S+) m", res.output)
    assert m is not None, res.output
    dist = np.linalg.norm(demo.x - demo.x_recorded, axis=1)
    # printed with 3 significant digits
    assert_allclose(float(m.group(1)), np.sqrt(np.mean(dist**2)), rtol=5e-3)
    assert_allclose(float(m.group(2)), np.max(dist), rtol=5e-3)


def test_inspect_of_a_file_without_recorded_positions_says_so(tmp_path: Path) -> None:
    cfg = config_from_text('[[agent]]\nname = "a"\nrecording = "s.csv"\n', tmp_path)
    write_demos(tmp_path / "old.h5", {"a": [_demo(None)]}, cfg)
    res = CliRunner().invoke(app_module.app, ["inspect", str(tmp_path / "old.h5")])
    assert res.exit_code == 0, res.output
    assert "1 demonstration(s) without x_recorded" in res.output
