"""The tool's orientation in the demonstrations (issue 20, item 1).

- Joint-space formats (joint CSV, FRI CSV, HDF5 q, ROS bags): the tool frame's rotation by
  forward kinematics. The reference is Pinocchio's ``oMf`` of the flange frame of the plain
  URDF (no base baked in, no tool frame added), composed by hand with the base pose and the
  tool offset — independent of ``load_robot`` and of the compiled chain.
- Cartesian CSV and HDF5 x: qw, qx, qy, qz of any sign and norm -> unit, sign-continuous;
  every bad row is one line naming the file, the line (or row) and the columns.
- Resampling and the idle trim carry the orientation like the positions; demos.h5 and
  model.h5 keep quat and quat_recorded; a recording without orientation is as before.
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import h5py
import numpy as np
import pinocchio as pin
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from gpdmp_cli.config import AgentConfig, RecordConfig, config_from_text
from gpdmp_cli.core.demos.preprocess import process_recording_report
from gpdmp_cli.core.demos.quaternion import (
    matrix_from_quat,
    quat_from_matrix,
    rotation_angle,
    sign_continuous,
)
from gpdmp_cli.errors import ConfigError, RecordingError
from gpdmp_cli.io import recording as recording_module
from gpdmp_cli.io.demos import read_demos
from gpdmp_cli.io.inspect import describe
from gpdmp_cli.io.recording import read_cartesian_csv
from gpdmp_cli.io.sources import read_recording
from gpdmp_cli.pipeline.record import record_files
from gpdmp_cli.robot.models import base_pose, load_robot, tool_positions, tool_rotations
from gpdmp_cli.testing import sim_logs

#: A base turned about all three axes and a tool offset off every axis: both must show.
BASE = (-0.75, 0.1, 0.05, 0.1, -0.2, 0.3)
TOOL = (0.02, -0.01, 0.05)
#: Rotation entries are products of 7 joint rotations, each exact to a few ulps: the two FK
#: evaluations agree to ~1e-15; 1e-12 is the issue's bound.
FK_TOL = 1e-12
CONFIG = """
[record]
derivative = "savgol"
{record}

