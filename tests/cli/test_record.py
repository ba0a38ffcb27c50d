"""Tests of ``gpdmp record`` through typer's CliRunner: the happy path and every user error."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner, Result

from gpdmp_cli.cli import app as app_module
from gpdmp_cli.io.demos import read_demos

app = app_module.app
runner = CliRunner()

CONFIG = """
[record]
force_threshold = 1.0   # N
rate = 10.0             # Hz
smooth_window = 0.5     # s

[[agent]]
name = "left"
recording = "left.csv"

[[agent]]
name = "right"
recording = ["right1.csv", "right2.csv"]
"""


def _csv(path: Path, dims: int = 3, T: int = 1001, rate: float = 100.0, force: float = 3.0) -> None:
    """A 10 s recording at 100 Hz of a movement from rest to rest (minimum jerk); the human
    pushes (|f| = ``force`` N) from 2 s to 6 s."""
    t = 5.0 + np.arange(T) / rate
    u = (t - t[0]) / (t[-1] - t[0])
    s = 10 * u**3 - 15 * u**4 + 6 * u**5
    x = np.column_stack([0.1 * k + (0.3 + 0.1 * k) * s for k in range(dims)])
    f = np.zeros((T, 3))
    f[(t >= 7.0) & (t < 11.0), 0] = force
    header = ",".join(["t", *"xyz"[:dims], "fx", "fy", "fz"])
    np.savetxt(
        path, np.column_stack([t, x, f]), delimiter=",", header=header, comments="", fmt="%.10g"
    )


@pytest.fixture
def setup(tmp_path: Path) -> Path:
    (tmp_path / "cfg.toml").write_text(CONFIG)
    for name in ("left", "right1", "right2"):
        _csv(tmp_path / f"{name}.csv")
    return tmp_path


def _run(*args: str | Path) -> Result:
    return runner.invoke(app, ["record", *map(str, args)])


def test_record_writes_demos_and_prints_a_summary(setup: Path) -> None:
    out = setup / "out.h5"
    result = _run(setup / "cfg.toml", "-o", out)
    assert result.exit_code == 0, result.output
    lines = result.stdout.splitlines()
    assert lines[0] == "agent left: 1 demonstration, 3-D"
    assert lines[1].split() == [
        "file", "samples", "span", "[s]", "recorded", "[Hz]", "resampled", "[Hz]", "training",
        "samples",
    ]  # fmt: skip
    # 1001 samples over 10 s at 100 Hz -> 101 at 10 Hz; force from 2 s to 6 s: 40 samples
    assert lines[2].split() == [
        "left.csv",
        "1001",
        "10.000",
        "100",
        "10",
        "40",
        "of",
        "101",
        "(39.6%)",
    ]
    assert lines[3] == "agent right: 2 demonstrations, 3-D"
    assert "right2.csv" in lines[6]
    assert lines[-1] == f"wrote {out}: 2 agent(s), 3 demonstration(s)"
    back = read_demos(out)
    assert list(back.demos) == ["left", "right"]
    demo = back.demos["left"][0]
    assert demo.t.shape == (101,) and int(demo.mask.sum()) == 40
    assert demo.source == str(setup / "left.csv")
    assert back.config_text == CONFIG and back.config_dir == str(setup)


def test_record_default_output_in_the_current_folder_and_overwrite(
    setup: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(setup)
    (setup / "demos.h5").write_bytes(b"an old file")
    result = _run("cfg.toml")
    assert result.exit_code == 0, result.output
    assert read_demos(setup / "demos.h5").demos["right"][1].n_dims == 3


def test_record_command_line_overrides_the_config(setup: Path) -> None:
    out = setup / "out.h5"
    result = _run(setup / "cfg.toml", "-o", out, "--rate", "20", "--force-threshold", "0",
                  "--smooth-window", "0")  # fmt: skip
    assert result.exit_code == 0, result.output
    back = read_demos(out)
    demo = back.demos["left"][0]
    assert demo.t.shape == (201,)  # 10 s at 20 Hz
    assert int(demo.mask.sum()) == 80  # 4 s of force at 20 Hz; zero force is not > 0 N
    assert back.attrs["record_rate"] == 20.0 and back.attrs["record_smooth_window"] == 0.0


def test_record_without_force_columns_keeps_every_sample(tmp_path: Path) -> None:
    (tmp_path / "a.csv").write_text("t,x,y\n" + "".join(f"{i / 10},{i},{-i}\n" for i in range(30)))
    (tmp_path / "cfg.toml").write_text('[[agent]]\nname = "a"\nrecording = "a.csv"\n')
    result = _run(tmp_path / "cfg.toml", "-o", tmp_path / "d.h5")
    assert result.exit_code == 0, result.output
    assert "not resampled" in result.stdout and "30 of 30 (100.0%)" in result.stdout


def test_help_explains_the_options_with_units() -> None:
    result = runner.invoke(app, ["record", "--help"])
    assert result.exit_code == 0
    text = " ".join(result.stdout.split())
    for phrase in ("--output", "demos.h5", "--rate", "in Hz", "--force-threshold", "in N",
                   "--smooth-window", "in s"):  # fmt: skip
        assert phrase in text, phrase


def _replace(path: Path, old: str, new: str) -> None:
    path.write_text(path.read_text().replace(old, new, 1))


def _set_line(path: Path, line: int, text: str) -> None:
    lines = path.read_text().splitlines()
    lines[line - 1] = text
    path.write_text("\n".join(lines) + "\n")


def _missing_column(d: Path) -> None:
    _replace(d / "right2.csv", "t,x,y,z", "t,u,y,z")


def _nan(d: Path) -> None:
    _set_line(d / "left.csv", 5, "5.03,nan,0,0,0,0,0")


def _time_back(d: Path) -> None:
    """61 of 1001 stamps (6.1 %) back at 5 s: more than the 5 % a stamp repair mends (one
    such stamp is repaired: tests/io/test_stamp_repair.py)."""
    for line in range(8, 69):
        _set_line(d / "left.csv", line, "5.0,0,0,0,0,0,0")


def _weak_force(d: Path) -> None:
    _csv(d / "right1.csv", force=0.5)


def _unknown_key(d: Path) -> None:
    _replace(d / "cfg.toml", "rate = 10.0", "rate = 10.0\nsmoothing = 3")


def _missing_file(d: Path) -> None:
    (d / "right2.csv").unlink()


def _dims_within_agent(d: Path) -> None:
    _csv(d / "right2.csv", dims=2)


def _dims_across_agents(d: Path) -> None:
    _csv(d / "right1.csv", dims=2)
    _csv(d / "right2.csv", dims=2)


def _no_recording(d: Path) -> None:
    _replace(d / "cfg.toml", 'recording = "left.csv"', "")


def _bad_option_value(d: Path) -> None:
    _replace(d / "cfg.toml", "rate = 10.0", "rate = -10.0")


def _too_short(d: Path) -> None:
    (d / "left.csv").write_text("t,x,y,z\n0,1,2,3\n0.05,1,2,3\n")


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (_missing_column, r"agent 'right': .*right2\.csv: cannot tell the recording format from "
                         r"its first non-empty line \(7 comma-separated field\(s\), none named x"),
        (_nan, r"left\.csv line 5, column 'x' \(field 2\): nan \(NaN and infinite values are "
               r"not allowed\)"),
        (_time_back, r"left\.csv \(samples\): 61 of 1001 samples \(6\.1%\) have a repeated or "
                     r"out-of-order time stamp .* line 8: time t = 5 s is not after t = 5\.05 s "
                     r"on line 7"),
        (_weak_force, r"right1\.csv: nothing is left after filtering: .*force_threshold = 1 N "
                      r"\(the largest after resampling to 10 Hz is 0\.5 N\); lower"),
        (_unknown_key, r"cfg\.toml: unknown key 'smoothing' in \[record\]"),
        (_missing_file, r"recording file .*right2\.csv does not exist"),
        (_dims_within_agent, r"agent 'right': right2\.csv has 2 position column\(s\) but "
                             r"right1\.csv has 3"),
        (_dims_across_agents, r"agent 'right' has 2-D positions but agent 'left' has 3-D"),
        (_no_recording, r"agent 'left' has no recording; add recording ="),
        (_bad_option_value, r"\[record\] rate must be a finite number > 0"),
        (_too_short, r"left\.csv: the recording lasts only 0\.05 s: at rate = 10 Hz"),
    ],
    ids=lambda v: v.__name__.strip("_") if callable(v) else "",
)  # fmt: skip
def test_user_errors_give_one_line_and_exit_1_and_write_nothing(
    setup: Path, damage: Callable[[Path], None], message: str
) -> None:
    damage(setup)
    out = setup / "out.h5"
    result = _run(setup / "cfg.toml", "-o", out)
    assert result.exit_code == 1, result.output
    assert isinstance(result.exception, SystemExit)  # not an unexpected exception
    assert "Traceback" not in result.output
    assert result.stdout == ""
    err = result.stderr.strip()
    assert err.startswith("error: ") and "\n" not in err
    assert re.search(message, err), err
    assert not out.exists()
    assert not [p for p in setup.iterdir() if p.suffix in (".h5", ".tmp")]


def test_existing_output_survives_an_error(setup: Path) -> None:
    out = setup / "out.h5"
    out.write_bytes(b"previous")
    _nan(setup)
    result = _run(setup / "cfg.toml", "-o", out)
    assert result.exit_code == 1
    assert out.read_bytes() == b"previous"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["missing.toml"], r"config file missing\.toml does not exist"),
        (["cfg.toml", "--rate", "-1"], r"command-line option: \[record\] rate must be"),
        (["cfg.toml", "-o", "nowhere/out.h5"], r"folder nowhere does not exist"),
        (["cfg.toml", "-o", "."], r"--output \. is a folder"),
    ],
)
def test_bad_arguments(
    setup: Path, monkeypatch: pytest.MonkeyPatch, args: list[str], message: str
) -> None:
    monkeypatch.chdir(setup)
    result = _run(*args)
    assert result.exit_code == 1, result.output
    assert "Traceback" not in result.output
    assert re.search(message, result.stderr), result.stderr
    assert not [p for p in setup.rglob("*") if p.suffix in (".h5", ".tmp")]


# --- real-robot recordings: joint CSV, FRI CSV, bags, HDF5 ----------------------------------------

ROBOT_CONFIG = """
[record]
force_threshold = 3.0   # N
hysteresis = 1.5        # N
min_segment = 0.2       # s
derivative = "savgol"
trim_idle = true

