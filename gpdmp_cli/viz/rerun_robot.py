"""A robot arm in the Rerun stream: its URDF geometry, its base pose and its joints over time.

Entity paths for the agent ``<a>`` (an escaped path segment): ``/<a>/<robot>/...`` the URDF
geometry (rerun's URDF loader, frames "<a>/<link>"), ``/<a>/tf_static`` the URDF's joint
origins, ``/<a>/base`` the static Transform3D "tf#/" -> "<a>/<root link>" (T_world_base) and
``/<a>/joints/<joint>`` one Transform3D column per actuated joint. Joint values are not clamped to
the URDF limits: the robot shows what was commanded.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr

from gpdmp_cli.errors import ReplayError
from gpdmp_cli.viz.scene import SceneArm


def entity_part(name: str) -> str:
    """``name`` escaped as one entity-path segment."""
    return str(rr.escape_entity_path_part(name))


@contextmanager
def _ros_package_path(urdf_path: Path) -> Iterator[None]:
    """Let rerun resolve package:// meshes: add the parents of the enclosing ROS packages."""
    roots = [str(p.parent) for p in urdf_path.resolve().parents if (p / "package.xml").is_file()]
    old = os.environ.get("ROS_PACKAGE_PATH")
    os.environ["ROS_PACKAGE_PATH"] = os.pathsep.join(roots + ([old] if old else []))
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("ROS_PACKAGE_PATH", None)
        else:
            os.environ["ROS_PACKAGE_PATH"] = old


@dataclass(frozen=True)
class LoadedRobot:
    """An arm's URDF as loaded by rerun, with its actuated joints in the order of q."""

    part: str  # the entity path segment (the escaped agent name)
    arm: SceneArm
    tree: rr.urdf.UrdfTree
    joints: tuple[rr.urdf.UrdfJoint, ...]
    root_frame: str


def load_robot(name: str, arm: SceneArm) -> LoadedRobot:
    part = entity_part(name)
    try:
        tree = rr.urdf.UrdfTree.from_file_path(
            arm.urdf_path,
            part,
            frame_prefix=f"{name}/",
            static_transform_entity_path=f"{part}/tf_static",
        )
    except Exception as exc:  # rerun raises ValueError/RuntimeError/OSError for a bad URDF
        raise ReplayError(f"cannot load the URDF {arm.urdf_path} of {name!r}: {exc}") from None
    joints = [tree.get_joint_by_name(j) for j in arm.joint_names]
    missing = [j for j, joint in zip(arm.joint_names, joints, strict=True) if joint is None]
    if missing:
        known = [j.name for j in tree.joints() if j.joint_type != "fixed"]
        raise ReplayError(
            f"agent {name!r}: joints {missing} are not in {arm.urdf_path.name}; "
            f"its movable joints are {known}"
        )
    found = tuple(j for j in joints if j is not None)
    return LoadedRobot(part, arm, tree, found, f"{name}/{tree.root_link().name}")


def log_robot(
    rec: rr.RecordingStream, robot: LoadedRobot, t_scene: rr.TimeColumn, idx: np.ndarray
) -> None:
    """The robot's geometry, its root attached to the world at T_world_base, its joints."""
    with _ros_package_path(robot.arm.urdf_path):
        robot.tree.log_to_recording(rec)
    T = robot.arm.T_world_base
    base = rr.Transform3D(
        translation=T[:3, 3], mat3x3=T[:3, :3], parent_frame="tf#/", child_frame=robot.root_frame
    )
    rec.log(f"{robot.part}/base", base, static=True)
    for j, joint in enumerate(robot.joints):
        columns = joint.compute_transform_columns(robot.arm.q[idx, j].tolist(), clamp=False)
        entity = f"{robot.part}/joints/{entity_part(joint.name)}"
        rec.send_columns(entity, indexes=[t_scene], columns=columns)
