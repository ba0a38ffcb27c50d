"""ROS 2 bag export: read back with rosbags' own Reader and deserializer — topics, one
JointState per step and arm, URDF joint names, exact positions and stamps, velocities, the
trajectory topic, the run id; the vectorised CDR bytes against the typestore's; limit
violations, bad names and failed writes leave nothing; only a bag folder is replaced."""

from __future__ import annotations

import time
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from rosbags.rosbag2 import Reader, Writer
from rosbags.typesys import Stores, get_typestore
from ruamel.yaml import YAML

import gpdmp_cli
from gpdmp_cli.errors import OutputError, ReplayError
from gpdmp_cli.io.atomic import Output, OutputRun
from gpdmp_cli.io.ros2_export import (
    JOINT_STATE,
    JOINT_TRAJECTORY,
    export_bag,
    joint_states_cdr,
    joint_trajectory_cdr,
    joint_velocities,
)
from gpdmp_cli.robot.arms import ArmReplay
from gpdmp_cli.robot.models import RobotModel, load_robot

STORE = get_typestore(Stores.ROS2_HUMBLE)
TY = STORE.types
DT = 1e-3  # [s] the control step of a replay
T = 1501  # 1.5 s at 1 kHz


def _arm(name: str, robot: RobotModel, q: np.ndarray) -> ArmReplay:
    n = q.shape[0]
    no = np.zeros(n, dtype=bool)
    return ArmReplay(name=name, robot=robot, q=q, residual=np.zeros(n), converged=~no,
                     at_limit=no, velocity_exceeded=no, p_tool=np.zeros((n, 3)),
                     report=None)  # fmt: skip


def _smooth_q(robot: RobotModel, t: np.ndarray, phase: float) -> np.ndarray:
    """0.1 rad sines at 0.5 Hz around the home pose: peaks 0.31 rad/s and 0.99 rad/s², far
    inside every KUKA limit."""
    k = np.arange(robot.nq)
    return robot.q_neutral + 0.1 * np.sin(np.pi * t[:, None] + phase + 0.7 * k)


@pytest.fixture(scope="module")
def t() -> np.ndarray:
    return np.arange(T) * DT


@pytest.fixture(scope="module")
def arms(t: np.ndarray) -> list[ArmReplay | None]:
    """left: KUKA LWR 4, an agent without an arm, right: KUKA iiwa 14."""
    lwr, iiwa = load_robot("kuka_lwr4"), load_robot("iiwa14", base=(0.0, 1.0, 0, 0, 0, 0))
    return [_arm("left", lwr, _smooth_q(lwr, t, 0.0)), None,
            _arm("right", iiwa, _smooth_q(iiwa, t, 1.0))]  # fmt: skip


def _read(path: Path) -> dict[str, list[tuple[int, object]]]:
    """topic -> [(bag timestamp [ns], deserialized message)] in bag order."""
    out: dict[str, list[tuple[int, object]]] = {}
    with Reader(path) as reader:
        for conn, stamp, raw in reader.messages():
            msg = STORE.deserialize_cdr(raw, conn.msgtype)
            out.setdefault(conn.topic, []).append((stamp, msg))
        types = {c.topic: c.msgtype for c in reader.connections}
    for topic, msgtype in types.items():
        assert msgtype == (JOINT_TRAJECTORY if topic.endswith("trajectory") else JOINT_STATE)
    return out


def _metadata(path: Path) -> dict:
    return YAML(typ="safe").load((path / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"
    ]


def _urdf_joint_names(robot: RobotModel) -> list[str]:
    """The movable joints of the URDF file, in file order (a serial chain: the chain order)."""
    root = ElementTree.parse(robot.urdf_path).getroot()
    return [j.get("name", "") for j in root.iter("joint") if j.get("type") != "fixed"]


def _ns(t: np.ndarray) -> list[int]:
    return [round(float(x) * 1e9) for x in t]


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory, arms: list, t: np.ndarray) -> Path:
    path = tmp_path_factory.mktemp("ros2") / "replay_bag"
    t0 = time.perf_counter()
    assert export_bag(path, arms, t, DT, trajectory=True) == path
    print(f"export_bag: 2 arms x {T} steps in {time.perf_counter() - t0:.2f} s")
    return path