[[agent]]
name = "left"
recording = "left.csv"
robot = "kuka_lwr4"
base = [-0.75, 0.0, 0.0, 0.0, 0.0, 0.0]

[[agent]]
name = "right"
recording = "right_mcap"
robot = "kuka_lwr4"
base = [0.75, 0.0, 0.0, 0.0, 0.0, 3.14159]
wrench_topic = "/wrench"
"""


@pytest.fixture
def robot_setup(tmp_path: Path) -> Path:
    """A joint CSV (with 2 repeated rows) and a ROS 2 MCAP bag (wrench at half the rate)."""
    from gpdmp_cli.robot.force import forces_from_joint_torques
    from gpdmp_cli.robot.models import load_robot
    from gpdmp_cli.testing import sim_logs

    (tmp_path / "cfg.toml").write_text(ROBOT_CONFIG)
    left = load_robot("kuka_lwr4", (-0.75, 0, 0, 0, 0, 0))
    log = sim_logs.simulate_guiding(left, np.random.default_rng(0), duration=3.0, rate=200.0,
                                    move=(0.4, 2.6), guiding=((0.5, 1.4), (1.6, 2.5)))  # fmt: skip
    sim_logs.write_joint_csv(tmp_path / "left.csv", log)
    lines = (tmp_path / "left.csv").read_text().splitlines()
    lines[1:1] = [lines[1], lines[1]]  # 2 repeats of the first sample
    (tmp_path / "left.csv").write_text("\n".join(lines) + "\n")
    right = load_robot("kuka_lwr4", (0.75, 0, 0, 0, 0, 3.14159))
    log = sim_logs.simulate_guiding(right, np.random.default_rng(1), duration=3.0, rate=200.0,
                                    move=(0.4, 2.6), guiding=((0.5, 1.4), (1.6, 2.5)))  # fmt: skip
    force = forces_from_joint_torques(right, log.q, log.tau_ext)
    sim_logs.write_rosbag2(tmp_path / "right_mcap", log, storage="mcap", force=force,
                           wrench_every=2)  # fmt: skip
    return tmp_path


def test_record_report_of_a_joint_csv_and_a_bag(robot_setup: Path) -> None:
    out = robot_setup / "out.h5"
    result = _run(robot_setup / "cfg.toml", "-o", out, "--report")
    assert result.exit_code == 0, result.output
    text = result.stdout

    def rows(key: str) -> list[str]:
        """The values of the report rows named key."""
        pattern = re.compile(rf"^  {re.escape(key)}\s{{2,}}(.*)$")  # keys are padded
        return [m.group(1) for ln in text.splitlines() if (m := pattern.match(ln))]

    assert (
        "note: left.csv: joint samples: 2 duplicate stamps dropped (first kept) (see --report)"
        in text
    )
    assert f"agent left, demonstration 1 of 1: {robot_setup / 'left.csv'}" in text
    assert rows("format") == ["joint_csv (detected)", "rosbag (detected)"]
    assert rows("read") == [
        "603 samples, [0.000, 3.000] s (3.000 s)",
        "601 samples, [0.000, 3.000] s (3.000 s), times from the first joint stamp",
    ]
    assert rows("stream") == [
        "joint samples: 603 samples at 200 Hz",
        "joint states /joint_states: 601 samples at 200 Hz",
        "wrench /wrench (frame 'world'): 301 samples at 100 Hz",
    ]
    assert rows("repairs")[0] == "joint samples: 2 duplicate stamps dropped (first kept)"
    assert rows("force") == [
        "external joint torques tau_ext1..tau_ext7 through the Jacobian of kuka_lwr4",
        "wrench topic /wrench, interpolated onto the joint stamps",
    ]
    assert rows("merged") == ["wrench /wrench (frame 'world') interpolated onto 601 stamps"]
    assert rows("derivative") == ["Savitzky-Golay, window 41 samples, order 3"] * 2
    assert rows("force filter") == ["threshold 3 N, hysteresis 1.5 N, min_segment 0.2 s"] * 2
    segs = rows("segments")
    assert len(segs) == 2 and all(v.startswith("2: [0.5") for v in segs)  # one per push
    trims = rows("idle trim")
    assert len(trims) == 2 and all(re.match(r"0\.4\d\d s at the start", v) for v in trims)
    back = read_demos(out)
    assert back.demos["right"][0].n_dims == 3
    assert not any(ln.startswith("agent left, demonstration") for ln in _run(
        robot_setup / "cfg.toml", "-o", out).stdout.splitlines())  # fmt: skip


def _set(d: Path, old: str, new: str) -> None:
    _replace(d / "cfg.toml", old, new)


def _no_robot(d: Path) -> None:
    _set(d, 'robot = "kuka_lwr4"\nbase = [-0.75, 0.0, 0.0, 0.0, 0.0, 0.0]\n', "")


def _unknown_robot(d: Path) -> None:
    _set(d, 'robot = "kuka_lwr4"\nbase = [-0.75', 'robot = "kuka_lwr5"\nbase = [-0.75')


def _unknown_format(d: Path) -> None:
    (d / "left.csv").write_text("stamp,a1,a2\n0,1,2\n1,2,3\n")


def _missing_topic(d: Path) -> None:
    _set(d, 'wrench_topic = "/wrench"', 'wrench_topic = "/ft_sensor"')


def _missing_joint(d: Path) -> None:
    joints = ", ".join(f'"kuka_lwr4_a{j}"' for j in (1, 2, 3, 4, 5, 6, 8))
    _set(d, 'wrench_topic = "/wrench"', f'wrench_topic = "/wrench"\njoints = [{joints}]')


def _six_joints(d: Path) -> None:
    lines = (d / "left.csv").read_text().splitlines()
    (d / "left.csv").write_text("\n".join(ln.rsplit(",", 8)[0] for ln in lines) + "\n")


def _corrupt_bag(d: Path) -> None:
    db = next((d / "right_mcap").glob("*.mcap"))
    db.write_bytes(db.read_bytes()[:3000])


def _corrupt_hdf5(d: Path) -> None:
    (d / "left.h5").write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(300))
    _set(d, 'recording = "left.csv"', 'recording = "left.h5"')


def _nothing_left(d: Path) -> None:
    _set(d, "min_segment = 0.2 ", "min_segment = 5.0 ")


def _savgol_too_short(d: Path) -> None:
    _set(d, 'derivative = "savgol"', 'derivative = "savgol"\nsavgol_window = 10.0')


def _too_many_repeats(d: Path) -> None:
    lines = (d / "left.csv").read_text().splitlines()
    (d / "left.csv").write_text("\n".join([lines[0]] + [lines[1]] * 60 + lines[1:]) + "\n")


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (_no_robot, r"agent 'left': .*left\.csv: this joint_csv recording holds joint angles; "
                    r"the tool positions and forces come from the robot model: add robot ="),
        (_unknown_robot, r"agent 'left': unknown robot 'kuka_lwr5'; choose one of: kuka_lwr4"),
        (_unknown_format, r"agent 'left': .*left\.csv: cannot tell the recording format from its "
                          r"first non-empty line \(\d+ comma-separated field\(s\), none named"),
        (_missing_topic, r"agent 'right': .*right_mcap: no topic '/ft_sensor' in the bag; its "
                         r"WrenchStamped topics are \['/wrench'\]"),
        (_missing_joint, r"agent 'right': .*right_mcap: topic '/joint_states' has no joint "
                         r"'kuka_lwr4_a8'"),
        (_six_joints, r"agent 'left': .*left\.csv: 6 joint column\(s\) q1\.\.q6, but robot "
                      r"kuka_lwr4 has 7 joints"),
        (_corrupt_bag, r"agent 'right': .*right_mcap: cannot be read as a ROS bag: "),
        (_corrupt_hdf5, r"agent 'left': .*left\.h5: not an HDF5 file, or damaged"),
        (_nothing_left, r"agent 'left': .*left\.csv: nothing is left after filtering: all 2 "
                        r"training segment\(s\) are shorter than min_segment = 5 s"),
        (_savgol_too_short, r"agent 'left': .*left\.csv: the recording is too short for the "
                            r"Savitzky-Golay filter"),
        (_too_many_repeats, r"agent 'left': .*left\.csv \(joint samples\): 62 of 663 samples "
                            r"\(9\.4%\) have a repeated or out-of-order time stamp"),
    ],
    ids=lambda v: v.__name__.strip("_") if callable(v) else "",
)  # fmt: skip
def test_robot_recording_errors_give_one_line_and_write_nothing(
    robot_setup: Path, damage: Callable[[Path], None], message: str
) -> None:
    damage(robot_setup)
    out = robot_setup / "out.h5"
    result = _run(robot_setup / "cfg.toml", "-o", out, "--report")
    assert result.exit_code == 1, result.output
    assert isinstance(result.exception, SystemExit)
    assert "Traceback" not in result.output and result.stdout == ""
    err = result.stderr.strip()
    assert err.startswith("error: ") and "\n" not in err
    assert re.search(message, err), err
    assert not out.exists()
    assert not [
        p for p in robot_setup.iterdir() if p.suffix in (".h5", ".tmp") and p.name != "left.h5"
    ]
