"""A free tool that turns while it moves, through record -> train -> replay (issue 20): its
orientation is learnt and reproduced (checked against the recording with an independent angle,
scipy's), a new goal orientation is reached, flipped quaternion signs change nothing, the
model and replay files carry it, and a position-only recording stays as it was."""

from __future__ import annotations

import json
import math
from pathlib import Path

import h5py
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner, Result

from gpdmp_cli.cli import app as app_module

runner = CliRunner()
DURATION, RATE = 2.0, 250.0  # [s], [Hz]
TURN = math.radians(70.0)  # about a slanted axis, with a wobble about another


def run(*args: str | Path) -> Result:
    return runner.invoke(app_module.app, [str(a) for a in args])


def _rotations(t: np.ndarray) -> Rotation:
    s = t / DURATION
    mj = 10 * s**3 - 15 * s**4 + 6 * s**5
    axis = np.array([0.2, -0.6, 0.77]) / np.linalg.norm([0.2, -0.6, 0.77])
    wob = np.array([0.6, 0.2, 0.0]) / np.linalg.norm([0.6, 0.2, 0.0])
    e = TURN * mj[:, None] * axis + math.radians(6) * np.sin(2 * np.pi * mj)[:, None] * wob
    return Rotation.from_rotvec(e) * Rotation.from_euler("xyz", [0.3, -0.2, 1.0])


def write_tool(path: Path, flip: np.ndarray | None = None, noise: bool = True) -> None:
    rng = np.random.default_rng(4)
    t = np.arange(0, round(DURATION * RATE) + 1) / RATE
    s = t / DURATION
    mj = 10 * s**3 - 15 * s**4 + 6 * s**5
    x = np.stack([0.25 * mj, -0.1 * mj, 0.05 * np.sin(np.pi * mj)], axis=1)
    R = _rotations(t)
    if noise:
        x = x + 1e-4 * rng.standard_normal(x.shape)
        R = Rotation.from_rotvec(math.radians(0.03) * rng.standard_normal((t.size, 3))) * R
    xyzw = R.as_quat()
    q = np.column_stack([xyzw[:, 3], xyzw[:, :3]])
    if flip is not None:
        q[flip] *= -1
    table = np.column_stack([t, x, q])
    np.savetxt(path, table, delimiter=",", header="t,x,y,z,qw,qx,qy,qz", comments="",
               fmt="%.12g")  # fmt: skip