def test_bag_is_mcap_version_9_with_one_topic_pair_per_arm(bag: Path) -> None:
    meta = _metadata(bag)
    assert (meta["storage_identifier"], meta["version"]) == ("mcap", 9)
    assert [p.name for p in bag.iterdir() if p.name != "metadata.yaml"] == [f"{bag.name}.mcap"]
    assert meta["relative_file_paths"] == [f"{bag.name}.mcap"]
    topics = {e["topic_metadata"]["name"]: e["message_count"]
              for e in meta["topics_with_message_count"]}  # fmt: skip
    assert topics == {"/left/joint_states": T, "/right/joint_states": T,
                      "/left/joint_trajectory": 1, "/right/joint_trajectory": 1}  # fmt: skip
    assert meta["starting_time"]["nanoseconds_since_epoch"] == 0


def test_joint_states_hold_q_urdf_names_and_stamps_from_zero(bag, arms, t) -> None:
    msgs = _read(bag)
    for arm in (a for a in arms if a is not None):
        states = msgs[f"/{arm.name}/joint_states"]
        assert len(states) == T  # one per control step
        names = list(arm.robot.joint_names)
        assert names == _urdf_joint_names(arm.robot)
        stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in states]
        assert stamps == _ns(t)  # exact integer nanoseconds, the first at 0
        assert [s for s, _ in states] == stamps  # bag time = header stamp
        assert all(0 <= m.header.stamp.nanosec < 10**9 for _, m in states)
        assert {m.header.frame_id for _, m in states} == {""}
        assert all(list(m.name) == names for _, m in states)
        # float64 in, float64 out: the positions are q bit for bit
        assert_array_equal(np.stack([m.position for _, m in states]), arm.q)
        assert all(m.effort.size == 0 for _, m in states)


def test_velocity_is_central_difference_one_sided_at_the_ends(bag, arms) -> None:
    arm = arms[0]
    v = np.stack([m.velocity for _, m in _read(bag)["/left/joint_states"]])
    q = arm.q
    assert_array_equal(v[0], (q[1] - q[0]) / DT)
    assert_array_equal(v[-1], (q[-1] - q[-2]) / DT)
    assert_array_equal(v[1:-1], (q[2:] - q[:-2]) / (2 * DT))
    # and it is the velocity: 0.1 pi cos(pi t + ...) to O(dt^2) inside (pi^3 0.1 dt^2 / 6 ~
    # 5e-7 rad/s), O(dt) at the ends (pi^2 0.1 dt / 2 ~ 5e-4 rad/s)
    t = np.arange(T) * DT
    exact = 0.1 * np.pi * np.cos(np.pi * t[:, None] + 0.7 * np.arange(arm.robot.nq))
    assert_allclose(v[1:-1], exact[1:-1], atol=1e-6)
    assert_allclose(v[[0, -1]], exact[[0, -1]], atol=1e-3)


def test_trajectory_topic_holds_every_step_at_stamp_zero(bag, arms, t) -> None:
    msgs = _read(bag)
    for arm in (a for a in arms if a is not None):
        ((stamp, traj),) = msgs[f"/{arm.name}/joint_trajectory"]
        assert stamp == 0 and (traj.header.stamp.sec, traj.header.stamp.nanosec) == (0, 0)
        assert list(traj.joint_names) == list(arm.robot.joint_names)
        assert len(traj.points) == T
        assert_array_equal(np.stack([p.positions for p in traj.points]), arm.q)
        assert_array_equal(np.stack([p.velocities for p in traj.points]),
                           joint_velocities(arm.q, DT))  # fmt: skip
        tfs = [p.time_from_start.sec * 10**9 + p.time_from_start.nanosec for p in traj.points]
        assert tfs == _ns(t)
        assert all(p.accelerations.size == 0 and p.effort.size == 0 for p in traj.points)


def test_without_trajectory_only_joint_states(tmp_path, arms, t) -> None:
    path = export_bag(tmp_path / "b", arms, t, DT)
    assert sorted(_read(path)) == ["/left/joint_states", "/right/joint_states"]


