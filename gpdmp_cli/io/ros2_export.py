"""Export of the arms' joint trajectories as a ROS 2 bag (MCAP storage) that ``ros2 bag play``
can feed to a ros2_control arm.

The bag folder holds, for every agent with an arm (agents without one are skipped):

==============================  ===============================  =============================
topic                           type                             messages
==============================  ===============================  =============================
``/<agent>/joint_states``       ``sensor_msgs/msg/JointState``   one per control step k
``/<agent>/joint_trajectory``   ``trajectory_msgs/msg/           one at t = 0 (only with
                                JointTrajectory``                ``trajectory=True``)
==============================  ===============================  =============================

JointState k: header.stamp = t[k] (from 0; exact integer nanoseconds round(t[k] 1e9) split
into sec + nanosec), frame_id "", name = the joint names of the arm's URDF, position = q[k]
[rad], velocity = dq/dt [rad/s] (:func:`joint_velocities`), effort empty. JointTrajectory:
stamp 0, joint_names as above, one JointTrajectoryPoint per step with positions q[k],
velocities dq/dt[k], time_from_start t[k] (accelerations and effort empty). Every message's
bag timestamp equals its header stamp. metadata.yaml's custom_data holds ``gpdmp.run_id``
and ``gpdmp.version``.

Nothing is written unless every arm is within its joint limits (``joints_csv.check_export``,
the CSV export's checks), and the folder appears at once when it is complete
(``atomic.atomic_folder``; an existing output folder is replaced only if it is a ROS 2 bag).

Serialization. Every message of a topic has one byte layout (same names, same array lengths),
so the CDR bytes (a 4-byte encapsulation header, then little-endian fields aligned to their
size relative to the payload; an empty float64 sequence is its count alone) are built once as
a template and the stamps and values of all steps are written into numpy views of it; the
tests compare them with ``typestore.serialize_cdr``. Measured for 2 arms x 150 001 steps
(150 s at 1 kHz, 2 cores): ~34 us per message through the typestore (10 s), 0.1 s this way;
rosbags' MCAP writer then takes 7-13 us per message, so the whole export takes 2-4 s (4-5 s
with the two trajectories), the limit checks 0.3 s of it. Shapes: T steps, nq joints.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Sequence
from pathlib import Path
from typing import Literal

import numpy as np

from gpdmp_cli._version import __version__
from gpdmp_cli.errors import ReplayError
from gpdmp_cli.io.atomic import atomic_folder
from gpdmp_cli.io.joints_csv import check_export
from gpdmp_cli.robot.arms import ArmReplay

JOINT_STATE = "sensor_msgs/msg/JointState"
JOINT_TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
# rosbag2 metadata format: rosbags 0.11 writes 8 or 9 only; a ros2 bag older than the
# format may refuse it (Humble's: ros2/rosbag2#1895)
BAG_VERSION: Literal[9] = 9
_CDR_LE = b"\x00\x01\x00\x00"  # encapsulation header: CDR, little-endian, no options
_NS = 1_000_000_000
# a ROS 2 topic name token: letters, digits and _, not starting with a digit (rmw's rule)
_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


class _Cdr:
    """A CDR byte string built field by field, ``start`` bytes into the payload (alignment is
    relative to the payload); ``slots``: name -> offset in ``buf`` of a field filled later."""

    def __init__(self, start: int = 0) -> None:
        self.start = start
        self.buf = bytearray()
        self.slots: dict[str, int] = {}

    @property
    def end(self) -> int:
        """Payload offset after the last field."""
        return self.start + len(self.buf)

    def _align(self, n: int) -> None:
        self.buf += bytes(-self.end % n)

    def u32(self, value: int) -> None:
        self._align(4)
        self.buf += struct.pack("<I", value)

    def string(self, value: str) -> None:
        """string: length (with the NUL), UTF-8 bytes, NUL."""
        raw = value.encode("utf-8") + b"\0"
        self.u32(len(raw))
        self.buf += raw

    def strings(self, values: Sequence[str]) -> None:
        """string[]: count, then each string."""
        self.u32(len(values))
        for v in values:
            self.string(v)

    def stamp(self, slot: str) -> None:
        """builtin_interfaces Time/Duration: int32 sec, uint32 nanosec (filled later)."""
        self._align(4)
        self.slots[slot] = len(self.buf)
        self.buf += bytes(8)

    def float64s(self, slot: str, n: int) -> None:
        """float64[n]: count, then (8-aligned if n > 0) the values (filled later)."""
        self.u32(n)
        if n:
            self._align(8)
        self.slots[slot] = len(self.buf)
        self.buf += bytes(8 * n)


def _fill(rows: np.ndarray, offset: int, values: np.ndarray, dtype: str) -> None:
    """Write values (T, ...) as ``dtype`` into the bytes rows[:, offset:...] (T, L) uint8."""
    raw = np.ascontiguousarray(values, dtype=dtype).view(np.uint8).reshape(rows.shape[0], -1)
    rows[:, offset : offset + raw.shape[1]] = raw


def _fill_stamp(rows: np.ndarray, offset: int, ns: np.ndarray) -> None:
    _fill(rows, offset, ns // _NS, "<i4")
    _fill(rows, offset + 4, ns % _NS, "<u4")


def joint_velocities(q: np.ndarray, dt: float) -> np.ndarray:
    """dq/dt (T, nq) [rad/s] of q (T, nq) [rad] sampled every dt [s]: central differences
    (q[k+1] - q[k-1]) / (2 dt) inside, one-sided (q[1] - q[0]) / dt and (q[T-1] - q[T-2]) / dt
    at the ends; zeros for a single sample."""
    v = np.zeros_like(q, dtype=float)
    if q.shape[0] >= 2:
        v[1:-1] = (q[2:] - q[:-2]) / (2.0 * dt)
        v[0] = (q[1] - q[0]) / dt
        v[-1] = (q[-1] - q[-2]) / dt
    return v


def joint_states_cdr(
    names: Sequence[str], stamp_ns: np.ndarray, position: np.ndarray, velocity: np.ndarray
) -> np.ndarray:
    """The CDR bytes (T, L) uint8 of T JointStates (row k = message k): stamp_ns (T,) int [ns]
    (>= 0), position and velocity (T, nq); frame_id "", effort empty."""
    T, nq = position.shape
    c = _Cdr()
    c.stamp("stamp")
    c.string("")  # header.frame_id
    c.strings(names)
    c.float64s("position", nq)
    c.float64s("velocity", nq)
    c.float64s("effort", 0)
    rows = np.tile(np.frombuffer(_CDR_LE + c.buf, dtype=np.uint8), (T, 1))
    h = len(_CDR_LE)
    _fill_stamp(rows, h + c.slots["stamp"], np.asarray(stamp_ns, dtype=np.int64))
    _fill(rows, h + c.slots["position"], position, "<f8")
    _fill(rows, h + c.slots["velocity"], velocity, "<f8")
    return rows


def _point(start: int, nq: int) -> _Cdr:
    """The template of one JointTrajectoryPoint beginning ``start`` bytes into the payload."""
    c = _Cdr(start)
    c.float64s("positions", nq)
    c.float64s("velocities", nq)
    c.float64s("accelerations", 0)
    c.float64s("effort", 0)
    c.stamp("time_from_start")
    return c


def joint_trajectory_cdr(
    names: Sequence[str], time_ns: np.ndarray, positions: np.ndarray, velocities: np.ndarray
) -> bytes:
    """The CDR bytes of one JointTrajectory (stamp 0, frame_id "") with T points: time_ns (T,)
    int [ns] (>= 0) the time_from_start, positions and velocities (T, nq)."""
    T, nq = positions.shape
    head = _Cdr()
    head.stamp("stamp")
    head.string("")  # header.frame_id
    head.strings(names)
    head.u32(T)
    # A point's layout depends on its offset mod 8 (where its float64s need padding): the
    # first point starts where the head ends, every later one where its predecessor ends; from
    # an 8-aligned start a point is a multiple of 8 long, so points 1.. share one layout.
    first = _point(head.end, nq)
    rest = _point(first.end, nq)
    if (rest.end - rest.start) % 8:  # pragma: no cover - would mean a CDR layout rule changed
        raise RuntimeError(f"JointTrajectoryPoint of {len(rest.buf)} bytes is not 8-aligned")
    rows = np.zeros((T, len(rest.buf)), dtype=np.uint8)
    rows[:] = np.frombuffer(rest.buf, dtype=np.uint8)
    ns = np.asarray(time_ns, dtype=np.int64)
    _fill(rows, rest.slots["positions"], positions, "<f8")
    _fill(rows, rest.slots["velocities"], velocities, "<f8")
    _fill_stamp(rows, rest.slots["time_from_start"], ns)
    one = np.frombuffer(first.buf, dtype=np.uint8).copy()[None, :]
    _fill(one, first.slots["positions"], positions[:1], "<f8")
    _fill(one, first.slots["velocities"], velocities[:1], "<f8")
    _fill_stamp(one, first.slots["time_from_start"], ns[:1])
    return b"".join([_CDR_LE, bytes(head.buf), one.tobytes(), rows[1:].tobytes()])


def _stamps_ns(t: np.ndarray, arms: Sequence[ArmReplay]) -> np.ndarray:
    """round(t 1e9) (T,) int64 [ns]; ReplayError unless t is finite, >= 0, increasing (after
    rounding) and has one entry per row of every arm's q."""
    t = np.asarray(t, dtype=float)
    for arm in arms:
        if t.ndim != 1 or arm.q.shape[0] != t.size:
            raise ReplayError(
                f"agent {arm.name!r}: q has {arm.q.shape[0]} steps but t has shape {t.shape}; "
                "give t (T,) [s] of the replay the arms were solved on"
            )
    if not (np.all(np.isfinite(t)) and np.all(t >= 0.0)) or (t.size > 0 and t[-1] >= 2.0**31):
        raise ReplayError("t must be finite times in [0, 2^31) s for ROS stamps")
    ns = np.rint(t * 1e9).astype(np.int64)
    if np.any(np.diff(ns) <= 0):
        k = int(np.flatnonzero(np.diff(ns) <= 0)[0])
        raise ReplayError(
            f"t must increase by at least 1 ns per step; t[{k}] = {float(t[k])!r} s, "
            f"t[{k + 1}] = {float(t[k + 1])!r} s"
        )
    return ns


