"""The test fixtures' simulated log, in every file format gpdmp reads.

For the tests and the ingest benchmark, and to try ``gpdmp record`` without a robot: the arm
sweeps every joint along a minimum-jerk profile (:func:`~gpdmp_cli.testing.motion.joint_sweep`)
while a hand pushes on its tool during given intervals, with raised-cosine ramps
(:func:`~gpdmp_cli.testing.guiding.envelope`), in a direction that turns with time::

    F(t) = F_peak e(t) w(t) / |w(t)|,   w(t) = (cos(t / 1 s), sin(t / 1 s), 0.5)     [N]

The joint torque sensors see tau_ext = J_p^T F plus Gaussian noise
(:func:`~gpdmp_cli.testing.sensors.external_torques`).

Writers: :func:`write_joint_csv` (optionally gzip, torques or force columns),
:func:`write_fri_csv` (pyfri's columns), :func:`write_rosbag1`, :func:`write_rosbag2` (sqlite3
or MCAP; JointState and optionally WrenchStamped at another rate), :func:`write_hdf5`. Values
are written at full float64 precision (``%.17g`` in text), so every format holds the same data.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gpdmp_cli.robot.force import tool_jacobians
from gpdmp_cli.robot.models import RobotModel, tool_positions
from gpdmp_cli.testing.bags import JOINT_STATE, WRENCH_STAMPED, Stream, write_bag
from gpdmp_cli.testing.files import FULL, csv_text, joint_csv_columns, write_text
from gpdmp_cli.testing.guiding import envelope
from gpdmp_cli.testing.motion import joint_sweep
from gpdmp_cli.testing.sensors import external_torques
from gpdmp_cli.testing.timing import stamps_ns

EPOCH_NS = 1_700_000_000 * 1_000_000_000
"""Header stamp of a bag's first message [ns] (bags hold absolute times)."""


@dataclass(frozen=True, eq=False)
class SimulatedLog:
    """t (T,) [s] from 0; q (T, nq) [rad]; force (T, 3) [N] the human's force at the tool
    (world frame); tau_ext (T, nq) [N m] = J_p^T force + noise; guiding: the intervals [s] of
    pushing (the force ramps up and down within them); joint_names: the robot's."""

    t: np.ndarray
    q: np.ndarray
    force: np.ndarray
    tau_ext: np.ndarray
    guiding: tuple[tuple[float, float], ...]
    joint_names: tuple[str, ...]


def simulate_guiding(
    robot: RobotModel,
    rng: np.random.Generator,
    *,
    duration: float = 4.0,
    rate: float = 500.0,
    move: tuple[float, float] = (0.5, 3.5),
    guiding: Sequence[tuple[float, float]] = ((0.6, 1.8), (2.2, 3.4)),
    force_peak: float = 10.0,
    ramp: float = 0.1,
    torque_noise: float = 0.05,
) -> SimulatedLog:
    """One simulated log. duration [s], rate [Hz]; move [s]: the tool moves (minimum-jerk
    joint motion from q_neutral) between these times and is idle before and after;
    guiding [s]: intervals of pushing with |F| up to force_peak [N] (ramps of ramp [s]);
    torque_noise [N m]: standard deviation of the torque sensor noise."""
    t = np.arange(round(duration * rate) + 1) / rate
    q = joint_sweep(robot, t, move)
    w = np.column_stack([np.cos(t), np.sin(t), np.full(t.shape, 0.5)])
    direction = w / np.linalg.norm(w, axis=1, keepdims=True)
    force = (force_peak * envelope(t, guiding, ramp))[:, None] * direction
    tau = external_torques(tool_jacobians(robot, q), force, rng, torque_noise)
    return SimulatedLog(t, q, force, tau, tuple(guiding), robot.joint_names)


def _stamps(t: np.ndarray) -> np.ndarray:
    """Header stamps [ns] of the samples at t (T,) [s]: EPOCH_NS + t."""
    return stamps_ns(t, EPOCH_NS)


