"""A robot arm in the Rerun stream: its URDF geometry, its base pose and its joints over time.

Entity paths for the agent ``<a>`` (an escaped path segment): ``/<a>/<robot>/...`` the URDF
geometry (rerun's URDF loader, frames "<a>/<link>"), ``/<a>/tf_static`` the URDF's joint
origins, ``/<a>/base`` the static Transform3D "tf#/" -> "<a>/<root link>" (T_world_base) and
``/<a>/joints/<joint>`` one Transform3D column per actuated joint. Joint values are not clamped to
the URDF limits: the robot shows what was commanded.

The URDF's collision geometry is not drawn (it would cover the visual geometry). The robot is
tinted in its agent's colour: every coloured primitive of the URDF (a cylinder,
sphere, box or capsule whose material is not grey) takes the agent's colour, drawn solid; grey
parts (joints) keep theirs; meshes get the colour as their albedo factor. ``link_positions``
is the forward kinematics of the link frames from the URDF's joint origins and axes (the
scene's bounding box and camera need it; rerun does the drawing itself), ``joint_transforms``
each joint's transform in the same way, vectorised, for the joint columns.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr

from gpdmp_cli.core.demos.quaternion import (
    exp_map,
    matrix_from_quat,
    matrix_from_rpy,
    multiply,
    quat_from_matrix,
)
from gpdmp_cli.errors import ReplayError
from gpdmp_cli.viz.rerun.scene import SceneArm
from gpdmp_cli.viz.rerun.style import TIMELINE

#: Columns of a (w, x, y, z) quaternion in rerun's (x, y, z, w) order.
XYZW = [1, 2, 3, 0]


def entity_part(name: str) -> str:
    """``name`` escaped as one entity-path segment."""
    return str(rr.escape_entity_path_part(name))


def link_part(first: str, second: str) -> str:
    """The entity-path segment "<first>-<second>" of the link between two agents."""
    return f"{entity_part(first)}-{entity_part(second)}"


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
    frame_prefix: str  # of every link's transform frame, "<name>/"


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
    return LoadedRobot(part, arm, tree, found, f"{name}/{tree.root_link().name}", f"{name}/")


#: A joint's transform is logged again once it moved by more than this [rad, or m for a
#: prismatic joint] since the last logged one: 10 µm at 1 m from the axis, far below a pixel,
#: and it halves the rows of Exp 2 (the arms rest for the last minute).
JOINT_DEADBAND = 1e-5
#: A URDF colour counts as grey (kept when tinting) when its channels differ by less than this.
GREY_SPREAD = 40
#: Primitive archetypes of rerun's URDF loader, by the prefix of their colour column.
PRIMITIVES: dict[str, Any] = {
    "Cylinders3D": rr.Cylinders3D,
    "Ellipsoids3D": rr.Ellipsoids3D,
    "Boxes3D": rr.Boxes3D,
    "Capsules3D": rr.Capsules3D,
}


def log_robot(
    rec: rr.RecordingStream,
    robot: LoadedRobot,
    t: np.ndarray,
    idx: np.ndarray,
    color: np.ndarray | None = None,
) -> None:
    """The robot's geometry (tinted in ``color`` (3,) uint8 if given), its root attached to the
    world at T_world_base, its joints at the scene frames idx of the control times t (T,) [s]."""
    hidden = collision_path(robot)
    with _ros_package_path(robot.arm.urdf_path):
        # the model without its collision geometry (drawn over the visual one it would hide
        # the arm's colour; gpdmp's check draws what collides, viz.rerun.collisions)
        rec.send_chunks(robot.tree.stream().filter(content=["+ /**", f"- {hidden}/**"]))
        if color is not None:
            _tint(rec, robot.tree, color, hidden)
    T = robot.arm.T_world_base
    base = rr.Transform3D(
        translation=T[:3, 3], mat3x3=T[:3, :3], parent_frame="tf#/", child_frame=robot.root_frame
    )
    rec.log(f"{robot.part}/base", base, static=True)
    for j, joint in enumerate(robot.joints):
        entity = f"{robot.part}/joints/{entity_part(joint.name)}"
        _log_joint(rec, entity, joint, robot.arm.q[idx, j], t[idx], robot.frame_prefix)


def deadband_rows(q: np.ndarray, tol: float) -> np.ndarray:
    """Indices of the samples of q (K,) that move by more than ``tol`` from the last kept one,
    with the first and the last always kept: holding each kept value until the next (what a
    viewer does with a transform) stays within ``tol`` of q."""
    if q.shape[0] <= 2:
        return np.arange(q.shape[0])
    kept = [0]
    last = q[0]
    for k in np.flatnonzero(np.abs(np.diff(q)) > 0) + 1:  # skip the runs that do not move
        if abs(q[k] - last) > tol:
            kept.append(int(k))
            last = q[k]
    if kept[-1] != q.shape[0] - 1:
        kept.append(q.shape[0] - 1)
    return np.asarray(kept)


def _log_joint(
    rec: rr.RecordingStream,
    entity: str,
    joint: rr.urdf.UrdfJoint,
    q: np.ndarray,
    t: np.ndarray,
    prefix: str,
) -> None:
    """One joint's Transform3D at the scene frames t (K,) [s], q (K,) [rad or m], where it
    moves by more than JOINT_DEADBAND from the last logged value (``deadband_rows``); its
    frames are the links' with ``prefix``."""
    rows = deadband_rows(q, JOINT_DEADBAND)
    moved = joint_transforms(joint, q[rows])
    if moved is None:  # a joint type of several values: rerun's own computation
        columns = joint.compute_transform_columns(q[rows].tolist(), clamp=False)
    else:
        n = rows.shape[0]
        columns = rr.Transform3D.columns(
            translation=moved[0], quaternion=moved[1],
            parent_frame=[prefix + joint.parent_link] * n,
            child_frame=[prefix + joint.child_link] * n,
        )  # fmt: skip
    rec.send_columns(entity, indexes=[rr.TimeColumn(TIMELINE, duration=t[rows])], columns=columns)


