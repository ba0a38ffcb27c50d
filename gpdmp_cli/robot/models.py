"""Robot arm models: the two KUKA arms of this package and four example-robot-data arms.

Frames. ``robot.model`` is expressed in the WORLD frame: the base pose T_world_base is baked into
the placement of the first joint (and of the frames fixed to the root link), so Pinocchio's
forward kinematics on ``robot.model``/``robot.data`` returns world coordinates. A viewer that
loads ``robot.urdf_path`` must place the URDF root link at ``robot.T_world_base`` itself.
The tool point is the frame ``"tool"``: the flange/end-effector frame of the arm moved by the
``tool`` offset [m], expressed in that flange frame (its orientation is the flange's).

Configurations q (nq,) [rad] hold one angle per arm joint (every joint is revolute, nq = nv):
Panda fingers are locked at 0 (``pin.buildReducedModel``); the Kinova Jaco2's continuous joints
become revolute joints with the ±2π range its URDF states. Limits per robot are in ``_SPECS``.
"""

from __future__ import annotations

import importlib.metadata
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import pinocchio as pin

from gpdmp_cli.errors import ConfigError
from gpdmp_cli.robot.chain import chain_of, chain_tool_sweep

ROBOT_NAMES = ("kuka_lwr4", "iiwa14", "panda", "ur5", "kinova", "xarm7")

_D = np.pi / 180.0
_URDF_DIR = Path(__file__).resolve().parent / "urdf"  # written by make_urdf.py


@dataclass(frozen=True)
class _Spec:
    """urdf: the KUKA name, or a path under example-robot-data's share dir; ee: flange frame;
    q_neutral (nq,) [rad]; accel (nq,) [rad/s²] or None for 2 × the URDF velocity limit [1/s];
    locked: joints fixed at 0."""

    urdf: str
    ee: str
    q_neutral: tuple[float, ...]
    accel: tuple[float, ...] | None = None
    locked: tuple[str, ...] = ()


# q_neutral: elbow bent, tool in front of the base pointing down, no joint at 0 where 0 is a
# singularity (elbow, wrist), >= 15° inside every limit; tests check the 6 x nq Jacobian has
# full rank there. accel: Franka publishes per-joint limits (Panda datasheet, "Limits for
# Panda"); KUKA, UR, Kinova and UFactory publish none for these arms, so the default is 2 × the
# velocity limit (full speed within 0.5 s) — conservative for a replayed demonstration.
_SPECS = {
    "kuka_lwr4": _Spec("kuka_lwr4", "flange", tuple(_D * a for a in (0, -30, 0, 90, 0, -60, 0))),
    "iiwa14": _Spec("iiwa14", "flange", tuple(_D * a for a in (0, 30, 0, -90, 0, 60, 0))),
    "panda": _Spec(
        "panda_description/urdf/panda.urdf",
        "panda_hand_tcp",
        (0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4),  # SRDF "default"
        accel=(15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0),
        locked=("panda_finger_joint1", "panda_finger_joint2"),
    ),
    "ur5": _Spec(
        "ur_description/urdf/ur5_robot.urdf",
        "tool0",
        (0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0),
    ),
    "kinova": _Spec(
        "kinova_description/robots/kinova.urdf",
        "j2s6s200_end_effector",
        tuple(_D * a for a in (120, 150, 300, 90, 270, -30)),
    ),
    "xarm7": _Spec("xarm_description/urdf/xarm7.urdf", "link_eef", (0, 0, 0, 1.2, 0, 1.2, 0)),
}