[[agent]]
name = "arm"
recording = "{file}"
format = "{fmt}"
robot = "kuka_lwr4"
base = [{base}]
tool = [{tool}]
"""


@pytest.fixture(scope="module")
def robot():  # type: ignore[no-untyped-def]
    return load_robot("kuka_lwr4", BASE, TOOL)


@pytest.fixture(scope="module")
def log(robot):  # type: ignore[no-untyped-def]
    """Noise-free: 4 s at 500 Hz, every joint sweeping, idle before 0.5 s and after 3.5 s."""
    return sim_logs.simulate_guiding(robot, np.random.default_rng(5), torque_noise=0.0)


@pytest.fixture(scope="module")
def R_ref(robot, log) -> np.ndarray:  # type: ignore[no-untyped-def]
    """(T, 3, 3) world rotation of the tool frame by Pinocchio on the plain URDF."""
    model = pin.buildModelFromUrdf(str(robot.urdf_path))
    data = model.createData()
    flange = model.getFrameId(robot.ee_frame)
    T_world_base = base_pose(BASE)
    tool = pin.SE3(np.eye(3), np.array(TOOL))
    out = np.empty((log.t.size, 3, 3))
    for k, q in enumerate(log.q):
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        out[k] = (T_world_base * data.oMf[flange] * tool).rotation
    return out


def _agent(fmt: str, **kw) -> AgentConfig:  # type: ignore[no-untyped-def]
    return AgentConfig(name="arm", format=fmt, robot="kuka_lwr4", base=BASE, tool=TOOL, **kw)


def _write_all(d: Path, log) -> dict[str, AgentConfig]:  # type: ignore[no-untyped-def]
    sim_logs.write_joint_csv(d / "arm.csv", log)
    sim_logs.write_fri_csv(d / "arm_fri.csv", log)
    sim_logs.write_hdf5(d / "arm.h5", log)
    sim_logs.write_rosbag1(d / "arm.bag", log)
    sim_logs.write_rosbag2(d / "arm_mcap", log, storage="mcap")
    roles = (("t", "/log/time"), ("q", "/log/q"), ("tau_ext", "/log/tau_ext"))
    return {
        "arm.csv": _agent("joint_csv"),
        "arm_fri.csv": _agent("fri_csv"),
        "arm.h5": _agent("hdf5", datasets=roles),
        "arm.bag": _agent("rosbag"),
        "arm_mcap": _agent("rosbag"),
    }


def test_every_joint_format_gives_the_fk_rotation_of_the_tool_frame(
    tmp_path: Path, robot, log, R_ref: np.ndarray
) -> None:  # type: ignore[no-untyped-def]
    ref_q = sign_continuous(quat_from_matrix(R_ref))
    for name, agent in _write_all(tmp_path, log).items():
        raw = read_recording(tmp_path / name, agent, robot)
        assert raw.quat is not None and raw.quat.shape == (log.t.size, 4), name
        err = float(np.max(np.abs(matrix_from_quat(raw.quat) - R_ref)))
        assert err < FK_TOL, (name, err)
        assert np.all(np.sum(raw.quat[1:] * raw.quat[:-1], axis=1) >= 0), name
        sign = math.copysign(1.0, float(raw.quat[0] @ ref_q[0]))
        assert_allclose(raw.quat, sign * ref_q, rtol=0, atol=FK_TOL, err_msg=name)
    # the compiled chain and Pinocchio on load_robot's model agree with the reference too
    assert_allclose(tool_rotations(robot, log.q), R_ref, rtol=0, atol=FK_TOL)


def _cartesian_csv(path: Path, t: np.ndarray, x: np.ndarray, q: np.ndarray | None) -> None:
    cols = ["t", "x", "y", "z"] + (["qw", "qx", "qy", "qz"] if q is not None else [])
    data = np.column_stack([t, x] + ([q] if q is not None else []))
    lines = [",".join(cols)] + [",".join(f"{v:.17g}" for v in row) for row in data]
    path.write_text("\n".join(lines) + "\n")


def test_cartesian_quaternions_of_random_sign_and_norm_become_one_continuous_series(
    tmp_path: Path, robot, log, R_ref: np.ndarray
) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(11)
    ref_q = sign_continuous(quat_from_matrix(R_ref))
    scale = rng.choice([-1.0, 1.0], size=log.t.size) * rng.uniform(0.2, 3.0, size=log.t.size)
    x = tool_positions(robot, log.q)
    _cartesian_csv(tmp_path / "c.csv", log.t, x, ref_q * scale[:, None])
    rec = read_cartesian_csv(tmp_path / "c.csv")
    assert rec.quat is not None
    # normalising a %.17g-exact quaternion: a few ulps
    assert_allclose(rec.quat, math.copysign(1.0, scale[0]) * ref_q, rtol=0, atol=1e-15)
    raw = read_recording(tmp_path / "c.csv", _agent("cartesian_csv"), robot)
    assert raw.quat is not None
    assert_array_equal(raw.quat, rec.quat)


def test_cartesian_quaternions_read_in_small_blocks_and_after_the_stamp_repair(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Blocks of 7 lines (fast path, several blocks); two rows swapped in time: the repair
    sorts them and the orientation follows its row."""
    monkeypatch.setattr(recording_module, "BLOCK_LINES", 7)
    n = 60
    t = np.arange(n) * 0.01
    angle = np.linspace(0, 1.0, n)
    q = np.column_stack([np.cos(angle / 2), np.sin(angle / 2), np.zeros(n), np.zeros(n)])
    x = np.column_stack([t, -t, 2 * t])
    order = np.arange(n)
    order[[20, 21]] = [21, 20]
    _cartesian_csv(tmp_path / "c.csv", t[order], x[order], -q[order])
    rec = read_cartesian_csv(tmp_path / "c.csv")
    assert rec.quat is not None
    assert_allclose(rec.quat, -q, rtol=0, atol=1e-15)
    assert_array_equal(rec.t, t)


