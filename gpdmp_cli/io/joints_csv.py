"""Export of the arms' joint trajectories as CSV files: ``joints.csv`` -> one
``joints_<agent>.csv`` per arm with columns time [s], q1..qn [rad] at the control rate, and
for a team with orientation one ``joints_<agent>_pose.csv`` per agent (t, x, y, z, qw, qx,
qy, qz: the columns of a Cartesian recording, so ``gpdmp record`` reads it back).

Nothing is written unless every arm's trajectory is within its joint position, velocity and
acceleration limits (``robot.limits``) and, unless --allow-collisions, free of collisions
(``check_export_collisions``; the same for a ROS 2 bag), and then every file is published together
(``io.atomic``). Shapes: T samples, nq joints.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Protocol, TypeVar

import numpy as np

from gpdmp_cli.errors import ReplayError
from gpdmp_cli.io.atomic import AtomicFiles
from gpdmp_cli.robot.arms import ArmReplay
from gpdmp_cli.robot.clearance import Contact
from gpdmp_cli.robot.limits import check_joint_trajectory, describe


class _Named(Protocol):
    @property
    def name(self) -> str: ...


N = TypeVar("N", bound=_Named)


def export_paths(path: Path, arms: Sequence[N | None]) -> list[tuple[N, Path]]:
    """joints.csv -> joints_<agent>.csv for every arm (anything with a ``name``: an arm, or
    the agent that will drive one)."""
    return [(a, path.with_name(f"{path.stem}_{a.name}{path.suffix or '.csv'}")) for a in arms if a]


def check_export(arms: Sequence[ArmReplay | None], dt: float) -> None:
    """ReplayError naming agent, joint, time and excess if an arm's joint trajectory violates
    its position, velocity or acceleration limits (checked at the control rate dt [s])."""
    if not any(arm is not None for arm in arms):
        raise ReplayError("--export needs agents with robots; this replay has none")
    for arm in arms:
        if arm is None:
            continue
        violations = check_joint_trajectory(arm.robot, arm.q, dt)
        if violations:
            order = {"position": 0, "velocity": 1, "acceleration": 2}
            kind = min((v.kind for v in violations), key=order.__getitem__)
            worst = max(
                (v for v in violations if v.kind == kind),
                key=lambda v: v.excess / max(v.limit, 1e-12),
            )  # the most basic kind first: position, then velocity, then acceleration
            more = f" (and {len(violations) - 1} more)" if len(violations) > 1 else ""
            raise ReplayError(
                f"not exporting: agent {arm.name!r}: {describe(worst)}{more}; slow the replay "
                "down with --tau > 1 or move the goal"
            )


def check_export_collisions(contacts: Sequence[Contact], say: Callable[[str], None]) -> None:
    """ReplayError if the replay's collision check (``robot.clearance``) found colliding
    pairs: each is first told to ``say`` on a line of its own (pair, first time, depth), then
    the error says nothing is exported and how to export anyway."""
    if not contacts:
        return
    for c in contacts:
        say(c.describe())
    n = len(contacts)
    raise ReplayError(
        f"not exporting: {n} colliding pair{'s' if n != 1 else ''} (listed above) — nothing "
        "written; move the bases or the goals apart, or give --allow-collisions to export anyway"
    )


def pose_paths(path: Path, names: Sequence[str]) -> list[Path]:
    """joints.csv -> joints_<agent>_pose.csv for every agent named (those with orientation)."""
    return [path.with_name(f"{path.stem}_{name}_pose{path.suffix or '.csv'}") for name in names]


def export_joints(
    path: Path,
    arms: Sequence[ArmReplay | None],
    t: np.ndarray,
    dt: float,
    poses: Sequence[tuple[str, np.ndarray, np.ndarray]] = (),
) -> list[Path]:
    """Check the limits (``check_export``), then write ``<stem>_<agent>.csv`` (columns time
    [s], q1..qn [rad]) for each arm, and ``<stem>_<agent>_pose.csv`` (t [s], x, y, z
    [position unit], qw, qx, qy, qz) for each of ``poses`` (name, positions (T, 3),
    orientations (T, 4)): the tool pose an arm reaches, or a Cartesian agent's reproduced one.
    Nothing is written if any arm violates a limit."""
    if any(arm is not None for arm in arms) or not poses:
        check_export(arms, dt)
    targets = export_paths(path, arms)
    pose_targets = pose_paths(path, [name for name, _, _ in poses])
    with AtomicFiles() as out:
        for arm, target in targets:
            header = ",".join(["time", *(f"q{k + 1}" for k in range(arm.q.shape[1]))])
            with out.open(target, "w", encoding="ascii") as fh:
                np.savetxt(fh, np.column_stack([t, arm.q]), delimiter=",", header=header,
                           comments="", fmt="%.9f")  # fmt: skip
        for (_, x, quat), target in zip(poses, pose_targets, strict=True):
            with out.open(target, "w", encoding="ascii") as fh:
                np.savetxt(fh, np.column_stack([t, x, quat]), delimiter=",",
                           header="t,x,y,z,qw,qx,qy,qz", comments="", fmt="%.9f")  # fmt: skip
    return [target for _, target in targets] + pose_targets
