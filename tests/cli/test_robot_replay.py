"""`gpdmp replay` with robots through the CLI: replay.h5 joint data, the .rrd, the joint export,
the unreachable-goal report and the limit checks of the export."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner, Result

from gpdmp_cli.cli import app as app_module
from gpdmp_cli.robot import load_robot, tool_positions

pytestmark = pytest.mark.slow  # records and trains the bundled Exp 1 (about 25 s)

app = app_module.app
runner = CliRunner()
REPO = Path(__file__).resolve().parents[2]


def run(*args: str | Path) -> Result:
    return runner.invoke(app, [str(a) for a in args])


def error_line(res: Result) -> str:
    assert res.exit_code == 1, res.output
    assert "Traceback" not in res.output
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("error: ")]
    assert len(lines) == 1, res.stderr
    return lines[0]


@pytest.fixture(scope="module")
def exp1(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("exp1")
    assert run("record", REPO / "configs" / "exp1.toml", "-o", d / "demos.h5").exit_code == 0
    res = run("train", d / "demos.h5", "-o", d / "model.h5")
    assert res.exit_code == 0, res.output
    return d


def test_robot_replay_files(exp1: Path) -> None:
    out = exp1 / "r.h5"
    res = run("replay", exp1 / "model.h5", "--dt", "0.005", "--duration", "60", "-o", out,
              "--metrics", exp1 / "m.json", "--export", exp1 / "joints.csv")  # fmt: skip
    assert res.exit_code == 0, res.output
    for col in ("IK residual max", "limit hits", "velocity hits"):
        assert col in res.output
    m = json.loads((exp1 / "m.json").read_text())
    for name in ("left", "right"):
        am = m["agents"][name]
        assert am["ik_residual_max"] <= 1e-4
        assert am["joint_limit_violations"] == 0 and am["joint_velocity_violations"] == 0
    with h5py.File(out) as f:
        T = f["agents/left/t"].shape[0]
        assert f["agents/left/q"].shape == (T, 7)
        assert f["agents/left/ik_residual"].shape == (T,)
        p_tool = f["agents/left/p_tool"][()]
        q = f["agents/left/q"][()]
        t = f["agents/left/t"][()]
        # p_tool is the forward kinematics of q (the tool point of the left arm's base pose);
        # the file keeps q as float32 (half an ulp: <= 6e-8 rad per joint, 7 joints, < 1.2 m
        # from the tool), p_tool as float64
        robot = load_robot("kuka_lwr4", (-0.75, 0.0, 0.0, 0.0, 0.0, 0.0))
        assert f["agents/left/q"].dtype == np.float32
        np.testing.assert_allclose(tool_positions(robot, q), p_tool, rtol=0, atol=7 * 6e-8 * 1.2)
        # the tracking metric is computed on p_tool, and p_tool follows x to the IK tolerance
        assert np.abs(p_tool - f["agents/left/x"][()]).max() <= 1e-4
    # the exported joints replay through forward kinematics onto p_tool (9 decimals in rad)
    data = np.loadtxt(exp1 / "joints_left.csv", delimiter=",", skiprows=1)
    header = (exp1 / "joints_left.csv").read_text().splitlines()[0]
    assert header == "time," + ",".join(f"q{k}" for k in range(1, 8))
    np.testing.assert_allclose(data[:, 0], t, atol=1e-9)
    np.testing.assert_allclose(tool_positions(robot, data[:, 1:]), p_tool, atol=1e-8)
    assert (exp1 / "joints_right.csv").is_file()
    # the .rrd: default output name, readable, verified by the rerun CLI
    rrd = out.with_suffix(".rrd")
    assert rrd.is_file()
    from rerun.chunk import RrdReader

    paths = {str(p) for p in RrdReader(str(rrd)).store().summary().splitlines()}
    text = "\n".join(paths)
    for entity in ("/left/", "/right/", "/object/left-right", "/signals/kappa/left",
                   "/signals/formation_error/left-right", "/signals/leader",
                   "/signals/clearance/arm-arm", "/signals/clearance/self"):  # fmt: skip
        assert entity in text, entity
    rerun_bin = Path(sys.executable).parent / "rerun"
    proc = subprocess.run(
        [str(rerun_bin), "rrd", "verify", str(rrd)],
        capture_output=True, env={**os.environ, "CI": "true"}, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr


def test_no_robots_keeps_the_cartesian_replay(exp1: Path) -> None:
    out = exp1 / "cart.h5"
    res = run("replay", exp1 / "model.h5", "--no-robots", "--dt", "0.01", "-o", out)
    assert res.exit_code == 0, res.output
    with h5py.File(out) as f:
        assert "q" not in f["agents/left"] and "x" in f["agents/left"]
    assert not out.with_suffix(".rrd").exists()  # auto: no robots, no Rerun


def test_unreachable_goal_is_reported_and_stops(exp1: Path) -> None:
    out = exp1 / "far.h5"
    res = run("replay", exp1 / "model.h5", "--goal", "left=5,0,0", "--dt", "0.01", "-o", out)
    err = error_line(res)
    assert "agent 'left' cannot reach its target from t = " in err
    assert "worst miss" in err and "--on-unreachable continue" in err
    assert not out.exists() and not out.with_suffix(".rrd").exists()
    res = run("replay", exp1 / "model.h5", "--goal", "left=5,0,0", "--dt", "0.01", "-o", out,
              "--on-unreachable", "continue", "--rerun", "none")  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "warning: agent 'left' cannot reach its target" in res.stderr
    with h5py.File(out) as f:
        assert f["agents/left/ik_residual"][()].max() > 1.0  # metres off, flagged
        assert not f["agents/left/ik_converged"][()].all()


def test_export_refuses_a_trajectory_beyond_the_velocity_limit(exp1: Path) -> None:
    out = exp1 / "fast.h5"
    # tau = 0.003 replays the 100 s movement in 0.3 s: far beyond the KUKA's joint speeds
    res = run("replay", exp1 / "model.h5", "--tau", "0.003", "--dt", "0.0001", "-o", out,
              "--export", exp1 / "fast.csv", "--rerun", "none")  # fmt: skip
    err = error_line(res)
    assert "not exporting: agent" in err and "velocity limit of joint" in err
    assert "exceeded at t = " in err and "by " in err
    assert not out.exists() and not (exp1 / "fast_left.csv").exists()


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--rerun", "bogus"], "--rerun must be one of"),
        (["--on-unreachable", "maybe"], "--on-unreachable must be stop or continue"),
        (["--display-rate", "0"], "--display-rate must be a number > 0"),
        (["--rerun", "connect", "--url", "http://nowhere"], "rerun+http"),
    ],
)
def test_robot_replay_option_errors(exp1: Path, args: list[str], match: str) -> None:
    out = exp1 / "bad.h5"
    res = run("replay", exp1 / "model.h5", "--dt", "0.05", "--duration", "5", "-o", out, *args)
    assert match in error_line(res)


def test_export_needs_robots(tmp_path: Path) -> None:
    d = tmp_path
    assert run("record", REPO / "configs" / "sim2.toml", "-o", d / "d.h5").exit_code == 0
    assert run("train", d / "d.h5", "-o", d / "m.h5").exit_code == 0
    res = run("replay", d / "m.h5", "--export", d / "j.csv", "-o", d / "r.h5")
    assert "--export needs a model whose agents have robots" in error_line(res)
    assert not (d / "r.h5").exists()


def test_replay_exports_a_ros2_bag_of_the_replayed_joints(exp1: Path) -> None:
    """`--export BAG --export-trajectory`: a bag folder of the run (its run id, listed in the
    replay's outputs) with one JointState per control step and arm, the URDF's joint names,
    the positions of replay.h5's q, and one JointTrajectory per arm."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    from gpdmp_cli.io.run_ids import run_id_of

    out, bag = exp1 / "rb.h5", exp1 / "replay_bag"
    res = run("replay", exp1 / "model.h5", "--dt", "0.005", "--duration", "10", "-o", out,
              "--rerun", "none", "--export", bag, "--export-trajectory")  # fmt: skip
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in bag.iterdir()) == ["metadata.yaml", "replay_bag.mcap"]
    store = get_typestore(Stores.ROS2_HUMBLE)
    with h5py.File(out) as f:
        assert run_id_of(bag) == f.attrs["run_id"]
        listed = json.loads(f.attrs["run_outputs"])
        assert {"path": "replay_bag", "run_id": f.attrs["run_id"]} in listed
        q = {a: f[f"agents/{a}/q"][()] for a in ("left", "right")}
        t = f["agents/left/t"][()]
    states: dict[str, list] = {"left": [], "right": []}
    trajectories = {}
    with Reader(bag) as reader:
        for conn, stamp, raw in reader.messages():
            agent, kind = conn.topic.strip("/").split("/")
            msg = store.deserialize_cdr(raw, conn.msgtype)
            if kind == "joint_states":
                states[agent].append((stamp, msg))
            else:
                trajectories[agent] = msg
    robot = load_robot("kuka_lwr4")
    for agent in ("left", "right"):
        assert [s for s, _ in states[agent]] == [round(x * 1e9) for x in t - t[0]]
        assert all(list(m.name) == list(robot.joint_names) for _, m in states[agent])
        positions = np.array([m.position for _, m in states[agent]])
        np.testing.assert_allclose(positions, q[agent], rtol=0, atol=1e-6)  # q: float32 in h5
        points = trajectories[agent].points
        assert len(points) == t.shape[0]
        np.testing.assert_array_equal(np.array([p.positions for p in points]), positions)
    assert "wrote" in res.output and "replay_bag" in res.output.splitlines()[-1]


