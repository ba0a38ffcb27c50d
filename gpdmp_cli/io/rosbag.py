"""ROS bags: ROS 1 ``.bag`` files and ROS 2 bags (a folder with metadata.yaml and sqlite3
``.db3`` or ``.mcap`` storage), read offline with ``rosbags.highlevel.AnyReader``.

- ``joint_topic`` (sensor_msgs/JointState): joint angles [rad] by joint name; ``joints`` picks
  and orders them (default: all, in message order; they must number the robot's nq);
- ``wrench_topic`` (optional, geometry_msgs/WrenchStamped): the external force at the tool
  [N], taken as world-frame, interpolated onto the joint stamps
  (:func:`gpdmp_cli.core.demos.streams.merge_onto`); without it the recording has no force.

Time is the messages' header stamps, relative to the first joint stamp [s] (the bag's
receive times if every header stamp is zero). Repeated and out-of-order stamps are repaired
per topic. Decoding: a topic whose messages all have the same layout (same joint names,
frame id and array lengths — the usual case) is decoded in one vectorised pass over the
serialized bytes, checked against rosbags' own deserializer; other topics message by message.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gpdmp_cli.core.demos.streams import merge_onto
from gpdmp_cli.errors import RecordingError
from gpdmp_cli.io.raw import (
    RawRecording,
    from_joint_angles,
    repaired_stream,
    require_robot,
    tool_quaternions,
)
from gpdmp_cli.io.ros_decode import JOINT_STATE, WRENCH_STAMPED, decode_uniform, xyz

if TYPE_CHECKING:  # annotations only
    from gpdmp_cli.io.raw import SourceSettings
    from gpdmp_cli.robot.models import RobotModel


def bag_path(path: Path) -> Path:
    """The path AnyReader opens: a .bag file, or a ROS 2 bag folder (also given as its
    .db3/.mcap storage file inside the folder)."""
    if path.is_file() and path.suffix in (".db3", ".mcap"):
        if (path.parent / "metadata.yaml").exists():
            return path.parent
    return path


def _topic(reader: Any, bag: Path, topic: str, msgtype: str, key: str) -> list[Any]:
    conns = [c for c in reader.connections if c.topic == topic]
    if not conns:
        same = sorted({c.topic for c in reader.connections if c.msgtype == msgtype})
        raise RecordingError(
            f"{bag}: no topic {topic!r} in the bag; its {msgtype.split('/')[-1]} topics are "
            f"{same or 'none'} (all topics: {sorted({c.topic for c in reader.connections})}); "
            f'set {key} = "..." in the [[agent]] table'
        )
    types = {c.msgtype for c in conns}
    if types != {msgtype}:
        raise RecordingError(
            f"{bag}: topic {topic!r} carries {sorted(types)}, not {msgtype}; set {key} to a "
            f"{msgtype} topic"
        )
    return conns


def _joint_columns(
    bag: Path, topic: str, names: list[str], agent: SourceSettings, robot: RobotModel
) -> list[int]:
    """Indices into the message's joints of the robot's joints, in the robot's order."""
    nq = robot.nq
    if agent.joints is None:
        if len(names) != nq:
            raise RecordingError(
                f"{bag}: topic {topic!r} has {len(names)} joint(s) {names}, but robot "
                f"{robot.name} has {nq}; name the arm's {nq} joints in the robot's order with "
                "joints = [...] in the [[agent]] table"
            )
        return list(range(nq))
    if len(agent.joints) != nq:
        raise RecordingError(
            f"joints names {len(agent.joints)} joint(s), but robot {robot.name} has {nq}; "
            f"name all {nq} in the robot's order"
        )
    missing = [j for j in agent.joints if j not in names]
    if missing:
        raise RecordingError(
            f"{bag}: topic {topic!r} has no joint {missing[0]!r}; its joints are {names}; fix "
            "joints = [...] in the [[agent]] table"
        )
    return [names.index(j) for j in agent.joints]


def _stamp_ns(m: Any) -> int:
    return int(m.header.stamp.sec) * 1_000_000_000 + int(m.header.stamp.nanosec)


def _joint_states(
    reader: Any, raws: list[bytes], ros2: bool, bag: Path, agent: SourceSettings, robot: RobotModel
) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """-> (header stamps [ns] (M,), joint angles (M, nq) [rad] in the robot's order, names)."""
    topic = agent.joint_topic
    first = reader.deserialize(raws[0], JOINT_STATE)
    names = [str(n) for n in first.name]
    if not names:  # a publisher without names: positions in the robot's order
        names = [f"position[{j}]" for j in range(len(first.position))]
    cols = _joint_columns(bag, topic, names, agent, robot)
    fast = decode_uniform(raws, ros2, JOINT_STATE, first)
    if fast is not None and fast[1][0].shape[1] == len(names):
        return fast[0], np.ascontiguousarray(fast[1][0][:, cols]), [names[c] for c in cols]
    ns = np.empty(len(raws), dtype=np.int64)
    q = np.empty((len(raws), robot.nq))
    wanted = [names[c] for c in cols]
    for k, data in enumerate(raws):
        m = first if k == 0 else reader.deserialize(data, JOINT_STATE)
        pos = np.asarray(m.position, dtype=float)
        have = [str(n) for n in m.name] or names
        if pos.shape[0] != len(have):
            raise RecordingError(
                f"{bag}: message {k + 1} on {topic!r} has {len(have)} joint name(s) but "
                f"{pos.shape[0]} position(s); every JointState needs one position per name"
            )
        if have == names:
            q[k] = pos[cols]
        else:
            index = {n: i for i, n in enumerate(have)}
            lost = [n for n in wanted if n not in index]
            if lost:
                raise RecordingError(
                    f"{bag}: message {k + 1} on {topic!r} has no joint {lost[0]!r} (its joints: "
                    f"{have}); every message needs all the agent's joints"
                )
            q[k] = pos[[index[n] for n in wanted]]
        ns[k] = _stamp_ns(m)
    return ns, q, wanted