def test_metadata_holds_the_run_id_of_the_output_run(tmp_path, arms, t) -> None:
    path = tmp_path / "b"
    with OutputRun([Output("--export", path, folder=True)]) as run:
        export_bag(path, [_arm("left", arms[0].robot, arms[0].q[:10])], t[:10], DT)
    custom = _metadata(path)["custom_data"]
    assert custom == {"gpdmp.run_id": run.run_id, "gpdmp.version": gpdmp_cli.__version__}
    alone = export_bag(tmp_path / "c", arms, t, DT)  # outside a run: a fresh id of its own
    assert len(_metadata(alone)["custom_data"]["gpdmp.run_id"]) == 32


@pytest.mark.parametrize("n_names", [1, 2, 3, 7])
@pytest.mark.parametrize("length", range(1, 9))
def test_cdr_bytes_equal_the_typestore_serializer(n_names: int, length: int) -> None:
    """Name lengths 1..8 move the float64 arrays across every 4/8-byte alignment case (and the
    first trajectory point to either phase)."""
    rng = np.random.default_rng(length * 10 + n_names)
    names = ["j" * length] + [f"joint_{i}" for i in range(n_names - 1)]
    ns = np.array([0, 999_999_999, 1_000_000_000, 2_500_000_001])
    q, v = rng.standard_normal((2, ns.size, n_names))
    rows = joint_states_cdr(names, ns, q, v)
    points = []
    for k, s in enumerate(ns.tolist()):
        time_k = {"sec": s // 10**9, "nanosec": s % 10**9}
        header = TY["std_msgs/msg/Header"](stamp=TY["builtin_interfaces/msg/Time"](**time_k),
                                           frame_id="")  # fmt: skip
        msg = TY[JOINT_STATE](header=header, name=names, position=q[k], velocity=v[k],
                              effort=np.zeros(0))  # fmt: skip
        assert rows[k].tobytes() == bytes(STORE.serialize_cdr(msg, JOINT_STATE))
        points.append(TY["trajectory_msgs/msg/JointTrajectoryPoint"](
            positions=q[k], velocities=v[k], accelerations=np.zeros(0), effort=np.zeros(0),
            time_from_start=TY["builtin_interfaces/msg/Duration"](**time_k)))  # fmt: skip
    zero = TY["std_msgs/msg/Header"](stamp=TY["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                                     frame_id="")  # fmt: skip
    traj = TY[JOINT_TRAJECTORY](header=zero, joint_names=names, points=points)
    assert joint_trajectory_cdr(names, ns, q, v) == bytes(
        STORE.serialize_cdr(traj, JOINT_TRAJECTORY)
    )


def test_joint_velocities_of_a_parabola() -> None:
    """q = t^2: central differences are exact (2 t) inside; the ends are one-sided."""
    tt = np.arange(5) * 0.5
    v = joint_velocities(tt[:, None] ** 2, 0.5)[:, 0]
    assert_allclose(v, [0.5, 1.0, 2.0, 3.0, 3.5], rtol=1e-15)  # 2 t = 0, 1, 2, 3, 4
    assert_array_equal(joint_velocities(np.ones((1, 3)), 0.5), np.zeros((1, 3)))


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_limit_violation_raises_and_writes_nothing(tmp_path, arms, t) -> None:
    q = arms[2].q.copy()
    q[700:, 3] += 0.05  # a 0.05 rad jump in 1 ms: 50 rad/s
    bad = [arms[0], _arm("right", arms[2].robot, q)]
    with pytest.raises(
        ReplayError, match=r"not exporting: agent 'right': velocity limit of joint 4"
    ):
        export_bag(tmp_path / "b", bad, t, DT, trajectory=True)
    assert _leftovers(tmp_path) == []


def test_no_arm_is_refused(tmp_path, t) -> None:
    with pytest.raises(ReplayError, match="--export needs agents with robots"):
        export_bag(tmp_path / "b", [None, None], t, DT)
    assert _leftovers(tmp_path) == []


def test_agent_name_that_cannot_name_a_topic_is_refused(tmp_path, arms, t) -> None:
    for name in ("left-arm", "2nd", "a b"):
        with pytest.raises(ReplayError, match=rf"agent '{name}' cannot name a ROS 2 topic"):
            export_bag(tmp_path / "b", [_arm(name, arms[0].robot, arms[0].q)], t, DT)
    assert _leftovers(tmp_path) == []


@pytest.mark.parametrize(
    ("times", "match"),
    [
        (np.arange(T - 1) * DT, r"q has 1501 steps but t has shape \(1500,\)"),
        (np.arange(T) * DT - 1.0, r"t must be finite times in \[0, 2\^31\) s"),
        (np.zeros(T), r"t must increase by at least 1 ns per step; t\[0\] = 0.0 s"),
    ],
)
def test_bad_times_are_refused(tmp_path, arms, times, match) -> None:
    with pytest.raises(ReplayError, match=match):
        export_bag(tmp_path / "b", arms, times, DT)
    assert _leftovers(tmp_path) == []


def test_existing_folder_that_is_not_a_bag_is_refused(tmp_path, arms, t) -> None:
    path = tmp_path / "results"
    path.mkdir()
    (path / "notes.txt").write_text("keep me")
    with pytest.raises(OutputError, match=r"results exists and is not a ROS 2 bag folder"):
        export_bag(path, arms, t, DT)
    assert _leftovers(tmp_path) == ["results"] and _leftovers(path) == ["notes.txt"]
    assert (path / "notes.txt").read_text() == "keep me"


def test_existing_bag_is_replaced(tmp_path, arms, t) -> None:
    path = export_bag(tmp_path / "b", arms, t, DT, trajectory=True)
    first = _metadata(path)["custom_data"]["gpdmp.run_id"]
    moved = _arm("left", arms[0].robot, arms[0].q[:100] + 0.01)
    export_bag(path, [moved], t[:100], DT)
    msgs = _read(path)
    assert sorted(msgs) == ["/left/joint_states"]
    assert_array_equal(np.stack([m.position for _, m in msgs["/left/joint_states"]]), moved.q)
    assert _metadata(path)["custom_data"]["gpdmp.run_id"] != first
    assert _leftovers(tmp_path) == ["b"]  # no temp folder, no old bag beside it


def test_failure_while_writing_leaves_the_old_bag(tmp_path, arms, t, monkeypatch) -> None:
    path = export_bag(tmp_path / "b", [_arm("left", arms[0].robot, arms[0].q[:50])], t[:50], DT)
    before = {p.name: p.read_bytes() for p in path.iterdir()}
    calls = 0
    real_write = Writer.write

    def failing_write(self, conn, stamp, data):
        nonlocal calls
        calls += 1
        if calls == 500:
            raise OSError(28, "No space left on device")
        real_write(self, conn, stamp, data)

    monkeypatch.setattr(Writer, "write", failing_write)
    with pytest.raises(OSError, match="No space left"):
        export_bag(path, arms, t, DT)
    assert calls == 500
    assert {p.name: p.read_bytes() for p in path.iterdir()} == before
    assert _leftovers(tmp_path) == ["b"]


@pytest.mark.slow
def test_full_replay_length_reads_back(tmp_path) -> None:
    """150 s at 1 kHz for 2 arms (300 002 JointStates): counts, a sample of the messages."""
    n = 150_001
    tt = np.arange(n) * DT
    lwr = load_robot("kuka_lwr4")
    full = [_arm(name, lwr, _smooth_q(lwr, tt, p)) for name, p in (("left", 0.0), ("right", 1.0))]
    t0 = time.perf_counter()
    path = export_bag(tmp_path / "b", full, tt, DT, trajectory=True)
    print(f"export_bag: 2 arms x {n} steps, with trajectories: {time.perf_counter() - t0:.2f} s")
    counts = {e["topic_metadata"]["name"]: e["message_count"]
              for e in _metadata(path)["topics_with_message_count"]}  # fmt: skip
    assert counts == {"/left/joint_states": n, "/right/joint_states": n,
                      "/left/joint_trajectory": 1, "/right/joint_trajectory": 1}  # fmt: skip
    with Reader(path) as reader:
        conns = [c for c in reader.connections if c.topic == "/right/joint_states"]
        for k, (_, stamp, raw) in enumerate(reader.messages(connections=conns)):
            if k % 10_007 == 0 or k == n - 1:
                msg = STORE.deserialize_cdr(raw, JOINT_STATE)
                assert stamp == round(tt[k] * 1e9)
                assert_array_equal(msg.position, full[1].q[k])
    assert k == n - 1