def test_export_refuses_a_colliding_replay_unless_allowed(exp1: Path) -> None:
    """A [scene] floor at 0.45 m (--config, at replay time) cuts through every arm's second
    link: --export exits 1 with one line per colliding pair and writes nothing;
    --allow-collisions writes, warns and records the depth in metrics.json."""
    scene = exp1 / "scene.toml"
    scene.write_text("[scene]\nfloor = 0.45\n", encoding="utf-8")
    out = exp1 / "hit.h5"
    args = ("replay", exp1 / "model.h5", "--dt", "0.005", "--duration", "20", "-o", out,
            "--config", scene, "--export", exp1 / "hit.csv", "--rerun", "none",
            "--metrics", exp1 / "hit.json")  # fmt: skip
    res = run(*args)
    err = error_line(res)
    assert "not exporting:" in err and "colliding pair" in err and "--allow-collisions" in err
    hits = [ln for ln in res.stderr.splitlines() if ln.startswith("collision ")]
    assert hits and all("floor (arm-scene) from t = " in ln and "depth" in ln for ln in hits)
    assert any(ln.startswith("collision left.link2–floor") for ln in hits)
    assert not out.exists() and not (exp1 / "hit_left.csv").exists()
    assert not (exp1 / "hit.json").exists()
    res = run(*args, "--allow-collisions")
    assert res.exit_code == 0, res.output
    assert "arm-scene clearance" in res.stderr and "< [ik] min_distance" in res.stderr
    # the shoulder stands on its base: the null space cannot lift it, the round is dropped
    assert "(the IK's avoidance could not clear it)" in res.stderr
    assert "collision avoidance: 0 round(s)" in res.output
    m = json.loads((exp1 / "hit.json").read_text())["collision"]
    assert m["avoidance"]["rounds"] == 0
    assert m["avoidance"]["closest_after"] == m["avoidance"]["closest_before"] < 0
    assert m["arm-scene"]["distance"] < 0 and m["arm-scene"]["pair"].endswith("floor")
    assert m["arm-arm"]["distance"] > m["min_distance"] == 0.03
    assert (exp1 / "hit_left.csv").exists() and out.exists()