def _wrenches(reader: Any, raws: list[bytes], ros2: bool) -> tuple[np.ndarray, np.ndarray, str]:
    """-> (header stamps [ns] (M,), forces (M, 3) [N], frame id of the first message)."""
    first = reader.deserialize(raws[0], WRENCH_STAMPED)
    fast = decode_uniform(raws, ros2, WRENCH_STAMPED, first)
    frame = str(first.header.frame_id)
    if fast is not None:
        return fast[0], np.ascontiguousarray(fast[1][0][:, :3]), frame
    msgs = [first] + [reader.deserialize(r, WRENCH_STAMPED) for r in raws[1:]]
    ns = np.array([_stamp_ns(m) for m in msgs], dtype=np.int64)
    return ns, np.array([xyz(m.wrench.force) for m in msgs], dtype=float), frame


def _read_bag(
    bag: Path, agent: SourceSettings, robot: RobotModel, ros2: bool
) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray, list[str]], tuple | None]:
    """-> ((stamps, bag times [ns], q, names) of the joint topic, (stamps, bag times, forces,
    frame) of the wrench topic or None)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE if ros2 else Stores.ROS1_NOETIC)
    topics = [agent.joint_topic] + ([agent.wrench_topic] if agent.wrench_topic else [])
    with AnyReader([bag], default_typestore=store) as reader:
        conns = _topic(reader, bag, agent.joint_topic, JOINT_STATE, "joint_topic")
        if agent.wrench_topic is not None:
            conns += _topic(reader, bag, agent.wrench_topic, WRENCH_STAMPED, "wrench_topic")
        got: dict[str, tuple[list[int], list[bytes]]] = {tp: ([], []) for tp in topics}
        for conn, stamp, data in reader.messages(connections=conns):
            ts, ds = got[conn.topic]
            ts.append(stamp)
            ds.append(bytes(data))
        for tp in topics:
            if len(got[tp][1]) < 2:
                raise RecordingError(
                    f"{bag}: topic {tp!r} has {len(got[tp][1])} message(s); a recording needs "
                    "at least 2"
                )
        bag_ns = np.array(got[agent.joint_topic][0], dtype=np.int64)
        ns, q, names = _joint_states(reader, got[agent.joint_topic][1], ros2, bag, agent, robot)
        wrench = None
        if agent.wrench_topic is not None:
            wns, f, frame = _wrenches(reader, got[agent.wrench_topic][1], ros2)
            wrench = (wns, np.array(got[agent.wrench_topic][0], dtype=np.int64), f, frame)
    return (ns, bag_ns, q, names), wrench


def read_rosbag(
    path: str | Path, agent: SourceSettings, robot: RobotModel | None, *, detected: bool = False
) -> RawRecording:
    """Read one ROS 1 or ROS 2 bag (the module docstring) -> :class:`RawRecording` with t (T,)
    [s], tool positions x (T, 3) [m, world], force (T, 3) [N] or None, q (T, nq) [rad],
    quat (T, 4) the tool frame's orientation by forward kinematics (w, x, y, z)."""
    bag = bag_path(Path(path))
    if not bag.exists():
        raise RecordingError(f"recording {bag} does not exist")
    rob = require_robot(robot, bag, "ROS bag")
    ros2 = bag.suffix != ".bag"
    try:
        joints, wrench = _read_bag(bag, agent, rob, ros2)
    except RecordingError:
        raise
    except Exception as exc:  # rosbags raises many kinds of errors on a damaged bag
        msg = " ".join(str(exc).split())[:300] or type(exc).__name__
        raise RecordingError(f"{bag}: cannot be read as a ROS bag: {msg}") from None
    notes: list[str] = []
    ns, bag_ns, q, names = joints
    zero = not ns.any()
    if zero:
        ns = bag_ns
        notes.append("the joint states' header stamps are all zero: used the bag's record times")
    origin = int(ns.min())
    t_all = (ns - origin) / 1e9
    keep, stream = repaired_stream(t_all, f"joint states {agent.joint_topic}", str(bag))
    t, q = t_all[keep], q[keep]
    streams = [stream]
    force = None
    n_outside = 0
    source = ""
    if wrench is not None:
        wns, wbag, f, frame = wrench
        if zero or not wns.any():
            wns = wbag
            if not zero:
                notes.append("the wrench header stamps are all zero: used the bag's record times")
        tw_all = (wns - origin) / 1e9
        name = f"wrench {agent.wrench_topic}" + (f" (frame {frame!r})" if frame else "")
        wkeep, wstream = repaired_stream(tw_all, name, str(bag))
        streams.append(wstream)
        inside, force = merge_onto(t, tw_all[wkeep], f[wkeep], f"{bag} ({name})")
        n_outside = int(inside.size - inside.sum())
        t, q = t[inside], q[inside]
        source = f"wrench topic {agent.wrench_topic}, interpolated onto the joint stamps"
    x, _ = from_joint_angles(rob, q, bag, [f"joint {n!r}" for n in names])
    return RawRecording(
        t=t,
        x=x,
        force=force,
        path=bag,
        format="rosbag",
        streams=tuple(streams),
        detected=detected,
        force_source=source,
        n_outside=n_outside,
        notes=tuple(notes),
        q=q,
        quat=tool_quaternions(rob, q),
    )