def _check_topic_names(arms: Sequence[ArmReplay]) -> None:
    for arm in arms:
        if not _TOKEN.fullmatch(arm.name):
            raise ReplayError(
                f"agent {arm.name!r} cannot name a ROS 2 topic (/{arm.name}/joint_states): "
                "use letters, digits and _ only, not starting with a digit, in its [[agent]] "
                "name, or export as .csv"
            )


def export_bag(
    path: Path,
    arms: Sequence[ArmReplay | None],
    t: np.ndarray,
    dt: float,
    *,
    trajectory: bool = False,
) -> Path:
    """Check the limits (``check_export``), then write the ROS 2 bag folder ``path`` (MCAP,
    see the module text) of every arm: q (T, nq) [rad] of each arm at times t (T,) [s] from 0,
    dt: the control step [s] (limit checks and velocities); ``trajectory``: also one
    JointTrajectory per arm. Nothing is written if anything fails (ReplayError for a limit
    violation or bad t, OutputError for a PATH that exists and is not a ROS 2 bag). Returns
    ``path``."""
    check_export(arms, dt)
    chosen = [arm for arm in arms if arm is not None]
    _check_topic_names(chosen)
    ns = _stamps_ns(t, chosen)
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    states = []
    trajectories = []
    for arm in chosen:
        q = np.asarray(arm.q, dtype=float)
        v = joint_velocities(q, dt)
        names = arm.robot.joint_names
        states.append(joint_states_cdr(names, ns, q, v))
        if trajectory:
            trajectories.append(joint_trajectory_cdr(names, ns, q, v))
    with atomic_folder(path) as (tmp, run_id):
        writer = Writer(tmp, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        writer.set_custom_data("gpdmp.run_id", run_id)
        writer.set_custom_data("gpdmp.version", __version__)
        with writer:
            add = writer.add_connection
            state_conns = [add(f"/{a.name}/joint_states", JOINT_STATE, typestore=store)
                           for a in chosen]  # fmt: skip
            if trajectory:
                for arm, data in zip(chosen, trajectories, strict=True):
                    topic = f"/{arm.name}/joint_trajectory"
                    writer.write(add(topic, JOINT_TRAJECTORY, typestore=store), 0, data)
            flat = [(rows.reshape(-1).data, rows.shape[1]) for rows in states]
            for k, stamp in enumerate(ns.tolist()):  # in time order, arm by arm
                for conn, (raw, L) in zip(state_conns, flat, strict=True):
                    writer.write(conn, stamp, raw[k * L : (k + 1) * L])
        _name_storage_file(tmp, Path(path).name)
    return path


def _name_storage_file(folder: Path, name: str) -> None:
    """rosbags names the storage file after its folder, here the hidden temp name: rename it
    ``<name>.mcap`` and say so in metadata.yaml (the temp name is unique, so replacing its
    text there changes nothing else)."""
    old = folder / f"{folder.name}.mcap"
    if not old.is_file() or folder.name == name:
        return
    old.rename(folder / f"{name}.mcap")
    meta = folder / "metadata.yaml"
    text = meta.read_text(encoding="utf-8")
    meta.write_text(text.replace(f"{folder.name}.mcap", f"{name}.mcap"), encoding="utf-8")