def joint_transforms(
    joint: rr.urdf.UrdfJoint, q: np.ndarray
) -> tuple[np.ndarray, np.ndarray] | None:
    """(translations (K, 3) [m], quaternions (K, 4) x, y, z, w) of the joint's child link in
    its parent link at the values q (K,) [rad or m], unclamped: the URDF origin (xyz, rpy),
    then the motion along the unit axis, as ``link_positions`` composes them and as rerun's
    ``UrdfJoint.compute_transform_columns`` returns them (to its float32 rounding), for a
    revolute, continuous, prismatic or fixed joint; None for another type. Vectorised: rerun's
    took 0.21 s for the 14 joints of Exp 2's .rrd, most of its joint stream."""
    kind = joint.joint_type
    if kind not in ("revolute", "continuous", "prismatic", "fixed"):
        return None
    K = q.shape[0]
    R_origin = matrix_from_rpy(joint.origin_rpy)
    origin = quat_from_matrix(R_origin)  # (w, x, y, z), as core.demos.quaternion
    xyz = np.asarray(joint.origin_xyz, dtype=np.float64)
    axis = np.asarray(joint.axis, dtype=np.float64)
    axis = axis / (np.linalg.norm(axis) or 1.0)
    if kind in ("revolute", "continuous"):
        quat = multiply(origin, exp_map(q[:, None] * axis))[:, XYZW]
        return np.broadcast_to(xyz, (K, 3)).copy(), quat
    quat = np.broadcast_to(origin[XYZW], (K, 4)).copy()
    if kind == "fixed":
        return np.broadcast_to(xyz, (K, 3)).copy(), quat
    return xyz + (q[:, None] * axis) @ R_origin.T, quat


def collision_path(robot: LoadedRobot) -> str:
    """The entity path under which rerun's URDF loader puts the robot's collision geometry."""
    return f"/{robot.part}/{robot.tree.name}/collision_geometries"