def _bad_file(tmp_path: Path, header: str, bad_row: str, n: int = 30, at: int = 17) -> Path:
    """A Cartesian CSV of n rows with ``bad_row`` as data row ``at`` (line at + 2)."""
    rows = [f"{0.01 * k:.2f},{0.01 * k:.2f},0,0,1,0,0,0" for k in range(n)]
    rows[at] = bad_row
    p = tmp_path / "bad.csv"
    p.write_text(header + "\n" + "\n".join(rows) + "\n")
    return p


@pytest.mark.parametrize("blocks", [65536, 5])
@pytest.mark.parametrize(
    ("row", "message"),
    [
        ("0.17,0.17,0,0,0,0,0,0", r"line 19, columns 'qw', 'qx', 'qy', 'qz' \(fields 5, 6, 7, "
         r"8\): a zero quaternion \(norm 0 < 1e-06\) has no orientation; give a unit "
         r"quaternion"),
        ("0.17,0.17,0,0,1e-7,0,0,0", r"line 19, columns 'qw', 'qx', 'qy', 'qz' .*norm 1e-07"),
        ("0.17,0.17,0,0,1,nan,0,0", r"line 19, column 'qx' \(field 6\): nan \(NaN and infinite "
         r"values are not allowed\)"),
        ("0.17,0.17,0,0,1,0,oops,0", r"line 19, column 'qy' \(field 7\): 4 character\(s\), not "
         r"a number"),
        ("0.17,0.17,0,0,1,0,0,", r"line 19, column 'qz' \(field 8\): an empty cell is not a "
         r"number"),
    ],
)  # fmt: skip
def test_a_bad_quaternion_is_one_line_naming_file_line_and_column(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, blocks: int, row: str, message: str
) -> None:
    monkeypatch.setattr(recording_module, "BLOCK_LINES", blocks)
    p = _bad_file(tmp_path, "t,x,y,z,qw,qx,qy,qz", row)
    with pytest.raises(RecordingError) as exc:
        read_cartesian_csv(p)
    text = str(exc.value)
    assert "\n" not in text
    assert text.startswith(f"{p} line 19"), text
    assert re.search(message, text), text
    assert "oops" not in text  # the file's text is never echoed


@pytest.mark.parametrize(
    ("header", "missing"),
    [("t,x,qw,qx", "qy, qz"), ("t,x,QZ", "qw, qx, qy"), ("t,x,qw,qy,qz", "qx")],
)
def test_some_of_the_quaternion_columns_is_an_error_naming_the_missing_ones(
    tmp_path: Path, header: str, missing: str
) -> None:
    n = header.count(",") + 1
    p = tmp_path / "part.csv"
    p.write_text(header + "\n" + "\n".join(",".join(["1"] * n) for _ in range(3)) + "\n")
    with pytest.raises(RecordingError) as exc:
        read_cartesian_csv(p)
    assert str(exc.value) == (
        f"{p} line 1: orientation column(s) {missing} missing (the header has "
        f"{4 - len(missing.split(', '))} of qw, qx, qy, qz); give all four (a unit quaternion "
        "of the tool in the world frame) or none"
    )