@pytest.fixture(scope="module")
def tool(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("tool")
    write_tool(d / "tool.csv")
    (d / "tool.toml").write_text('[[agent]]\nname = "tool"\nrecording = "tool.csv"\n')
    assert run("record", d / "tool.toml", "-o", d / "demos.h5").exit_code == 0
    res = run("train", d / "demos.h5", "-o", d / "model.h5")
    assert res.exit_code == 0, res.output
    assert "3-D + orientation" in res.output
    res = run("replay", d / "model.h5", "-o", d / "replay.h5", "--metrics", d / "m.json")
    assert res.exit_code == 0, res.output
    assert "orientation RMSE [deg]" in res.output
    return {"dir": d, "model": d / "model.h5", "replay": d / "replay.h5", "metrics": d / "m.json"}


def _replayed(path: Path) -> tuple[np.ndarray, np.ndarray]:
    with h5py.File(path) as f:
        return f["agents/tool/t"][()], f["agents/tool/quat"][()]


def test_the_taught_orientation_is_reproduced(tool: dict[str, Path]) -> None:
    t, q = _replayed(tool["replay"])
    k = np.round(np.arange(0, round(DURATION * RATE) + 1) / RATE / (t[1] - t[0])).astype(int)
    got = Rotation.from_quat(np.column_stack([q[k, 1:], q[k, 0]]))
    truth = _rotations(t[k])
    err = np.degrees((got.inv() * truth).magnitude())
    # 0.03 deg of noise per axis in the recording; the reproduction follows the noise-free
    # turn of 70 deg to within a few hundredths of a degree (RMS)
    assert np.sqrt(np.mean(err**2)) < 0.05
    m = json.loads(tool["metrics"].read_text())["agents"]["tool"]
    assert m["orientation_tracking_rmse_deg"] < 0.05
    assert m["orientation_goal_error_deg"] < 0.01
    # the turn was really learnt: holding the start would be off by the whole turn
    assert np.degrees((truth[0].inv() * truth[-1]).magnitude()) > 60


def test_a_new_goal_orientation_is_reached(tool: dict[str, Path]) -> None:
    d = tool["dir"]
    goal = Rotation.from_euler("xyz", [0.9, 0.1, -0.4])
    x, y, z, w = goal.as_quat()
    arg = f"tool=0.2,0.0,0.1,{-2 * w},{-2 * x},{-2 * y},{-2 * z}"  # any sign and norm
    res = run("replay", tool["model"], "-o", d / "goal.h5", "--goal", arg)
    assert res.exit_code == 0, res.output
    _, q = _replayed(d / "goal.h5")
    end = Rotation.from_quat([*q[-1, 1:], q[-1, 0]])
    assert np.degrees((end.inv() * goal).magnitude()) < 0.1
    bad = run("replay", tool["model"], "-o", d / "bad.h5", "--goal", "tool=0.2,0,0.1,1,0")
    assert bad.exit_code == 1 and "qw,qx,qy,qz" in bad.stderr
    zero = run("replay", tool["model"], "-o", d / "bad.h5", "--goal", "tool=0.2,0,0.1,0,0,0,0")
    assert zero.exit_code == 1 and "zero" in zero.stderr
    assert not (d / "bad.h5").exists()


@pytest.mark.parametrize(("turn", "warned"), [(175.0, True), (140.0, False)])
def test_a_new_goal_near_a_half_turn_from_the_start_is_warned_about(
    tool: dict[str, Path], turn: float, warned: bool
) -> None:
    """A --goal orientation 175 deg from the start (the recording's first rotation turned
    about a slanted axis, scipy) is near the log's cut, where the way round is a choice: one
    warning line naming the agent and the angle; 140 deg is not (the cut warning is 150)."""
    d = tool["dir"]
    axis = np.array([0.48, 0.6, 0.64])
    goal = Rotation.from_rotvec(np.radians(turn) * axis) * _rotations(np.zeros(1))[0]
    x, y, z, w = goal.as_quat()
    res = run("replay", tool["model"], "-o", d / f"turn{turn:.0f}.h5",
              "--goal", f"tool=0.2,0.0,0.1,{w},{x},{y},{z}")  # fmt: skip
    assert res.exit_code == 0, res.output
    lines = [line for line in res.stderr.splitlines() if "from the goal orientation" in line]
    if warned:
        assert len(lines) == 1 and lines[0].startswith("warning: agent 'tool': ")
        assert f"is {turn:.0f}° from the goal" in lines[0]  # +-0.5 deg: the start is the
        # trained (smoothed) one, within the recording's 0.03 deg noise of its first sample
    else:
        assert lines == []


def test_flipped_quaternion_signs_give_the_same_replay(tool: dict[str, Path]) -> None:
    d = tool["dir"] / "flipped"
    d.mkdir()
    flip = np.random.default_rng(9).random(round(DURATION * RATE) + 1) < 0.5
    write_tool(d / "tool.csv", flip=flip)
    (d / "tool.toml").write_text('[[agent]]\nname = "tool"\nrecording = "tool.csv"\n')
    for cmd in (("record", d / "tool.toml", "-o", d / "demos.h5"),
                ("train", d / "demos.h5", "-o", d / "model.h5"),
                ("replay", d / "model.h5", "-o", d / "replay.h5")):  # fmt: skip
        assert run(*cmd).exit_code == 0
    _, q1 = _replayed(tool["replay"])
    _, q2 = _replayed(d / "replay.h5")
    angle = 2 * np.arctan2(np.linalg.norm(q1[:, 1:] * q2[:, :1] - q2[:, 1:] * q1[:, :1]
                                          - np.cross(q1[:, 1:], q2[:, 1:]), axis=1),
                           np.abs(np.sum(q1 * q2, axis=1)))  # fmt: skip
    assert np.degrees(angle).max() < 1e-6


def test_files_carry_the_orientation(tool: dict[str, Path]) -> None:
    with h5py.File(tool["model"]) as f:
        og = f["agents/tool/orientation"]
        assert og["goal"].shape == (4,) and og["rate0"].shape == (3,)
        assert f["agents/tool/gp/Y"].shape[1] == 6
    res = run("inspect", tool["model"])
    assert "tool learnt" in res.output
    out = tool["dir"] / "pose.csv"
    res = run("replay", tool["model"], "-o", tool["dir"] / "exp.h5", "--export", out)
    assert res.exit_code == 0, res.output
    table = np.loadtxt(tool["dir"] / "pose_tool_pose.csv", delimiter=",", skiprows=1)
    assert table.shape[1] == 8
    assert np.allclose(np.linalg.norm(table[:, 4:], axis=1), 1.0, atol=1e-8)


def test_the_exported_pose_csv_is_a_cartesian_recording_of_the_pose(
    tool: dict[str, Path],
) -> None:
    """--export's pose CSV has the columns t, x, y, z, qw, qx, qy, qz (issue 20, item 5), so
    that ``gpdmp record`` reads it back as a Cartesian recording with orientation; its
    rotations are the taught ones (scipy, against the noise-free motion: 0.1 deg is ~3x the
    recording's 0.03 deg noise per axis)."""
    d = tool["dir"] / "again"
    d.mkdir()
    res = run("replay", tool["model"], "-o", d / "r.h5", "--export", d / "pose.csv")
    assert res.exit_code == 0, res.output
    path = d / "pose_tool_pose.csv"
    assert path.read_text().splitlines()[0] == "t,x,y,z,qw,qx,qy,qz"
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    taught = table[:, 0] <= DURATION
    got = Rotation.from_quat(table[taught][:, [5, 6, 7, 4]])
    angle = (got.inv() * _rotations(table[taught, 0])).magnitude()
    assert np.degrees(angle).max() < 0.1
    (d / "again.toml").write_text('[[agent]]\nname = "tool"\nrecording = "pose_tool_pose.csv"\n')
    res = run("record", d / "again.toml", "-o", d / "demos.h5")
    assert res.exit_code == 0, res.output
    with h5py.File(d / "demos.h5") as f:
        quat = f["agents/tool/demo_0/quat_recorded"][()]
    assert_rows = np.abs(np.sum(quat * table[:, 4:], axis=1))  # the same rotations, any sign
    np.testing.assert_allclose(assert_rows, 1.0, rtol=0, atol=1e-9)  # 9 decimals in the file


def test_orientation_off_keeps_a_position_only_agent(tmp_path: Path) -> None:
    write_tool(tmp_path / "tool.csv")
    (tmp_path / "tool.toml").write_text(
        '[dmp]\norientation = "off"\n[[agent]]\nname = "tool"\nrecording = "tool.csv"\n'
    )
    assert run("record", tmp_path / "tool.toml", "-o", tmp_path / "demos.h5").exit_code == 0
    res = run("train", tmp_path / "demos.h5", "-o", tmp_path / "model.h5")
    assert res.exit_code == 0 and "orientation" not in res.output.split("\n")[2]
    with h5py.File(tmp_path / "model.h5") as f:
        assert "orientation" not in f["agents/tool"]
        assert f["agents/tool/gp/Y"].shape[1] == 3
    res = run("replay", tmp_path / "model.h5", "-o", tmp_path / "replay.h5")
    assert res.exit_code == 0, res.output
    res = run("inspect", tmp_path / "replay.h5")
    assert "orientation (quat, w x y z): tool no (position only)" in res.output


def test_inspect_of_a_replay_says_which_agents_have_orientation(tool: dict[str, Path]) -> None:
    res = run("inspect", tool["replay"])
    assert res.exit_code == 0, res.output
    assert "orientation (quat, w x y z): tool reproduced\n" in res.output


def test_a_turn_of_more_than_half_a_circle_is_replayed_the_way_it_was_taught(
    tmp_path: Path,
) -> None:
    """200° about z in 2 s: the log's cut lies inside the turn. The replay turns the taught
    way (through +100° at mid-time), not the short way round (-80°), and train warns."""
    t = np.arange(0, 501) / 250.0
    s = t / 2.0
    turn = np.radians(200.0) * (10 * s**3 - 15 * s**4 + 6 * s**5)
    half = turn / 2
    q = np.column_stack([np.cos(half), 0 * t, 0 * t, np.sin(half)])
    x = np.column_stack([0.1 * s, 0 * t, 0 * t])
    np.savetxt(tmp_path / "turn.csv", np.column_stack([t, x, q]), delimiter=",",
               header="t,x,y,z,qw,qx,qy,qz", comments="", fmt="%.12g")  # fmt: skip
    (tmp_path / "turn.toml").write_text('[[agent]]\nname = "tool"\nrecording = "turn.csv"\n')
    assert run("record", tmp_path / "turn.toml", "-o", tmp_path / "demos.h5").exit_code == 0
    res = run("train", tmp_path / "demos.h5", "-o", tmp_path / "model.h5")
    assert res.exit_code == 0, res.output
    assert "turns 200° away from its goal" in res.output
    assert run("replay", tmp_path / "model.h5", "-o", tmp_path / "r.h5").exit_code == 0
    tr, qr = _replayed(tmp_path / "r.h5")
    yaw = np.unwrap(2 * np.arctan2(qr[:, 3], qr[:, 0]))
    yaw -= yaw[0]
    mid = np.searchsorted(tr, 1.0)
    assert abs(np.degrees(yaw[mid]) - 100.0) < 1.0
    assert abs(np.degrees(yaw[-1]) - 200.0) < 0.1