def write_joint_csv(
    path: str | Path, log: SimulatedLog, *, force: np.ndarray | None = None
) -> None:
    """Joint CSV t, q1..qN, tau_ext1..N; with ``force`` (T, 3) [N] columns fx, fy, fz instead
    of the torques. A name ending in .gz is gzip-compressed."""
    columns = joint_csv_columns(log.q.shape[1], force=force is not None)
    data = np.column_stack([log.t, log.q, log.tau_ext if force is None else force])
    write_text(path, csv_text(columns, data, [FULL] * len(columns)))


def write_fri_csv(path: str | Path, log: SimulatedLog, *, t0: float = 0.0) -> None:
    """FRI CSV as pyfri writes it: index, time [s] (from t0), mp1..mpN, mt1..mtN (here a
    made-up measured torque), et1..etN, dt."""
    nq = log.q.shape[1]
    columns = ["index", "time"]
    for p in ("mp", "mt", "et"):
        columns += [f"{p}{j + 1}" for j in range(nq)]
    columns.append("dt")
    dt = np.diff(log.t, prepend=log.t[0])
    data = np.column_stack(
        [np.arange(log.t.shape[0]), t0 + log.t, log.q, 10.0 + log.tau_ext, log.tau_ext, dt]
    )
    write_text(path, csv_text(columns, data, [FULL] * len(columns)))


def write_hdf5(path: str | Path, log: SimulatedLog, *, group: str = "log") -> None:
    """HDF5 with datasets <group>/time, <group>/q, <group>/tau_ext (float64)."""
    import h5py

    with h5py.File(path, "w") as f:
        g = f.create_group(group)
        g.create_dataset("time", data=log.t)
        g.create_dataset("q", data=log.q)
        g.create_dataset("tau_ext", data=log.tau_ext)


def _streams(
    log: SimulatedLog,
    joint_topic: str,
    wrench_topic: str,
    force: np.ndarray | None,
    wrench_every: int,
) -> list[Stream]:
    """The JointState stream of the log and, with ``force``, the WrenchStamped stream at every
    ``wrench_every``-th joint stamp; received at their stamps."""
    ns = _stamps(log.t)
    streams = [Stream(joint_topic, JOINT_STATE, ns, ns, log.q, names=log.joint_names)]
    if force is not None:
        ns_w = ns[::wrench_every]
        w = Stream(
            wrench_topic, WRENCH_STAMPED, ns_w, ns_w, force[::wrench_every], frame_id="world"
        )
        streams.append(w)
    return streams


def write_rosbag1(
    path: str | Path,
    log: SimulatedLog,
    *,
    joint_topic: str = "/joint_states",
    wrench_topic: str = "/wrench",
    force: np.ndarray | None = None,
    wrench_every: int = 1,
) -> None:
    """ROS 1 bag: sensor_msgs/JointState on joint_topic (header stamps from EPOCH_NS) and,
    with ``force`` (T, 3) [N], geometry_msgs/WrenchStamped on wrench_topic at every
    ``wrench_every``-th joint stamp."""
    streams = _streams(log, joint_topic, wrench_topic, force, wrench_every)
    write_bag(path, streams, storage="ros1")


def write_rosbag2(
    path: str | Path,
    log: SimulatedLog,
    *,
    storage: str = "sqlite3",
    joint_topic: str = "/joint_states",
    wrench_topic: str = "/wrench",
    force: np.ndarray | None = None,
    wrench_every: int = 1,
) -> None:
    """ROS 2 bag folder (storage "sqlite3" or "mcap", bag format version 9): the topics of
    :func:`write_rosbag1`."""
    if storage not in ("sqlite3", "mcap"):
        raise ValueError(f"storage must be 'sqlite3' or 'mcap', got {storage!r}")
    streams = _streams(log, joint_topic, wrench_topic, force, wrench_every)
    write_bag(path, streams, storage=storage)


def tool_path(robot: RobotModel, log: SimulatedLog) -> np.ndarray:
    """The simulated tool-point positions (T, 3) [m, world]."""
    return tool_positions(robot, log.q)