@dataclass(frozen=True, eq=False)
class RobotModel:
    """One arm, ready for forward and inverse kinematics in the world frame.

    model/data: Pinocchio model (world frame, see the module docstring) and its workspace (not
    thread-safe: one RobotModel per thread). urdf_path: the URDF file a viewer loads, with
    package_dirs to resolve ``package://`` meshes. tool_frame: frame id of the tool point;
    ee_frame: name of the flange frame it hangs from; tool (3,) [m]: offset in that frame.
    T_world_base: base pose. lower, upper (nq,) [rad]; velocity_limit (nq,) [rad/s];
    acceleration_limit (nq,) [rad/s²]; q_neutral (nq,) [rad]; joint_names: nq names.
    """

    name: str
    model: pin.Model
    data: pin.Data
    urdf_path: Path
    package_dirs: tuple[Path, ...]
    tool_frame: int
    ee_frame: str
    tool: np.ndarray
    T_world_base: pin.SE3
    lower: np.ndarray
    upper: np.ndarray
    velocity_limit: np.ndarray
    acceleration_limit: np.ndarray
    q_neutral: np.ndarray
    joint_names: tuple[str, ...]

    @property
    def nq(self) -> int:
        """Number of joint angles."""
        return int(self.model.nq)


def erd_share_dir() -> Path:
    """The directory ``package://example-robot-data/...`` paths resolve against."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as e:
        raise ConfigError(
            "example-robot-data is not installed: pip install example-robot-data"
        ) from e
    return Path(str(dist.locate_file("cmeel.prefix/share")))


def base_pose(base: Sequence[float]) -> pin.SE3:
    """base [x, y, z, roll, pitch, yaw] ([m], [rad]; R = Rz(yaw) Ry(pitch) Rx(roll)) -> SE3."""
    b = np.asarray(base, dtype=float).reshape(-1)
    if b.shape != (6,) or not np.all(np.isfinite(b)):
        raise ConfigError(f"base must be 6 finite numbers [x, y, z, roll, pitch, yaw], got {base}")
    return pin.SE3(pin.rpy.rpyToMatrix(b[3], b[4], b[5]), b[:3].copy())


def _build(name: str, spec: _Spec) -> tuple[pin.Model, Path, tuple[Path, ...]]:
    if name in ("kuka_lwr4", "iiwa14"):
        path = _URDF_DIR / f"{name}.urdf"
        return pin.buildModelFromUrdf(str(path)), path, (path.parent,)
    share = erd_share_dir()
    path = share / "example-robot-data" / "robots" / spec.urdf
    if not path.is_file():
        raise ConfigError(
            f"robot {name!r}: example-robot-data has no {spec.urdf} (looked for {path}); "
            "install example-robot-data>=6 or choose another robot"
        )
    xml = path.read_text(encoding="utf-8").replace('type="continuous"', 'type="revolute"')
    model = pin.buildModelFromXML(xml)
    if spec.locked:
        ids = [model.getJointId(j) for j in spec.locked]
        model = pin.buildReducedModel(model, ids, pin.neutral(model))
    return model, path, (share,)


def load_robot(
    name: str,
    base: Sequence[float] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    tool: Sequence[float] = (0.0, 0.0, 0.0),
) -> RobotModel:
    """Load arm `name` (one of ROBOT_NAMES) with its base at `base` and tool offset `tool`.

    base: [x, y, z, roll, pitch, yaw] of the base in the world ([m], [rad]); tool (3,) [m]: the
    tool point in the flange frame. Raises ConfigError for an unknown name or a missing file.
    """
    if name not in _SPECS:
        raise ConfigError(f"unknown robot {name!r}; choose one of: {', '.join(ROBOT_NAMES)}")
    spec = _SPECS[name]
    T_world_base = base_pose(base)
    p_tool = np.asarray(tool, dtype=float).reshape(-1)
    if p_tool.shape != (3,) or not np.all(np.isfinite(p_tool)):
        raise ConfigError(f"tool must be 3 finite numbers [x, y, z] in metres, got {tool}")
    model, path, package_dirs = _build(name, spec)
    if model.nq != model.nv or model.nq not in (6, 7):
        raise ConfigError(f"robot {name!r}: expected a 6/7-joint revolute arm, got nq = {model.nq}")
    for j in range(1, model.njoints):  # bake the base pose into the model
        if model.parents[j] == 0:
            model.jointPlacements[j] = T_world_base * model.jointPlacements[j]
    for i in range(1, len(model.frames)):
        f = model.frames[i]
        if f.parentJoint == 0:
            f.placement = T_world_base * f.placement
            model.frames[i] = f
    if not model.existFrame(spec.ee):
        raise ConfigError(f"robot {name!r}: its URDF {path} has no frame {spec.ee!r}")
    ee_id = model.getFrameId(spec.ee)
    ee = model.frames[ee_id]
    placement = ee.placement * pin.SE3(np.eye(3), p_tool)
    tool_id = model.addFrame(
        pin.Frame("tool", ee.parentJoint, ee_id, placement, pin.FrameType.OP_FRAME), False
    )
    vel = np.array(model.velocityLimit, dtype=float)
    accel = 2.0 * vel if spec.accel is None else np.array(spec.accel, dtype=float)
    return RobotModel(
        name=name,
        model=model,
        data=model.createData(),
        urdf_path=path,
        package_dirs=package_dirs,
        tool_frame=int(tool_id),
        ee_frame=spec.ee,
        tool=p_tool,
        T_world_base=T_world_base,
        lower=np.array(model.lowerPositionLimit, dtype=float),
        upper=np.array(model.upperPositionLimit, dtype=float),
        velocity_limit=vel,
        acceleration_limit=accel,
        q_neutral=np.array(spec.q_neutral, dtype=float),
        joint_names=tuple(model.names[j] for j in range(1, model.njoints)),
    )


def tool_pose(robot: RobotModel, q: np.ndarray) -> pin.SE3:
    """World pose of the tool frame at q (nq,) [rad] (a copy)."""
    pin.forwardKinematics(robot.model, robot.data, np.asarray(q, dtype=float))
    return pin.SE3(pin.updateFramePlacement(robot.model, robot.data, robot.tool_frame))


def tool_position(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """World position (3,) [m] of the tool point at q (nq,) [rad]."""
    return tool_pose(robot, q).translation.copy()


def tool_positions(robot: RobotModel, Q: np.ndarray) -> np.ndarray:
    """World positions (T, 3) [m] of the tool point along Q (T, nq) [rad]."""
    return _tool_sweep(robot, Q, "translation")


def tool_rotations(robot: RobotModel, Q: np.ndarray) -> np.ndarray:
    """World rotations (T, 3, 3) of the tool frame along Q (T, nq) [rad]: R maps tool-frame
    vectors into the world (base pose baked in; the tool offset moves the point, not the
    frame's orientation, which is the flange's). Pinocchio's ``oMf[tool].rotation``."""
    return _tool_sweep(robot, Q, "rotation")