def test_hdf5_x_with_quat_reads_it_and_refuses_a_zero_row_or_quat_beside_q(
    tmp_path: Path, robot, log, R_ref: np.ndarray
) -> None:  # type: ignore[no-untyped-def]
    ref_q = sign_continuous(quat_from_matrix(R_ref))
    flips = np.random.default_rng(4).choice([-1.0, 1.0], size=log.t.size)
    x = tool_positions(robot, log.q)
    with h5py.File(tmp_path / "c.h5", "w") as f:
        f["t"], f["x"], f["pose/quat"] = log.t, x, ref_q * flips[:, None]
    agent = _agent("hdf5", datasets=(("quat", "/pose/quat"),))
    raw = read_recording(tmp_path / "c.h5", agent, robot)
    assert raw.quat is not None
    assert_allclose(raw.quat, flips[0] * ref_q, rtol=0, atol=1e-15)
    # a root /quat is found without a table
    with h5py.File(tmp_path / "root.h5", "w") as f:
        f["t"], f["x"], f["quat"] = log.t, x, ref_q
    assert read_recording(tmp_path / "root.h5", _agent("hdf5"), robot).quat is not None
    with h5py.File(tmp_path / "c.h5", "a") as f:
        f["pose/quat"][7] = 0.0
    with pytest.raises(RecordingError) as exc:
        read_recording(tmp_path / "c.h5", agent, robot)
    assert str(exc.value) == (
        f"{tmp_path / 'c.h5'}: dataset '/pose/quat' (quat), row 7 (0-based): a zero quaternion "
        "(norm 0 < 1e-06); give a unit quaternion (w, x, y, z) in every row"
    )
    sim_logs.write_hdf5(tmp_path / "q.h5", log)
    roles = (("t", "/log/time"), ("q", "/log/q"), ("quat", "/log/q"))
    with pytest.raises(RecordingError, match="datasets gives quat beside joint angles q"):
        read_recording(tmp_path / "q.h5", _agent("hdf5", datasets=roles), robot)
    with pytest.raises(ConfigError, match="datasets roles are t, q, x, tau_ext, force, quat"):
        _agent("hdf5", datasets=(("orientation", "/q"),))


def _record(tmp_path: Path, file: str, fmt: str, record: str = "") -> Path:
    text = CONFIG.format(
        record=record, file=file, fmt=fmt, base=", ".join(map(str, BASE)),
        tool=", ".join(map(str, TOOL)),
    )  # fmt: skip
    cfg = config_from_text(text, tmp_path)
    out = tmp_path / f"demos_{fmt}.h5"
    record_files(cfg, out)
    return out


def test_demos_h5_keeps_the_orientation_beside_the_positions(
    tmp_path: Path, log, R_ref: np.ndarray
) -> None:  # type: ignore[no-untyped-def]
    sim_logs.write_joint_csv(tmp_path / "arm.csv", log)
    path = _record(tmp_path, "arm.csv", "joint_csv")
    demo = read_demos(path).demos["arm"][0]
    assert demo.quat is not None and demo.quat_recorded is not None
    assert_array_equal(demo.quat, demo.quat_recorded)  # nothing smooths it yet
    ref_q = sign_continuous(quat_from_matrix(R_ref))
    assert_allclose(demo.quat, math.copysign(1, demo.quat[0] @ ref_q[0]) * ref_q, atol=FK_TOL)
    with h5py.File(path) as f:
        g = f["agents/arm/demo_0"]
        assert g["quat"].shape == g["quat_recorded"].shape == (log.t.size, 4)


def test_resampling_and_the_idle_trim_carry_the_orientation_with_the_positions(
    robot, log, R_ref: np.ndarray
) -> None:  # type: ignore[no-untyped-def]
    """At 50 Hz from a 500 Hz log (the trim cuts on that grid) every kept sample is a
    recorded one: the orientation is the FK's there. Flipped signs in the input change
    nothing but the sign of the whole series."""
    ref_q = sign_continuous(quat_from_matrix(R_ref))
    flips = np.random.default_rng(8).choice([-1.0, 1.0], size=log.t.size)
    x = tool_positions(robot, log.q)
    cfg = RecordConfig(rate=50.0, derivative="savgol", trim_idle=True)
    demo, rep = process_recording_report(log.t, x, None, cfg, "arm", quat=ref_q * flips[:, None])
    assert rep.trimmed is not None and rep.trimmed[0] > 0.1 and demo.quat is not None
    idx = np.round((demo.t + rep.t_offset) * 500.0).astype(int)
    assert_allclose(demo.t + rep.t_offset, log.t[idx], rtol=0, atol=1e-9)
    assert demo.x_recorded is not None
    # linear interpolation at grid times that are recorded stamps up to ~1e-15 s
    assert_allclose(demo.x_recorded, x[idx], rtol=0, atol=1e-12)
    assert_allclose(demo.quat, flips[0] * ref_q[idx], rtol=0, atol=1e-12)


