"""ROS bags of simulated streams: sensor_msgs/JointState and geometry_msgs/WrenchStamped.

A :class:`Stream` is one topic: M messages with header stamps and log (receive) times [ns] and
one row of values each, joint positions [rad] or a force [N] (torque 0). :func:`write_bag`
writes streams as a ROS 1 bag (noetic types) or a ROS 2 bag (humble types, CDR, bag format
version 9, storage sqlite3 or MCAP, optionally zstd-compressed), the messages of all topics in
the order of their log times (ties: the earlier stream, then the earlier message), with the
rosbags writers.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp_cli.testing.files import replacing

JOINT_STATE = "sensor_msgs/msg/JointState"
WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"
STORAGES = ("ros1", "sqlite3", "mcap")


@dataclass(frozen=True, eq=False)
class Stream:
    """One topic: msgtype JOINT_STATE or WRENCH_STAMPED; stamp_ns (M,) header stamps and
    log_ns (M,) log times [ns] (int); values (M, nq) joint positions [rad] named ``names``, or
    (M, 3) forces [N] in ``frame_id``."""

    topic: str
    msgtype: str
    stamp_ns: np.ndarray
    log_ns: np.ndarray
    values: np.ndarray
    names: tuple[str, ...] = ()
    frame_id: str = ""

    def __post_init__(self) -> None:
        if self.msgtype not in (JOINT_STATE, WRENCH_STAMPED):
            raise ValueError(f"{self.topic}: msgtype must be {JOINT_STATE} or {WRENCH_STAMPED}")
        width = len(self.names) if self.msgtype == JOINT_STATE else 3
        m = self.stamp_ns.shape[0]
        if self.values.shape != (m, width) or self.log_ns.shape != (m,):
            raise ValueError(
                f"{self.topic}: need stamp_ns (M,), log_ns (M,), values (M, {width}), got "
                f"{self.stamp_ns.shape}, {self.log_ns.shape}, {self.values.shape}"
            )


def _encoder(store: Any, ros1: bool, stream: Stream) -> Callable[[int, np.ndarray], memoryview]:
    """(stamp [ns], values row) -> the serialised message of ``stream``."""
    T = store.types
    serialize = store.serialize_ros1 if ros1 else store.serialize_cdr
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    extra = {"seq": 0} if ros1 else {}
    frame = stream.frame_id

    def header(ns: int) -> Any:
        return Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=frame, **extra)

    if stream.msgtype == JOINT_STATE:
        JointState = T[JOINT_STATE]
        names = list(stream.names)
        empty = np.zeros(0, dtype=np.float64)

        def joint_state(ns: int, q: np.ndarray) -> memoryview:
            msg = JointState(
                header=header(ns), name=names, position=q, velocity=empty, effort=empty
            )
            return serialize(msg, JOINT_STATE)

        return joint_state
    WrenchStamped, Wrench, Vector3 = (
        T[WRENCH_STAMPED],
        T["geometry_msgs/msg/Wrench"],
        T["geometry_msgs/msg/Vector3"],
    )
    zero = Vector3(x=0.0, y=0.0, z=0.0)

    def wrench(ns: int, f: np.ndarray) -> memoryview:
        w = Wrench(force=Vector3(x=f[0], y=f[1], z=f[2]), torque=zero)
        msg = WrenchStamped(header=header(ns), wrench=w)
        return serialize(msg, WRENCH_STAMPED)

    return wrench


def _open_writer(
    path: Path, storage: str, compression: str | None, custom_data: Mapping[str, str]
) -> Any:
    if storage == "ros1":
        if compression is not None or custom_data:
            raise ValueError("compression and custom_data are for ROS 2 bags only")
        from rosbags.rosbag1 import Writer as Writer1

        return Writer1(path)
    from rosbags.rosbag2 import Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin

    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    writer = Writer(path, version=9, storage_plugin=plugin)
    if compression is not None:  # before open()
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat[compression.upper()])
    for key, value in custom_data.items():
        writer.set_custom_data(key, value)
    return writer


def write_bag(
    path: str | Path,
    streams: Sequence[Stream],
    *,
    storage: str = "sqlite3",
    compression: str | None = None,
    custom_data: Mapping[str, str] | None = None,
) -> Path:
    """Write ``streams`` as a bag at path (a ROS 1 file or a ROS 2 folder; replaced if there).

    storage: "ros1", or "sqlite3" / "mcap" for ROS 2. compression: None, or "zstd" (ROS 2:
    the storage's chunks). custom_data: key-value pairs of a ROS 2 bag's metadata.yaml.
    """
    if storage not in STORAGES:
        raise ValueError(f"storage must be one of {STORAGES}, got {storage!r}")
    if not streams:
        raise ValueError("a bag needs at least one stream")
    from rosbags.typesys import Stores, get_typestore

    ros1 = storage == "ros1"
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    encoders = [_encoder(store, ros1, s) for s in streams]
    log = np.concatenate([s.log_ns for s in streams])
    which = np.concatenate([np.full(s.log_ns.size, i) for i, s in enumerate(streams)])
    within = np.concatenate([np.arange(s.log_ns.size) for s in streams])
    sequence = np.lexsort((within, which, log))  # by log time, then stream, then message
    with replacing(Path(path)) as staged:
        with _open_writer(staged, storage, compression, custom_data or {}) as writer:
            conns = [writer.add_connection(s.topic, s.msgtype, typestore=store) for s in streams]
            for i, j in zip(which[sequence].tolist(), within[sequence].tolist(), strict=True):
                s = streams[i]
                data = encoders[i](int(s.stamp_ns[j]), s.values[j])
                writer.write(conns[i], int(s.log_ns[j]), data)
    return Path(path)
