"""A raw recording as every source delivers it, and the steps all joint-space sources share.

Every reader of :mod:`gpdmp_cli.io.sources` returns a :class:`RawRecording`: strictly
increasing times, tool-point (or Cartesian) positions and an optional external force, plus
what was done on the way for ``gpdmp record --report`` (streams, stamp repairs, notes).

Joint-space sources (joint CSV, FRI CSV, ROS bags, HDF5 with joint angles) hand their joint
angles to :func:`from_joint_angles`, which checks them against the robot model, computes the
tool positions by forward kinematics and, from external joint torques, the tool force
(:func:`gpdmp_cli.robot.force.forces_from_joint_torques`); :func:`tool_quaternions` gives the
tool frame's orientation by the same forward kinematics.

Orientation: ``quat`` (T, 4) holds unit quaternions (w, x, y, z) of the tool frame in the world
frame (``core.demos.quaternion``), sign-continuous; None for a recording without orientation
(a Cartesian CSV without qw, qx, qy, qz columns, an HDF5 file without a quat dataset).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np

from gpdmp_cli.core.demos.demo import TimedPositions
from gpdmp_cli.core.demos.preprocess import mean_rate
from gpdmp_cli.core.demos.quaternion import quat_from_matrix, sign_continuous
from gpdmp_cli.core.demos.streams import StampRepair, repair_stamps
from gpdmp_cli.errors import RecordingError

if TYPE_CHECKING:
    from gpdmp_cli.robot.models import RobotModel


class SourceSettings(Protocol):
    """How to read one agent's recordings (the config's ``[[agent]]`` table has these keys):
    format ("auto" or a format name); joint_topic, wrench_topic (None: no wrench): the ROS bag
    topics; joints: the joint names to take from a bag, in the robot's order (None: all);
    datasets: (role, dataset path) pairs of an HDF5 recording."""

    @property
    def format(self) -> str: ...
    @property
    def joint_topic(self) -> str: ...
    @property
    def wrench_topic(self) -> str | None: ...
    @property
    def joints(self) -> tuple[str, ...] | None: ...
    @property
    def datasets(self) -> tuple[tuple[str, str], ...]: ...


LIMIT_SLACK = 0.2
"""[rad] joint angles further than this outside the robot's limits are refused (wrong unit,
joint order or robot)."""


@dataclass(frozen=True)
class StreamInfo:
    """One time series of a recording: name (e.g. "joint states /joint_states"), n_samples as
    read, span [s] and mean rate [Hz] after the stamp repair, repair (what was repaired)."""

    name: str
    n_samples: int
    span: float
    rate: float
    repair: StampRepair


@dataclass(frozen=True, eq=False)
class RawRecording(TimedPositions):
    """One recording as read, before :func:`gpdmp_cli.core.demos.preprocess.process_recording`.

    t: (T,) strictly increasing times [s] (as in the file for CSV; from the first joint stamp
    for bags). x: (T, n) tool-point positions in the world [m] (joint-space sources) or the
    Cartesian positions of the file. force: (T, k) external force [N], or None. path: the file
    (or ROS 2 bag folder). format: one of ``config.RECORDING_FORMATS`` but "auto"; detected:
    True if it was detected rather than configured. force_source: where the force came from
    ("" for none). streams: the time series read, the primary (positions) first. n_outside:
    primary samples dropped because no force was recorded around them (outside the span of a
    force stream of its own clock). notes: anything else the report should say.
    q: (T, nq) joint angles [rad] of joint-space sources, else None.
    quat: (T, 4) unit quaternions (w, x, y, z) of the tool frame in the world, sign-continuous
    (from the forward kinematics of q, or the file's columns qw, qx, qy, qz), or None.
    """

    t: np.ndarray
    x: np.ndarray
    force: np.ndarray | None
    path: Path
    format: str
    streams: tuple[StreamInfo, ...]
    detected: bool = False
    force_source: str = ""
    n_outside: int = 0
    notes: tuple[str, ...] = ()
    q: np.ndarray | None = None
    quat: np.ndarray | None = None

    @property
    def n_samples(self) -> int:
        """Samples of the primary stream as read (before the stamp repair)."""
        return self.streams[0].n_samples if self.streams else int(self.t.shape[0])


def repaired_stream(t: np.ndarray, name: str, source: str) -> tuple[np.ndarray, StreamInfo]:
    """Stamp repair (:func:`gpdmp_cli.core.demos.streams.repair_stamps`) of one stream.

    t: (T,) times [s] in file order. Returns ``(keep (T',) indices into t, StreamInfo)``."""
    keep, repair = repair_stamps(t, f"{source} ({name})")
    tk = t[keep]
    return keep, StreamInfo(name, int(t.shape[0]), float(tk[-1] - tk[0]), mean_rate(tk), repair)


def require_robot(
    robot: RobotModel | None, path: Path, fmt: str, what: str = "joint angles"
) -> RobotModel:
    """The robot model a joint-space recording needs, or a RecordingError saying how to add it."""
    if robot is None:
        from gpdmp_cli.robot.models import ROBOT_NAMES

        raise RecordingError(
            f"{path}: this {fmt} recording holds {what}; the tool positions and forces come "
            f'from the robot model: add robot = "..." (one of {", ".join(ROBOT_NAMES)}) with '
            "its base and tool to the agent's [[agent]] table"
        )
    return robot


def check_joint_angles(robot: RobotModel, q: np.ndarray, path: Path, names: list[str]) -> None:
    """Refuse joint angles (T, nq) [rad] that are not finite or lie well outside the robot's
    limits (by more than LIMIT_SLACK); ``names`` label the columns (or joints) in messages."""
    if q.ndim != 2 or q.shape[1] != robot.nq:
        raise RecordingError(
            f"{path}: {q.shape[-1] if q.ndim == 2 else q.shape} joint angle(s) per sample, but "
            f"robot {robot.name} has {robot.nq} joints; record all {robot.nq} joints in the "
            "robot's order (or choose the right robot)"
        )
    if not np.all(np.isfinite(q)):
        r, j = (int(v) for v in np.argwhere(~np.isfinite(q))[0])
        raise RecordingError(f"{path}: sample {r + 1}, {names[j]}: {q[r, j]} is not a number")
    lo, hi = q.min(axis=0), q.max(axis=0)
    bad = np.flatnonzero((lo < robot.lower - LIMIT_SLACK) | (hi > robot.upper + LIMIT_SLACK))
    if bad.size:
        j = int(bad[0])
        v = lo[j] if lo[j] < robot.lower[j] - LIMIT_SLACK else hi[j]
        raise RecordingError(
            f"{path}: {names[j]} reaches {v:.4g} rad, outside joint {robot.joint_names[j]}'s "
            f"limits [{robot.lower[j]:.3f}, {robot.upper[j]:.3f}] rad of robot {robot.name}: "
            "are the angles in degrees, the joints in another order, or is it another robot?"
        )


def from_joint_angles(
    robot: RobotModel,
    q: np.ndarray,
    path: Path,
    names: list[str],
    tau_ext: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Tool positions (T, 3) [m, world] of q (T, nq) [rad], and the tool force (T, 3) [N]
    from external joint torques tau_ext (T, nq) [N m] (None: no force); names label the
    joints (columns or joint names) in messages."""
    from gpdmp_cli.robot.force import forces_from_joint_torques
    from gpdmp_cli.robot.models import tool_positions

    check_joint_angles(robot, q, path, names)
    x = tool_positions(robot, q)
    if tau_ext is None:
        return x, None
    if tau_ext.shape != q.shape:
        raise RecordingError(
            f"{path}: {tau_ext.shape[1]} external joint torque(s) per sample but "
            f"{q.shape[1]} joint angles; record one torque per joint"
        )
    with np.errstate(all="ignore"):  # checked just below
        force = forces_from_joint_torques(robot, q, tau_ext)
    if not np.all(np.isfinite(force)):
        raise RecordingError(
            f"{path}: the external joint torques (up to {np.abs(tau_ext).max():.4g} N m) give "
            "a non-finite tool force; check the torque columns (N m, one per joint)"
        )
    return x, force


def tool_quaternions(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """The tool frame's orientation in the world along q (T, nq) [rad] (checked by
    :func:`from_joint_angles`): unit quaternions (T, 4) (w, x, y, z), sign-continuous, of the
    forward kinematics' rotation (``robot.models.tool_rotations``: base pose and tool applied)."""
    from gpdmp_cli.robot.models import tool_rotations

    return sign_continuous(quat_from_matrix(tool_rotations(robot, q)))