def test_resampling_between_samples_is_normalised_linear_interpolation(
    robot, log, R_ref: np.ndarray
) -> None:  # type: ignore[no-untyped-def]
    """At 37 Hz the grid falls between recorded samples: the orientation is the normalised
    chord of its two neighbours, with the weights of the positions; it differs from Pinocchio's
    slerp by O(theta^3) of the step theta between them (< 1e-3 rad here): below 1e-9 rad."""
    ref_q = sign_continuous(quat_from_matrix(R_ref))
    x = tool_positions(robot, log.q)
    cfg = RecordConfig(rate=37.0, derivative="savgol")
    demo, _ = process_recording_report(log.t, x, None, cfg, "arm", quat=ref_q)
    assert demo.quat is not None
    k = np.minimum(np.searchsorted(log.t, demo.t, side="right") - 1, log.t.size - 2)
    u = (demo.t - log.t[k]) * 500.0
    slerp = np.array([
        pin.Quaternion(*ref_q[j]).slerp(w, pin.Quaternion(*ref_q[j + 1])).coeffs()
        for j, w in zip(k, u, strict=True)
    ])[:, [3, 0, 1, 2]]  # fmt: skip
    assert float(np.max(rotation_angle(demo.quat, slerp))) < 1e-9
    assert_allclose(np.linalg.norm(demo.quat, axis=1), 1.0, rtol=0, atol=1e-15)


def test_a_recording_without_orientation_is_as_before(tmp_path: Path, robot, log) -> None:  # type: ignore[no-untyped-def]
    """No qw..qz columns: quat None all the way; demos.h5 holds no quat dataset; the
    positions, derivatives and mask are those of the same file with orientation columns."""
    x = tool_positions(robot, log.q)
    q = sign_continuous(quat_from_matrix(tool_rotations(robot, log.q)))
    _cartesian_csv(tmp_path / "plain.csv", log.t, x, None)
    _cartesian_csv(tmp_path / "posed.csv", log.t, x, q)
    plain = read_recording(tmp_path / "plain.csv", _agent("cartesian_csv"), robot)
    posed = read_recording(tmp_path / "posed.csv", _agent("cartesian_csv"), robot)
    assert plain.quat is None
    for key in ("t", "x"):
        assert_array_equal(getattr(plain, key), getattr(posed, key))
    cfg = RecordConfig(derivative="savgol", trim_idle=True)
    d0, r0 = process_recording_report(plain.t, plain.x, None, cfg, "a")
    d1, r1 = process_recording_report(posed.t, posed.x, None, cfg, "a", quat=posed.quat)
    assert d0.quat is None and d0.quat_recorded is None and d1.quat is not None
    for key in ("t", "x", "xd", "xdd", "mask", "x_recorded"):
        assert_array_equal(getattr(d0, key), getattr(d1, key))
    assert r0 == r1
    path = _record(tmp_path, "plain.csv", "cartesian_csv")
    demo = read_demos(path).demos["arm"][0]
    assert demo.quat is None and demo.quat_recorded is None
    with h5py.File(path) as f:
        assert "quat" not in f["agents/arm/demo_0"]
        assert "quat_recorded" not in f["agents/arm/demo_0"]
    assert "  orientation (quat, w x y z): arm no (position only)" in describe(path)


def test_inspect_names_the_agents_with_orientation(tmp_path: Path, log) -> None:  # type: ignore[no-untyped-def]
    sim_logs.write_joint_csv(tmp_path / "arm.csv", log)
    lines = describe(_record(tmp_path, "arm.csv", "joint_csv"))
    assert "  orientation (quat, w x y z): arm yes" in lines