def _tint(rec: rr.RecordingStream, tree: rr.urdf.UrdfTree, color: np.ndarray, hidden: str) -> None:
    """Static overrides that draw the tree's coloured primitives solid in ``color`` and give its
    meshes ``color`` as albedo factor (see the module docstring); nothing under ``hidden``."""
    rgb = np.asarray(color, dtype=np.uint8)
    for chunk in tree.stream(include_joint_transforms=False):
        batch = chunk.to_record_batch()
        names, entity = batch.schema.names, chunk.entity_path
        if entity.startswith(hidden + "/"):
            continue
        for prefix, archetype in PRIMITIVES.items():
            column = f"{prefix}:colors"
            if column in names:
                packed = batch[column].to_pylist()[0] or []
                colors = [rgb if _is_coloured(c) else _unpack(c) for c in packed]
                override = archetype.from_fields(colors=colors or rgb, fill_mode="solid")
                rec.log(entity, override, static=True)
        if "Asset3D:blob" in names:
            rec.log(entity, rr.Asset3D.from_fields(albedo_factor=rgb), static=True)
        if "Mesh3D:vertex_positions" in names:
            rec.log(entity, rr.Mesh3D.from_fields(albedo_factor=rgb), static=True)


def _unpack(rgba: int) -> np.ndarray:
    """(4,) uint8 of a rerun colour packed as 0xRRGGBBAA."""
    return np.array([(rgba >> s) & 0xFF for s in (24, 16, 8, 0)], dtype=np.uint8)


def _is_coloured(rgba: int) -> bool:
    r, g, b, _ = _unpack(rgba).astype(int)
    return max(r, g, b) - min(r, g, b) >= GREY_SPREAD


def _kinematic_order(robot: LoadedRobot) -> list[rr.urdf.UrdfJoint]:
    """The URDF's joints from the root link outwards (each after the joint of its parent
    link); joints of links not connected to the root are left out (not drawn either)."""
    reached = {robot.tree.root_link().name}
    pending = list(robot.tree.joints())
    order: list[rr.urdf.UrdfJoint] = []
    while pending:
        ready = [j for j in pending if j.parent_link in reached]
        if not ready:
            break
        for j in ready:
            order.append(j)
            reached.add(j.child_link)
            pending.remove(j)
    return order


def link_names(robot: LoadedRobot) -> tuple[str, ...]:
    """The links of ``robot`` in the order of ``link_positions``: the root, then outwards."""
    return (robot.tree.root_link().name, *(j.child_link for j in _kinematic_order(robot)))


def link_positions(robot: LoadedRobot, rows: np.ndarray) -> np.ndarray:
    """(K, n_links, 3) world positions [m] of the link frames ``link_names(robot)`` at the
    samples ``rows`` (K,) of its joint trajectory: T_world_link = T_world_parent · origin ·
    motion(q) along each joint, with the URDF's origin (xyz, rpy) and unit axis; joints not in
    q (fixed, passive) at 0."""
    q_of = {j.name: robot.arm.q[rows, c] for c, j in enumerate(robot.joints)}
    K = len(rows)
    poses = {robot.tree.root_link().name: np.broadcast_to(robot.arm.T_world_base, (K, 4, 4))}
    for j in _kinematic_order(robot):
        origin = np.eye(4)
        origin[:3, :3] = matrix_from_rpy(j.origin_rpy)
        origin[:3, 3] = j.origin_xyz
        motion = np.broadcast_to(np.eye(4), (K, 4, 4)).copy()
        q = q_of.get(j.name, np.zeros(K))
        axis = np.asarray(j.axis, dtype=np.float64)
        axis = axis / (np.linalg.norm(axis) or 1.0)
        if j.joint_type in ("revolute", "continuous"):
            motion[:, :3, :3] = matrix_from_quat(exp_map(q[:, None] * axis))
        elif j.joint_type == "prismatic":
            motion[:, :3, 3] = q[:, None] * axis
        poses[j.child_link] = poses[j.parent_link] @ origin @ motion
    return np.stack([poses[name][:, :3, 3] for name in link_names(robot)], axis=1)