def _tool_sweep(
    robot: RobotModel, Q: np.ndarray, part: Literal["translation", "rotation"]
) -> np.ndarray:
    """The tool frame's world ``part`` along Q (T, nq) [rad]: positions (T, 3) [m] or
    rotations (T, 3, 3); compiled (robot.chain) for a serial chain, else Pinocchio per row."""
    Q = np.asarray(Q, dtype=float)
    out = np.empty((Q.shape[0], 3) if part == "translation" else (Q.shape[0], 3, 3))
    m, d, fid = robot.model, robot.data, robot.tool_frame
    chain = chain_of(m, fid)
    if chain is not None and Q.ndim == 2 and Q.shape[1] == robot.nq:  # compiled (robot.chain)
        p_out = out if part == "translation" else np.empty((0, 3))
        R_out = out if part == "rotation" else np.empty((0, 3, 3))
        chain_tool_sweep(*chain, np.ascontiguousarray(Q), p_out, np.empty((0, 3, robot.nq)), R_out)
        return out
    for k in range(Q.shape[0]):
        pin.forwardKinematics(m, d, Q[k])
        out[k] = getattr(pin.updateFramePlacement(m, d, fid), part)
    return out


def tool_jacobian(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """(6, nq) Jacobian of the tool frame at q [rad], LOCAL_WORLD_ALIGNED: rows 0-2 are
    d p_tool_world / dq [m/rad], rows 3-5 the world angular velocity per joint rate [1]."""
    q = np.asarray(q, dtype=float)
    return pin.computeFrameJacobian(
        robot.model, robot.data, q, robot.tool_frame, pin.LOCAL_WORLD_ALIGNED
    ).copy()