def test_a_model_keeps_the_demos_orientation(tmp_path: Path) -> None:
    """model.h5 stores the demos' optional fields: a team read back, its demos given an
    orientation, written and read again keeps it (and the digest of the file checks)."""
    from gpdmp_cli.io.model import read_model, write_model
    from gpdmp_cli.pipeline.train import train_files

    text = """
[[agent]]
name = "a"
recording = "a.csv"
"""
    n = 200
    t = np.linspace(0, 2, n)
    tau = t / 2
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5  # minimum jerk: at rest at both ends
    x = np.column_stack([0.3 * s, 0.2 * np.sin(np.pi * s)])
    angle = 0.8 * s
    q = np.column_stack([np.cos(angle / 2), np.zeros(n), np.zeros(n), np.sin(angle / 2)])
    lines = ["t,x,y,qw,qx,qy,qz"] + [",".join(f"{v:.17g}" for v in r) for r in np.c_[t, x, q]]
    (tmp_path / "a.csv").write_text("\n".join(lines) + "\n")
    record_files(config_from_text(text, tmp_path), tmp_path / "demos.h5")
    train_files(tmp_path / "demos.h5", None, tmp_path / "model.h5")
    team = read_model(tmp_path / "model.h5")
    demo = team.agents[0].demos[0]
    assert demo.quat is not None and demo.quat_recorded is not None
    assert_allclose(demo.quat_recorded, q, rtol=0, atol=1e-15)  # as recorded
    # what trained: the smoothed rotation coordinates' rotations, a hair off the noise-free q
    assert np.degrees(rotation_angle(demo.quat, q)).max() < 0.01
    assert team.agents[0].orientation is not None
    again = dataclasses.replace(team)
    write_model(tmp_path / "again.h5", again)
    assert_array_equal(read_model(tmp_path / "again.h5").agents[0].demos[0].quat, demo.quat)


@pytest.mark.parametrize(
    ("header", "row", "match"),
    [
        ("t,x,y,z,qw,qx,qy,qz", "0.17,0.17,0,0,0,0,0,0", "bad.csv line 19, columns 'qw', 'qx'"),
        ("t,x,y,z,qw,qx,qy,qz", "0.17,0.17,0,0,1,x,0,0", "bad.csv line 19, column 'qx' (field 6)"),
        ("t,x,y,z,qw,qx,qy", "0.17,0.17,0,0,1,0,0", "line 1: orientation column(s) qz missing"),
    ],
)
def test_gpdmp_record_says_a_bad_orientation_in_one_line(
    tmp_path: Path, header: str, row: str, match: str
) -> None:
    from typer.testing import CliRunner

    from gpdmp_cli.cli.app import app

    n = header.count(",") + 1
    rows = [",".join([f"{0.01 * k:.2f}", f"{0.01 * k:.2f}", "0", "0", "1", "0", "0", "0"][:n])
            for k in range(30)]  # fmt: skip
    rows[17] = row
    (tmp_path / "bad.csv").write_text(header + "\n" + "\n".join(rows) + "\n")
    (tmp_path / "cfg.toml").write_text('[[agent]]\nname = "a"\nrecording = "bad.csv"\n')
    res = CliRunner().invoke(
        app, ["record", str(tmp_path / "cfg.toml"), "-o", str(tmp_path / "d.h5")]
    )
    assert res.exit_code == 1, res.output
    assert "Traceback" not in res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: agent 'a': "), lines
    assert match in lines[0], lines[0]
    assert not (tmp_path / "d.h5").exists()


def test_a_demonstration_refuses_quaternions_that_are_not_unit(tmp_path: Path) -> None:
    from gpdmp_cli.core.demos.demo import Demonstration

    t = np.linspace(0, 1, 5)
    x = np.zeros((5, 2))
    q = np.tile([1.0, 0.0, 0.0, 0.0], (5, 1))
    kw = {"t": t, "x": x, "xd": x, "xdd": x, "mask": np.ones(5, dtype=bool), "source": "s"}
    Demonstration(**kw, quat=q, quat_recorded=q)  # type: ignore[arg-type]
    bad = q.copy()
    bad[2] = [1.0, 1.0, 0.0, 0.0]
    with pytest.raises(RecordingError, match=r"^s: quat_recorded holds quaternions that are not"):
        Demonstration(**kw, quat=q, quat_recorded=bad)  # type: ignore[arg-type]
    bad[2] = np.nan
    with pytest.raises(RecordingError, match=r"^s: quat holds quaternions that are not of unit"):
        Demonstration(**kw, quat=bad)  # type: ignore[arg-type]
    with pytest.raises(RecordingError, match=r"^s: quat has shape \(4, 4\), expected \(5, 4\)"):
        Demonstration(**kw, quat=q[:4])  # type: ignore[arg-type]
