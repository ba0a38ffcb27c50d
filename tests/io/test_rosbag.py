"""ROS 1 and ROS 2 bags: topics, joint names, stamps, stream merging, damaged bags."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_typestore

from gpdmp_cli.config import AgentConfig
from gpdmp_cli.errors import RecordingError
from gpdmp_cli.io import ros_decode
from gpdmp_cli.io.sources import read_recording
from gpdmp_cli.robot.models import load_robot
from gpdmp_cli.testing import sim_logs

KINDS = ["ros1", "sqlite3", "mcap"]
JS, WS = "sensor_msgs/msg/JointState", "geometry_msgs/msg/WrenchStamped"


@pytest.fixture(scope="module")
def robot():
    return load_robot("kuka_lwr4")


@pytest.fixture(scope="module")
def log(robot):
    return sim_logs.simulate_guiding(robot, np.random.default_rng(11), duration=2.0, rate=250.0)


def _path(d: Path, kind: str, name: str = "b") -> Path:
    return d / (f"{name}.bag" if kind == "ros1" else f"{name}_{kind}")


def _write(path: Path, kind: str, joints: list[tuple], wrenches: list[tuple] = (), **topics):
    """joints: (bag_ns, stamp_ns, names, positions, frame); wrenches: (bag_ns, stamp_ns, xyz).
    Messages are written in bag-time order."""
    store = get_typestore(Stores.ROS1_NOETIC if kind == "ros1" else Stores.ROS2_HUMBLE)
    T = store.types
    ser = store.serialize_ros1 if kind == "ros1" else store.serialize_cdr

    def header(ns: int, frame: str):
        stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        kw = {"seq": 0} if kind == "ros1" else {}
        return T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame, **kw)

    msgs = []
    for bag_ns, ns, names, pos, frame in joints:
        m = T[JS](header=header(ns, frame), name=list(names), position=np.asarray(pos, float),
                  velocity=np.zeros(0), effort=np.zeros(0))  # fmt: skip
        msgs.append((bag_ns, "j", bytes(ser(m, JS))))
    V, W = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Wrench"]
    for bag_ns, ns, f in wrenches:
        m = T[WS](header=header(ns, "world"), wrench=W(force=V(x=f[0], y=f[1], z=f[2]),
                                                      torque=V(x=0.0, y=0.0, z=0.0)))  # fmt: skip
        msgs.append((bag_ns, "w", bytes(ser(m, WS))))
    msgs.sort(key=lambda m: m[0])
    jt, wt = topics.get("joint_topic", "/joint_states"), topics.get("wrench_topic", "/wrench")
    if kind == "ros1":
        writer = Writer1(path)
    else:
        plugin = StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3
        writer = Writer2(path, version=9, storage_plugin=plugin)
    with writer as w:
        cj = w.add_connection(jt, JS, typestore=store)
        cw = w.add_connection(wt, topics.get("wrench_type", WS), typestore=store)
        for bag_ns, which, data in msgs:
            w.write(cj if which == "j" else cw, bag_ns, data)


def _joint_msgs(log, names=None, order=None, extra: float | None = None) -> list[tuple]:
    names = list(names or log.joint_names)
    stamps = sim_logs._stamps(log.t).tolist()
    out = []
    for ns, q in zip(stamps, log.q, strict=True):
        pos = list(q) if order is None else [q[j] for j in order]
        if extra is not None:
            pos.append(extra)
        out.append((ns, ns, names, pos, ""))
    return out


def _agent(**kw) -> AgentConfig:
    return AgentConfig(name="arm", robot="kuka_lwr4", **kw)


@pytest.fixture(scope="module")
def reference(tmp_path_factory, robot, log):
    """The joint CSV of the log, read: what every bag must reproduce."""
    d = tmp_path_factory.mktemp("ref")
    sim_logs.write_joint_csv(d / "ref.csv", log, force=log.force)
    return read_recording(d / "ref.csv", _agent(), robot)


@pytest.mark.parametrize("kind", KINDS)
def test_joint_names_picked_and_reordered_by_the_config(tmp_path, robot, log, reference, kind):
    order = [3, 0, 6, 1, 5, 2, 4]
    names = [log.joint_names[j] for j in order] + ["gripper_finger"]
    p = _path(tmp_path, kind)
    _write(p, kind, _joint_msgs(log, names, order, extra=0.01))
    raw = read_recording(p, _agent(joints=log.joint_names), robot)
    assert raw.format == "rosbag" and raw.detected and raw.force is None
    assert_array_equal(raw.t, reference.t)
    assert_array_equal(raw.x, reference.x)
    msg = (
        r"has 8 joint\(s\) \['kuka_lwr4_a4', .*'gripper_finger'\], but robot kuka_lwr4 has 7; "
        r"name the arm's 7 joints"
    )
    with pytest.raises(RecordingError, match=msg):
        read_recording(p, _agent(), robot)
    with pytest.raises(RecordingError, match=r"topic '/joint_states' has no joint 'elbow'; its "
                       r"joints are \['kuka_lwr4_a4'"):  # fmt: skip
        read_recording(p, _agent(joints=(*log.joint_names[:6], "elbow")), robot)
    with pytest.raises(RecordingError, match=r"joints names 6 joint\(s\), but robot kuka_lwr4 "
                       r"has 7"):  # fmt: skip
        read_recording(p, _agent(joints=log.joint_names[:6]), robot)


@pytest.mark.parametrize("kind", KINDS)
def test_a_slower_later_wrench_topic_is_merged_onto_the_joint_stamps(
    tmp_path, robot, log, reference, kind
) -> None:
    stamps = sim_logs._stamps(log.t)
    idx = np.arange(3, log.t.size, 4)  # 62.5 Hz, from the 4th joint stamp on
    wrenches = [(int(stamps[k]) + 10, int(stamps[k]), log.force[k]) for k in idx]
    p = _path(tmp_path, kind)
    _write(p, kind, _joint_msgs(log), wrenches)
    raw = read_recording(p, _agent(wrench_topic="/wrench"), robot)
    inside = (log.t >= log.t[idx[0]]) & (log.t <= log.t[idx[-1]])
    assert raw.n_outside == int((~inside).sum()) == 3 + (log.t.size - 1 - idx[-1])
    assert_array_equal(raw.t, reference.t[inside])
    assert raw.force is not None
    # linear interpolation between 16 ms samples of a force that ramps 10 N in 0.1 s: off by
    # at most 10 N / 0.1 s * 16 ms = 1.6 N on the ramps, and exact where the force is constant
    err = np.linalg.norm(raw.force - log.force[inside], axis=1)
    assert err.max() < 1.6 and np.median(err) < 0.05
    assert [s.name for s in raw.streams] == [
        "joint states /joint_states", "wrench /wrench (frame 'world')"
    ]  # fmt: skip
    assert raw.streams[1].rate == pytest.approx(62.5)


@pytest.mark.parametrize("kind", KINDS)
def test_out_of_order_and_repeated_header_stamps_are_repaired(tmp_path, robot, log, reference,
                                                              kind) -> None:  # fmt: skip
    msgs = _joint_msgs(log)
    msgs[10], msgs[11] = (msgs[10][0], msgs[11][1], *msgs[11][2:]), (msgs[11][0], *msgs[10][1:])
    msgs.insert(20, (msgs[20][0] + 1, *msgs[20][1:]))  # a repeated header stamp
    p = _path(tmp_path, kind)
    _write(p, kind, msgs)
    raw = read_recording(p, _agent(), robot)
    assert_array_equal(raw.x, reference.x)
    rep = raw.streams[0].repair
    assert (rep.n_duplicates, rep.n_reordered) == (1, 1)


@pytest.mark.parametrize("kind", KINDS)
def test_zero_header_stamps_fall_back_to_the_bag_times(tmp_path, robot, log, reference, kind):
    msgs = [(b, 0, *rest) for b, _, *rest in _joint_msgs(log)]
    p = _path(tmp_path, kind)
    _write(p, kind, msgs)
    raw = read_recording(p, _agent(), robot)
    assert_array_equal(raw.t, reference.t)
    assert any("header stamps are all zero" in n for n in raw.notes)


@pytest.mark.parametrize("kind", KINDS)
def test_messages_of_different_layouts_are_decoded_one_by_one(tmp_path, robot, log, reference,
                                                              kind) -> None:  # fmt: skip
    msgs = _joint_msgs(log)
    msgs[5] = (*msgs[5][:4], "base_link")  # another frame id: another byte layout
    order = [6, 5, 4, 3, 2, 1, 0]  # and one message with the joints in another order
    msgs[7] = (*msgs[7][:2], [log.joint_names[j] for j in order], [log.q[7][j] for j in order], "")
    p = _path(tmp_path, kind)
    _write(p, kind, msgs)
    raw = read_recording(p, _agent(), robot)
    assert_array_equal(raw.x, reference.x)


def test_the_vectorised_decoder_agrees_with_rosbags(tmp_path, log) -> None:
    from rosbags.highlevel import AnyReader

    for kind in KINDS:
        p = _path(tmp_path, kind)
        _write(p, kind, _joint_msgs(log), [(b, s, log.force[0]) for b, s, *_ in _joint_msgs(log)])
        with AnyReader([p]) as r:
            for topic, msgtype in (("/joint_states", JS), ("/wrench", WS)):
                conns = [c for c in r.connections if c.topic == topic]
                raws = [bytes(d) for _, _, d in r.messages(connections=conns)]
                fast = ros_decode.decode_uniform(
                    raws, kind != "ros1", msgtype, r.deserialize(raws[0], msgtype)
                )
                assert fast is not None, (kind, topic)  # fmt: skip
                ns, values = fast
                for k in (0, 17, len(raws) - 1):
                    m = r.deserialize(raws[k], msgtype)
                    assert ns[k] == m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                    f = m.wrench.force if msgtype == WS else None
                    want = m.position if f is None else [f.x, f.y, f.z, 0, 0, 0]
                    assert_allclose(values[0][k], want, rtol=0, atol=0)


def test_a_ros2_bag_given_by_its_storage_file(tmp_path, robot, log, reference) -> None:
    p = _path(tmp_path, "sqlite3")
    _write(p, "sqlite3", _joint_msgs(log))
    raw = read_recording(next(p.glob("*.db3")), _agent(), robot)
    assert raw.path == p
    assert_array_equal(raw.x, reference.x)


@pytest.mark.parametrize("kind", KINDS)
def test_topic_errors(tmp_path, robot, log, kind) -> None:
    p = _path(tmp_path, kind)
    _write(p, kind, _joint_msgs(log)[:5], joint_topic="/left/joint_states",
           wrench_topic="/left/wrench_wrong")  # fmt: skip
    msg = (
        r"no topic '/joint_states' in the bag; its JointState topics are "
        r"\['/left/joint_states'\].* set joint_topic = "
    )
    with pytest.raises(RecordingError, match=msg):
        read_recording(p, _agent(), robot)
    with pytest.raises(RecordingError, match=r"no topic '/wrench' in the bag; its WrenchStamped "
                       r"topics are \['/left/wrench_wrong'\]"):  # fmt: skip
        read_recording(p, _agent(joint_topic="/left/joint_states", wrench_topic="/wrench"), robot)
    with pytest.raises(RecordingError, match=r"topic '/left/wrench_wrong' has 0 message\(s\)"):
        read_recording(
            p, _agent(joint_topic="/left/joint_states", wrench_topic="/left/wrench_wrong"), robot
        )
    msg = (
        r"topic '/left/joint_states' carries \['sensor_msgs/msg/JointState'\], not "
        r"geometry_msgs/msg/WrenchStamped"
    )
    with pytest.raises(RecordingError, match=msg):
        read_recording(
            p, _agent(joint_topic="/left/joint_states", wrench_topic="/left/joint_states"), robot
        )


def test_damaged_bags_give_one_line(tmp_path, robot, log) -> None:
    good1, good2 = _path(tmp_path, "ros1"), _path(tmp_path, "sqlite3")
    _write(good1, "ros1", _joint_msgs(log))
    _write(good2, "sqlite3", _joint_msgs(log))
    data = good1.read_bytes()
    (tmp_path / "cut.bag").write_bytes(data[: len(data) // 3])
    (tmp_path / "junk.bag").write_bytes(b"#ROSBAG V2.0\n" + bytes(range(256)) * 4)
    bad2 = tmp_path / "bad_sqlite3"
    shutil.copytree(good2, bad2)
    db = next(bad2.glob("*.db3"))
    db.write_bytes(db.read_bytes()[:2000])
    bad3 = tmp_path / "bad_meta"
    shutil.copytree(good2, bad3)
    (bad3 / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n")
    for p in (tmp_path / "cut.bag", tmp_path / "junk.bag", bad2, bad3):
        with pytest.raises(RecordingError, match=r"cannot be read as a ROS bag: ") as info:
            read_recording(p, _agent(), robot)
        assert "\n" not in str(info.value)
